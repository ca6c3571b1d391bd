//! The partition tree of the clauses — the paper's "equation tree", Darwiche's *dtree*.
//!
//! The paper recursively partitions the CNF's clauses so that clauses that refer to the
//! same variables stay together; the result is a tree with an AND at every internal node
//! and a clause at every leaf (paper, Figure 4). For every internal node N:
//!
//! * `vars(N)` — the variables of the clauses below N;
//! * the *acutset* — the variables already conditioned on by N's ancestors;
//! * the **separator** (the paper's `N.Sep`, Darwiche's cutset) —
//!   `vars(left) ∩ vars(right) \ acutset`, the variables the compiler enumerates at N;
//! * the **context** — `vars(N) ∩ acutset`: every value the subtree's compilation can
//!   depend on, and so the key of the compiler's cache.
//!
//! Each split is a hypergraph bisection ([`crate::partition`]) of the node's clauses. Nets
//! weigh by information: a variable with d values costs log₂ d in the cut, since it
//! multiplies the separator's instances by d. Variables already in the acutset no longer
//! enter a separator, only contexts, so they weigh less.

use crate::encode::{CnfVar, Encoding, VarKind};
use crate::partition::{bisect, cut_weight, refine, BisectOptions, Hypergraph};
use rand::Rng;
use serde::{Deserialize, Serialize};
use std::ops::Range;

/// Index of a node in [`Dtree::nodes`].
pub type DtreeId = usize;

#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum DtreeKind {
    /// A clause, by its index in [`Encoding::clauses`].
    Leaf {
        clause: u32,
    },
    Internal {
        left: DtreeId,
        right: DtreeId,
    },
}

#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct DtreeNode {
    pub kind: DtreeKind,
    /// The separator `N.Sep`, sorted. Empty at leaves.
    pub separator: Vec<CnfVar>,
    /// The context, sorted: the acutset variables this subtree mentions.
    pub context: Vec<CnfVar>,
    /// The positions in [`Dtree::leaf_order`] of this subtree's clauses.
    pub leaves: Range<u32>,
}

/// A partition tree over an encoding's clauses.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Dtree {
    pub nodes: Vec<DtreeNode>,
    pub root: DtreeId,
    /// Clause indices in left-to-right leaf order: every subtree owns a contiguous run.
    pub leaf_order: Vec<u32>,
}

/// Partitioning parameters.
#[derive(Clone, Debug)]
pub struct DtreeOptions {
    pub bisect: BisectOptions,
    /// Weight, in percent of a fresh variable's, of a variable already in the acutset.
    pub context_weight_percent: u32,
    /// Optional clause groups (for example agents). While a node's clauses come from more
    /// than one group, its split keeps every group whole, on the side chosen for it by a
    /// bisection of the groups themselves; below that the clauses split freely.
    pub groups: Option<Vec<u32>>,
    /// How the groups are split while a node holds several: the shape of the agent tree.
    pub group_split: GroupSplit,
}

/// How a node that holds clauses of several groups splits them. With agents as groups,
/// this is the shape of the agent tree ([`crate::distribute`]): a node above the agents
/// is held by the head of its larger child, so the top of the dtree decides who is whose
/// parent.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum GroupSplit {
    /// A min-cut bisection of the groups' hypergraph with balanced sides, as everywhere
    /// else in the dtree: the agent tree is balanced, about log₂ K + 1 deep, and its
    /// edges carry the smallest separators the bisection finds.
    #[default]
    Balanced,
    /// Peel one group off at a time, the one with the lightest nets to the rest: every
    /// peeled agent becomes a child of the last one, and the agent tree is two levels deep
    /// whatever K. (A peeled agent with more clauses than all the agents left would head
    /// the node itself, one level deeper; agents of one domain family never come close.)
    /// Each tree edge carries what its child shares with all the others.
    Flat,
}

impl GroupSplit {
    pub fn name(self) -> &'static str {
        match self {
            GroupSplit::Balanced => "balanced",
            GroupSplit::Flat => "flat",
        }
    }
}

