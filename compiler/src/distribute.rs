//! Distribution: one universal(n) plan cut into one part per agent (paper, *Future Work*:
//! "the compiler \[must\] find acceptably small DNNF structures that group state reasoning
//! and action selection components by agent in order to reduce cross agent
//! communication").
//!
//! **Agent-aligned partitioning.** Every clause belongs to an agent: a precondition or
//! effect clause to its operator's agent, a frame clause to its variable's owner, an
//! exclusion clause to the agent of its first operator, and a clause of a write tree
//! ([`crate::encode`]) to the agent of the first writer below its lowest node — so every
//! agent's writers and the nodes of its own subtree go together. The dtree is then built with those
//! groups ([`DtreeOptions::groups`]): while a node holds clauses of several agents, its
//! cut keeps each agent's clauses whole — the bisection runs on the hypergraph of agents —
//! and below the first node with a single agent, the clauses split freely. So the top of
//! the dtree is a tree over agents, and each agent's clauses form one subtree.
//!
//! **The agent tree.** A dtree node above the agents' subtrees is held by the *head* of its
//! larger child (the head of an agent's own subtree is that agent). An agent's part is
//! its own subtree plus the nodes it heads: a chain from its top node down to its subtree.
//! Where that chain's other child is headed by another agent, that agent is a child in
//! the agent tree, and the edge between them carries the child's top *context*: the
//! separator variables already fixed above it.
//!
//! **Parts and entry points.** Compiling, the conditioner keeps one DNNF per part. When a
//! parent reaches a child's top node under context values α, the child's DNNF for α
//! becomes one of the child's *entries*, and the parent's DNNF holds a literal
//! `entry(child) = k` in its place. Evaluation is then DPOP's two sweeps (Petcu and
//! Faltings 2005): each part computes the cost of all its entries from its own leaves and
//! its children's tables and sends the table up; the root picks its cheapest model and
//! sends each child the entry it chose; each child drills down from that entry. Costs are
//! exactly those of evaluating the whole DNNF, since every entry literal costs exactly
//! what the node it replaces would have.

use crate::compile::{stream_on_every_core, CompileOptions, Conditioner};
use crate::dnnf::{Dnnf, DnnfBuilder, NodeId};
use crate::domain::{AgentId, Domain, OpId, Semantics};
use crate::dtree::{Dtree, DtreeKind, DtreeOptions};
use crate::encode::{encode, CnfVar, Encoding, VarKind, TRUE};
use crate::error::{Error, Result};
use crate::planfile::frame::{self, Checksum, Format};
use crate::query::{CostModel, Query, INFINITE};
use crate::universal::UniversalPlan;
use rand::rngs::StdRng;
use rand::SeedableRng;
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::sync::Mutex;

mod evaluator;
pub use evaluator::PartEvaluator;

/// A part is identified by its agent.
pub type PartId = usize;

/// One agent's piece of a distributed universal(n) plan.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Part {
    pub agent: AgentId,
    pub name: String,
    pub parent: Option<PartId>,
    pub children: Vec<PartId>,
    /// The length of each child's table, in the order of `children`: its number of
    /// entries. A table of another length is malformed; the parent knows it from the
    /// compile rather than learning it from the first table, which could be forged.
    pub child_entries: Vec<u16>,
    /// The distribution's fingerprint; every message carries it.
    pub fingerprint: String,
    pub domain: Domain,
    pub encoding: Encoding,
    /// The part's DNNF; entry literals name child parts by variable
    /// `encoding.num_vars() + child`.
    pub dnnf: Dnnf,
    /// The DNNF node of every entry: one per distinct DNNF among the separator instances
    /// (and per value of the agent's own level-0 actions among them).
    pub entries: Vec<NodeId>,
    /// The variables of the tree edge to the parent: the top node's context.
    pub separator: Vec<CnfVar>,
    /// The separator values of one instance of each entry, the first the parent reached:
    /// what the part must know of its parent's choice ([`PartEvaluator::decide`]).
    pub entry_instances: Vec<Vec<u16>>,
    /// The entry that prices each instance the parent reached, in the order it reached
    /// them: the rows of DPOP's table for this edge. Instances whose DNNFs merged share
    /// one, so the table sent holds one cost per entry, not per instance.
    pub instance_entry: Vec<u16>,
}

