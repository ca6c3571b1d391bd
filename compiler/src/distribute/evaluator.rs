//! Evaluating one part: the agent's share of DPOP's two sweeps (the parent module's
//! *Parts and entry points*). The bottom-up sweep is the paper's cost propagation
//! (*Evaluating DNNF*, traced in Figure 5) over the part's DNNF, with every
//! `entry(child) = k` literal priced by the child's table; the top-down sweep is its
//! descent from the root, here from the entry that the parent chose, and reads off the
//! agent's own level-0 actions and the entries that it chose for its children.

use super::{Part, PartDecision, PartId};
use crate::domain::OpId;
use crate::encode::{VarKind, TRUE};
use crate::eval::Evaluator;
use crate::query::{Query, INFINITE};

/// Evaluates one part: the agent's share of the DPOP sweeps.
pub struct PartEvaluator<'a> {
    part: &'a Part,
    eval: Evaluator<'a>,
    table: Vec<u64>,
}

impl<'a> PartEvaluator<'a> {
    pub fn new(part: &'a Part) -> Self {
        let costs: Vec<u64> = part.domain.operators.iter().map(|o| o.cost).collect();
        let model = part
            .cost_model()
            .expect("checked when the part was made or read");
        PartEvaluator {
            part,
            eval: Evaluator::new(&part.dnnf, &part.encoding, &costs, model),
            table: Vec::new(),
        }
    }

    /// The bottom-up sweep: the cost of every entry given the current state, the goal and
    /// each child's table. A child missing from `child_tables` is priced infinite.
    pub fn table(
        &mut self,
        state: &[u16],
        goal: &[Option<u16>],
        child_tables: &[(PartId, &[u64])],
    ) -> Vec<u64> {
        for &c in &self.part.children {
            let t = child_tables
                .iter()
                .find(|(p, _)| *p == c)
                .map_or(&[][..], |(_, t)| t);
            self.eval.set_table(c as u32, t);
        }
        let q = Query {
            state: state.to_vec(),
            goal: goal.to_vec(),
        };
        self.eval.propagate(&q);
        let costs = self.eval.costs();
        self.table = self
            .part
            .entries
            .iter()
            .map(|&e| costs[e as usize])
            .collect();
        self.table.clone()
    }

    /// The top-down sweep from `entry` (after [`Self::table`] for the same tick).
    pub fn decide(&mut self, entry: Option<u32>) -> PartDecision {
        let idle = PartDecision {
            children: self.part.children.iter().map(|&c| (c, None)).collect(),
            cost: INFINITE,
            ..Default::default()
        };
        let Some(k) = entry.filter(|&k| (k as usize) < self.part.entries.len()) else {
            return idle;
        };
        let cost = self.table.get(k as usize).copied().unwrap_or(INFINITE);
        if cost == INFINITE {
            return idle;
        }
        self.eval.drill_down_from(self.part.entries[k as usize]);
        let actions = self.eval.actions().to_vec();
        let mut children: Vec<(PartId, Option<u32>)> =
            self.part.children.iter().map(|&c| (c, None)).collect();
        for &(p, e) in self.eval.chosen_entries() {
            if let Some(slot) = children.iter_mut().find(|(c, _)| *c == p as usize) {
                slot.1 = Some(e as u32);
            }
        }
        // The agent's own level-0 actions: those its drill-down takes, and those fixed to
        // true by the separator values it was sent.
        let enc = &self.part.encoding;
        let mine = |o: OpId| self.part.domain.operators[o].agent == Some(self.part.agent);
        let mut own: Vec<OpId> = actions
            .iter()
            .filter(|&&(level, o)| level == 0 && mine(o))
            .map(|&(_, o)| o)
            .collect();
        for (&x, &v) in self
            .part
            .separator
            .iter()
            .zip(&self.part.entry_instances[k as usize])
        {
            if let VarKind::Action { op, level: 0 } = enc.kind(x) {
                if v == TRUE && mine(op) {
                    own.push(op);
                }
            }
        }
        own.sort_unstable();
        own.dedup();
        PartDecision {
            actions,
            own_level0: own,
            children,
            cost,
        }
    }

    /// The last table computed.
    pub fn last_table(&self) -> &[u64] {
        &self.table
    }
}