impl std::str::FromStr for GroupSplit {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "balanced" => Ok(GroupSplit::Balanced),
            "flat" => Ok(GroupSplit::Flat),
            _ => Err(format!(
                "unknown agent tree '{}' (expected balanced or flat)",
                crate::names::quote(s)
            )),
        }
    }
}

impl Default for DtreeOptions {
    fn default() -> Self {
        DtreeOptions {
            bisect: BisectOptions::default(),
            context_weight_percent: 25,
            groups: None,
            group_split: GroupSplit::Balanced,
        }
    }
}

/// Width measures of a dtree; the compiled size is what [`crate::compile`] keeps.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct DtreeWidth {
    /// Most variables in one separator.
    pub max_separator: usize,
    /// Most variables in one context.
    pub max_context: usize,
    /// log₂ of the most separator instances at one node, rounded up.
    pub log2_max_instances: u32,
}

impl Dtree {
    /// Build a dtree for `enc` by recursive bisection.
    pub fn build(enc: &Encoding, opts: &DtreeOptions, rng: &mut impl Rng) -> Dtree {
        let mut b = Builder {
            enc,
            op_place: operator_places(enc),
            opts,
            in_acutset: vec![false; enc.num_vars()],
            occurrences: vec![Vec::new(); enc.num_vars()],
            tree: Dtree {
                nodes: Vec::new(),
                root: 0,
                leaf_order: Vec::new(),
            },
        };
        let all: Vec<u32> = (0..enc.clauses.len() as u32).collect();
        if all.is_empty() {
            // An empty CNF (a domain without variables): one leaf-less root stands for True.
            b.tree.nodes.push(DtreeNode {
                kind: DtreeKind::Internal { left: 0, right: 0 },
                separator: Vec::new(),
                context: Vec::new(),
                leaves: 0..0,
            });
            return b.tree;
        }
        b.tree.root = b.build(&all, rng);
        b.tree
    }

    pub fn is_empty(&self) -> bool {
        self.leaf_order.is_empty()
    }

    pub fn width(&self, enc: &Encoding) -> DtreeWidth {
        let mut w = DtreeWidth::default();
        for n in &self.nodes {
            w.max_separator = w.max_separator.max(n.separator.len());
            w.max_context = w.max_context.max(n.context.len());
            let bits: f64 = n
                .separator
                .iter()
                .map(|&x| (enc.domain_sizes[x as usize] as f64).log2())
                .sum();
            w.log2_max_instances = w.log2_max_instances.max(bits.ceil() as u32);
        }
        w
    }
}

/// The mean state-variable index of each operator's two-literal clauses `o=f ∨ V=c`.
fn operator_places(enc: &Encoding) -> Vec<f64> {
    let mut sum: Vec<(f64, f64)> = Vec::new();
    for c in &enc.clauses {
        if let [a, b] = c.as_slice() {
            let (op, var) = match (enc.kind(a.var), enc.kind(b.var)) {
                (VarKind::Action { op, .. }, VarKind::State { var, .. })
                | (VarKind::State { var, .. }, VarKind::Action { op, .. }) => (op, var),
                _ => continue,
            };
            if sum.len() <= op {
                sum.resize(op + 1, (0.0, 0.0));
            }
            sum[op].0 += var as f64;
            sum[op].1 += 1.0;
        }
    }
    sum.iter()
        .map(|&(s, n)| if n > 0.0 { s / n } else { 0.0 })
        .collect()
}

struct Builder<'a> {
    enc: &'a Encoding,
    /// For every operator, the mean index of the state variables its precondition and
    /// effect clauses mention (see [`Builder::space_key`]).
    op_place: Vec<f64>,
    opts: &'a DtreeOptions,
    in_acutset: Vec<bool>,
    /// Scratch: for each variable, the local vertices (clauses) of the current node.
    occurrences: Vec<Vec<u32>>,
    tree: Dtree,
}

