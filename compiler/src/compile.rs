//! Step two of the paper: CNF to DNNF by conditioning on separators (*CNF to DNNF*).
//!
//! The compiler walks the dtree with a partial assignment α of the variables conditioned
//! on so far, and implements the paper's two equations:
//!
//! ```text
//! dnnf(N, α)    = ⋁_{β ∈ instances(N.Sep, α)} ( β ∧ ⋀_{c ∈ N.kids} dnnf(c, α ∧ β) )
//! dnnf(disj, α) = True                           if α ⇒ disj
//!               = ⋁ { β ∈ disj : α ⇏ ¬β }         if some literal survives α
//!               = False                          otherwise
//! ```
//!
//! with the two optimisations the paper takes from Darwiche (2002):
//!
//! * **caching** — `dnnf(N, α)` depends on α only through N's *context*, so results are
//!   cached per dtree node under the context's values, except at nodes where a cache
//!   could never hit (the `cache` module);
//! * **node merging** — every node goes through the [`DnnfBuilder`]'s unique table.
//!
//! Two refinements do not change the result. The instance enumeration assigns the
//! separator one variable at a time and runs unit propagation over the clauses below N
//! after each (`crate::propagate`); a prefix whose consequences falsify one of them is
//! abandoned, and values that propagation has already ruled out are never tried. Such
//! instances would have compiled to False and been dropped. Long clauses do not
//! propagate; each is checked once, at the separator position that assigns the last of
//! its variables (known before compiling: those below N whose variables all lie in N's
//! context and the separator's first k + 1, and that mention the k-th). And a False left
//! child skips the right one.
//!
//! **Leaf omission** (paper, end of *Evaluating DNNF*): literals that the evaluator always
//! prices at zero — an action that is *not* taken, and any state at an intermediate level
//! 1..n−1 — are compiled as True. Every node then computes the same cost for every query,
//! the drill-down picks the same actions, and the structure shrinks (by ~25 % in the
//! paper). `keep_zero_leaves` turns this off and yields a DNNF equivalent to the CNF.
//!
//! Which dtree gets compiled is the `tries` submodule's choice: several, free and
//! agent-aligned, raced on every core, the smallest DNNF kept.

use crate::dnnf::{Dnnf, DnnfBuilder, NodeId};
use crate::dtree::{Dtree, DtreeId, DtreeKind, DtreeOptions};
use crate::encode::{Encoding, Lit, VarKind, FALSE};
use crate::propagate::{Units, LONG_CLAUSE};
use cache::{ContextCache, ContextMap};
use rustc_hash::FxHashMap as HashMap;
use serde::{Deserialize, Serialize};

mod cache;
mod tries;

use tries::Race;
pub use tries::{compile, compile_with_agents, Selection};
pub(crate) use tries::{on_every_core, stream_on_every_core};

const UNASSIGNED: u16 = u16::MAX;

/// Everything that shapes a compilation.
#[derive(Clone, Debug)]
pub struct CompileOptions {
    pub keep_zero_leaves: bool,
    /// How many dtrees to build; the best is kept by `selection`.
    pub tries: usize,
    pub selection: Selection,
    pub seed: u64,
    pub dtree: DtreeOptions,
}

impl Default for CompileOptions {
    fn default() -> Self {
        CompileOptions {
            keep_zero_leaves: false,
            tries: 4,
            selection: Selection::Size,
            seed: 0,
            dtree: DtreeOptions::default(),
        }
    }
}

/// Counts from one compilation (SPEC §4).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct CompileStats {
    pub nodes: usize,
    pub edges: usize,
    pub clauses: usize,
    pub cnf_vars: usize,
    pub max_separator: usize,
    pub max_context: usize,
    pub log2_max_instances: u32,
    /// Context-cache entries made while compiling the kept dtree.
    pub cache_entries: usize,
    /// Nodes the builder made, reachable or not, for the kept dtree.
    pub nodes_made: usize,
    pub tries: usize,
    /// Which try was kept, from 0.
    pub chosen_try: usize,
    /// How many of the tries were agent-aligned dtrees (`tries` module). Absent in plan
    /// files written before these existed, like the two fields below.
    #[serde(default)]
    pub aligned_tries: usize,
    /// How many tries were abandoned as hopeless, having made too many nodes.
    #[serde(default)]
    pub abandoned_tries: usize,
    /// Was the kept dtree agent-aligned?
    #[serde(default)]
    pub chosen_aligned: bool,
    pub compile_ms: f64,
    /// Set when what no query selects was removed ([`crate::prune`]); `nodes` and
    /// `edges` then count what is left. Absent in plan files written before pruning
    /// existed.
    #[serde(default)]
    pub pruned: Option<crate::prune::Pruning>,
}

