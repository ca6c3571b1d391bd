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
//!
//! **Write trees** (not in the paper; for variables that many agents write). A frame
//! clause names every writer of its variable, and the exclusion clauses join every pair of
//! them: when the writers belong to many agents, as a hub's resource that every spoke
//! acquires, that is one hyperedge across all those agents, and no partition of them
//! cuts it small. Every separator between two groups of agents then holds the writers of
//! one group, and both the separators and the compile grow with K. For a variable whose
//! writers belong to [`WRITE_TREE_AGENTS`] or more agents, the encoding says "some writer
//! of V acts at level i" once, through a balanced binary tree of auxiliary variables over
//! its writers, each agent's writers one subtree ([`WriteNode`]):
//!
//! * every node `w` of the tree, with children `c₁`, `c₂` (writers, or nodes below):
//!   `c₁=f ∨ w=t`, `c₂=f ∨ w=t`, `w=f ∨ c₁=t ∨ c₂=t` (w is their disjunction) and
//!   `c₁=f ∨ c₂=f` (at most one of them: any two writers of V interfere);
//! * the frame clauses use the root `r` for the disjunction of writers:
//!   `r=t ∨ ⋁_{c'≠c} V_i=c' ∨ V_{i+1}=c`;
//! * an operator that mentions V without writing it interferes with every writer:
//!   `o_i=f ∨ r=f`;
//! * the exclusion clause of a pair is left out when a write tree already excludes it.
//!
//! Every auxiliary variable is a function of the action variables (a node is the
//! disjunction of the writers below it), so the models of the CNF are those of the plain
//! encoding, one for one, and so are the plans and their costs. What changes is the
//! shape: a group of agents meets the rest through one node per level, and the separators
//! stay the same width at any K. Rovers star, n = 3, compiled whole on agent-aligned
//! dtrees: K = 32 went from 49 174 nodes in 10.5 s to 11 931 in 1.0 s (docs/design.md,
//! *Write trees*). A node is priced at zero, like an intermediate state, and omitted
//! like one. Domains without agents, and variables that fewer agents write, are encoded
//! as before: there a tree adds more variables than it saves (3blocks, n = 3, written that
//! way for every variable: 2429 → 4245 nodes; below 8 agents, see [`WRITE_TREE_AGENTS`]).
//!
//! **The acting tree** does the same for the exclusion clauses of `sequential` semantics,
//! which join every pair of operators: across agents they are said through one tree of
//! "one of these operators acts" nodes ([`acting`]).

use crate::domain::{AgentId, Domain, OpId, Operator, Semantics, VarId};
use acting::{ActingTree, Below};
use serde::{Deserialize, Serialize};

pub mod acting;
pub use acting::{ActingNode, ACTING_TREE_AGENTS};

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
    /// Node `node` of `var`'s write tree ([`Encoding::write_nodes`]) at action level
    /// `level`: [`TRUE`] when one of the writers below it acts (module docs).
    Write { var: VarId, node: u32, level: u32 },
    /// Node `node` of the acting tree ([`Encoding::acting_nodes`]) at action level
    /// `level`: [`TRUE`] when one of the operators below it acts ([`acting`]).
    Acting { node: u32, level: u32 },
}

/// Variables written by operators of at least this many agents get a write tree (module
/// docs). Measured on the generated star families (rovers and satellites, n = 2 and 3,
/// compiled per agent): from K = 8 on, the trees make fewer nodes, fewer table entries,
/// narrower separators and a faster compile; at K = 6 the separators and tables are
/// smaller but the parts hold up to 30 % more nodes; at K = 3 and 4 the nodes and
/// entries are about even or worse. The workshop stars agree; of the three families at
/// K = 8 to 16, only satellites K = 12, n = 2 grows in nodes (+11 %) while its tables
/// halve (docs/design.md, *Write trees*).
pub const WRITE_TREE_AGENTS: usize = 8;