impl Builder<'_> {
    fn vars_of(&self, clauses: &[u32]) -> Vec<CnfVar> {
        let mut vars: Vec<CnfVar> = clauses
            .iter()
            .flat_map(|&c| self.enc.clauses[c as usize].iter().map(|l| l.var))
            .collect();
        vars.sort_unstable();
        vars.dedup();
        vars
    }

    fn build(&mut self, clauses: &[u32], rng: &mut impl Rng) -> DtreeId {
        if clauses.len() == 1 {
            let pos = self.tree.leaf_order.len() as u32;
            self.tree.leaf_order.push(clauses[0]);
            let context = self
                .vars_of(clauses)
                .into_iter()
                .filter(|&x| self.in_acutset[x as usize])
                .collect();
            self.tree.nodes.push(DtreeNode {
                kind: DtreeKind::Leaf { clause: clauses[0] },
                separator: Vec::new(),
                context,
                leaves: pos..pos + 1,
            });
            return self.tree.nodes.len() - 1;
        }
        let sides = self.split(clauses, rng);
        let (left, right): (Vec<u32>, Vec<u32>) = {
            let mut l = Vec::new();
            let mut r = Vec::new();
            for (&c, &s) in clauses.iter().zip(&sides) {
                if s {
                    r.push(c)
                } else {
                    l.push(c)
                }
            }
            (l, r)
        };
        let vars = self.vars_of(clauses);
        let lv = self.vars_of(&left);
        let rv = self.vars_of(&right);
        let separator: Vec<CnfVar> = lv
            .iter()
            .filter(|&&x| rv.binary_search(&x).is_ok() && !self.in_acutset[x as usize])
            .copied()
            .collect();
        let context: Vec<CnfVar> = vars
            .iter()
            .filter(|&&x| self.in_acutset[x as usize])
            .copied()
            .collect();
        for &x in &separator {
            self.in_acutset[x as usize] = true;
        }
        let lo = self.tree.leaf_order.len() as u32;
        let l = self.build(&left, rng);
        let r = self.build(&right, rng);
        let hi = self.tree.leaf_order.len() as u32;
        for &x in &separator {
            self.in_acutset[x as usize] = false;
        }
        self.tree.nodes.push(DtreeNode {
            kind: DtreeKind::Internal { left: l, right: r },
            separator,
            context,
            leaves: lo..hi,
        });
        self.tree.nodes.len() - 1
    }

    /// Bisect the clauses of one node; `true` sends a clause right.
    fn split(&mut self, clauses: &[u32], rng: &mut impl Rng) -> Vec<bool> {
        if clauses.len() == 2 {
            return vec![false, true];
        }
        if let Some(groups) = &self.opts.groups {
            let mut present: Vec<u32> = clauses.iter().map(|&c| groups[c as usize]).collect();
            present.sort_unstable();
            present.dedup();
            if present.len() > 1 {
                return self.split_by_groups(clauses, groups, &present, rng);
            }
        }
        let h = self.hypergraph(clauses, |i| i as u32);
        let time: Vec<u32> = clauses.iter().map(|&c| self.level_key(c)).collect();
        let space: Vec<u32> = clauses.iter().map(|&c| self.space_key(c)).collect();
        bisect(
            &h,
            &vec![None; clauses.len()],
            &[&time, &space],
            self.opts.bisect,
            rng,
        )
    }

    /// Split whole groups: bisect the hypergraph whose vertices are the groups present.
    fn split_by_groups(
        &mut self,
        clauses: &[u32],
        groups: &[u32],
        present: &[u32],
        rng: &mut impl Rng,
    ) -> Vec<bool> {
        let vertex_of =
            |i: usize| present.binary_search(&groups[clauses[i] as usize]).unwrap() as u32;
        let mut h = self.hypergraph(clauses, vertex_of);
        h.num_vertices = present.len();
        let group_side = if present.len() == 2 {
            vec![false, true]
        } else if self.opts.group_split == GroupSplit::Flat {
            peel_lightest(&h)
        } else {
            let free = vec![None; present.len()];
            let side = bisect(&h, &free, &[], self.opts.bisect, rng);
            // One more start: the first half of the agents as declared. Structure that
            // follows the agents' order, as a write tree's blocks or a chain's links do, is
            // cut once there, where random starts among many agents can miss it (a star
            // of 64 split its write tree's quarters crosswise). It wins only by a smaller
            // cut, and takes nothing from `rng`: the splits it does not win stay as they were.
            let declared: Vec<bool> = (0..present.len()).map(|v| v >= present.len() / 2).collect();
            let declared = refine(&h, &free, &declared, self.opts.bisect.imbalance);
            if cut_weight(&h, &declared) < cut_weight(&h, &side) {
                declared
            } else {
                side
            }
        };
        (0..clauses.len())
            .map(|i| group_side[vertex_of(i) as usize])
            .collect()
    }

    /// Where a clause sits in plan time, in half levels: state level l counts 2l, action
    /// level i counts 2i + 1, and a clause takes the mean of its variables.
    fn level_key(&self, clause: u32) -> u32 {
        let lits = &self.enc.clauses[clause as usize];
        let sum: u32 = lits
            .iter()
            .map(|l| match self.enc.kind(l.var) {
                VarKind::State { level, .. } => 2 * level,
                VarKind::Action { level, .. }
                | VarKind::Write { level, .. }
                | VarKind::Acting { level, .. } => 2 * level + 1,
            })
            .sum();
        // Scaled so that means of different clauses stay distinct enough to order.
        sum * 16 / lits.len() as u32
    }

    /// Where a clause sits in the variable order: a state literal counts its variable's
    /// index, an action literal the mean index of the variables its operator touches; a
    /// clause takes the mean. Subsystems declared together end up on one side.
    fn space_key(&self, clause: u32) -> u32 {
        let lits = &self.enc.clauses[clause as usize];
        let sum: f64 = lits
            .iter()
            .map(|l| match self.enc.kind(l.var) {
                // A write-tree node sits with the variable it tells about.
                VarKind::State { var, .. } | VarKind::Write { var, .. } => var as f64,
                VarKind::Action { op, .. } => self.op_place.get(op).copied().unwrap_or(0.0),
                // An acting-tree node sits with the first operator below it.
                VarKind::Acting { node, .. } => {
                    let op = self.enc.acting_nodes[node as usize].first;
                    self.op_place.get(op).copied().unwrap_or(0.0)
                }
            })
            .sum();
        (sum * 16.0 / lits.len() as f64) as u32
    }

    /// The hypergraph of `clauses`, each mapped to vertex `vertex(i)`; nets are the
    /// variables that reach at least two vertices.
    fn hypergraph(&mut self, clauses: &[u32], vertex: impl Fn(usize) -> u32) -> Hypergraph {
        let mut touched: Vec<CnfVar> = Vec::new();
        for (i, &c) in clauses.iter().enumerate() {
            let v = vertex(i);
            for l in &self.enc.clauses[c as usize] {
                let occ = &mut self.occurrences[l.var as usize];
                if occ.is_empty() {
                    touched.push(l.var);
                }
                if occ.last() != Some(&v) {
                    occ.push(v);
                }
            }
        }
        let mut h = Hypergraph {
            num_vertices: clauses.len(),
            ..Default::default()
        };
        for x in touched {
            let mut pins = std::mem::take(&mut self.occurrences[x as usize]);
            pins.sort_unstable();
            pins.dedup();
            if pins.len() >= 2 {
                let bits = (self.enc.domain_sizes[x as usize] as f64).log2();
                let mut w = (16.0 * bits).round() as u32;
                if self.in_acutset[x as usize] {
                    w = w * self.opts.context_weight_percent / 100;
                }
                h.nets.push(pins);
                h.weights.push(w.max(1));
            }
        }
        h
    }
}