/// What [`PartEvaluator::decide`] returns.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct PartDecision {
    /// Every action the part's share of the model takes, at every level, sorted.
    pub actions: Vec<(u32, OpId)>,
    /// The level-0 operators of this part's agent that the joint model takes — the
    /// actions to execute now. Some are fixed by the separator values received.
    pub own_level0: Vec<OpId>,
    /// The entry chosen for each child; `None` leaves the child idle.
    pub children: Vec<(PartId, Option<u32>)>,
    /// The combined cost of the chosen entry ([`INFINITE`] when idle or unreachable).
    pub cost: u64,
}

const MAGIC: &str = "uplan agent part";
/// 3: one instance per entry (`entry_instances`), not every instance. 4: write trees
/// ([`crate::encode`]), and the encoding is checked against the part's domain. 5: the
/// acting tree ([`crate::encode::acting`]). 6: a checksum of the whole file
/// ([`crate::planfile::frame`]). 7: the length of each child's table (`child_entries`).
/// Only this version is read: parts are compiled anew for every run, so an older one is
/// refused with a request to compile it again.
const VERSION: u32 = 7;

const FORMAT: Format = Format {
    magic: MAGIC,
    what: "part",
    newest: VERSION,
    checked_since: VERSION,
};

/// What a part file holds, as read (the frame checked the rest).
#[derive(Deserialize)]
struct PartFile {
    part: Part,
}

/// What a part file holds, as written: the magic tag first, the checksum last.
#[derive(Serialize)]
struct PartFileOut<'a> {
    magic: &'a str,
    version: u32,
    part: &'a Part,
    checksum: Checksum,
}

impl Part {
    /// Size of the table this part sends to its parent.
    pub fn entries(&self) -> usize {
        self.entries.len()
    }

    /// Rows of DPOP's table for the edge to the parent: the separator instances reached.
    pub fn instances(&self) -> usize {
        self.instance_entry.len()
    }

    /// DPOP's table for the edge to the parent, from the one this part sends: the cost of
    /// every instance.
    pub fn instance_costs(&self, table: &[u64]) -> Vec<u64> {
        self.instance_entry
            .iter()
            .map(|&k| table.get(k as usize).copied().unwrap_or(INFINITE))
            .collect()
    }

    pub fn cost_model(&self) -> Result<CostModel> {
        CostModel::new(&self.domain, self.encoding.levels)
    }

    pub fn to_bytes(&self) -> Vec<u8> {
        frame::seal(&PartFileOut {
            magic: MAGIC,
            version: VERSION,
            part: self,
            checksum: Checksum,
        })
    }

    pub fn write(&self, path: &Path) -> Result<()> {
        crate::planfile::write_atomically(path, &self.to_bytes())
    }

    pub fn read(path: &Path) -> Result<Part> {
        let shown = path.display().to_string();
        let bytes = std::fs::read(path).map_err(|e| Error::io(&shown, e))?;
        Part::from_bytes(&bytes).map_err(|message| Error::PlanFile {
            path: shown,
            message,
        })
    }