/// A compiled DNNF with the dtree it came from.
#[derive(Clone, Debug)]
pub struct Compiled {
    pub dnnf: Dnnf,
    pub dtree: Dtree,
    pub stats: CompileStats,
}

/// Should literal `l` be compiled as True under leaf omission?
pub fn omitted(enc: &Encoding, l: Lit) -> bool {
    match enc.kind(l.var) {
        VarKind::Action { .. } => l.value == FALSE,
        VarKind::State { level, .. } => level > 0 && level < enc.levels,
        // A write-tree node is priced at zero either way (`crate::encode`, *Write trees*).
        // So is an acting-tree node (`crate::encode::acting`).
        VarKind::Write { .. } | VarKind::Acting { .. } => true,
    }
}

/// Compile one dtree. Returns the DNNF, the number of cache entries and of nodes made.
pub fn compile_dtree(
    enc: &Encoding,
    dtree: &Dtree,
    keep_zero_leaves: bool,
) -> (Dnnf, usize, usize) {
    Conditioner::new(enc, dtree, keep_zero_leaves).compile_whole()
}

/// The entry points of one part: the distinct compiled results of its top dtree node.
///
/// DPOP would send one table row per *instance* of the separator, the context values
/// under which the parent reached the part's top node. Many instances compile to the same
/// DNNF node — node merging finds that the part's clauses do not tell them apart — and
/// such instances cost the same for every query, so they share one entry: the table
/// holds one cost per entry, the parent's DNNF one literal, and the parent's nodes above
/// merge as they do in the whole DNNF. Instances are kept apart only where the part must
/// know which one the parent chose: the values of its own level-0 actions, which the
/// parent fixes and the part executes ([`Conditioner::own_level0_actions`]).
pub(crate) struct Entries {
    /// The entry of every instance reached, by its context values.
    entry_at: ContextMap<u16>,
    /// Entry of each (DNNF node, own level-0 action values).
    entry_of: HashMap<(NodeId, Box<[u16]>), u16>,
    /// The part's DNNF node of each entry, in its own builder.
    pub(crate) roots: Vec<NodeId>,
    /// The context values of each entry's first instance. The part needs no more of the
    /// instance its parent chose than this: all instances of an entry agree on the
    /// values that matter to it, its own level-0 actions.
    pub(crate) entry_instance: Vec<Vec<u16>>,
    /// The entry of each instance, in the order the parent reached them: DPOP's rows.
    /// Their values are not kept; at rovers star K = 32, n = 3 they were 2.5 GB of the
    /// compile's 3.4 (every try's parts, 495 251 instances of up to 190 variables).
    pub(crate) instance_entry: Vec<u16>,
}

impl Entries {
    /// The entries of a part whose top node has `context`.
    fn new(domain_sizes: &[u16], context: &[u32]) -> Entries {
        Entries {
            entry_at: ContextMap::new(domain_sizes, context),
            entry_of: HashMap::default(),
            roots: Vec::new(),
            entry_instance: Vec::new(),
            instance_entry: Vec::new(),
        }
    }
}

/// The distinct context values that one node was compiled under.
pub(crate) type ContextsSeen = rustc_hash::FxHashSet<Box<[u16]>>;

