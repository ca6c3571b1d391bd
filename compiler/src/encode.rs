//! Step one of the paper: the n-level planning problem as CNF (section *Domains to CNF*).
//!
//! As in SATPLAN, there is an enumerated variable for every ⟨state variable, level⟩ with
//! levels 0..n and a boolean variable for every ⟨action, level⟩ with levels 0..n−1. The
//! encoding is in *variable logic*: every literal is an assignment `x=c`, and the negation
//! of `x=c` is the disjunction of the variable's other values. Each variable takes exactly
//! one value; that is built into the logic, not written as clauses.
//!
//! The clauses, for every level i < n:
//!
//! * **precondition** — `o_i=f ∨ V_i=c` for every `V=c` in `o`'s `:prec`;
//! * **effect** — `o_i=f ∨ V_{i+1}=c` for every `V=c` in `o`'s `:post`;
//! * **frame** — the paper's disjunct "some writer of V acts, or V persists",
//!   `⋁_{o writes V} o_i=t ∨ ⋁_c (V_i=c ∧ V_{i+1}=c)`, expanded into CNF. Its
//!   non-subsumed clauses are, for each value c, `⋁ o_i=t ∨ ⋁_{c'≠c} V_i=c' ∨ V_{i+1}=c`
//!   ("if V_i=c and nobody writes V, then V_{i+1}=c");
//! * **exclusion** — `o_i=f ∨ p_i=f` for every pair that may not share a level: pairs that
//!   interfere under `forall`, all pairs under `sequential` (SPEC §2).
//!
//! Tautologies (a clause holding every value of a variable) are dropped, and so is every
//! clause subsumed by another — the paper's subset rule.

use crate::domain::{Domain, OpId, Semantics, VarId};
use serde::{Deserialize, Serialize};

/// Index of a CNF variable.
pub type CnfVar = u32;

/// Value index of an action variable that is false (the action is not taken).
pub const FALSE: u16 = 0;
/// Value index of an action variable that is true (the action is taken).
pub const TRUE: u16 = 1;

/// What a CNF variable stands for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum VarKind {
    /// State variable `var` at state level `level` (0..=n).
    State { var: VarId, level: u32 },
    /// Operator `op` at action level `level` (0..n); values [`FALSE`] and [`TRUE`].
    Action { op: OpId, level: u32 },
}

/// A variable-logic literal `var = value`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Lit {
    pub var: CnfVar,
    pub value: u16,
}

/// The n-level encoding of a domain: the CNF variables and the clauses over them.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Encoding {
    pub levels: u32,
    pub semantics: Semantics,
    num_state_vars: u32,
    num_ops: u32,
    /// Domain size of every CNF variable.
    pub domain_sizes: Vec<u16>,
    /// The clauses, each sorted and free of repeated literals.
    pub clauses: Vec<Vec<Lit>>,
}

impl Encoding {
    /// The CNF variable of state variable `var` at level `level`.
    pub fn state(&self, var: VarId, level: u32) -> CnfVar {
        level * self.num_state_vars + var as u32
    }

    /// The CNF variable of operator `op` at action level `level`.
    pub fn action(&self, op: OpId, level: u32) -> CnfVar {
        (self.levels + 1) * self.num_state_vars + level * self.num_ops + op as u32
    }

    pub fn num_vars(&self) -> usize {
        self.domain_sizes.len()
    }

    /// What CNF variable `x` stands for.
    pub fn kind(&self, x: CnfVar) -> VarKind {
        let states = (self.levels + 1) * self.num_state_vars;
        if x < states {
            VarKind::State {
                var: (x % self.num_state_vars) as VarId,
                level: x / self.num_state_vars,
            }
        } else {
            let a = x - states;
            VarKind::Action {
                op: (a % self.num_ops) as OpId,
                level: a / self.num_ops,
            }
        }
    }

    /// A readable name for CNF variable `x`, such as `at@1` or `do[a->b]@0`.
    pub fn var_name(&self, domain: &Domain, x: CnfVar) -> String {
        match self.kind(x) {
            VarKind::State { var, level } => format!("{}@{level}", domain.variables[var].name),
            VarKind::Action { op, level } => format!("{}@{level}", domain.operators[op].name),
        }
    }

