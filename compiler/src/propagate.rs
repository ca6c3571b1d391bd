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
//! **Why caching stays sound.** Propagation at N reads only the clauses below N, and it
//! needs no filter for that. A variable of a clause below N that some clause outside N
//! also mentions lies in both subtrees of an ancestor, so it is in that ancestor's
//! separator or acutset: it is in N's context, which α fixes to one value, and a clause
//! cannot narrow it further. Every variable that does narrow, the separator variable set
//! and whatever follows, is therefore local to N's subtree, and so is every clause of it.
//! So the domains that reach a node are a function of its context values, like the
//! node's cached result. (Visits once went through a binary search for the clauses inside
//! N's leaf range: measured on rovers chain and star, K = 16, n = 3, that run was always
//! the whole list, and the search a quarter of propagation. Tests and debug builds now
//! check that every clause visited lies in the range.)
//!
//! Only clauses of at most [`LONG_CLAUSE`] literals propagate; the conditioner checks
//! longer ones once the enumeration has assigned all their variables.
//!
//! **Which clauses a narrowing visits.** What a clause tells (its surviving values) changes
//! only when one of its literals leaves a domain. So the clauses are listed by literal,
//! and narrowing `x` visits the lists of the values it removes, not every clause of `x`:
//! setting an action true skips its frame clauses, which it satisfies, and setting a state
//! variable skips the clauses of the value it keeps. (rovers chain K = 16, n = 3 compiled
//! 1.9 times faster; chain K = 4, n = 4 and star K = 8, n = 3 1.2–1.3 times.) The one
//! exception is a clause on one variable only, `x = a ∨ x = b`: it restricts `x` from the
//! start, but propagation looks at it only once `x` narrows, whichever values go; it is
//! listed under every value of `x`. With it, propagation reaches exactly the fixpoint of
//! visiting every clause of every narrowed variable, the same pruning and the same DNNF
//! (a unit test checks this against that propagation). Two watched literals per clause
//! in place of these lists were measured 10 % slower (design.md): the clauses are short.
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
    /// For every literal `x = v` (at `first_literal[x] + v`): the clauses that can change
    /// when `v` leaves `x`'s domain. These are the clauses with that literal; a clause
    /// whose literals all name one variable is in the lists of all its values (see
    /// [`Self::new`]).
    occurs: Vec<Box<[u32]>>,
    /// Each clause's position in the dtree's leaf order (`u32::MAX` for none), to check
    /// in tests that propagation stays below the node (module docs).
    position: Vec<u32>,
    /// Where each variable's literals start in `occurs`.
    first_literal: Vec<u32>,
    /// (variable, previous domain) for every narrowing, oldest first.
    trail: Vec<(u32, u64)>,
    /// Narrowings not yet propagated: (variable, domain before, domain after).
    queue: Vec<(u32, u64, u64)>,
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
        let mut first_literal = Vec::with_capacity(enc.num_vars());
        let mut all_literals = 0u32;
        for &d in &enc.domain_sizes {
            first_literal.push(all_literals);
            all_literals += u32::from(d);
        }
        let mut occurs: Vec<Vec<u32>> = vec![Vec::new(); all_literals as usize];
        for (c, clause) in enc.clauses.iter().enumerate() {
            // A clause that is no leaf of the dtree is below no node.
            if clause.len() > LONG_CLAUSE || position[c] == u32::MAX {
                continue;
            }
            let at = c as u32;
            // Listed by literal (module docs); a clause on one variable under every value
            // of it.
            let var = clause.first().map(|l| l.var);
            if clause.iter().all(|l| Some(l.var) == var) {
                if let Some(x) = var {
                    let base = first_literal[x as usize];
                    for v in 0..u32::from(enc.domain_sizes[x as usize]) {
                        occurs[(base + v) as usize].push(at);
                    }
                }
                continue;
            }
            for l in clause {
                occurs[(first_literal[l.var as usize] + u32::from(l.value)) as usize].push(at);
            }
        }
        for o in &mut occurs {
            o.sort_unstable();
            o.dedup();
        }
        Units {
            enc,
            enabled: true,
            domain,
            occurs: occurs.into_iter().map(Vec::into_boxed_slice).collect(),
            position,
            first_literal,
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

    /// Set `x = value`, a variable of the node whose leaf positions are `below`, and
    /// propagate. `false` means a clause below the node has no value left: no extension
    /// of α satisfies them. Either way, [`Self::undo`] to a mark taken before restores.
    pub(crate) fn assign(&mut self, x: u32, value: u16, below: &Range<u32>) -> bool {
        if !self.enabled {
            return true;
        }
        let to = if self.is_wide(x) {
            WIDE + value as u64 + 1
        } else {
            1 << value
        };
        self.narrow(x, to);
        while let Some((v, before, after)) = self.queue.pop() {
            let base = self.first_literal[v as usize];
            let values = u32::from(self.enc.domain_sizes[v as usize]);
            for value in 0..values {
                let removed = if before & WIDE == 0 {
                    before & !after & (1 << value) != 0
                } else {
                    // A wide variable only goes from free to set (nothing narrows it).
                    before == WIDE && after != WIDE && after != WIDE + u64::from(value) + 1
                };
                if removed && !self.propagate_literal(base + value, below) {
                    self.queue.clear();
                    return false;
                }
            }
        }
        true
    }

    /// Revisit the clauses that lost the literal at `occurs[literal]`; `false` on a clause
    /// with nothing left. All of them lie below the node, at leaf positions `below`
    /// (module docs); tests and debug builds check it.
    fn propagate_literal(&mut self, literal: u32, below: &Range<u32>) -> bool {
        if cfg!(any(test, debug_assertions)) {
            let outside = self.occurs[literal as usize]
                .iter()
                .find(|&&c| !below.contains(&self.position[c as usize]));
            assert!(
                outside.is_none(),
                "propagation left the node: clause {outside:?}"
            );
        }
        for i in 0..self.occurs[literal as usize].len() {
            let c = self.occurs[literal as usize][i];
            match self.survivors(c) {
                Survivors::None => return false,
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
        true
    }

    fn narrow(&mut self, x: u32, to: u64) {
        let before = self.domain[x as usize];
        self.trail.push((x, before));
        self.domain[x as usize] = to;
        self.queue.push((x, before, to));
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
    use super::{Units, LONG_CLAUSE};
    use crate::domain::Semantics;
    use crate::dtree::{Dtree, DtreeOptions};
    use crate::encode::{encode, Encoding, Lit};
    use crate::parse::parse_domain;
    use crate::query::{Answer, Query};
    use crate::universal::UniversalPlan;
    use rand::rngs::StdRng;
    use rand::{Rng, SeedableRng};
    use std::ops::Range;

    /// The oracle, propagation by variable as it was: revisit every short clause at
    /// positions `range` that mentions a narrowed variable, until none narrows a domain
    /// (masks only); `false` when one has no value left. (A clause of no narrowed
    /// variable has all its values, so it only tells something if it names one variable,
    /// and propagation has never looked at those before their variable narrows.)
    fn fixpoint(enc: &Encoding, dtree: &Dtree, range: &Range<u32>, domain: &mut [u64]) -> bool {
        let allows = |d: &[u64], l: &Lit| d[l.var as usize] & (1 << l.value) != 0;
        let full = |x: u32| (1u64 << enc.domain_sizes[x as usize]) - 1;
        loop {
            let mut changed = false;
            for p in range.clone() {
                let clause = &enc.clauses[dtree.leaf_order[p as usize] as usize];
                if clause.len() > LONG_CLAUSE
                    || clause.iter().all(|l| domain[l.var as usize] == full(l.var))
                {
                    continue;
                }
                let alive: Vec<&Lit> = clause.iter().filter(|l| allows(domain, l)).collect();
                let Some(first) = alive.first() else {
                    return false;
                };
                if alive.iter().all(|l| l.var == first.var) {
                    let mask = alive.iter().fold(0, |m, l| m | 1 << l.value);
                    if domain[first.var as usize] & !mask != 0 {
                        domain[first.var as usize] &= mask;
                        changed = true;
                    }
                }
            }
            if !changed {
                return true;
            }
        }
    }

    /// Propagation by literal (visiting only the clauses of the values a narrowing
    /// removes) reaches exactly the fixpoint of propagation by variable: the same verdict
    /// and, when there is no conflict, the same domains. On real encodings with random
    /// one-variable clauses added (the case that needs care), and on random CNFs over a
    /// real encoding's variables, along random nested assignments, undone as the
    /// conditioner undoes them.
    #[test]
    fn propagation_by_literal_reaches_the_fixpoint_by_variable() {
        let mut rng = StdRng::seed_from_u64(11);
        let mut cases = Vec::new();
        for (name, text, levels) in [
            ("robot.dom", include_str!("../../domains/robot.dom"), 3),
            ("coffee.dom", include_str!("../../domains/coffee.dom"), 3),
            ("3blocks.dom", include_str!("../../domains/3blocks.dom"), 2),
            ("rovers.dom", include_str!("../../domains/rovers.dom"), 3),
        ] {
            let domain = parse_domain(name, text).unwrap();
            let mut enc = encode(&domain, levels, Semantics::Forall);
            for _ in 0..enc.num_vars() / 4 {
                let x = rng.gen_range(0..enc.num_vars()) as u32;
                let clause = some_values(&mut rng, &enc, x);
                if !clause.is_empty() {
                    enc.clauses.push(clause);
                }
            }
            cases.push((name.to_string(), enc));
        }
        // Random CNFs over 3blocks' variables (4 and 2 values): many clauses that narrow a
        // variable only partly, which is where a clause on one variable can be missed.
        let domain = parse_domain("3blocks.dom", include_str!("../../domains/3blocks.dom"));
        let base = encode(&domain.unwrap(), 1, Semantics::Forall);
        for i in 0..30 {
            let mut enc = base.clone();
            let vars: Vec<u32> = (0..12)
                .map(|_| rng.gen_range(0..enc.num_vars()) as u32)
                .collect();
            enc.clauses.clear();
            for k in 0..50 {
                let mut clause = Vec::new();
                for _ in 0..if k % 8 == 0 { 1 } else { rng.gen_range(2..4) } {
                    let x = vars[rng.gen_range(0..vars.len())];
                    clause.extend(some_values(&mut rng, &enc, x));
                }
                clause.sort();
                clause.dedup();
                if !clause.is_empty() {
                    enc.clauses.push(clause);
                }
            }
            cases.push((format!("random CNF {i}"), enc));
        }
        let (mut checked, mut conflicts) = (0, 0);
        for (name, enc) in &cases {
            assert!(
                enc.domain_sizes.iter().all(|&d| d < 64),
                "{name}: masks only"
            );
            let dtree = Dtree::build(enc, &DtreeOptions::default(), &mut rng);
            let mut units = Units::new(enc, &dtree);
            // Every clause is below the root, so any variable may be set there; deeper
            // nodes only ever set their own (module docs).
            let range = 0..dtree.leaf_order.len() as u32;
            for _ in 0..200 {
                let vars: Vec<u32> = range
                    .clone()
                    .flat_map(|p| &enc.clauses[dtree.leaf_order[p as usize] as usize])
                    .map(|l| l.var)
                    .collect();
                if vars.is_empty() {
                    continue;
                }
                let mut marks = Vec::new();
                for _ in 0..rng.gen_range(1..12) {
                    let x = vars[rng.gen_range(0..vars.len())];
                    let allowed: Vec<u16> = (0..enc.domain_sizes[x as usize])
                        .filter(|&v| units.allows(x, v))
                        .collect();
                    if allowed.is_empty() {
                        break;
                    }
                    let value = allowed[rng.gen_range(0..allowed.len())];
                    let mut want = units.domain.clone();
                    want[x as usize] = 1 << value;
                    let want_ok = fixpoint(enc, &dtree, &range, &mut want);
                    marks.push(units.mark());
                    let ok = units.assign(x, value, &range);
                    assert_eq!(ok, want_ok, "{name}: the verdict of {x} = {value}");
                    checked += 1;
                    if !ok {
                        conflicts += 1;
                        break;
                    }
                    assert_eq!(
                        units.domain, want,
                        "{name}: the domains after {x} = {value}"
                    );
                }
                for mark in marks.into_iter().rev() {
                    units.undo(mark);
                }
                let full = enc.domain_sizes.iter().map(|&d| (1u64 << d) - 1);
                assert!(units.domain.iter().copied().eq(full), "{name}: undone");
            }
        }
        // The walk must meet both outcomes for the test to mean anything.
        assert!(
            checked > 5000 && conflicts > 100,
            "{checked} checked, {conflicts} conflicts"
        );
    }

    /// The clause `x = v1 ∨ x = v2 ∨ ...` of some but not all of `x`'s values.
    fn some_values(rng: &mut StdRng, enc: &Encoding, x: u32) -> Vec<Lit> {
        let d = enc.domain_sizes[x as usize];
        let skip = rng.gen_range(0..d);
        (0..d)
            .filter(|&v| v != skip && rng.gen_bool(0.6))
            .map(|value| Lit { var: x, value })
            .collect()
    }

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
