//! The compiled DNNF: a DAG of AND, OR and literal nodes in flat arrays.
//!
//! Definition 2 of the paper: a variable-logic formula is in Decomposable Negation Normal
//! Form when it has no negations and the subformulas under every AND mention disjoint sets
//! of variables. Decomposability is what makes the min-cost evaluation of
//! [`crate::eval`] exact in one bottom-up pass.
//!
//! Nodes are stored in topological order — every child has a smaller index than its
//! parent — with the children of all nodes in one array. Evaluation is then a single loop
//! over the nodes, touching each edge once. [`DnnfBuilder`] constructs such a DAG with a
//! *unique table*: identical nodes are merged as they are made (the paper's "merging
//! common sub-expressions"), and constants are simplified away.

use crate::encode::Lit;
use rustc_hash::FxHashMap as HashMap;
use serde::{Deserialize, Serialize};

/// Index of a node in [`Dnnf::nodes`].
pub type NodeId = u32;

/// One node. `And` and `Or` name a run `start..start+len` of [`Dnnf::children`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Node {
    False,
    True,
    Lit(Lit),
    And { start: u32, len: u32 },
    Or { start: u32, len: u32 },
}

/// A DNNF DAG in topological order.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Dnnf {
    pub nodes: Vec<Node>,
    pub children: Vec<NodeId>,
    pub root: NodeId,
}

impl Dnnf {
    /// Every node, literal leaves and constants included (SPEC §4 `nodes`).
    pub fn node_count(&self) -> usize {
        self.nodes.len()
    }

    /// Parent–child links (SPEC §4 `edges`).
    pub fn edge_count(&self) -> usize {
        self.children.len()
    }

    pub fn kids(&self, n: NodeId) -> &[NodeId] {
        match self.nodes[n as usize] {
            Node::And { start, len } | Node::Or { start, len } => {
                &self.children[start as usize..(start + len) as usize]
            }
            _ => &[],
        }
    }

    /// Check the invariants a loaded file must meet before evaluation trusts it: children
    /// precede parents, runs lie inside the child array, literals name real variables
    /// and values, and the root exists.
    pub fn validate(&self, domain_sizes: &[u16]) -> Result<(), String> {
        if self.nodes.is_empty() {
            return Err("the DNNF has no nodes".into());
        }
        if self.root as usize >= self.nodes.len() {
            return Err(format!("root {} is not a node", self.root));
        }
        for (i, n) in self.nodes.iter().enumerate() {
            match *n {
                Node::False | Node::True => {}
                Node::Lit(l) => {
                    let size = domain_sizes.get(l.var as usize).copied().unwrap_or(0);
                    if l.value >= size {
                        return Err(format!("node {i}: literal names no variable or value"));
                    }
                }
                Node::And { start, len } | Node::Or { start, len } => {
                    let end = start as u64 + len as u64;
                    if end > self.children.len() as u64 {
                        return Err(format!("node {i}: children out of range"));
                    }
                    if self.children[start as usize..end as usize]
                        .iter()
                        .any(|&c| c as usize >= i)
                    {
                        return Err(format!("node {i}: a child does not precede its parent"));
                    }
                }
            }
        }
        Ok(())
    }

    /// Is every AND decomposable? Returns the first offending node. Used by tests; costs
    /// time quadratic in the worst case.
    pub fn check_decomposable(&self) -> Result<(), NodeId> {
        let mut vars: Vec<Vec<u32>> = Vec::with_capacity(self.nodes.len());
        for (i, n) in self.nodes.iter().enumerate() {
            let mut here: Vec<u32> = match *n {
                Node::Lit(l) => vec![l.var],
                _ => Vec::new(),
            };
            if let Node::And { .. } = n {
                let mut seen = std::collections::HashSet::new();
                for &c in self.kids(i as NodeId) {
                    for &x in &vars[c as usize] {
                        if !seen.insert(x) {
                            return Err(i as NodeId);
                        }
                    }
                }
            }
            for &c in self.kids(i as NodeId) {
                here.extend(&vars[c as usize]);
            }
            here.sort_unstable();
            here.dedup();
            vars.push(here);
        }
        Ok(())
    }
}

/// Builds a DNNF bottom-up with constant simplification and a unique table.
pub struct DnnfBuilder {
    nodes: Vec<Node>,
    children: Vec<NodeId>,
    /// The unique table, one per connective, keyed by the sorted children: looked up by
    /// slice, so a hit allocates nothing.
    unique: [HashMap<Box<[NodeId]>, NodeId>; 2],
    lits: HashMap<Lit, NodeId>,
    scratch: Vec<NodeId>,
}

impl Default for DnnfBuilder {
    fn default() -> Self {
        Self::new()
    }
}

impl DnnfBuilder {
    pub const FALSE: NodeId = 0;
    pub const TRUE: NodeId = 1;

    pub fn new() -> Self {
        DnnfBuilder {
            nodes: vec![Node::False, Node::True],
            children: Vec::new(),
            unique: Default::default(),
            lits: HashMap::default(),
            scratch: Vec::new(),
        }
    }

    /// How many nodes have been made so far (reachable or not).
    pub fn made(&self) -> usize {
        self.nodes.len()
    }

