//! Removing what no query ever selects (paper, *Future Work*).
//!
//! The paper observes that in its example's universal(2) plan "the action nodes with cost
//! 10 (i.e. the higher level action variables) are never selected, and can thus be removed
//! from the structure", and leaves open how to find such nodes algorithmically. For
//! domains whose queries can be enumerated, this module finds them exactly.
//!
//! **What is removed.** Run every query — every complete current state with every partial
//! goal — through the evaluator and its drill-down (steps 2 and 3 of *Evaluating DNNF*),
//! and mark each OR→child edge the drill-down takes and each node it reaches. Then keep
//! only the marked nodes, each OR with only its marked edges (in their order), each AND
//! with all its children (a reached AND's children are all reached), and let a gate left
//! with one child stand for that child.
//!
//! **Why every answer stays the same.** Take any query with a plan. Bottom-up over the
//! reached nodes, each keeps its cost: an AND keeps all its children; an OR keeps, among
//! others, the child that this very query's drill-down took, whose cost is the OR's
//! minimum, and dropping other children can only remove costs at least as large. The
//! drill-down then takes the same child everywhere: the first child of least cost before
//! pruning is still there and still first among those of least cost. So the root's cost
//! and the plan are unchanged. A query without a plan keeps an infinite root, since
//! dropping children of an OR can only raise its minimum and no AND loses one.
//!
//! **What it costs.** One evaluation per query, and there are Π|Dᵥ| · Π(|Dᵥ| + 1) of them
//! (a goal leaves each variable out or names one of its values): 373 248 for 3blocks. So
//! this is an offline step for small domains, refused past [`MAX_QUERIES`]. The result is
//! a smaller structure for the same universal(n) plan, not a DNNF of the same formula: it
//! lacks models no query needs, so model counts and the c2d export describe it, not the
//! CNF.

use crate::compile::on_every_core;
use crate::dnnf::{Dnnf, Node, NodeId};
use crate::domain::Domain;
use crate::error::{Error, Result};
use crate::query::{Query, INFINITE};
use crate::universal::UniversalPlan;
use serde::{Deserialize, Serialize};

/// The most queries [`prune_unselected`] runs (about a minute of evaluation for a
/// 10 000-edge DNNF at a few ns per edge on one core).
pub const MAX_QUERIES: u64 = 20_000_000;

/// What pruning did (kept in the plan's [`crate::compile::CompileStats`]).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Pruning {
    /// Queries run: every complete state with every partial goal.
    pub queries: u64,
    /// Of those, the ones with a plan.
    pub with_plan: u64,
    pub nodes_before: usize,
    pub edges_before: usize,
}

/// How many queries the domain has: Π|Dᵥ| states times Π(|Dᵥ| + 1) partial goals, or
/// `None` past `u64`.
pub fn query_count(domain: &Domain) -> Option<u64> {
    domain.variables.iter().try_fold(1u64, |acc, v| {
        let d = v.values.len() as u64;
        acc.checked_mul(d)?.checked_mul(d + 1)
    })
}

/// The queries that pruning `domain`'s plan runs, or the error that refuses it when they
/// are more than [`MAX_QUERIES`]. It depends on the domain alone, so a caller can refuse
/// before compiling rather than after.
pub fn queries_to_run(domain: &Domain) -> Result<u64> {
    query_count(domain)
        .filter(|&q| q <= MAX_QUERIES)
        .ok_or_else(|| {
            Error::Invalid(format!(
                "pruning runs every query and this domain has more than {MAX_QUERIES} \
                 (states × partial goals); compile without --prune-unselected"
            ))
        })
}

/// Each variable's number of values.
pub(crate) fn domain_sizes(domain: &Domain) -> Vec<usize> {
    domain.variables.iter().map(|v| v.values.len()).collect()
}

/// Which edges and nodes the drill-downs of a set of queries took.
struct Marks {
    edge: Vec<bool>,
    node: Vec<bool>,
    with_plan: u64,
}

impl Marks {
    fn merge(mut self, o: Marks) -> Marks {
        self.edge
            .iter_mut()
            .zip(&o.edge)
            .for_each(|(a, &b)| *a |= b);
        self.node
            .iter_mut()
            .zip(&o.node)
            .for_each(|(a, &b)| *a |= b);
        self.with_plan += o.with_plan;
        self
    }
}

/// The `index`-th complete state, as a mixed-radix number over the domain sizes.
fn nth_state(sizes: &[usize], mut index: u64, state: &mut [u16]) {
    for (s, &d) in state.iter_mut().zip(sizes) {
        *s = (index % d as u64) as u16;
        index /= d as u64;
    }
}

/// Step to the next partial goal (digit `d` of a variable is "left out"); false after
/// the last.
fn next_goal(sizes: &[usize], goal: &mut [Option<u16>]) -> bool {
    for (g, &d) in goal.iter_mut().zip(sizes) {
        *g = match *g {
            None => Some(0),
            Some(v) if (v as usize) + 1 < d => Some(v + 1),
            Some(_) => None,
        };
        if g.is_some() {
            return true;
        }
    }
    false
}

