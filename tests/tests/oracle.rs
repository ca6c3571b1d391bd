//! An independent, brute-force optimal planner used as a test oracle.
//!
//! It implements SPEC §2 directly and shares nothing with the compiler beyond the parsed
//! [`Domain`] data: no encoding, no DNNF, no search code, no `Operator` helper methods.
//!
//! * A plan has `n` levels; a level is a set of actions (possibly empty).
//! * Forall semantics: two distinct actions interfere when the post of one mentions a
//!   variable that the prec or the post of the other mentions; a level holds pairwise
//!   non-interfering actions. Sequential semantics: at most one action per level.
//! * Every action of a level reads the state before the level; posts are written after;
//!   unwritten variables keep their value.
//! * Optimality is lexicographic on `(cost, secondary)` where `cost` is the sum of operator
//!   costs and `secondary` is the sum over actions of `level + 1` (levels from 0).
//!
//! The optimum is computed by a forward dynamic programme over levels: the best key of each
//! state reachable in exactly `i` levels. Since the key of a plan is a sum of per-level
//! keys, and lexicographic order on pairs is compatible with addition, keeping only the best
//! key per state is exact. The successors of a state are found by enumerating every
//! admissible subset of its applicable actions.
//!
//! (Cargo also builds this file as its own, empty, test target; that is harmless.)

#![allow(dead_code)]

use std::collections::HashMap;
use std::rc::Rc;

use uplan_compiler::domain::{Domain, Semantics};

/// `(cost, secondary)`, compared lexicographically.
pub type Key = (u64, u64);

/// One operator, reduced to what the semantics needs.
#[derive(Clone, Debug)]
pub struct Op {
    pub prec: Vec<(usize, u16)>,
    pub post: Vec<(usize, u16)>,
    pub cost: u64,
}

/// The successors of one state: `(next state, cost, number of actions)`.
pub type Successors = Vec<(Vec<u16>, u64, u64)>;

/// The oracle's own copy of a domain.
#[derive(Clone, Debug)]
pub struct Model {
    /// Number of values of each variable.
    pub radix: Vec<u16>,
    pub ops: Vec<Op>,
    pub sequential: bool,
    /// `clash[a][b]`: distinct `a` and `b` interfere (forall reading, SPEC §2).
    pub clash: Vec<Vec<bool>>,
}

impl Model {
    pub fn new(domain: &Domain, semantics: Semantics) -> Model {
        let radix = domain
            .variables
            .iter()
            .map(|v| v.values.len() as u16)
            .collect();
        let ops: Vec<Op> = domain
            .operators
            .iter()
            .map(|o| Op {
                prec: o.prec.iter().map(|a| (a.var, a.value)).collect(),
                post: o.post.iter().map(|a| (a.var, a.value)).collect(),
                cost: o.cost,
            })
            .collect();
        let m = ops.len();
        let mut clash = vec![vec![false; m]; m];
        for a in 0..m {
            for b in 0..m {
                if a != b {
                    clash[a][b] = one_way(&ops[a], &ops[b]) || one_way(&ops[b], &ops[a]);
                }
            }
        }
        Model {
            radix,
            ops,
            sequential: matches!(semantics, Semantics::Sequential),
            clash,
        }
    }

    pub fn state_count(&self) -> u128 {
        self.radix.iter().map(|&r| r as u128).product()
    }

    /// The `index`-th complete state in mixed radix (variable 0 varies fastest).
    pub fn state_at(&self, mut index: u128) -> Vec<u16> {
        self.radix
            .iter()
            .map(|&r| {
                let v = (index % r as u128) as u16;
                index /= r as u128;
                v
            })
            .collect()
    }

    pub fn holds(&self, op: usize, state: &[u16]) -> bool {
        self.ops[op].prec.iter().all(|&(v, c)| state[v] == c)
    }

    /// May the (distinct) operators `a` and `b` share a level?
    pub fn may_share(&self, a: usize, b: usize) -> bool {
        !self.sequential && !self.clash[a][b]
    }

    /// Every admissible level from `state`: each distinct successor with the best
    /// `(cost, number of actions)` of a level producing it.
    pub fn successors(&self, state: &[u16]) -> Successors {
        let applicable: Vec<usize> = (0..self.ops.len())
            .filter(|&o| self.holds(o, state))
            .collect();
        let mut best: HashMap<Vec<u16>, (u64, u64)> = HashMap::new();
        let mut chosen: Vec<usize> = Vec::new();
        self.subsets(state, &applicable, 0, &mut chosen, &mut best);
        best.into_iter().map(|(s, (c, k))| (s, c, k)).collect()
    }

    fn subsets(
        &self,
        state: &[u16],
        applicable: &[usize],
        from: usize,
        chosen: &mut Vec<usize>,
        best: &mut HashMap<Vec<u16>, (u64, u64)>,
    ) {
        // Record the current set.
        let mut next = state.to_vec();
        let mut cost = 0;
        for &o in chosen.iter() {
            cost += self.ops[o].cost;
            for &(v, c) in &self.ops[o].post {
                next[v] = c;
            }
        }
        let key = (cost, chosen.len() as u64);
        best.entry(next)
            .and_modify(|k| {
                if key < *k {
                    *k = key
                }
            })
            .or_insert(key);
        if self.sequential && !chosen.is_empty() {
            return;
        }
        for i in from..applicable.len() {
            let o = applicable[i];
            if chosen.iter().all(|&p| self.may_share(p, o)) {
                chosen.push(o);
                self.subsets(state, applicable, i + 1, chosen, best);
                chosen.pop();
            }
        }
    }
}

