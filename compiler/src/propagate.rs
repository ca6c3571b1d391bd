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
//! Only clauses of at most [`LONG_CLAUSE`] literals propagate; the conditioner checks
//! longer ones once the enumeration has assigned all their variables.
//!
//! Domains are bit masks. A variable of 64 values or more, which no mask holds, is only
//! ever free or set: its clauses still propagate to the others and are still found
//! falsified, but nothing narrows it.

use crate::dtree::Dtree;
use crate::encode::Encoding;
use std::ops::Range;

/// Clauses longer than this do not propagate: rescanning one whenever one of its
/// variables narrows costs its length, and such clauses (the frame axioms of a variable
/// with many values and writers) seldom become unit. The conditioner only checks them
/// once they are fully assigned. (3blocks n = 4: its frame clauses are 9–16 literals long
/// and must propagate; a 70-value variable's are ~140 long and made compiling 15x
/// slower.)
pub(crate) const LONG_CLAUSE: usize = 16;

/// Marks the domain of a variable too wide for a mask (64 values or more).
const WIDE: u64 = 1 << 63;

/// The live domains of every CNF variable, with an undo trail.
pub(crate) struct Units<'a> {
    enc: &'a Encoding,
    enabled: bool,
    /// Allowed values of every variable, one bit per value; for a variable of 64 values or
    /// more, [`WIDE`] plus the value it is set to plus one, or plus 0 while it is free.
    domain: Vec<u64>,
    /// The clauses that mention each variable, as (position in the dtree's leaf order,
    /// clause), sorted by position: those below a dtree node are one run of each list.
    occurs: Vec<Box<[(u32, u32)]>>,
    /// (variable, previous domain) for every narrowing, oldest first.
    trail: Vec<(u32, u64)>,
    queue: Vec<u32>,
}

impl<'a> Units<'a> {
    pub(crate) fn new(enc: &'a Encoding, dtree: &Dtree) -> Self {
        let domain = enc
            .domain_sizes
            .iter()
            .map(|&d| if d >= 64 { WIDE } else { (1u64 << d) - 1 })
            .collect();
        let mut position = vec![u32::MAX; enc.clauses.len()];
        for (p, &c) in dtree.leaf_order.iter().enumerate() {
            position[c as usize] = p as u32;
        }
        let mut occurs: Vec<Vec<(u32, u32)>> = vec![Vec::new(); enc.num_vars()];
        for (c, clause) in enc.clauses.iter().enumerate() {
            if clause.len() > LONG_CLAUSE {
                continue;
            }
            let mut last = None;
            for l in clause {
                // Literals are sorted, so one variable's literals are adjacent.
                if last != Some(l.var) {
                    occurs[l.var as usize].push((position[c], c as u32));
                    last = Some(l.var);
                }
            }
        }
        for o in &mut occurs {
            o.sort_unstable();
        }
        Units {
            enc,
            enabled: true,
            domain,
            occurs: occurs.into_iter().map(Vec::into_boxed_slice).collect(),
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
        let d = self.domain[x as usize];
        if d & WIDE == 0 {
            d & (1 << value) != 0
        } else {
            d == WIDE || d == WIDE + value as u64 + 1
        }
    }

    fn is_wide(&self, x: u32) -> bool {
        self.domain[x as usize] & WIDE != 0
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
        let to = if self.is_wide(x) {
            WIDE + value as u64 + 1
        } else {
            1 << value
        };
        self.narrow(x, to);
        while let Some(v) = self.queue.pop() {
            // Only the clauses below the node propagate: a run of the sorted list, found
            // by binary search rather than by testing every clause that mentions `v`
            // (most of them lie outside a deep node's range; this was ~70 % of compiling).
            let occurs = &self.occurs[v as usize];
            let from = occurs.partition_point(|&(p, _)| p < clauses.start);
            let to = from + occurs[from..].partition_point(|&(p, _)| p < clauses.end);
            for i in from..to {
                let c = self.occurs[v as usize][i].1;
                match self.survivors(c) {
                    Survivors::None => {
                        self.queue.clear();
                        return false;
                    }
                    Survivors::One(y, _) if self.is_wide(y) => {}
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
            if !self.allows(l.var, l.value) {
                continue;
            }
            if var != l.var {
                if var != u32::MAX {
                    return Survivors::Many;
                }
                var = l.var;
            }
            // (A wide variable's values may not fit; its mask is never used.)
            mask |= 1u64.checked_shl(l.value as u32).unwrap_or(0);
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

#[cfg(test)]
mod tests {
    use crate::parse::parse_domain;
    use crate::query::{Answer, Query};
    use crate::universal::UniversalPlan;

    /// A variable with more values than a mask holds is never narrowed, but its clauses
    /// still prune (without that this compile runs out of memory), and the plan is the
    /// search baseline's.
    #[test]
    fn a_variable_of_more_than_64_values_compiles_and_agrees_with_search() {
        let values: Vec<String> = (0..70).map(|i| format!("p{i}")).collect();
        let mut text = format!(
            "(make-var :name at :values ({}))\n(make-var :name lamp :values (off on))\n",
            values.join(" ")
        );
        for i in 0..69 {
            text += &format!(
                "(make-op :name step{i} :prec (at=p{i} lamp=on) :post (at=p{}))\n",
                i + 1
            );
        }
        text += "(make-op :name switch :prec (lamp=off) :post (lamp=on) :cost 2)\n";
        let domain = parse_domain("wide.dom", &text).unwrap();
        let plan =
            UniversalPlan::compile(domain, 3, Default::default(), &Default::default()).unwrap();
        let search = plan.search();
        let mut eval = plan.evaluator();
        for (state, goal) in [
            ("at=p3,lamp=off", "at=p5"),
            ("at=p3,lamp=on", "at=p6"),
            ("at=p3,lamp=off", "at=p6"),
            ("at=p68,lamp=on", "at=p69"),
            ("at=p0,lamp=on", "at=p0,lamp=off"),
        ] {
            let q = Query::parse(&plan.domain, state, goal).unwrap();
            let cost = |a: Answer| match a {
                Answer::Plan(p) => Some(p.combined),
                Answer::Unreachable => None,
            };
            let want = cost(search.answer(&q));
            assert_eq!(cost(eval.evaluate(&q)), want, "{state} -> {goal}");
        }
        // And the middle one needs four steps: not within three levels.
        let q = Query::parse(&plan.domain, "at=p3,lamp=off", "at=p6").unwrap();
        assert_eq!(eval.evaluate(&q), Answer::Unreachable);
    }
}