/// The recursive conditioning state of one compilation.
///
/// A compilation may be cut into *parts* (for the distributed action selector): every
/// dtree node belongs to one part, each part has its own [`DnnfBuilder`], and where a
/// part's subtree hangs below another part, the parent sees the child's result for the
/// current context as a literal `entry(child) = k` — the k-th entry point of the child.
/// Its cost, at evaluation time, is the k-th entry of the child's table.
pub(crate) struct Conditioner<'a> {
    enc: &'a Encoding,
    dtree: &'a Dtree,
    keep_zero_leaves: bool,
    /// α: the value of every variable conditioned on so far, or [`UNASSIGNED`].
    alpha: Vec<u16>,
    /// For every internal dtree node N and every position k of its separator, the long
    /// clauses below N that assigning the k-th separator variable can falsify (see the
    /// module docs); empty for leaves.
    checks: Vec<Vec<Box<[u32]>>>,
    pub(crate) builders: Vec<DnnfBuilder>,
    pub(crate) cache: Vec<ContextCache>,
    /// When set, for the nodes marked `Some`: the distinct context values that each was
    /// compiled under, if it has no cache (leaves, and [`ContextCache::Never`]). This only
    /// serves to measure what a cut there would exchange ([`Conditioner::contexts_reached`]).
    pub(crate) uncached_contexts: Option<Vec<Option<ContextsSeen>>>,
    /// The part of every dtree node (empty: everything in part 0).
    part_of: Vec<u32>,
    /// For the top node of every part but the root's, that part.
    part_top: Vec<Option<u32>>,
    pub(crate) entries: Vec<Entries>,
    /// For each part, the positions in its top node's context that hold the part's own
    /// level-0 actions: instances that differ there get different entries ([`Entries`]),
    /// and one that sets one of them true gets an entry even where the part's DNNF is
    /// `true`, or the part would never hear that its parent chose it to act. Empty:
    /// instances are told apart by their DNNF alone.
    pub(crate) own_level0_actions: Vec<Vec<usize>>,
    /// Every instance its own entry, as in DPOP, rather than one entry per distinct DNNF
    /// and own actions (for measuring what merging saves).
    pub(crate) entry_per_instance: bool,
    /// Set when a part needs more entries than a literal value can name.
    pub(crate) overflow: bool,
    /// Scratch for wide cache keys, so a lookup allocates only on a miss.
    key: Vec<u64>,
    /// Scratch for a leaf's surviving literals.
    leaf_kids: Vec<NodeId>,
    /// Live domains, narrowed by unit propagation ([`crate::propagate`]).
    units: Units<'a>,
    /// The race this compilation runs in against other tries, if any (`tries` module),
    /// and the nodes it may make while no try has finished.
    race: Option<(&'a Race, usize)>,
    /// Set once the race has left this compilation behind, or it passed its cap: from then
    /// on every node compiles to False at once, and the result means nothing.
    pub(crate) abandoned: bool,
    /// Abandoned at its cap, with no try finished: not left behind, only not yet done.
    pub(crate) capped: bool,
    /// How often each internal node was asked for (cache hits included).
    #[cfg(test)]
    calls: Vec<usize>,
}

impl<'a> Conditioner<'a> {
    pub(crate) fn new(enc: &'a Encoding, dtree: &'a Dtree, keep_zero_leaves: bool) -> Self {
        Self::with_parts(enc, dtree, keep_zero_leaves, Vec::new(), Vec::new(), 1)
    }

    /// A conditioner that compiles `parts` parts: `part_of[n]` for every dtree node and
    /// `part_top[n]` for the top node of each non-root part.
    pub(crate) fn with_parts(
        enc: &'a Encoding,
        dtree: &'a Dtree,
        keep_zero_leaves: bool,
        part_of: Vec<u32>,
        part_top: Vec<Option<u32>>,
        parts: usize,
    ) -> Self {
        let checks = falsifiable_clauses(enc, dtree);
        let mut top_of_part = vec![None; parts];
        for (n, p) in part_top.iter().enumerate() {
            if let Some(p) = p {
                top_of_part[*p as usize] = Some(n);
            }
        }
        let entries = top_of_part
            .iter()
            .map(|top| {
                let context = top.map_or(&[][..], |t| &dtree.nodes[t].context[..]);
                Entries::new(&enc.domain_sizes, context)
            })
            .collect();
        Conditioner {
            enc,
            dtree,
            keep_zero_leaves,
            alpha: vec![UNASSIGNED; enc.num_vars()],
            checks,
            builders: (0..parts).map(|_| DnnfBuilder::new()).collect(),
            cache: ContextCache::for_every_node(&enc.domain_sizes, dtree),
            uncached_contexts: None,
            part_of,
            part_top,
            entries,
            own_level0_actions: Vec::new(),
            entry_per_instance: false,
            overflow: false,
            key: Vec::new(),
            leaf_kids: Vec::new(),
            units: Units::new(enc, dtree),
            race: None,
            abandoned: false,
            capped: false,
            #[cfg(test)]
            calls: vec![0; dtree.nodes.len()],
        }
    }