/// Call `f` with every query whose state is one of `states` (mixed-radix indices), each
/// state with every partial goal.
pub(crate) fn each_query(
    sizes: &[usize],
    states: impl Iterator<Item = u64>,
    mut f: impl FnMut(&Query),
) {
    let mut q = Query {
        state: vec![0; sizes.len()],
        goal: vec![None; sizes.len()],
    };
    for s in states {
        nth_state(sizes, s, &mut q.state);
        q.goal.iter_mut().for_each(|g| *g = None);
        loop {
            f(&q);
            if !next_goal(sizes, &mut q.goal) {
                break;
            }
        }
    }
}

/// Mark what the drill-downs of every query from the states `t, t + step, ...` take.
fn mark(plan: &UniversalPlan, sizes: &[usize], t: u64, step: u64) -> Marks {
    let dnnf = &plan.dnnf;
    let mut m = Marks {
        edge: vec![false; dnnf.children.len()],
        node: vec![false; dnnf.nodes.len()],
        with_plan: 0,
    };
    let states: u64 = sizes.iter().map(|&d| d as u64).product();
    let mut eval = plan.evaluator();
    let mut stack = Vec::new();
    each_query(sizes, (t..states).step_by(step as usize), |q| {
        if eval.propagate(q) == INFINITE {
            return;
        }
        m.with_plan += 1;
        // The drill-down's walk, marking as it goes (its OR rule is the evaluator's own).
        stack.push(dnnf.root);
        while let Some(n) = stack.pop() {
            m.node[n as usize] = true;
            match dnnf.nodes[n as usize] {
                Node::And { start, len } => {
                    stack.extend_from_slice(&dnnf.children[start as usize..(start + len) as usize]);
                }
                Node::Or { start, len } => {
                    let e = eval.chosen_edge(n, start, len);
                    m.edge[e] = true;
                    stack.push(dnnf.children[e]);
                }
                _ => {}
            }
        }
    });
    m
}

/// Remove from `plan`'s DNNF every node and OR edge that no query's drill-down takes
/// (module docs). Every query's answer — cost and plan — is unchanged.
pub fn prune_unselected(plan: &mut UniversalPlan) -> Result<Pruning> {
    let queries = queries_to_run(&plan.domain)?;
    let sizes = domain_sizes(&plan.domain);
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let marks = on_every_core(threads, |t| mark(plan, &sizes, t as u64, threads as u64))
        .into_iter()
        .reduce(Marks::merge)
        .expect("at least one thread");
    let pruning = Pruning {
        queries,
        with_plan: marks.with_plan,
        nodes_before: plan.dnnf.node_count(),
        edges_before: plan.dnnf.edge_count(),
    };
    plan.dnnf = rebuild(&plan.dnnf, &marks);
    plan.stats.nodes = plan.dnnf.node_count();
    plan.stats.edges = plan.dnnf.edge_count();
    plan.stats.pruned = Some(pruning.clone());
    Ok(pruning)
}

fn push(out: &mut Dnnf, n: Node) -> NodeId {
    out.nodes.push(n);
    out.nodes.len() as NodeId - 1
}

/// The marked part of `dnnf`, in the same topological order.
fn rebuild(dnnf: &Dnnf, m: &Marks) -> Dnnf {
    let mut out = Dnnf::default();
    // The constants, made when first needed.
    let mut constant = [None::<NodeId>; 2];

    // Old node → new node; unmarked nodes are never looked up (a kept node's kept
    // children are marked).
    let mut new: Vec<NodeId> = vec![0; dnnf.nodes.len()];
    let mut kids: Vec<NodeId> = Vec::new();
    for (i, n) in dnnf.nodes.iter().enumerate() {
        if !m.node[i] {
            continue;
        }
        new[i] = match *n {
            Node::False | Node::True => {
                let c = &mut constant[matches!(n, Node::True) as usize];
                *c.get_or_insert_with(|| push(&mut out, *n))
            }
            Node::Lit(_) => push(&mut out, *n),
            Node::And { start, len } | Node::Or { start, len } => {
                let is_and = matches!(n, Node::And { .. });
                kids.clear();
                for e in start as usize..(start + len) as usize {
                    let keep = if is_and { true } else { m.edge[e] };
                    let k = new[dnnf.children[e] as usize];
                    // A True under an AND adds nothing (it can appear once an OR above
                    // it is left with only its True child).
                    if keep && !(is_and && Some(k) == constant[1]) {
                        kids.push(k);
                    }
                }
                match kids.len() {
                    0 if is_and => *constant[1].get_or_insert_with(|| push(&mut out, Node::True)),
                    1 => kids[0],
                    _ => {
                        let start = out.children.len() as u32;
                        out.children.extend_from_slice(&kids);
                        let len = kids.len() as u32;
                        push(
                            &mut out,
                            if is_and {
                                Node::And { start, len }
                            } else {
                                Node::Or { start, len }
                            },
                        )
                    }
                }
            }
        };
    }
    // No query has a plan: the root was never reached, and False answers every query.
    // (Not met with n ≥ 1, where doing nothing reaches the empty goal; kept for safety.)
    out.root = if m.node[dnnf.root as usize] {
        new[dnnf.root as usize]
    } else {
        constant[0].unwrap_or_else(|| push(&mut out, Node::False))
    };
    out
}

#[cfg(test)]
mod tests;
