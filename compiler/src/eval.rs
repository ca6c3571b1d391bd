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
//! The DNNF is in topological order, so step 2 is one loop over a flat array. Only the
//! literal costs that depend on the query are rewritten per query, and an [`Evaluator`]
//! owns all its scratch space: answering a query allocates nothing.

use crate::dnnf::{Dnnf, Node, NodeId};
use crate::domain::{OpId, ValueId, VarId};
use crate::encode::{Encoding, VarKind, TRUE};
use crate::query::{Answer, CostModel, Plan, Query, INFINITE};

/// An internal node, flattened for the propagation loop.
#[derive(Clone, Copy, Debug)]
struct Gate {
    node: u32,
    start: u32,
    end: u32,
    is_and: bool,
}

/// Reusable evaluation state for one DNNF.
pub struct Evaluator<'a> {
    dnnf: &'a Dnnf,
    model: CostModel,
    gates: Vec<Gate>,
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
                Node::And { start, len } | Node::Or { start, len } => e.gates.push(Gate {
                    node: i as u32,
                    start,
                    end: start + len,
                    is_and: matches!(n, Node::And { .. }),
                }),
            }
        }
        e.entry_lits.sort_unstable();
        e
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
        for g in &self.gates {
            let ks = &kids[g.start as usize..g.end as usize];
            cost[g.node as usize] = if g.is_and {
                ks.iter()
                    .fold(0u64, |acc, &k| acc.saturating_add(cost[k as usize]))
            } else {
                ks.iter()
                    .fold(INFINITE, |acc, &k| acc.min(cost[k as usize]))
            };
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