    /// `dnnf(root, ∅)` in the one builder of an undivided compilation: the DNNF, the
    /// cache entries made and the nodes made. The caches stay, for a caller to inspect.
    pub(crate) fn compile_whole(&mut self) -> (Dnnf, usize, usize) {
        let root = if self.dtree.is_empty() {
            DnnfBuilder::TRUE
        } else {
            self.node(self.dtree.root)
        };
        let entries = self.cache.iter().map(|m| m.len()).sum();
        let builder = self.builders.pop().expect("one builder");
        let made = builder.made();
        (builder.finish(root), entries, made)
    }

    /// The same conditioner, run in `race`: abandoned once it has made more nodes than the
    /// race allows, or, while no try has finished, more than `cap`.
    pub(crate) fn racing(mut self, race: &'a Race, cap: usize) -> Self {
        self.race = Some((race, cap));
        self
    }

    /// Has this compilation made more nodes than its race allows? If so it is abandoned:
    /// the nodes made only grow. Left behind by a finished try, for good, as that limit
    /// only falls; at its cap ([`Self::capped`]), until it is run again with a larger one.
    fn fell_behind(&mut self) -> bool {
        if let Some((race, cap)) = self.race {
            let made: usize = self.builders.iter().map(DnnfBuilder::made).sum();
            let (limit, capped) = race.limit_for(cap);
            if made > limit {
                self.abandoned = true;
                self.capped = capped;
            }
        }
        self.abandoned
    }

    /// The same conditioner with a cache at every internal node.
    #[cfg(test)]
    fn caching_every_node(mut self) -> Self {
        for (cache, node) in self.cache.iter_mut().zip(&self.dtree.nodes) {
            if matches!(cache, ContextCache::Never) {
                *cache =
                    ContextCache::Cached(ContextMap::new(&self.enc.domain_sizes, &node.context));
            }
        }
        self
    }

    /// The same conditioner with every cache and instance map keyed by a boxed slice of
    /// words, as those of contexts wider than 64 bits are.
    #[cfg(test)]
    fn with_wide_keys(mut self) -> Self {
        for cache in &mut self.cache {
            if let ContextCache::Cached(map) = std::mem::replace(cache, ContextCache::Never) {
                *cache = ContextCache::Cached(map.into_many());
            }
        }
        for e in &mut self.entries {
            let map = std::mem::replace(&mut e.entry_at, ContextMap::new(&[], &[]));
            e.entry_at = map.into_many();
        }
        self
    }

    /// The same conditioner without unit propagation: the paper's plain enumeration.
    #[cfg(test)]
    fn without_propagation(mut self) -> Self {
        self.units.disable();
        self
    }

    fn part(&self, n: DtreeId) -> usize {
        self.part_of.get(n).map_or(0, |&p| p as usize)
    }

    fn lit(&mut self, part: usize, l: Lit) -> NodeId {
        if !self.keep_zero_leaves && omitted(self.enc, l) {
            DnnfBuilder::TRUE
        } else {
            self.builders[part].lit(l)
        }
    }

    /// `dnnf(N, α)`, in the builder of N's part.
    pub(crate) fn node(&mut self, n: DtreeId) -> NodeId {
        let node = &self.dtree.nodes[n];
        match node.kind {
            DtreeKind::Leaf { clause } => {
                self.note_context(n);
                self.leaf(clause, self.part(n))
            }
            DtreeKind::Internal { left, right } => {
                #[cfg(test)]
                {
                    self.calls[n] += 1;
                }
                if self.abandoned {
                    return DnnfBuilder::FALSE;
                }
                let key = match &self.cache[n] {
                    ContextCache::Cached(map) => {
                        match map.find(&node.context, &self.alpha, &mut self.key) {
                            Ok(hit) => return hit,
                            Err(key) => Some(key),
                        }
                    }
                    ContextCache::Never => {
                        self.note_context(n);
                        None
                    }
                };
                // A miss is where the work is, and so where a try falls behind.
                if self.fell_behind() {
                    return DnnfBuilder::FALSE;
                }
                let mut lits = Vec::with_capacity(node.separator.len() + 2);
                let mut disjuncts = Vec::new();
                self.instances(n, 0, left, right, &mut lits, &mut disjuncts);
                let part = self.part(n);
                let result = self.builders[part].or(&disjuncts);
                if let (ContextCache::Cached(map), Some(key)) = (&mut self.cache[n], key) {
                    map.insert(key, result);
                }
                result
            }
        }
    }