/// [`GroupSplit::Flat`]'s side of each vertex: the vertex whose nets weigh least goes left
/// alone (every net of it is cut, since a net reaches two vertices at least), the lowest
/// such vertex on a tie; the rest go right.
fn peel_lightest(h: &Hypergraph) -> Vec<bool> {
    let mut weight = vec![0u64; h.num_vertices];
    for (net, &w) in h.nets.iter().zip(&h.weights) {
        for &v in net {
            weight[v as usize] += w as u64;
        }
    }
    let peeled = (0..h.num_vertices)
        .min_by_key(|&v| (weight[v], v))
        .expect("two vertices at least");
    (0..h.num_vertices).map(|v| v != peeled).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::domain::Semantics;
    use crate::encode::encode;
    use crate::parse::parse_domain;
    use rand::rngs::StdRng;
    use rand::SeedableRng;

    #[test]
    fn separators_and_contexts_follow_their_definitions() {
        let d = parse_domain(
            "t.dom",
            "(make-op :name a :prec (x=0 y=0) :post (x=1))\n\
             (make-op :name b :prec (y=1) :post (y=0 z=1))\n\
             (make-op :name c :prec (z=1) :post (x=0 z=0))",
        )
        .unwrap();
        let enc = encode(&d, 2, Semantics::Forall);
        let t = Dtree::build(
            &enc,
            &DtreeOptions::default(),
            &mut StdRng::seed_from_u64(5),
        );
        assert_eq!(t.leaf_order.len(), enc.clauses.len());
        let mut sorted = t.leaf_order.clone();
        sorted.sort();
        assert_eq!(sorted, (0..enc.clauses.len() as u32).collect::<Vec<_>>());
        // Recompute vars, acutset, separator and context from scratch, top down.
        fn check(t: &Dtree, enc: &Encoding, n: DtreeId, acutset: &[CnfVar]) -> Vec<CnfVar> {
            let node = &t.nodes[n];
            let clause_vars = |range: &Range<u32>| {
                let mut v: Vec<CnfVar> = t.leaf_order[range.start as usize..range.end as usize]
                    .iter()
                    .flat_map(|&c| enc.clauses[c as usize].iter().map(|l| l.var))
                    .collect();
                v.sort();
                v.dedup();
                v
            };
            let vars = clause_vars(&node.leaves);
            let ctx: Vec<CnfVar> = vars
                .iter()
                .filter(|x| acutset.contains(x))
                .copied()
                .collect();
            assert_eq!(node.context, ctx);
            if let DtreeKind::Internal { left, right } = node.kind {
                let lv = clause_vars(&t.nodes[left].leaves);
                let rv = clause_vars(&t.nodes[right].leaves);
                let sep: Vec<CnfVar> = lv
                    .iter()
                    .filter(|x| rv.contains(x) && !acutset.contains(x))
                    .copied()
                    .collect();
                assert_eq!(node.separator, sep);
                let mut below = acutset.to_vec();
                below.extend(&sep);
                check(t, enc, left, &below);
                check(t, enc, right, &below);
            }
            vars
        }
        check(&t, &enc, t.root, &[]);
    }

    #[test]
    fn groups_stay_whole_at_the_top() {
        let d = parse_domain(
            "t.dom",
            "(make-op :name a :prec (x=0) :post (x=1))\n\
             (make-op :name b :prec (y=0) :post (y=1))\n\
             (make-op :name c :prec (x=1) :post (y=0))",
        )
        .unwrap();
        let enc = encode(&d, 1, Semantics::Forall);
        // Group by the lowest state variable a clause mentions.
        let groups: Vec<u32> = enc
            .clauses
            .iter()
            .map(|c| c.iter().map(|l| l.var % 2).min().unwrap())
            .collect();
        let opts = DtreeOptions {
            groups: Some(groups.clone()),
            ..Default::default()
        };
        let t = Dtree::build(&enc, &opts, &mut StdRng::seed_from_u64(1));
        let DtreeKind::Internal { left, right } = t.nodes[t.root].kind else {
            panic!("root is a leaf")
        };
        for side in [left, right] {
            let r = &t.nodes[side].leaves;
            let g: Vec<u32> = t.leaf_order[r.start as usize..r.end as usize]
                .iter()
                .map(|&c| groups[c as usize])
                .collect();
            assert!(
                g.iter().all(|&x| x == g[0]),
                "a group was split at the root"
            );
        }
    }
}