    /// Decode and check a part file; the error says what is wrong.
    pub fn from_bytes(bytes: &[u8]) -> std::result::Result<Part, String> {
        let opened = frame::open(bytes, &FORMAT)?;
        if opened.version != VERSION {
            return Err(format!(
                "written by an older uplan (part file version {}; this build reads only \
                 {VERSION}): compile the parts again",
                opened.version
            ));
        }
        let file: PartFile = opened.decoded().map_err(|e| format!("corrupt part: {e}"))?;
        let p = file.part;
        // What the DNNF's literals mean comes from the encoding: it must be the one of
        // the part's own domain, or nothing in it can be trusted.
        crate::planfile::check_domain(&p.domain, p.encoding.levels)
            .map_err(|e| format!("corrupt part: {e}"))?;
        if p.encoding != encode(&p.domain, p.encoding.levels, p.encoding.semantics) {
            return Err("corrupt part: the encoding is not that of the part's domain".into());
        }
        if p.child_entries.len() != p.children.len()
            || p.child_entries.contains(&0)
            || p.children
                .iter()
                .any(|&c| c >= p.domain.agents.len() || c == p.agent)
        {
            return Err("corrupt part: bad children".into());
        }
        // An entry literal names a child and one of its entries: of any other agent, or
        // beyond the child's table, it names nothing.
        let mut sizes = p.encoding.domain_sizes.clone();
        sizes.extend((0..p.domain.agents.len()).map(|a| {
            p.children
                .iter()
                .position(|&c| c == a)
                .map_or(0, |i| p.child_entries[i])
        }));
        p.dnnf
            .validate(&sizes)
            .map_err(|e| format!("corrupt part: {e}"))?;
        let n = p.dnnf.nodes.len() as u32;
        if p.entries.is_empty()
            || p.entries.iter().any(|&e| e >= n)
            || p.entry_instances.len() != p.entries.len()
            || p.entry_instances
                .iter()
                .any(|v| v.len() != p.separator.len())
            || p.instance_entry
                .iter()
                .any(|&k| k as usize >= p.entries.len())
            || !every_entry_priced(&p.instance_entry, p.entries.len())
        {
            return Err("corrupt part: bad entries".into());
        }
        Ok(p)
    }
}

/// Does some instance use each of the `entries` entries?
fn every_entry_priced(instance_entry: &[u16], entries: usize) -> bool {
    let mut priced = vec![false; entries];
    for &k in instance_entry {
        priced[k as usize] = true;
    }
    priced.into_iter().all(|p| p)
}

/// A universal(n) plan cut into parts, one per agent.
#[derive(Clone, Debug)]
pub struct Distribution {
    pub parts: Vec<Part>,
    pub root: PartId,
    /// The whole plan, compiled from the same agent-aligned dtree: the centralized
    /// evaluation that a fault-free distributed tick must match.
    pub plan: UniversalPlan,
    pub dtree: Dtree,
}

/// The agent of every clause (see the module docs).
pub fn clause_groups(domain: &Domain, enc: &Encoding) -> Vec<u32> {
    let owner_of_var = |v: usize| -> AgentId {
        domain.variables[v]
            .agent
            .or_else(|| {
                domain
                    .operators
                    .iter()
                    .find(|o| o.mentions(v))
                    .and_then(|o| o.agent)
            })
            .unwrap_or(0)
    };
    enc.clauses
        .iter()
        .map(|clause| {
            let mut prec_effect_op = None;
            let mut first_op = None;
            let mut state_var = None;
            let mut tree_op = None;
            for l in clause {
                match enc.kind(l.var) {
                    VarKind::Write { node, .. } => {
                        tree_op = tree_op.or(Some(enc.write_nodes[node as usize].first))
                    }
                    VarKind::Acting { node, .. } => {
                        tree_op = tree_op.or(Some(enc.acting_nodes[node as usize].first))
                    }
                    VarKind::Action { op, .. } => {
                        first_op = first_op.or(Some(op));
                        if l.value != TRUE {
                            prec_effect_op = prec_effect_op.or(Some(op));
                        }
                    }
                    VarKind::State { var, .. } => state_var = state_var.or(Some(var)),
                }
            }
            let agent = match (prec_effect_op, state_var, first_op) {
                // o_i=f ∨ V=c: a precondition or effect of o (or an exclusion).
                (Some(o), _, _) => domain.operators[o].agent.unwrap_or(0),
                // A frame clause: some writer acts, or V persists.
                (None, Some(v), _) => owner_of_var(v),
                (None, None, Some(o)) => domain.operators[o].agent.unwrap_or(0),
                // Between tree nodes (write or acting): the agent of the first operator
                // below the first node, which is also its parent's (the nodes come
                // children first).
                (None, None, None) => tree_op.map_or(0, |o| domain.operators[o].agent.unwrap_or(0)),
            };
            agent as u32
        })
        .collect()
}

