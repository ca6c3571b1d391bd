//! Evaluating a universal(n) plan (paper, *Evaluating DNNF*), in time linear in its size.
//!
//! The paper's three steps:
//!
//! 1. **leaf costs** — an action not taken costs 0; taken at level i it costs
//!    `cost(o)·scale + i + 1` ([`CostModel`]: the paper's "earlier is preferred");
//!    level-0 state literals cost 0 when they agree with the current state and ∞ otherwise;
//!    level-n literals cost ∞ when they contradict the goal and 0 otherwise; intermediate
//!    states cost 0;
//! 2. **propagation** — an OR takes the minimum of its children, an AND their sum.
//!    Decomposability makes this the exact minimum over all models, and since every
//!    variable has a zero-cost value, a variable missing from a branch is priced right;
//! 3. **drill-down** — an infinite root means no n-level plan; otherwise descend from the
//!    root through every child of an AND and the first child of an OR whose cost equals
//!    the OR's, and collect the actions taken.
//!
//! Step 2 is one pass over flat arrays. Only the literal costs that depend on the query
//! are rewritten per query, and an [`Evaluator`] owns all its scratch space: answering a
//! query allocates nothing.
//!
//! The pass does not visit gates in the DNNF's own topological order but by *height* (the
//! longest path down to a leaf): every child of a gate is lower than the gate, so any
//! height-ascending order is topological too. Two things are gained. Gates of one height
//! never read one another's cost, so consecutive iterations are independent and the
//! processor overlaps them, where in node order a parent often comes right after the
//! child it waits for. And within one height the gates are grouped into runs of one
//! kind and arity — most ANDs have two or three children — so the loop branches once per
//! run rather than once per gate and the small arities are unrolled. On 3blocks, n = 4
//! that is about 1.2× (same-process A/B); the answers cannot change, since every gate
//! still takes the min or sum of the same children's final costs.

use crate::dnnf::{Dnnf, Node, NodeId};
use crate::domain::{OpId, ValueId, VarId};
use crate::encode::{Encoding, VarKind, TRUE};
use crate::query::{Answer, CostModel, Plan, Query, INFINITE};

/// An internal node, flattened for the propagation loop: its children are
/// `start..end` of [`Dnnf::children`].
#[derive(Clone, Copy, Debug)]
struct Gate {
    node: u32,
    start: u32,
    end: u32,
}

/// What every gate of a [`Run`] computes, with the arities the loop unrolls.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
enum RunKind {
    And2,
    And3,
    And,
    Or2,
    Or3,
    Or,
}

impl RunKind {
    fn of(is_and: bool, arity: u32) -> RunKind {
        match (is_and, arity) {
            (true, 2) => RunKind::And2,
            (true, 3) => RunKind::And3,
            (true, _) => RunKind::And,
            (false, 2) => RunKind::Or2,
            (false, 3) => RunKind::Or3,
            (false, _) => RunKind::Or,
        }
    }
}

/// Consecutive gates of one height and one [`RunKind`]: `start..end` of
/// `Evaluator::gates`.
#[derive(Clone, Copy, Debug)]
struct Run {
    kind: RunKind,
    start: u32,
    end: u32,
}

/// Reusable evaluation state for one DNNF.
pub struct Evaluator<'a> {
    dnnf: &'a Dnnf,
    model: CostModel,
    /// Every gate, ordered by height, then [`RunKind`] (see the module doc).
    gates: Vec<Gate>,
    runs: Vec<Run>,
    /// Level-0 literals: (node, variable, value).
    state_lits: Vec<(NodeId, VarId, ValueId)>,
    /// Level-n literals.
    goal_lits: Vec<(NodeId, VarId, ValueId)>,
    /// Taken-action literals: node → (level, operator).
    action_of: Vec<Option<(u32, OpId)>>,
    /// Entry literals of a distributed part: (child part, entry, node), sorted, so that
    /// each child's are one run. Their costs come from the child's table
    /// ([`Self::set_table`]).
    entry_lits: Vec<(u32, u16, NodeId)>,
    /// Entry literal nodes: node → (child part, entry), for the drill-down.
    entry_of: Vec<Option<(u32, u16)>>,
    /// Entry literals met by the last drill-down: (child part, entry).
    chosen_entries: Vec<(u32, u16)>,
    cost: Vec<u64>,
    stack: Vec<NodeId>,
    actions: Vec<(u32, OpId)>,
}

