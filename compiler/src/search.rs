//! The online baseline: answer a query by search instead of by a compiled plan.
//!
//! This is what the paper's compilation replaces — a planner that searches from the
//! current state each time. It runs Dijkstra's algorithm over (level, state) pairs: from a
//! state at level i < n, every admissible set of actions (applicable, and pairwise
//! compatible under the semantics, the empty set included) leads to a state at level i + 1.
//! Costs are the same [`CostModel`] the evaluator minimises, so both engines agree on the
//! optimal combined cost — the plan's cost and the early-and-few tie-break in one number —
//! and the first goal state popped at level n is optimal. Plans that tie on that number
//! too (two operators alike but for their names) may differ between the engines: search
//! takes the first in its heap's order, the evaluator the first in the compiled order
//! (docs/design.md, *Costs and ties*).

use crate::domain::{Domain, OpId, Semantics, ValueId};
use crate::query::{apply, Answer, CostModel, Plan, Query};
use std::cmp::Reverse;
use std::collections::{BinaryHeap, HashMap};

/// A search node: level, state, best cost so far, and the predecessor with the actions
/// that led here.
type SearchNode = (u32, Vec<ValueId>, u64, Option<(usize, Vec<OpId>)>);

/// Dijkstra over n levels.
pub struct Search<'a> {
    domain: &'a Domain,
    levels: u32,
    semantics: Semantics,
    model: CostModel,
    /// `compatible[a][b]`: may a and b act at one level?
    compatible: Vec<Vec<bool>>,
}

impl<'a> Search<'a> {
    pub fn new(domain: &'a Domain, levels: u32, semantics: Semantics, model: CostModel) -> Self {
        let ops = &domain.operators;
        let compatible = ops
            .iter()
            .map(|a| ops.iter().map(|b| semantics.compatible(a, b)).collect())
            .collect();
        Search {
            domain,
            levels,
            semantics,
            model,
            compatible,
        }
    }

    pub fn semantics(&self) -> Semantics {
        self.semantics
    }

    /// Every admissible action set in `state`, as sorted operator lists.
    fn action_sets(&self, state: &[ValueId], out: &mut Vec<Vec<OpId>>) {
        out.clear();
        let applicable: Vec<OpId> = (0..self.domain.operators.len())
            .filter(|&o| self.domain.operators[o].applicable(state))
            .collect();
        let mut chosen = Vec::new();
        self.extend(&applicable, 0, &mut chosen, out);
    }

    fn extend(&self, app: &[OpId], from: usize, chosen: &mut Vec<OpId>, out: &mut Vec<Vec<OpId>>) {
        out.push(chosen.clone());
        for k in from..app.len() {
            let o = app[k];
            if chosen.iter().all(|&c| self.compatible[c][o]) {
                chosen.push(o);
                self.extend(app, k + 1, chosen, out);
                chosen.pop();
            }
        }
    }

    /// Answer `q` by search.
    pub fn answer(&self, q: &Query) -> Answer {
        // Nodes of the search: (level, state) with the best cost found and a back link.
        let mut index: HashMap<(u32, Vec<ValueId>), usize> = HashMap::new();
        let mut nodes: Vec<SearchNode> = Vec::new();
        let mut heap = BinaryHeap::new();
        index.insert((0, q.state.clone()), 0);
        nodes.push((0, q.state.clone(), 0, None));
        heap.push(Reverse((0u64, 0usize)));
        let mut done = vec![false];
        let mut sets = Vec::new();
        while let Some(Reverse((cost, id))) = heap.pop() {
            if done[id] || cost > nodes[id].2 {
                continue;
            }
            done[id] = true;
            let level = nodes[id].0;
            if level == self.levels {
                if q.goal_holds(&nodes[id].1) {
                    return Answer::Plan(self.plan(&nodes, id, cost));
                }
                continue;
            }
            let state = nodes[id].1.clone();
            self.action_sets(&state, &mut sets);
            for set in sets.drain(..) {
                let step: u64 = set
                    .iter()
                    .map(|&o| self.model.action(self.domain.operators[o].cost, level))
                    .sum();
                let mut next = state.clone();
                apply(self.domain, &mut next, set.iter().copied());
                let c = cost + step;
                let key = (level + 1, next);
                match index.get(&key) {
                    Some(&j) if nodes[j].2 <= c => {}
                    Some(&j) => {
                        nodes[j].2 = c;
                        nodes[j].3 = Some((id, set));
                        heap.push(Reverse((c, j)));
                    }
                    None => {
                        let j = nodes.len();
                        nodes.push((key.0, key.1.clone(), c, Some((id, set))));
                        done.push(false);
                        index.insert(key, j);
                        heap.push(Reverse((c, j)));
                    }
                }
            }
        }
        Answer::Unreachable
    }

    fn plan(&self, nodes: &[SearchNode], mut id: usize, combined: u64) -> Plan {
        let mut actions = Vec::new();
        while let Some((prev, set)) = &nodes[id].3 {
            let level = nodes[*prev].0;
            actions.extend(set.iter().map(|&o| (level, o)));
            id = *prev;
        }
        actions.sort_unstable();
        Plan {
            cost: self.model.split(combined).0,
            combined,
            actions,
        }
    }
}