    /// Record α's values on `n`'s context, when measuring ([`Self::uncached_contexts`]).
    fn note_context(&mut self, n: DtreeId) {
        if let Some(Some(seen)) = self.uncached_contexts.as_mut().map(|s| &mut s[n]) {
            let context = &self.dtree.nodes[n].context;
            seen.insert(context.iter().map(|&x| self.alpha[x as usize]).collect());
        }
    }

    /// How many distinct values of its context node `n` was compiled under: its cache's
    /// size, or for a node without one, what [`Self::uncached_contexts`] recorded (0 when
    /// not measuring it).
    pub(crate) fn contexts_reached(&self, n: DtreeId) -> usize {
        match (&self.dtree.nodes[n].kind, &self.cache[n]) {
            (DtreeKind::Internal { .. }, ContextCache::Cached(map)) => map.len(),
            _ => self
                .uncached_contexts
                .as_ref()
                .and_then(|seen| seen[n].as_ref())
                .map_or(0, |seen| seen.len()),
        }
    }

    /// `dnnf(c, α)` for a child `c` of a node in part `parent_part`: the node itself, or,
    /// when `c` is the top of another part, the entry literal that stands for it.
    fn child(&mut self, c: DtreeId, parent_part: usize) -> NodeId {
        let r = self.node(c);
        let Some(p) = self.part_top.get(c).copied().flatten() else {
            return r;
        };
        let context = &self.dtree.nodes[c].context;
        // A part that is `false` here is never chosen, and one that is `true` has nothing
        // to decide — unless the instance makes it act: its own level-0 action, fixed
        // true by the parent, is still its to execute, and only an entry tells it so.
        let acts = || {
            self.own_level0_actions.get(p as usize).is_some_and(|at| {
                at.iter()
                    .any(|&i| self.alpha[context[i] as usize] == crate::encode::TRUE)
            })
        };
        if r == DnnfBuilder::FALSE || (r == DnnfBuilder::TRUE && !acts()) {
            return r;
        }
        let e = &mut self.entries[p as usize];
        let k = match e.entry_at.find(context, &self.alpha, &mut self.key) {
            Ok(k) => k,
            Err(key) => {
                let value = |&x: &crate::encode::CnfVar| self.alpha[x as usize];
                let own: Box<[u16]> = if self.entry_per_instance {
                    context.iter().map(value).collect()
                } else {
                    let at = self
                        .own_level0_actions
                        .get(p as usize)
                        .map_or(&[][..], |v| v);
                    at.iter().map(|&i| value(&context[i])).collect()
                };
                let k = match e.entry_of.get(&(r, own.clone())) {
                    Some(&k) => k,
                    None if e.roots.len() >= u16::MAX as usize => {
                        self.overflow = true;
                        return DnnfBuilder::FALSE;
                    }
                    None => {
                        let k = e.roots.len() as u16;
                        e.roots.push(r);
                        e.entry_instance
                            .push(context.iter().map(|&x| self.alpha[x as usize]).collect());
                        e.entry_of.insert((r, own), k);
                        k
                    }
                };
                e.entry_at.insert(key, k);
                e.instance_entry.push(k);
                k
            }
        };
        let var = self.enc.num_vars() as u32 + p;
        self.builders[parent_part].lit(Lit { var, value: k })
    }