impl<'a> Evaluator<'a> {
    /// Prepare to evaluate `dnnf`, whose literals are over `enc`'s variables, with operator
    /// costs `op_costs`.
    pub fn new(dnnf: &'a Dnnf, enc: &Encoding, op_costs: &[u64], model: CostModel) -> Self {
        let mut e = Evaluator {
            dnnf,
            model,
            gates: Vec::new(),
            runs: Vec::new(),
            state_lits: Vec::new(),
            goal_lits: Vec::new(),
            action_of: vec![None; dnnf.nodes.len()],
            entry_lits: Vec::new(),
            entry_of: vec![None; dnnf.nodes.len()],
            chosen_entries: Vec::new(),
            cost: vec![0; dnnf.nodes.len()],
            stack: Vec::new(),
            actions: Vec::new(),
        };
        for (i, n) in dnnf.nodes.iter().enumerate() {
            match *n {
                Node::False => e.cost[i] = INFINITE,
                Node::True => e.cost[i] = 0,
                Node::Lit(l) if l.var as usize >= enc.num_vars() => {
                    let part = l.var - enc.num_vars() as u32;
                    e.entry_lits.push((part, l.value, i as NodeId));
                    e.entry_of[i] = Some((part, l.value));
                    e.cost[i] = INFINITE;
                }
                Node::Lit(l) => match enc.kind(l.var) {
                    VarKind::Action { op, level } => {
                        if l.value == TRUE {
                            e.cost[i] = model.action(op_costs[op], level);
                            e.action_of[i] = Some((level, op));
                        }
                    }
                    // A write-tree node costs nothing and tells nothing the actions don't.
                    VarKind::Write { .. } | VarKind::Acting { .. } => {}
                    VarKind::State { var, level } => {
                        // A 1-level plan's level-0 literal is not a goal literal, and with
                        // n ≥ 1 no literal is both.
                        if level == 0 {
                            e.state_lits.push((i as NodeId, var, l.value));
                        } else if level == enc.levels {
                            e.goal_lits.push((i as NodeId, var, l.value));
                        }
                    }
                },
                Node::And { .. } | Node::Or { .. } => {}
            }
        }
        e.entry_lits.sort_unstable();
        e.schedule();
        e
    }

    /// Order the gates by height, kind and arity and cut them into [`Run`]s.
    fn schedule(&mut self) {
        let dnnf = self.dnnf;
        // Heights in node order, which is topological: children come first.
        let mut height = vec![0u32; dnnf.nodes.len()];
        let mut keyed = Vec::new();
        for (i, n) in dnnf.nodes.iter().enumerate() {
            if let Node::And { start, len } | Node::Or { start, len } = *n {
                let kids = &dnnf.children[start as usize..(start + len) as usize];
                height[i] = 1 + kids.iter().map(|&k| height[k as usize]).max().unwrap_or(0);
                let kind = RunKind::of(matches!(n, Node::And { .. }), len);
                let gate = Gate {
                    node: i as u32,
                    start,
                    end: start + len,
                };
                keyed.push((height[i], kind, gate.node, gate));
            }
        }
        // Node as the last key keeps the order deterministic and the cost array's writes
        // ascending within a run.
        keyed.sort_unstable_by_key(|&(h, kind, node, _)| (h, kind, node));
        self.gates = keyed.iter().map(|&(.., g)| g).collect();
        self.runs.clear();
        for (i, &(h, kind, ..)) in keyed.iter().enumerate() {
            match self.runs.last_mut() {
                Some(r) if r.kind == kind && keyed[r.start as usize].0 == h => r.end += 1,
                _ => self.runs.push(Run {
                    kind,
                    start: i as u32,
                    end: i as u32 + 1,
                }),
            }
        }
    }

    /// Answer one query.
    pub fn evaluate(&mut self, q: &Query) -> Answer {
        match self.propagate(q) {
            INFINITE => Answer::Unreachable,
            combined => {
                self.drill_down();
                Answer::Plan(Plan {
                    cost: self.model.split(combined).0,
                    combined,
                    actions: self.actions.clone(),
                })
            }
        }
    }