impl Distribution {
    /// Compile `domain` for `levels` levels into one part per agent.
    pub fn compile(
        domain: Domain,
        levels: u32,
        semantics: Semantics,
        opts: &CompileOptions,
    ) -> Result<Distribution> {
        if domain.agents.is_empty() {
            return Err(Error::Invalid(
                "a distributed run needs a domain with :agent declarations".into(),
            ));
        }
        if levels == 0 {
            return Err(Error::Invalid("-n must be at least 1".into()));
        }
        CostModel::new(&domain, levels)?;
        let enc = encode(&domain, levels, semantics);
        let groups = clause_groups(&domain, &enc);
        let dtree_opts = DtreeOptions {
            groups: Some(groups.clone()),
            ..opts.dtree.clone()
        };
        // Keep the smallest of several agent-aligned dtrees, as the monolithic compiler
        // does: built in sequence (one random stream), compiled on every core, the
        // earliest of equal sizes kept. Only the best so far is held, not every try's
        // parts, so that memory does not grow with the tries.
        let mut rng = StdRng::seed_from_u64(opts.seed);
        // The smallest so far, by (size, try), and the earliest try that failed.
        type Kept = ((usize, usize), Dtree, Vec<Part>);
        let best: Mutex<Option<Kept>> = Mutex::new(None);
        let failed: Mutex<Option<(usize, Error)>> = Mutex::new(None);
        stream_on_every_core(
            opts.tries.max(1),
            |_| Dtree::build(&enc, &dtree_opts, &mut rng),
            |_, tree| {
                let parts =
                    compile_parts(&domain, &enc, &tree, &groups, opts.keep_zero_leaves, true);
                (tree, parts)
            },
            |i, (tree, parts)| match parts {
                // The earliest try's error, as when the tries were looked at in order.
                Err(e) => {
                    let mut failed = failed.lock().expect("no compile thread panics");
                    if failed.as_ref().is_none_or(|(j, _)| i < *j) {
                        *failed = Some((i, e));
                    }
                }
                Ok(parts) => {
                    let size: usize = parts
                        .iter()
                        .map(|p| p.dnnf.node_count() + p.dnnf.edge_count())
                        .sum();
                    let mut best = best.lock().expect("no compile thread panics");
                    if best.as_ref().is_none_or(|(k, ..)| (size, i) < *k) {
                        *best = Some(((size, i), tree, parts));
                    }
                }
            },
        );
        if let Some((_, e)) = failed.into_inner().expect("no compile thread panics") {
            return Err(e);
        }
        let best = best.into_inner().expect("no compile thread panics");
        let (_, dtree, mut parts) = best.expect("at least one try");
        // The centralized plan is compiled on its own from the kept dtree, not stitched
        // from the parts, so that a distributed tick is checked against an independent
        // compilation; only once, for the dtree kept.
        let whole = crate::compile::compile_dtree(&enc, &dtree, opts.keep_zero_leaves).0;
        let mut plan = UniversalPlan {
            domain,
            encoding: enc,
            dnnf: whole,
            keep_zero_leaves: opts.keep_zero_leaves,
            seed: opts.seed,
            stats: Default::default(),
        };
        plan.stats.nodes = plan.dnnf.node_count();
        plan.stats.edges = plan.dnnf.edge_count();
        plan.stats.clauses = plan.encoding.clauses.len();
        let fingerprint = plan.fingerprint();
        for p in &mut parts {
            p.fingerprint = fingerprint.clone();
        }
        let root = parts
            .iter()
            .position(|p| p.parent.is_none())
            .expect("a root part");
        Ok(Distribution {
            parts,
            root,
            plan,
            dtree,
        })
    }