fn mentions(op: &Op, var: usize) -> bool {
    op.prec.iter().any(|&(v, _)| v == var) || op.post.iter().any(|&(v, _)| v == var)
}

/// Does `a`'s post mention a variable that `b` mentions?
fn one_way(a: &Op, b: &Op) -> bool {
    a.post.iter().any(|&(v, _)| mentions(b, v))
}

/// The oracle proper: a model with a cache of per-state successor lists.
pub struct Oracle {
    pub model: Model,
    cache: HashMap<Vec<u16>, Rc<Successors>>,
}

/// The states reachable from one start in exactly `n` levels, with their best keys.
pub struct Reach {
    pub finals: Vec<(Vec<u16>, Key)>,
}

impl Reach {
    /// The optimum for a goal (a partial assignment), or `None` when unreachable.
    pub fn best(&self, goal: &[Option<u16>]) -> Option<Key> {
        self.finals
            .iter()
            .filter(|(s, _)| goal.iter().zip(s).all(|(g, v)| g.is_none_or(|g| g == *v)))
            .map(|&(_, k)| k)
            .min()
    }
}

impl Oracle {
    pub fn new(domain: &Domain, semantics: Semantics) -> Oracle {
        Oracle {
            model: Model::new(domain, semantics),
            cache: HashMap::new(),
        }
    }

    fn successors(&mut self, state: &[u16]) -> Rc<Successors> {
        if let Some(s) = self.cache.get(state) {
            return s.clone();
        }
        let s = Rc::new(self.model.successors(state));
        self.cache.insert(state.to_vec(), s.clone());
        s
    }

    /// Forward DP over `levels` levels from `start`.
    pub fn reach(&mut self, start: &[u16], levels: u32) -> Reach {
        let mut layer: HashMap<Vec<u16>, Key> = HashMap::new();
        layer.insert(start.to_vec(), (0, 0));
        for i in 0..levels as u64 {
            let mut next: HashMap<Vec<u16>, Key> = HashMap::new();
            for (s, (c0, t0)) in layer {
                for (t, c, k) in self.successors(&s).iter() {
                    let key = (c0 + c, t0 + (i + 1) * k);
                    match next.get_mut(t) {
                        Some(old) if *old <= key => {}
                        Some(old) => *old = key,
                        None => {
                            next.insert(t.clone(), key);
                        }
                    }
                }
            }
            layer = next;
        }
        Reach {
            finals: layer.into_iter().collect(),
        }
    }
}

/// Check a plan (sorted `(level, op)` pairs) step by step under the model's semantics.
/// Returns its `(cost, secondary)` when it is valid and reaches `goal` at level `levels`.
pub fn validate(
    model: &Model,
    levels: u32,
    start: &[u16],
    goal: &[Option<u16>],
    actions: &[(u32, usize)],
) -> Result<Key, String> {
    for w in actions.windows(2) {
        if w[0] >= w[1] {
            return Err(format!(
                "actions not strictly sorted by (level, op): {actions:?}"
            ));
        }
    }
    let mut state = start.to_vec();
    let mut cost = 0u64;
    let mut secondary = 0u64;
    for level in 0..levels {
        let here: Vec<usize> = actions
            .iter()
            .filter(|&&(l, _)| l == level)
            .map(|&(_, o)| o)
            .collect();
        for &o in &here {
            if o >= model.ops.len() {
                return Err(format!("level {level}: no operator {o}"));
            }
            if !model.holds(o, &state) {
                return Err(format!(
                    "level {level}: precondition of operator {o} fails in state {state:?}"
                ));
            }
        }
        if model.sequential && here.len() > 1 {
            return Err(format!(
                "level {level}: {} actions under sequential semantics",
                here.len()
            ));
        }
        for (i, &a) in here.iter().enumerate() {
            for &b in &here[i + 1..] {
                if model.clash[a][b] {
                    return Err(format!("level {level}: operators {a} and {b} interfere"));
                }
            }
        }
        let mut next = state.clone();
        for &o in &here {
            cost += model.ops[o].cost;
            secondary += level as u64 + 1;
            for &(v, c) in &model.ops[o].post {
                next[v] = c;
            }
        }
        state = next;
    }
    if let Some(&(l, _)) = actions.iter().find(|&&(l, _)| l >= levels) {
        return Err(format!(
            "action at level {l}, but the plan has {levels} levels"
        ));
    }
    for (v, g) in goal.iter().enumerate() {
        if let Some(g) = g {
            if state[v] != *g {
                return Err(format!(
                    "goal not reached: variable {v} is {} at level {levels}, wanted {g} (final state {state:?})",
                    state[v]
                ));
            }
        }
    }
    Ok((cost, secondary))
}