/// One node of a write tree: it stands, at every level, for "one of the writers of `var`
/// from `first` to `last` (in the tree's order: by agent, then as declared) acts".
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct WriteNode {
    pub var: VarId,
    /// The first and the last writer below the node.
    pub first: OpId,
    pub last: OpId,
    /// How many writers are below it.
    pub writers: u32,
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
    /// The nodes of every write tree, children before parents (module docs); the same
    /// at every level. Their variables follow the actions', level by level. Empty, and
    /// absent from plan files written before write trees existed, for most domains.
    #[serde(default)]
    pub write_nodes: Vec<WriteNode>,
    /// The nodes of the acting tree, children before parents ([`acting`]); the same at
    /// every level, their variables after the write nodes', level by level. Empty but
    /// for `sequential` encodings across agents, and absent from older plan files.
    #[serde(default)]
    pub acting_nodes: Vec<ActingNode>,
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

    /// The CNF variable of write-tree node `node` at action level `level`.
    pub fn write(&self, node: u32, level: u32) -> CnfVar {
        self.actions_end() + level * self.write_nodes.len() as u32 + node
    }

    /// The CNF variable of acting-tree node `node` at action level `level`.
    pub fn acting(&self, node: u32, level: u32) -> CnfVar {
        self.writes_end() + level * self.acting_nodes.len() as u32 + node
    }

    fn actions_end(&self) -> CnfVar {
        (self.levels + 1) * self.num_state_vars + self.levels * self.num_ops
    }

    fn writes_end(&self) -> CnfVar {
        self.actions_end() + self.levels * self.write_nodes.len() as u32
    }

    pub fn num_vars(&self) -> usize {
        self.domain_sizes.len()
    }

    /// What CNF variable `x` stands for.
    pub fn kind(&self, x: CnfVar) -> VarKind {
        let states = (self.levels + 1) * self.num_state_vars;
        let actions_end = self.actions_end();
        if x < states {
            VarKind::State {
                var: (x % self.num_state_vars) as VarId,
                level: x / self.num_state_vars,
            }
        } else if x < actions_end {
            let a = x - states;
            VarKind::Action {
                op: (a % self.num_ops) as OpId,
                level: a / self.num_ops,
            }
        } else if x < self.writes_end() {
            let w = x - actions_end;
            let nodes = self.write_nodes.len() as u32;
            let node = w % nodes;
            VarKind::Write {
                var: self.write_nodes[node as usize].var,
                node,
                level: w / nodes,
            }
        } else {
            let a = x - self.writes_end();
            let nodes = self.acting_nodes.len() as u32;
            VarKind::Acting {
                node: a % nodes,
                level: a / nodes,
            }
        }
    }

    /// A readable name for CNF variable `x`, such as `at@1`, `do[a->b]@0`, for a
    /// write-tree node `written(relay:acquire[r1]..release[r2])@0`, and for an
    /// acting-tree node `acting(drive[r1]..send[r2])@0`.
    pub fn var_name(&self, domain: &Domain, x: CnfVar) -> String {
        match self.kind(x) {
            VarKind::State { var, level } => format!("{}@{level}", domain.variables[var].name),
            VarKind::Action { op, level } => format!("{}@{level}", domain.operators[op].name),
            VarKind::Write { var, node, level } => {
                let n = &self.write_nodes[node as usize];
                format!(
                    "written({}:{}..{})@{level}",
                    domain.variables[var].name,
                    domain.operators[n.first].name,
                    domain.operators[n.last].name
                )
            }
            VarKind::Acting { node, level } => {
                let n = &self.acting_nodes[node as usize];
                format!(
                    "acting({}..{})@{level}",
                    domain.operators[n.first].name, domain.operators[n.last].name
                )
            }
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
            VarKind::Action { .. } | VarKind::Write { .. } | VarKind::Acting { .. } => format!(
                "{}={}",
                self.var_name(domain, l.var),
                if l.value == TRUE { "t" } else { "f" }
            ),
        }
    }
}

/// Encode `domain` for `levels` levels under `semantics`.
pub fn encode(domain: &Domain, levels: u32, semantics: Semantics) -> Encoding {
    encode_with(
        domain,
        levels,
        semantics,
        WriteTrees::of(domain, WRITE_TREE_AGENTS),
        ActingTree::of(domain, semantics, ACTING_TREE_AGENTS),
    )
}