    pub fn lit(&mut self, l: Lit) -> NodeId {
        if let Some(&n) = self.lits.get(&l) {
            return n;
        }
        self.nodes.push(Node::Lit(l));
        let id = (self.nodes.len() - 1) as NodeId;
        self.lits.insert(l, id);
        id
    }

    /// AND of `kids`: drops True, is False if any kid is, and merges duplicates.
    pub fn and(&mut self, kids: &[NodeId]) -> NodeId {
        if kids.contains(&Self::FALSE) {
            return Self::FALSE;
        }
        self.combine(true, kids, Self::TRUE)
    }

    /// OR of `kids`: drops False, and is True if any kid is (all costs are ≥ 0, so a True
    /// branch is always a cheapest one).
    pub fn or(&mut self, kids: &[NodeId]) -> NodeId {
        if kids.contains(&Self::TRUE) {
            return Self::TRUE;
        }
        self.combine(false, kids, Self::FALSE)
    }

    fn combine(&mut self, is_and: bool, kids: &[NodeId], unit: NodeId) -> NodeId {
        let mut v = std::mem::take(&mut self.scratch);
        v.clear();
        v.extend(kids.iter().copied().filter(|&k| k != unit));
        v.sort_unstable();
        v.dedup();
        let id = match v.len() {
            0 => unit,
            1 => v[0],
            _ => match self.unique[is_and as usize].get(v.as_slice()) {
                Some(&n) => n,
                None => {
                    let start = self.children.len() as u32;
                    self.children.extend_from_slice(&v);
                    let len = v.len() as u32;
                    self.nodes.push(if is_and {
                        Node::And { start, len }
                    } else {
                        Node::Or { start, len }
                    });
                    let id = (self.nodes.len() - 1) as NodeId;
                    self.unique[is_and as usize].insert(v.as_slice().into(), id);
                    id
                }
            },
        };
        self.scratch = v;
        id
    }

    /// Keep only what `root` reaches, renumbered in topological order.
    pub fn finish(self, root: NodeId) -> Dnnf {
        self.finish_many(&[root]).0
    }

    /// Keep only what `roots` reach, renumbered in topological order; returns the DNNF
    /// (rooted at the first of them) and every root's new index.
    pub fn finish_many(self, roots: &[NodeId]) -> (Dnnf, Vec<NodeId>) {
        let mut reach = vec![false; self.nodes.len()];
        for &r in roots {
            reach[r as usize] = true;
        }
        // Creation order is topological, so one backward sweep marks everything reachable.
        for i in (0..self.nodes.len()).rev() {
            if !reach[i] {
                continue;
            }
            if let Node::And { start, len } | Node::Or { start, len } = self.nodes[i] {
                for &c in &self.children[start as usize..(start + len) as usize] {
                    reach[c as usize] = true;
                }
            }
        }
        let mut new_id = vec![u32::MAX; self.nodes.len()];
        let mut out = Dnnf::default();
        for (i, n) in self.nodes.iter().enumerate() {
            if !reach[i] {
                continue;
            }
            new_id[i] = out.nodes.len() as u32;
            out.nodes.push(match *n {
                Node::And { start, len } | Node::Or { start, len } => {
                    let s = out.children.len() as u32;
                    for &c in &self.children[start as usize..(start + len) as usize] {
                        out.children.push(new_id[c as usize]);
                    }
                    if matches!(n, Node::And { .. }) {
                        Node::And { start: s, len }
                    } else {
                        Node::Or { start: s, len }
                    }
                }
                other => other,
            });
        }
        let roots: Vec<NodeId> = roots.iter().map(|&r| new_id[r as usize]).collect();
        out.root = roots.first().copied().unwrap_or(0);
        (out, roots)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builder_simplifies_and_merges() {
        let mut b = DnnfBuilder::new();
        let x = b.lit(Lit { var: 0, value: 1 });
        let y = b.lit(Lit { var: 1, value: 0 });
        assert_eq!(b.and(&[x, DnnfBuilder::TRUE]), x);
        assert_eq!(b.and(&[x, DnnfBuilder::FALSE]), DnnfBuilder::FALSE);
        assert_eq!(b.or(&[x, DnnfBuilder::TRUE]), DnnfBuilder::TRUE);
        assert_eq!(b.or(&[DnnfBuilder::FALSE]), DnnfBuilder::FALSE);
        let a1 = b.and(&[x, y]);
        let a2 = b.and(&[y, x, y]);
        assert_eq!(a1, a2);
        let root = b.or(&[a1, x]);
        let d = b.finish(root);
        // x, y, the AND and the OR; unreachable constants are gone.
        assert_eq!(d.node_count(), 4);
        assert_eq!(d.edge_count(), 4);
        assert!(d.validate(&[2, 2]).is_ok());
        assert!(d.check_decomposable().is_ok());
    }

    #[test]
    fn validate_rejects_broken_structure() {
        let mut d = Dnnf {
            nodes: vec![
                Node::Lit(Lit { var: 0, value: 0 }),
                Node::And { start: 0, len: 2 },
            ],
            children: vec![0, 1],
            root: 1,
        };
        assert!(d.validate(&[2]).is_err());
        d.children = vec![0];
        d.nodes[1] = Node::And { start: 0, len: 1 };
        assert!(d.validate(&[2]).is_ok());
        assert!(d.validate(&[]).is_err());
        d.root = 9;
        assert!(d.validate(&[2]).is_err());
    }
}
