//! **The acting tree** (not in the paper; for `sequential` semantics across many agents).
//!
//! Under `sequential` at most one operator acts per level, and the plain encoding says so
//! with an exclusion clause `o_i=f ∨ p_i=f` for *every* pair of operators. Across agents
//! that is |O_a| · |O_b| clauses for every two agents a and b: a clique over all the
//! operators of the domain, and every separator between two groups of agents holds all
//! the operators of one group at every level. Independent agents become coupled, and the
//! compile grows with K faster than linearly (rovers, coupling none, n = 2: 3213 nodes at
//! K = 8, 50 410 at K = 32; n = 3, K = 16, not within 120 s).
//!
//! When the operators belong to [`ACTING_TREE_AGENTS`] or more agents, the cross-agent
//! pairs are said through a tree instead, the same at every level:
//!
//! * one **block node** `A` per agent with two or more operators (in a domain with agents
//!   every operator has one, SPEC §1), standing for "one of the agent's operators acts":
//!   `o_i=f ∨ A=t` for each of them and `A=f ∨ ⋁ o_i=t`. The pairwise exclusions *within*
//!   a block stay as they are, so nothing inside an agent's part changes;
//! * a balanced binary tree of **join nodes** over the blocks (a one-operator block is the
//!   operator itself): a join `J` over children `c₁`, `c₂` is their disjunction,
//!   `c₁=f ∨ J=t`, `c₂=f ∨ J=t`, `J=f ∨ c₁=t ∨ c₂=t`, and allows at most one of them,
//!   `c₁=f ∨ c₂=f`;
//! * the top of the tree needs no variable: only its children's `c₁=f ∨ c₂=f`;
//! * the exclusion clause of two operators of different blocks is left out, since the
//!   tree keeps them apart: they meet at one join, below which they are on different
//!   sides.
//!
//! Every node is a function of the action variables (a disjunction of the operators below
//! it), so the models of this CNF and of the plain one correspond one for one, and so do
//! the plans and their costs. A group of agents meets the rest through one node per level.
//! Nodes are priced at zero and omitted like intermediate states, as write-tree nodes are
//! (`crate::encode`, *Write trees*). Under `forall` semantics, with fewer agents, or with
//! none, nothing changes: the paper's Table 1 is encoded as before.

use super::{balanced, blocks_by_agent, TreeChild};
use crate::domain::{Domain, OpId, Semantics};
use serde::{Deserialize, Serialize};

/// Sequential encodings of domains whose operators belong to at least this many agents
/// get an acting tree (module docs): every domain of several agents. Measured on the
/// generated families (rovers, workshop, satellites; none, chain, star; K = 2..8; n = 2,
/// 3; split per agent), the tree shrinks the tables the agents send in 86 of the 87
/// configurations that compiled without it, by up to 100 times (the other: 84 → 85
/// entries), and compiles the 3 that did not within 60 s; the parts' nodes grow by up to
/// half at K ≤ 4, n = 2 (satellites none K = 4: 1003 → 1516), where they are small, and
/// shrink at n = 3 in 25 of 27 below K = 6 and in every case from there or from K = 8
/// (docs/design.md, *The acting tree*).
pub const ACTING_TREE_AGENTS: usize = 2;

/// One node of the acting tree: it stands, at every level, for "one of the operators from
/// `first` to `last` (in the tree's order: by agent, then as declared) acts".
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ActingNode {
    /// The first and the last operator below the node.
    pub first: OpId,
    pub last: OpId,
    /// How many operators are below it.
    pub ops: u32,
}

/// What a node is the disjunction of.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(super) enum Below {
    /// A block: the operators of one agent, whose pairs keep their own exclusions.
    Block(Vec<OpId>),
    /// A join of two children, at most one of which acts.
    Join([TreeChild; 2]),
}

/// The acting tree of a domain, or an empty one (module docs).
#[derive(Clone, Debug, Default)]
pub(super) struct ActingTree {
    /// Children before parents.
    pub nodes: Vec<ActingNode>,
    /// What every node joins.
    pub below: Vec<Below>,
    /// The children of the top join, which has no variable of its own.
    pub top: Option<[TreeChild; 2]>,
    /// The block of every operator, while there is a tree.
    block: Vec<usize>,
}

impl ActingTree {
    /// The tree of `domain` under `semantics` when its operators belong to `min_agents`
    /// agents or more; otherwise an empty one.
    pub fn of(domain: &Domain, semantics: Semantics, min_agents: usize) -> ActingTree {
        let mut tree = ActingTree::default();
        if semantics != Semantics::Sequential {
            return tree;
        }
        let blocks = blocks_by_agent(domain, 0..domain.operators.len());
        if blocks.iter().filter(|(a, _)| a.is_some()).count() < min_agents.max(2) {
            return tree;
        }
        tree.block = vec![0; domain.operators.len()];
        let children: Vec<TreeChild> = blocks
            .iter()
            .enumerate()
            .map(|(b, (_, ops))| {
                for &o in ops {
                    tree.block[o] = b;
                }
                match ops.as_slice() {
                    [o] => TreeChild::Op(*o),
                    _ => tree.push(
                        ActingNode {
                            first: ops[0],
                            last: ops[ops.len() - 1],
                            ops: ops.len() as u32,
                        },
                        Below::Block(ops.clone()),
                    ),
                }
            })
            .collect();
        let (left, right) = children.split_at(children.len() / 2);
        let over = |t: &mut ActingTree, half| balanced(t, half, &|_, &c| c, &ActingTree::join);
        tree.top = Some([over(&mut tree, left), over(&mut tree, right)]);
        tree
    }

    /// Does the tree keep operators `a` and `b` off one level? It does when they are in
    /// different blocks.
    pub fn keeps_apart(&self, a: OpId, b: OpId) -> bool {
        !self.block.is_empty() && self.block[a] != self.block[b]
    }

    /// A join node over `l` and `r`, for the balanced tree over the blocks.
    fn join(&mut self, l: TreeChild, r: TreeChild) -> TreeChild {
        let span = |c: TreeChild, nodes: &[ActingNode]| match c {
            TreeChild::Op(o) => (o, o, 1),
            TreeChild::Node(j) => {
                let n = &nodes[j as usize];
                (n.first, n.last, n.ops)
            }
        };
        let ((first, _, lo), (_, last, ro)) = (span(l, &self.nodes), span(r, &self.nodes));
        self.push(
            ActingNode {
                first,
                last,
                ops: lo + ro,
            },
            Below::Join([l, r]),
        )
    }

    fn push(&mut self, node: ActingNode, below: Below) -> TreeChild {
        self.nodes.push(node);
        self.below.push(below);
        TreeChild::Node(self.nodes.len() as u32 - 1)
    }
}