    /// A readable literal, such as `at@1=b` or `do[a->b]@0=t`.
    pub fn lit_name(&self, domain: &Domain, l: Lit) -> String {
        match self.kind(l.var) {
            VarKind::State { var, .. } => format!(
                "{}={}",
                self.var_name(domain, l.var),
                domain.variables[var].values[l.value as usize]
            ),
            VarKind::Action { .. } => format!(
                "{}={}",
                self.var_name(domain, l.var),
                if l.value == TRUE { "t" } else { "f" }
            ),
        }
    }
}

/// Encode `domain` for `levels` levels under `semantics`.
pub fn encode(domain: &Domain, levels: u32, semantics: Semantics) -> Encoding {
    let num_state_vars = domain.variables.len() as u32;
    let num_ops = domain.operators.len() as u32;
    let mut enc = Encoding {
        levels,
        semantics,
        num_state_vars,
        num_ops,
        domain_sizes: Vec::new(),
        clauses: Vec::new(),
    };
    for _ in 0..=levels {
        enc.domain_sizes
            .extend(domain.variables.iter().map(|v| v.values.len() as u16));
    }
    enc.domain_sizes
        .extend(std::iter::repeat_n(2, (levels * num_ops) as usize));

    // Which pairs may not share a level does not depend on the level.
    let mut excluded: Vec<(OpId, OpId)> = Vec::new();
    for a in 0..domain.operators.len() {
        for b in a + 1..domain.operators.len() {
            if !semantics.compatible(&domain.operators[a], &domain.operators[b]) {
                excluded.push((a, b));
            }
        }
    }
    let writers: Vec<Vec<OpId>> = (0..domain.variables.len())
        .map(|v| domain.writers(v).collect())
        .collect();

    let mut clauses: Vec<Vec<Lit>> = Vec::new();
    for i in 0..levels {
        for (o, op) in domain.operators.iter().enumerate() {
            let not_o = Lit {
                var: enc.action(o, i),
                value: FALSE,
            };
            for a in &op.prec {
                let at = Lit {
                    var: enc.state(a.var, i),
                    value: a.value,
                };
                clauses.push(vec![not_o, at]);
            }
            for a in &op.post {
                let at = Lit {
                    var: enc.state(a.var, i + 1),
                    value: a.value,
                };
                clauses.push(vec![not_o, at]);
            }
        }
        for (v, var) in domain.variables.iter().enumerate() {
            let some_writer: Vec<Lit> = writers[v]
                .iter()
                .map(|&o| Lit {
                    var: enc.action(o, i),
                    value: TRUE,
                })
                .collect();
            for c in 0..var.values.len() as u16 {
                let mut clause = some_writer.clone();
                clause.extend(
                    (0..var.values.len() as u16)
                        .filter(|&d| d != c)
                        .map(|d| Lit {
                            var: enc.state(v, i),
                            value: d,
                        }),
                );
                clause.push(Lit {
                    var: enc.state(v, i + 1),
                    value: c,
                });
                clauses.push(clause);
            }
        }
        for &(a, b) in &excluded {
            clauses.push(vec![
                Lit {
                    var: enc.action(a, i),
                    value: FALSE,
                },
                Lit {
                    var: enc.action(b, i),
                    value: FALSE,
                },
            ]);
        }
    }
    enc.clauses = simplify(clauses, &enc.domain_sizes);
    enc
}

/// Sort each clause, drop tautologies, then drop every clause that another one subsumes
/// (is a subset of it). Keeps the first of identical clauses, so the result is stable.
pub fn simplify(clauses: Vec<Vec<Lit>>, domain_sizes: &[u16]) -> Vec<Vec<Lit>> {
    let mut kept: Vec<Vec<Lit>> = Vec::new();
    for mut c in clauses {
        c.sort();
        c.dedup();
        if !is_tautology(&c, domain_sizes) {
            kept.push(c);
        }
    }
    // Occurrence lists let us test only clauses that share a literal.
    let mut occurs: std::collections::HashMap<Lit, Vec<usize>> = Default::default();
    for (i, c) in kept.iter().enumerate() {
        for &l in c {
            occurs.entry(l).or_default().push(i);
        }
    }
    let mut removed = vec![false; kept.len()];
    for i in 0..kept.len() {
        // A subsumer D ⊆ C contains a literal of C, so C's occurrence lists reach every
        // candidate. Of identical clauses only the first survives.
        let c = &kept[i];
        let subsumed = c.iter().any(|l| {
            occurs[l].iter().any(|&j| {
                j != i
                    && !removed[j]
                    && kept[j].len() <= c.len()
                    && (kept[j].len() < c.len() || j < i)
                    && is_subset(&kept[j], c)
            })
        });
        if subsumed {
            removed[i] = true;
        }
    }
    kept.into_iter()
        .zip(removed)
        .filter(|(_, r)| !r)
        .map(|(c, _)| c)
        .collect()
}