    pub fn fingerprint(&self) -> String {
        self.parts[self.root].fingerprint.clone()
    }

    /// Depth of the agent tree (a single agent: 1).
    pub fn depth(&self) -> usize {
        fn d(parts: &[Part], p: PartId) -> usize {
            1 + parts[p]
                .children
                .iter()
                .map(|&c| d(parts, c))
                .max()
                .unwrap_or(0)
        }
        d(&self.parts, self.root)
    }

    /// Evaluate all parts in this process, as the agents would over the network with no
    /// faults: tables up in post-order, choices down. Returns each part's decision.
    pub fn evaluate(&self, q: &Query) -> Vec<PartDecision> {
        let mut evals: Vec<PartEvaluator> = self.parts.iter().map(PartEvaluator::new).collect();
        let tables = tables_up(&self.parts, self.root, &mut evals, q);
        let mut decisions = vec![PartDecision::default(); self.parts.len()];
        let root_entry = (tables[self.root][0] != INFINITE).then_some(0);
        let mut stack = vec![(self.root, root_entry)];
        while let Some((p, entry)) = stack.pop() {
            let d = evals[p].decide(entry);
            stack.extend(d.children.iter().copied());
            decisions[p] = d;
        }
        decisions
    }
}

/// What crossing agent boundaries costs for one dtree and one assignment of its nodes
/// to agents: the DPOP message volume of a tick.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct CrossAgentVolume {
    /// Dtree edges whose two ends belong to different agents.
    pub cut_edges: usize,
    /// Table entries sent over those edges per tick: for each, the number of distinct
    /// context instances its lower end is compiled under.
    pub table_entries: usize,
    /// Separator variables on those edges (the sum of the lower ends' context sizes).
    pub separator_vars: usize,
}

/// The volume of a dtree when each node goes to an agent: with `by_majority`, to the
/// agent owning most of its clauses (how an unaligned dtree would have to be shared out);
/// otherwise by the heads of [`Distribution`].
pub fn cross_agent_volume(
    enc: &Encoding,
    dtree: &Dtree,
    groups: &[u32],
    agents: usize,
    by_majority: bool,
) -> CrossAgentVolume {
    if dtree.is_empty() {
        return CrossAgentVolume::default();
    }
    let nodes = dtree.nodes.len();
    let mut counts: Vec<Vec<u32>> = vec![Vec::new(); nodes];
    let mut head = vec![0u32; nodes];
    let mut size = vec![0u32; nodes];
    let mut parent = vec![None; nodes];
    for n in 0..nodes {
        match dtree.nodes[n].kind {
            DtreeKind::Leaf { clause } => {
                let mut c = vec![0; agents.max(1)];
                c[groups[clause as usize] as usize] = 1;
                counts[n] = c;
                head[n] = groups[clause as usize];
                size[n] = 1;
            }
            DtreeKind::Internal { left, right } => {
                parent[left] = Some(n);
                parent[right] = Some(n);
                counts[n] = counts[left]
                    .iter()
                    .zip(&counts[right])
                    .map(|(a, b)| a + b)
                    .collect();
                size[n] = size[left] + size[right];
                head[n] = if size[left] >= size[right] {
                    head[left]
                } else {
                    head[right]
                };
            }
        }
    }
    let agent: Vec<u32> = (0..nodes)
        .map(|n| {
            if by_majority {
                // The most clauses; ties to the lower agent.
                let c = &counts[n];
                (0..c.len())
                    .max_by_key(|&a| (c[a], std::cmp::Reverse(a)))
                    .unwrap() as u32
            } else {
                head[n]
            }
        })
        .collect();
    let cut = |n: usize| parent[n].is_some_and(|up| agent[n] != agent[up]);
    let mut c = Conditioner::new(enc, dtree, false);
    c.uncached_contexts = Some((0..nodes).map(|n| cut(n).then(Default::default)).collect());
    c.node(dtree.root);
    let mut v = CrossAgentVolume::default();
    for n in 0..nodes {
        if cut(n) {
            v.cut_edges += 1;
            v.separator_vars += dtree.nodes[n].context.len();
            v.table_entries += c.contexts_reached(n);
        }
    }
    v
}