    /// Enumerate the separator instances of node `n` from its `k`-th variable on.
    fn instances(
        &mut self,
        n: DtreeId,
        k: usize,
        left: DtreeId,
        right: DtreeId,
        lits: &mut Vec<NodeId>,
        disjuncts: &mut Vec<NodeId>,
    ) {
        let sep = &self.dtree.nodes[n].separator;
        let part = self.part(n);
        if k == sep.len() {
            let l = self.child(left, part);
            if l == DnnfBuilder::FALSE {
                return;
            }
            let r = self.child(right, part);
            if r == DnnfBuilder::FALSE {
                return;
            }
            let mark = lits.len();
            lits.push(l);
            lits.push(r);
            disjuncts.push(self.builders[part].and(lits));
            lits.truncate(mark);
            return;
        }
        let x = sep[k];
        for value in 0..self.enc.domain_sizes[x as usize] {
            if self.abandoned {
                break;
            }
            // A value that propagation has ruled out, or whose consequences falsify a
            // clause below N, cannot extend to a model there (module docs).
            if !self.units.allows(x, value) {
                continue;
            }
            self.alpha[x as usize] = value;
            if self.falsifies(n, k) {
                continue;
            }
            let mark = self.units.mark();
            if self.units.assign(x, value, &self.dtree.nodes[n].leaves) {
                let l = self.lit(part, Lit { var: x, value });
                lits.push(l);
                self.instances(n, k + 1, left, right, lits, disjuncts);
                lits.pop();
            }
            self.units.undo(mark);
        }
        self.alpha[x as usize] = UNASSIGNED;
    }

    /// Does α falsify a clause below `n` now that its `k`-th separator variable is set?
    fn falsifies(&self, n: DtreeId, k: usize) -> bool {
        self.checks[n][k].iter().any(|&c| {
            self.enc.clauses[c as usize]
                .iter()
                .all(|l| self.alpha[l.var as usize] != l.value)
        })
    }

    /// `dnnf(disj, α)`.
    fn leaf(&mut self, clause: u32, part: usize) -> NodeId {
        let enc = self.enc;
        let lits = &enc.clauses[clause as usize];
        if lits.iter().any(|l| self.alpha[l.var as usize] == l.value) {
            return DnnfBuilder::TRUE;
        }
        // Leaves are not cached and are reached once per instance of their parent's
        // context: no allocation here.
        let mut kids = std::mem::take(&mut self.leaf_kids);
        kids.clear();
        for &l in lits {
            if self.alpha[l.var as usize] == UNASSIGNED {
                kids.push(self.lit(part, l));
            }
        }
        let r = self.builders[part].or(&kids);
        self.leaf_kids = kids;
        r
    }
}

/// For every internal node N and separator position k: the long clauses (more than
/// [`LONG_CLAUSE`] literals, which do not propagate) below N whose variables all lie in
/// N's context and N's separator up to k, the k-th among them. α assigns no other
/// variable below N, so these, and only these, are fully assigned once the k-th separator
/// variable is; each clause below N falls to at most one k.
fn falsifiable_clauses(enc: &Encoding, dtree: &Dtree) -> Vec<Vec<Box<[u32]>>> {
    const FREE: u32 = u32::MAX;
    // rank[x]: 0 for N's context, k + 1 for its k-th separator variable, FREE otherwise.
    let mut rank = vec![FREE; enc.num_vars()];
    dtree
        .nodes
        .iter()
        .map(|node| {
            if matches!(node.kind, DtreeKind::Leaf { .. }) {
                return Vec::new();
            }
            for &x in &node.context {
                rank[x as usize] = 0;
            }
            for (k, &x) in node.separator.iter().enumerate() {
                rank[x as usize] = k as u32 + 1;
            }
            let mut at: Vec<Vec<u32>> = vec![Vec::new(); node.separator.len()];
            for &c in &dtree.leaf_order[node.leaves.start as usize..node.leaves.end as usize] {
                if enc.clauses[c as usize].len() <= LONG_CLAUSE {
                    continue;
                }
                let latest = enc.clauses[c as usize]
                    .iter()
                    .map(|l| rank[l.var as usize])
                    .max();
                if let Some(r) = latest.filter(|&r| r != FREE && r > 0) {
                    at[r as usize - 1].push(c);
                }
            }
            for &x in node.context.iter().chain(&node.separator) {
                rank[x as usize] = FREE;
            }
            at.into_iter().map(Vec::into_boxed_slice).collect()
        })
        .collect()
}

#[cfg(test)]
mod tests;