/// A clause is a tautology when it holds every value of one of its variables.
fn is_tautology(sorted: &[Lit], domain_sizes: &[u16]) -> bool {
    let mut i = 0;
    while i < sorted.len() {
        let var = sorted[i].var;
        let mut j = i;
        while j < sorted.len() && sorted[j].var == var {
            j += 1;
        }
        if (j - i) as u16 == domain_sizes[var as usize] {
            return true;
        }
        i = j;
    }
    false
}

/// Is sorted `a` a subset of sorted `b`? (Also the cache's test of contexts.)
pub(crate) fn is_subset<T: PartialEq>(a: &[T], b: &[T]) -> bool {
    let mut bi = b.iter();
    a.iter().all(|x| bi.any(|y| y == x))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::parse::parse_domain;

    fn paper() -> Domain {
        parse_domain(
            "paper.dom",
            "(make-op :name do[a->b] :prec (at=a) :post (at=b))\n\
             (make-op :name do[b->a] :prec (at=b) :post (at=a))",
        )
        .unwrap()
    }

    #[test]
    fn papers_example_has_the_papers_clauses() {
        let d = paper();
        let enc = encode(&d, 2, Semantics::Forall);
        let mut shown: Vec<String> = enc
            .clauses
            .iter()
            .map(|c| {
                c.iter()
                    .map(|&l| enc.lit_name(&d, l))
                    .collect::<Vec<_>>()
                    .join(" | ")
            })
            .collect();
        shown.sort();
        // Per level: two precondition, two effect, two frame and one exclusion clause. The
        // paper's disjunct (or do[a->b]_i=f (and at_i=a at_{i+1}=b)) gives the first two.
        let mut want = Vec::new();
        for i in 0..2 {
            let j = i + 1;
            want.push(format!("at@{i}=a | do[a->b]@{i}=f"));
            want.push(format!("at@{j}=b | do[a->b]@{i}=f"));
            want.push(format!("at@{i}=b | do[b->a]@{i}=f"));
            want.push(format!("at@{j}=a | do[b->a]@{i}=f"));
            want.push(format!(
                "at@{i}=b | at@{j}=a | do[a->b]@{i}=t | do[b->a]@{i}=t"
            ));
            want.push(format!(
                "at@{i}=a | at@{j}=b | do[a->b]@{i}=t | do[b->a]@{i}=t"
            ));
            want.push(format!("do[a->b]@{i}=f | do[b->a]@{i}=f"));
        }
        want.sort();
        assert_eq!(shown, want);
    }

    #[test]
    fn simplify_drops_tautologies_and_subsumed_clauses() {
        let l = |var, value| Lit { var, value };
        let sizes = [2, 3];
        let out = simplify(
            vec![
                vec![l(0, 0), l(1, 2)],
                vec![l(1, 2), l(0, 0), l(0, 1)], // tautology on var 0
                vec![l(1, 0), l(1, 1), l(1, 2)], // tautology on var 1
                vec![l(1, 2)],
                vec![l(0, 1), l(1, 0)],
                vec![l(1, 0), l(0, 1)], // duplicate
            ],
            &sizes,
        );
        assert_eq!(out, vec![vec![l(1, 2)], vec![l(0, 1), l(1, 0)]]);
    }

    #[test]
    fn variable_numbering_round_trips() {
        let d = paper();
        let enc = encode(&d, 3, Semantics::Sequential);
        for x in 0..enc.num_vars() as u32 {
            let back = match enc.kind(x) {
                VarKind::State { var, level } => enc.state(var, level),
                VarKind::Action { op, level } => enc.action(op, level),
            };
            assert_eq!(back, x);
        }
        assert_eq!(enc.num_vars(), 4 + 6);
    }
}