/// The cross-agent volume of the agent-aligned dtree that [`Distribution::compile`] kept.
pub fn aligned_volume(dist: &Distribution) -> CrossAgentVolume {
    volume_of(dist, &dist.dtree, false)
}

/// The cross-agent volume of `unaligned`, a dtree of `dist`'s encoding built without
/// agent groups (the monolithic compiler's), its nodes shared out by majority.
pub fn unaligned_volume(dist: &Distribution, unaligned: &Dtree) -> CrossAgentVolume {
    volume_of(dist, unaligned, true)
}

fn volume_of(dist: &Distribution, dtree: &Dtree, by_majority: bool) -> CrossAgentVolume {
    let enc = &dist.plan.encoding;
    let groups = clause_groups(&dist.plan.domain, enc);
    cross_agent_volume(enc, dtree, &groups, dist.parts.len(), by_majority)
}

/// Every part's table for query `q`, as the agents compute them when nothing fails:
/// children before parents, from `root` down. `evals[p]` evaluates `parts[p]`.
pub fn tables_up(
    parts: &[Part],
    root: PartId,
    evals: &mut [PartEvaluator],
    q: &Query,
) -> Vec<Vec<u64>> {
    let mut order = Vec::new();
    post_order(parts, root, &mut order);
    let mut tables: Vec<Vec<u64>> = vec![Vec::new(); parts.len()];
    for &p in &order {
        let kids: Vec<(PartId, &[u64])> = parts[p]
            .children
            .iter()
            .map(|&c| (c, tables[c].as_slice()))
            .collect();
        tables[p] = evals[p].table(&q.state, &q.goal, &kids);
    }
    tables
}

fn post_order(parts: &[Part], p: PartId, out: &mut Vec<PartId>) {
    for &c in &parts[p].children {
        post_order(parts, c, out);
    }
    out.push(p);
}

