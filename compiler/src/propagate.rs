//! Unit propagation for the conditioner: pruning separator instances that cannot extend.
//!
//! The paper's `dnnf(N, α)` enumerates every instance β of N's separator and drops those
//! whose children compile to False. That is exact but can be slow: an instance that
//! contradicts the clauses below N only through variables *local* to N (not yet assigned)
//! is found out only after compiling a child, once per instance. Darwiche's compilers
//! (c2d) run unit resolution while conditioning to find such instances early; this module
//! does the same in the encoding's variable logic, where a clause whose surviving literals
//! all name one variable `y` is not a single forced value but a restriction of `y`'s
//! domain to those literals' values.
//!
//! **Why it changes nothing but time.** The compiler returns the constant False for
//! `dnnf(N, α)` exactly when the clauses below N are unsatisfiable under α: a leaf is
//! False when α falsifies its clause, an AND of decomposable children when one of them is
//! False, and an OR when no instance survives. Unit propagation only ever proves
//! unsatisfiability, so an instance (or a prefix of one) it rejects is one that the
//! enumeration would have dropped anyway, and the DNNF is the same.
//!
//! **Why caching stays sound.** Propagation at N reads only the clauses below N (their
//! positions in [`Dtree::leaf_order`] form N's range). The variables of those clauses are
//! N's context, which α fixes, and variables local to N's subtree, which no clause outside
//! it mentions. So the domains that reach a node are a function of its context values,
//! like the node's cached result.
//!
//! Domains are bit masks, so propagation is off when a variable has more than 64 values.

use crate::dtree::Dtree;
use crate::encode::Encoding;
use std::ops::Range;

/// The live domains of every CNF variable, with an undo trail.
pub(crate) struct Units<'a> {
    enc: &'a Encoding,
    enabled: bool,
    /// Allowed values of every variable, one bit per value.
    domain: Vec<u64>,
    /// The clauses that mention each variable.
    occurs: Vec<Box<[u32]>>,
    /// Each clause's position in the dtree's leaf order.
    position: Vec<u32>,
    /// (variable, previous domain) for every narrowing, oldest first.
    trail: Vec<(u32, u64)>,
    queue: Vec<u32>,
}

impl<'a> Units<'a> {
    pub(crate) fn new(enc: &'a Encoding, dtree: &Dtree) -> Self {
        let enabled = enc.domain_sizes.iter().all(|&d| d <= 64);
        let domain = enc
            .domain_sizes
            .iter()
            .map(|&d| if d >= 64 { u64::MAX } else { (1u64 << d) - 1 })
            .collect();
        let mut occurs: Vec<Vec<u32>> = vec![Vec::new(); enc.num_vars()];
        for (c, clause) in enc.clauses.iter().enumerate() {
            let mut last = None;
            for l in clause {
                // Literals are sorted, so one variable's literals are adjacent.
                if last != Some(l.var) {
                    occurs[l.var as usize].push(c as u32);
                    last = Some(l.var);
                }
            }
        }
        let mut position = vec![u32::MAX; enc.clauses.len()];
        for (p, &c) in dtree.leaf_order.iter().enumerate() {
            position[c as usize] = p as u32;
        }
        Units {
            enc,
            enabled,
            domain,
            occurs: occurs.into_iter().map(Vec::into_boxed_slice).collect(),
            position,
            trail: Vec::new(),
            queue: Vec::new(),
        }
    }

    /// Turn propagation off (to compare against the plain enumeration).
    #[cfg(test)]
    pub(crate) fn disable(&mut self) {
        self.enabled = false;
    }

    /// May `x` still take `value`?
    pub(crate) fn allows(&self, x: u32, value: u16) -> bool {
        !self.enabled || self.domain[x as usize] & (1 << value) != 0
    }

    /// A point to [`Self::undo`] to.
    pub(crate) fn mark(&self) -> usize {
        self.trail.len()
    }

    pub(crate) fn undo(&mut self, mark: usize) {
        for (x, old) in self.trail.drain(mark..).rev() {
            self.domain[x as usize] = old;
        }
    }

    /// Set `x = value` and propagate over the clauses at leaf positions `clauses` (a dtree
    /// node's range). `false` means a clause there has no value left: no extension of α
    /// satisfies them. Either way, [`Self::undo`] to a mark taken before restores.
    pub(crate) fn assign(&mut self, x: u32, value: u16, clauses: &Range<u32>) -> bool {
        if !self.enabled {
            return true;
        }
        self.narrow(x, 1 << value);
        while let Some(v) = self.queue.pop() {
            for i in 0..self.occurs[v as usize].len() {
                let c = self.occurs[v as usize][i];
                if !clauses.contains(&self.position[c as usize]) {
                    continue;
                }
                match self.survivors(c) {
                    Survivors::None => {
                        self.queue.clear();
                        return false;
                    }
                    Survivors::One(y, mask) => {
                        let narrowed = self.domain[y as usize] & mask;
                        if narrowed != self.domain[y as usize] {
                            self.narrow(y, narrowed);
                        }
                    }
                    Survivors::Many => {}
                }
            }
        }
        true
    }

    fn narrow(&mut self, x: u32, to: u64) {
        self.trail.push((x, self.domain[x as usize]));
        self.domain[x as usize] = to;
        self.queue.push(x);
    }

    /// What is left of clause `c`: nothing, the values of one variable, or more.
    fn survivors(&self, c: u32) -> Survivors {
        let mut var = u32::MAX;
        let mut mask = 0u64;
        for l in &self.enc.clauses[c as usize] {
            if self.domain[l.var as usize] & (1 << l.value) == 0 {
                continue;
            }
            if var != l.var {
                if var != u32::MAX {
                    return Survivors::Many;
                }
                var = l.var;
            }
            mask |= 1 << l.value;
        }
        if var == u32::MAX {
            Survivors::None
        } else {
            Survivors::One(var, mask)
        }
    }
}

enum Survivors {
    None,
    One(u32, u64),
    Many,
}