    /// Steps 1 and 2: set the query's leaf costs and propagate; returns the root's cost.
    pub fn propagate(&mut self, q: &Query) -> u64 {
        let cost = &mut self.cost;
        for &(n, v, c) in &self.state_lits {
            cost[n as usize] = if q.state[v] == c { 0 } else { INFINITE };
        }
        for &(n, v, c) in &self.goal_lits {
            cost[n as usize] = match q.goal[v] {
                Some(g) if g != c => INFINITE,
                _ => 0,
            };
        }
        let kids = &self.dnnf.children;
        // The paper's min/sum rule; `kid(g, j)` is the cost of gate g's j-th child.
        let kid = |cost: &[u64], g: &Gate, j: u32| cost[kids[(g.start + j) as usize] as usize];
        for run in &self.runs {
            let gates = &self.gates[run.start as usize..run.end as usize];
            match run.kind {
                RunKind::And2 => {
                    for g in gates {
                        cost[g.node as usize] = kid(cost, g, 0).saturating_add(kid(cost, g, 1));
                    }
                }
                RunKind::And3 => {
                    for g in gates {
                        cost[g.node as usize] = kid(cost, g, 0)
                            .saturating_add(kid(cost, g, 1))
                            .saturating_add(kid(cost, g, 2));
                    }
                }
                RunKind::And => {
                    for g in gates {
                        cost[g.node as usize] = kids[g.start as usize..g.end as usize]
                            .iter()
                            .fold(0u64, |acc, &k| acc.saturating_add(cost[k as usize]));
                    }
                }
                RunKind::Or2 => {
                    for g in gates {
                        cost[g.node as usize] = kid(cost, g, 0).min(kid(cost, g, 1));
                    }
                }
                RunKind::Or3 => {
                    for g in gates {
                        cost[g.node as usize] =
                            kid(cost, g, 0).min(kid(cost, g, 1)).min(kid(cost, g, 2));
                    }
                }
                RunKind::Or => {
                    for g in gates {
                        cost[g.node as usize] = kids[g.start as usize..g.end as usize]
                            .iter()
                            .fold(INFINITE, |acc, &k| acc.min(cost[k as usize]));
                    }
                }
            }
        }
        cost[self.dnnf.root as usize]
    }

    /// A distributed part: price the entry literals of child part `part` by its `table`
    /// (entries beyond the table are infinite). Call before [`Self::propagate`].
    pub fn set_table(&mut self, part: u32, table: &[u64]) {
        let from = self.entry_lits.partition_point(|&(p, ..)| p < part);
        let to = self.entry_lits.partition_point(|&(p, ..)| p <= part);
        for &(_, k, n) in &self.entry_lits[from..to] {
            self.cost[n as usize] = table.get(k as usize).copied().unwrap_or(INFINITE);
        }
    }

    /// Step 3 after [`Self::propagate`]: the actions of a cheapest model, sorted, in
    /// [`Self::actions`].
    pub fn drill_down(&mut self) {
        self.drill_down_from(self.dnnf.root);
    }

    /// Step 3 from any node (a part's entry point): its cheapest model's actions in
    /// [`Self::actions`] and the child entries it chose in [`Self::chosen_entries`].
    pub fn drill_down_from(&mut self, from: NodeId) {
        self.actions.clear();
        self.chosen_entries.clear();
        self.stack.clear();
        self.stack.push(from);
        while let Some(n) = self.stack.pop() {
            match self.dnnf.nodes[n as usize] {
                Node::And { start, len } => {
                    self.stack.extend_from_slice(
                        &self.dnnf.children[start as usize..(start + len) as usize],
                    );
                }
                Node::Or { start, len } => {
                    let e = self.chosen_edge(n, start, len);
                    self.stack.push(self.dnnf.children[e]);
                }
                Node::Lit(l) => {
                    if let Some(a) = self.action_of[n as usize] {
                        self.actions.push(a);
                    } else if let Some((p, k)) = self.entry_of[n as usize] {
                        debug_assert_eq!(l.value, k);
                        self.chosen_entries.push((p, k));
                    }
                }
                Node::True | Node::False => {}
            }
        }
        self.actions.sort_unstable();
    }