/// The plain encoding, without write trees or an acting tree, to compare with.
#[cfg(test)]
pub(crate) fn encode_without_write_trees(
    domain: &Domain,
    levels: u32,
    semantics: Semantics,
) -> Encoding {
    encode_with_trees(domain, levels, semantics, None, None)
}

/// The encoding with a write tree for every variable that `min_agents` agents write, and
/// no acting tree: small domains to test the write trees on.
#[cfg(test)]
pub(crate) fn encode_with_write_trees_from(
    domain: &Domain,
    levels: u32,
    semantics: Semantics,
    min_agents: usize,
) -> Encoding {
    encode_with_trees(domain, levels, semantics, Some(min_agents), None)
}

/// The encoding with write trees from `write_min` agents on and an acting tree from
/// `acting_min` on; `None`: no tree of that kind.
#[cfg(test)]
pub(crate) fn encode_with_trees(
    domain: &Domain,
    levels: u32,
    semantics: Semantics,
    write_min: Option<usize>,
    acting_min: Option<usize>,
) -> Encoding {
    encode_with(
        domain,
        levels,
        semantics,
        write_min.map_or_else(|| WriteTrees::none(domain), |m| WriteTrees::of(domain, m)),
        acting_min.map_or_else(ActingTree::default, |m| {
            ActingTree::of(domain, semantics, m)
        }),
    )
}