/// Assign dtree nodes to parts, compile, and cut the result into parts. Without
/// `merge_entries`, every separator instance gets an entry of its own, as in DPOP (the
/// tests' baseline).
fn compile_parts(
    domain: &Domain,
    enc: &Encoding,
    dtree: &Dtree,
    groups: &[u32],
    keep_zero_leaves: bool,
    merge_entries: bool,
) -> Result<Vec<Part>> {
    let agents = domain.agents.len();
    let nodes = dtree.nodes.len();
    // The head of every subtree: its agent for an agent's own subtree, above those the
    // head of the larger child.
    let mut head: Vec<u32> = vec![0; nodes];
    let mut size: Vec<u32> = vec![0; nodes];
    let mut parent: Vec<Option<usize>> = vec![None; nodes];
    // Children precede parents in the dtree's node order.
    for n in 0..nodes {
        let node = &dtree.nodes[n];
        match node.kind {
            DtreeKind::Leaf { clause } => {
                head[n] = groups[clause as usize];
                size[n] = 1;
            }
            DtreeKind::Internal { left, right } => {
                if dtree.is_empty() {
                    break;
                }
                parent[left] = Some(n);
                parent[right] = Some(n);
                size[n] = size[left] + size[right];
                head[n] = if size[left] >= size[right] {
                    head[left]
                } else {
                    head[right]
                };
            }
        }
    }
    let part_of: Vec<u32> = head.clone();
    let mut part_top: Vec<Option<u32>> = vec![None; nodes];
    let mut tops: Vec<Option<usize>> = vec![None; agents];
    let root_part = if dtree.is_empty() {
        0
    } else {
        head[dtree.root] as usize
    };
    if !dtree.is_empty() {
        for n in 0..nodes {
            let p = part_of[n];
            let is_top = match parent[n] {
                None => true,
                Some(up) => part_of[up] != p,
            };
            if is_top {
                if tops[p as usize].is_some() {
                    return Err(Error::Invalid(format!(
                        "agent '{}' would hold two separate parts of the plan",
                        domain.agents[p as usize]
                    )));
                }
                tops[p as usize] = Some(n);
                if parent[n].is_some() {
                    part_top[n] = Some(p);
                }
            }
        }
    }
    let mut c = Conditioner::with_parts(
        enc,
        dtree,
        keep_zero_leaves,
        part_of.clone(),
        part_top,
        agents,
    );
    // A part executes its own level-0 actions that the parent fixed: which instance the
    // parent chose must stay visible there (see `Entries`).
    c.own_level0_actions = (0..agents)
        .map(|a| {
            tops[a].map_or_else(Vec::new, |t| {
                own_level0_positions(domain, enc, &dtree.nodes[t].context, a)
            })
        })
        .collect();
    c.entry_per_instance = !merge_entries;
    let root_node = if dtree.is_empty() {
        DnnfBuilder::TRUE
    } else {
        c.node(dtree.root)
    };
    if c.overflow {
        return Err(Error::Invalid(
            "a part needs more than 65535 entry points; use fewer levels or agents".into(),
        ));
    }

    let mut parts = Vec::with_capacity(agents);
    let builders = std::mem::take(&mut c.builders);
    let entries = std::mem::take(&mut c.entries);
    for (a, (builder, e)) in builders.into_iter().zip(entries).enumerate() {
        let one = (vec![Vec::new()], vec![0]);
        let (roots, (entry_instances, instance_entry), separator, parent_part) = match tops[a] {
            Some(_) if a == root_part => (vec![root_node], one, Vec::new(), None),
            Some(t) => {
                let up = part_of[parent[t].expect("a non-root top has a parent")] as usize;
                (
                    e.roots,
                    (e.entry_instance, e.instance_entry),
                    dtree.nodes[t].context.clone(),
                    Some(up),
                )
            }
            // An agent without clauses holds an empty part under the root: always idle.
            None => (vec![DnnfBuilder::TRUE], one, Vec::new(), Some(root_part)),
        };
        // A part none of whose entries was ever reached still sends a one-entry table.
        let (roots, entry_instances, instance_entry) = if roots.is_empty() {
            (
                vec![DnnfBuilder::FALSE],
                vec![vec![0; separator.len()]],
                vec![0],
            )
        } else {
            (roots, entry_instances, instance_entry)
        };
        let (dnnf, entries) = builder.finish_many(&roots);
        parts.push(Part {
            agent: a,
            name: domain.agents[a].clone(),
            parent: if a == root_part { None } else { parent_part },
            children: Vec::new(),
            child_entries: Vec::new(),
            fingerprint: String::new(),
            domain: domain.clone(),
            encoding: enc.clone(),
            dnnf,
            entries,
            separator,
            entry_instances,
            instance_entry,
        });
    }
    for a in 0..agents {
        if let Some(p) = parts[a].parent {
            let entries = u16::try_from(parts[a].entries.len()).expect("at most 65535 entries");
            parts[p].children.push(a);
            parts[p].child_entries.push(entries);
        }
    }
    Ok(parts)
}

/// The positions in `context` of agent `a`'s own level-0 actions.
fn own_level0_positions(
    domain: &Domain,
    enc: &Encoding,
    context: &[CnfVar],
    a: usize,
) -> Vec<usize> {
    context
        .iter()
        .enumerate()
        .filter(|&(_, &x)| {
            matches!(enc.kind(x), VarKind::Action { op, level: 0 }
                if domain.operators[op].agent == Some(a))
        })
        .map(|(i, _)| i)
        .collect()
}

#[cfg(test)]
mod tests;