    /// Step 3's rule at the OR node `or` (whose children are `start..start + len` of
    /// [`Dnnf::children`]), after [`Self::propagate`]: the first child whose cost is the
    /// OR's — the deterministic tie-break. Returns the edge's index in [`Dnnf::children`].
    /// Only called on ORs a drill-down reaches, whose cost is finite and so one of their
    /// children's.
    pub fn chosen_edge(&self, or: NodeId, start: u32, len: u32) -> usize {
        let want = self.cost[or as usize];
        let run = start as usize..(start + len) as usize;
        let at = self.dnnf.children[run.clone()]
            .iter()
            .position(|&k| self.cost[k as usize] == want)
            .expect("an OR's cost is one of its children's");
        run.start + at
    }

    /// The actions found by the last [`Self::drill_down`].
    pub fn actions(&self) -> &[(u32, OpId)] {
        &self.actions
    }

    /// The child entries chosen by the last drill-down: (child part, entry).
    pub fn chosen_entries(&self) -> &[(u32, u16)] {
        &self.chosen_entries
    }

    /// Propagated cost of every node from the last query (for pictures, parts and
    /// pruning).
    pub fn costs(&self) -> &[u64] {
        &self.cost
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::compile::CompileOptions;
    use crate::domain::Semantics;
    use crate::parse::parse_domain;
    use crate::universal::UniversalPlan;
    use rand::{rngs::StdRng, SeedableRng};

    fn compiled(file: &str, levels: u32) -> UniversalPlan {
        let path = format!("{}/../domains/{file}", env!("CARGO_MANIFEST_DIR"));
        let domain = parse_domain(file, &std::fs::read_to_string(&path).unwrap()).unwrap();
        let options = CompileOptions::default();
        UniversalPlan::compile(domain, levels, Semantics::Forall, &options).unwrap()
    }

    #[test]
    fn the_schedule_is_topological_and_its_runs_are_uniform() {
        for (file, levels) in [("paper.dom", 2), ("coffee.dom", 3), ("3blocks.dom", 4)] {
            let plan = compiled(file, levels);
            let eval = plan.evaluator();
            let d = &plan.dnnf;
            let mut done = vec![false; d.nodes.len()];
            for (i, n) in d.nodes.iter().enumerate() {
                done[i] = !matches!(n, Node::And { .. } | Node::Or { .. });
            }
            let gates = d.nodes.len() - done.iter().filter(|&&l| l).count();
            assert_eq!(eval.gates.len(), gates, "{file}: every gate once");
            let mut next = 0;
            for run in &eval.runs {
                assert_eq!(run.start, next, "{file}: runs tile the gates");
                assert!(run.end > run.start, "{file}: no empty run");
                next = run.end;
                for g in &eval.gates[run.start as usize..run.end as usize] {
                    let n = d.nodes[g.node as usize];
                    let kids = d.kids(g.node);
                    let is_and = matches!(n, Node::And { .. });
                    assert_eq!(RunKind::of(is_and, kids.len() as u32), run.kind, "{file}");
                    assert!(
                        kids.iter().all(|&k| done[k as usize]),
                        "{file}: gate {} before one of its children",
                        g.node
                    );
                }
                // Gates of one run are independent: none is another's child.
                for g in &eval.gates[run.start as usize..run.end as usize] {
                    done[g.node as usize] = true;
                }
            }
            assert_eq!(next as usize, eval.gates.len(), "{file}");
        }
    }

    /// The scheduled pass gives every node the cost that the plain min/sum recurrence
    /// over the DNNF's own node order gives it.
    #[test]
    fn scheduled_propagation_matches_the_plain_recurrence() {
        for (file, levels) in [("robot.dom", 3), ("wkshop.dom", 4), ("3blocks.dom", 4)] {
            let plan = compiled(file, levels);
            let mut eval = plan.evaluator();
            let d = &plan.dnnf;
            let mut rng = StdRng::seed_from_u64(7);
            for _ in 0..100 {
                let root = eval.propagate(&Query::random(&plan.domain, 0.5, &mut rng));
                let mut want = eval.costs().to_vec();
                for (i, n) in d.nodes.iter().enumerate() {
                    let kids = d.kids(i as NodeId).iter().map(|&k| want[k as usize]);
                    match n {
                        Node::And { .. } => want[i] = kids.fold(0, u64::saturating_add),
                        Node::Or { .. } => want[i] = kids.fold(INFINITE, u64::min),
                        _ => {}
                    }
                }
                assert!(
                    eval.costs() == want.as_slice(),
                    "{file}: a node's cost differs"
                );
                assert_eq!(root, want[d.root as usize], "{file}");
            }
        }
    }
}