fn encode_with(
    domain: &Domain,
    levels: u32,
    semantics: Semantics,
    trees: WriteTrees,
    acting: ActingTree,
) -> Encoding {
    let num_state_vars = domain.variables.len() as u32;
    let num_ops = domain.operators.len() as u32;
    let WriteTrees {
        nodes,
        children,
        root: tree_root,
    } = trees;
    let mut enc = Encoding {
        levels,
        semantics,
        num_state_vars,
        num_ops,
        domain_sizes: Vec::new(),
        clauses: Vec::new(),
        write_nodes: nodes,
        acting_nodes: acting.nodes.clone(),
    };
    for _ in 0..=levels {
        enc.domain_sizes
            .extend(domain.variables.iter().map(|v| v.values.len() as u16));
    }
    enc.domain_sizes
        .extend(std::iter::repeat_n(2, (levels * num_ops) as usize));
    enc.domain_sizes.extend(std::iter::repeat_n(
        2,
        levels as usize * (enc.write_nodes.len() + enc.acting_nodes.len()),
    ));

    // Which pairs may not share a level does not depend on the level. A pair that a write
    // tree or the acting tree already keeps apart needs no clause of its own.
    let mut excluded: Vec<(OpId, OpId)> = Vec::new();
    for a in 0..domain.operators.len() {
        for b in a + 1..domain.operators.len() {
            let (oa, ob) = (&domain.operators[a], &domain.operators[b]);
            if !semantics.compatible(oa, ob)
                && !kept_apart_by_trees(&tree_root, oa, ob)
                && !acting.keeps_apart(a, b)
            {
                excluded.push((a, b));
            }
        }
    }
    let writers: Vec<Vec<OpId>> = (0..domain.variables.len())
        .map(|v| domain.writers(v).collect())
        .collect();

    let mut clauses: Vec<Vec<Lit>> = Vec::new();
    for i in 0..levels {
        let lit = |c: TreeChild, value: u16| child_lit(&enc, Encoding::write, c, i, value);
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
            let some_writer: Vec<Lit> = match tree_root[v] {
                Some(root) => vec![lit(root, TRUE)],
                None => writers[v]
                    .iter()
                    .map(|&o| Lit {
                        var: enc.action(o, i),
                        value: TRUE,
                    })
                    .collect(),
            };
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
        for (j, &[c1, c2]) in children.iter().enumerate() {
            let w = |value| Lit {
                var: enc.write(j as u32, i),
                value,
            };
            clauses.push(vec![lit(c1, FALSE), w(TRUE)]);
            clauses.push(vec![lit(c2, FALSE), w(TRUE)]);
            clauses.push(vec![w(FALSE), lit(c1, TRUE), lit(c2, TRUE)]);
            clauses.push(vec![lit(c1, FALSE), lit(c2, FALSE)]);
        }
        acting_clauses(&enc, &acting, i, &mut clauses);
        for (v, root) in tree_root.iter().enumerate() {
            let Some(root) = *root else { continue };
            for (o, op) in domain.operators.iter().enumerate() {
                if op.mentions(v) && !op.writes(v) {
                    clauses.push(vec![
                        Lit {
                            var: enc.action(o, i),
                            value: FALSE,
                        },
                        lit(root, FALSE),
                    ]);
                }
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

/// The clauses of the acting tree at level `i` ([`acting`]): every node the disjunction of
/// what is below it, and at most one child of every join, the top's included.
fn acting_clauses(enc: &Encoding, tree: &ActingTree, i: u32, clauses: &mut Vec<Vec<Lit>>) {
    let lit = |c: TreeChild, value: u16| child_lit(enc, Encoding::acting, c, i, value);
    for (j, below) in tree.below.iter().enumerate() {
        let node = |value| lit(TreeChild::Node(j as u32), value);
        let children: Vec<TreeChild> = match below {
            Below::Block(ops) => ops.iter().map(|&o| TreeChild::Op(o)).collect(),
            Below::Join(pair) => pair.to_vec(),
        };
        for &c in &children {
            clauses.push(vec![lit(c, FALSE), node(TRUE)]);
        }
        let mut some = vec![node(FALSE)];
        some.extend(children.iter().map(|&c| lit(c, TRUE)));
        clauses.push(some);
        if let Below::Join([c1, c2]) = below {
            clauses.push(vec![lit(*c1, FALSE), lit(*c2, FALSE)]);
        }
    }
    if let Some([c1, c2]) = tree.top {
        clauses.push(vec![lit(c1, FALSE), lit(c2, FALSE)]);
    }
}

/// A child in a write tree or in the acting tree: an operator, or a node below.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum TreeChild {
    Op(OpId),
    Node(u32),
}

/// The literal `c = value` at action level `i`, where `node(enc, j, i)` numbers node `j`
/// of `c`'s tree ([`Encoding::write`] or [`Encoding::acting`]).
fn child_lit(
    enc: &Encoding,
    node: fn(&Encoding, u32, u32) -> CnfVar,
    c: TreeChild,
    i: u32,
    value: u16,
) -> Lit {
    let var = match c {
        TreeChild::Op(o) => enc.action(o, i),
        TreeChild::Node(j) => node(enc, j, i),
    };
    Lit { var, value }
}

/// `ops` in blocks of one agent each, the blocks by agent and unowned operators last,
/// each block in the order given: how both kinds of tree group their operators.
fn blocks_by_agent(
    domain: &Domain,
    ops: impl IntoIterator<Item = OpId>,
) -> Vec<(Option<AgentId>, Vec<OpId>)> {
    let mut blocks: Vec<(Option<AgentId>, Vec<OpId>)> = Vec::new();
    for o in ops {
        let agent = domain.operators[o].agent;
        match blocks.iter_mut().find(|(a, _)| *a == agent) {
            Some((_, block)) => block.push(o),
            None => blocks.push((agent, vec![o])),
        }
    }
    blocks.sort_by_key(|(a, _)| (a.is_none(), *a));
    blocks
}

/// The write trees of a domain (module docs).
struct WriteTrees {
    /// Children before parents.
    nodes: Vec<WriteNode>,
    /// The two children of every node.
    children: Vec<[TreeChild; 2]>,
    /// The root of every state variable's tree, if it has one.
    root: Vec<Option<TreeChild>>,
}

impl WriteTrees {
    fn none(domain: &Domain) -> WriteTrees {
        WriteTrees {
            nodes: Vec::new(),
            children: Vec::new(),
            root: vec![None; domain.variables.len()],
        }
    }

    fn of(domain: &Domain, min_agents: usize) -> WriteTrees {
        let mut trees = WriteTrees::none(domain);
        for v in 0..domain.variables.len() {
            let blocks = blocks_by_agent(domain, domain.writers(v));
            if blocks.iter().filter(|(a, _)| a.is_some()).count() < min_agents {
                continue;
            }
            let blocks: Vec<Vec<OpId>> = blocks.into_iter().map(|(_, b)| b).collect();
            trees.root[v] = Some(trees.over_blocks(v, &blocks));
        }
        trees
    }

    /// A balanced tree over the agents' blocks, each block a balanced tree of its own:
    /// every agent's writers hang below one node.
    fn over_blocks(&mut self, v: VarId, blocks: &[Vec<OpId>]) -> TreeChild {
        let join = |t: &mut Self, l, r| t.join(v, l, r);
        let writers =
            |t: &mut Self, block: &Vec<OpId>| balanced(t, block, &|_, &o| TreeChild::Op(o), &join);
        balanced(self, blocks, &writers, &join)
    }

    fn join(&mut self, var: VarId, l: TreeChild, r: TreeChild) -> TreeChild {
        let span = |c: TreeChild| match c {
            TreeChild::Op(o) => (o, o, 1),
            TreeChild::Node(j) => {
                let n = &self.nodes[j as usize];
                (n.first, n.last, n.writers)
            }
        };
        let ((first, _, lw), (_, last, rw)) = (span(l), span(r));
        self.nodes.push(WriteNode {
            var,
            first,
            last,
            writers: lw + rw,
        });
        self.children.push([l, r]);
        TreeChild::Node(self.nodes.len() as u32 - 1)
    }
}

/// `items` folded into a balanced binary tree: split at the middle down to single items,
/// each made a leaf by `leaf`, and the halves put together by `join`, bottom up. Both
/// trees of the encoding are built so (the write trees above and the acting tree), since
/// a balanced tree keeps the auxiliary variables between an operator and the root to
/// about log₂ of the operators.
fn balanced<C, T, N>(
    cx: &mut C,
    items: &[T],
    leaf: &impl Fn(&mut C, &T) -> N,
    join: &impl Fn(&mut C, N, N) -> N,
) -> N {
    if let [item] = items {
        return leaf(cx, item);
    }
    let (left, right) = items.split_at(items.len() / 2);
    let l = balanced(cx, left, leaf, join);
    let r = balanced(cx, right, leaf, join);
    join(cx, l, r)
}

/// Does a write tree keep `a` and `b` off one level? It does when one writes a variable
/// with a tree (`root`, by variable) that the other mentions: two writers meet at a node
/// with `c₁=f ∨ c₂=f` above them, and a reader is excluded from the root.
fn kept_apart_by_trees(root: &[Option<TreeChild>], a: &Operator, b: &Operator) -> bool {
    let by_tree = |w: &Operator, m: &Operator| {
        w.post
            .iter()
            .any(|x| root[x.var].is_some() && m.mentions(x.var))
    };
    by_tree(a, b) || by_tree(b, a)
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

/// A hub's resource that `agents` agents acquire and release, and that an
/// operator of the hub only reads: a domain for testing write trees.
#[cfg(test)]
pub(crate) fn relay_domain(agents: usize) -> Domain {
    let mut text = String::from(
        "(make-var :name relay :values (free busy) :agent hub)\n\
         (make-var :name seen :values (f t) :agent hub)\n\
         (make-op :name watch :prec (relay=busy) :post (seen=t) :agent hub)\n",
    );
    for a in 1..=agents {
        text += &format!(
            "(make-var :name has-{a} :values (f t) :agent a{a})\n\
             (make-op :name acquire[{a}] :prec (relay=free) :post (relay=busy has-{a}=t) :agent a{a})\n\
             (make-op :name release[{a}] :prec (has-{a}=t) :post (relay=free has-{a}=f) :agent a{a} :cost 0)\n"
        );
    }
    crate::parse::parse_domain("relay.dom", &text).unwrap()
}

#[cfg(test)]
mod tests;
