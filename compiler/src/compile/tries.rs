//! Several dtrees, one DNNF: which candidates the compiler tries, and which it keeps.
//!
//! The paper partitions the clauses once. The compiled size depends on that partition far
//! more than any width bound predicts (docs/design.md, *Choosing among dtrees*), so the
//! compiler builds `tries` dtrees, compiles them on every core, and keeps the smallest DNNF
//! (nodes + edges, the earliest on ties). Two refinements decide what is tried and how
//! long each try may run.
//!
//! **Agent-aligned candidates.** When the domain declares agents, every other dtree
//! (tries 1, 3, ...) keeps each agent's clauses together until the agents are apart, as
//! the distributed compile does ([`crate::distribute::clause_groups`]). Neither kind wins
//! everywhere. Under sequential semantics every pair of actions at a level is exclusive,
//! a clique of clauses across all agents that a free bisection cuts badly: rovers, four
//! independent agents, n = 3, compiles to 3.2 M nodes in 44 s on a free dtree and to
//! 1 766 nodes in 0.13 s on an aligned one. Rovers star, K = 8, n = 3 (forall) halves on
//! an aligned dtree, while rovers chain, K = 8, n = 3 is six times larger on it.
//!
//! **A race.** Candidates can differ by orders of magnitude, and the slowest would set the
//! compile time. So a try is *abandoned* once it has made more than [`Race::FACTOR`] times
//! the nodes of the cheapest try finished so far, and afterwards only the tries that made
//! at most `FACTOR` times the nodes of the cheapest are compared. The kept DNNF does not
//! depend on timing or on the number of cores. Let m be the fewest nodes any try makes.
//! Every finished try made at least m, so no try that makes at most `FACTOR · m` nodes is
//! ever abandoned: the cheapest always finishes. An abandoned try had made more than
//! `FACTOR · m`, and so would have been left out of the comparison anyway. The tries
//! compared are therefore exactly those that make at most `FACTOR · m` nodes, whichever
//! finished first. The nodes *made* (reachable or not) are the yardstick because they only
//! grow while a try compiles.
//!
//! **Caps.** Until some try has finished there is no limit to abandon by, and the first
//! tries would run unchecked: on one core, a hopeless try 0 alone. So while none has
//! finished, a try is also stopped at a cap of nodes made and resumed later with four
//! times the cap, after the tries not yet begun ([`race_on_every_core`]). Resuming
//! compiles the same dtree again, so caps change the work, never the result.

use super::{CompileOptions, CompileStats, Compiled, Conditioner};
use crate::dnnf::Dnnf;
use crate::dtree::{Dtree, DtreeOptions, DtreeWidth};
use crate::encode::Encoding;
use rand::rngs::StdRng;
use rand::SeedableRng;
use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Instant;

/// How to choose among candidate dtrees.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum Selection {
    /// Compile every candidate and keep the smallest DNNF (nodes + edges). The default:
    /// width bounds do not predict the compiled size well (docs/design.md).
    #[default]
    Size,
    /// Compile only the candidate with the fewest separator instances at its widest node.
    Width,
}

/// What the tries running at once know of each other: the fewest nodes that a finished
/// try made (module docs).
#[derive(Debug)]
pub(crate) struct Race {
    least_made: AtomicUsize,
}

impl Race {
    /// How many times the cheapest finished try's nodes a try may make. Small enough that
    /// a hopeless try costs little, large enough that tries whose sizes are alike all
    /// finish: on the bundled and generated domains the tries that finish within this
    /// factor include every smallest one found by compiling them all.
    pub(crate) const FACTOR: usize = 4;

    pub(crate) fn new() -> Race {
        Race {
            least_made: AtomicUsize::new(usize::MAX),
        }
    }

    /// The nodes a try may make before it is abandoned, as far as the finished tries tell.
    #[cfg(test)]
    pub(crate) fn limit(&self) -> usize {
        self.limit_for(usize::MAX).0
    }

    /// The nodes a try with `cap` may make, and whether that is its cap: until some try
    /// has finished, the cap; from then on [`Race::FACTOR`] times the fewest made.
    pub(crate) fn limit_for(&self, cap: usize) -> (usize, bool) {
        match self.least_made.load(Ordering::Relaxed) {
            usize::MAX => (cap, true),
            least => (least.saturating_mul(Self::FACTOR), false),
        }
    }

    /// A try finished having made `made` nodes.
    pub(crate) fn finished(&self, made: usize) {
        self.least_made.fetch_min(made, Ordering::Relaxed);
    }

    /// Which tries take part in the comparison, from the nodes each made (`None`:
    /// abandoned): those within [`Race::FACTOR`] of the cheapest.
    pub(crate) fn contenders(made: &[Option<usize>]) -> Vec<bool> {
        let least = made.iter().flatten().min().copied().unwrap_or(0);
        made.iter()
            .map(|m| m.is_some_and(|m| m <= least.saturating_mul(Self::FACTOR)))
            .collect()
    }
}

/// Build `opts.tries` dtrees and compile the best one.
pub fn compile(enc: &Encoding, opts: &CompileOptions) -> Compiled {
    compile_tries(enc, opts, None)
}

/// As [`compile`], with every other dtree (tries 1, 3, ...) agent-aligned by `groups`,
/// each clause's agent ([`crate::distribute::clause_groups`]); see the module docs.
pub fn compile_with_agents(enc: &Encoding, opts: &CompileOptions, groups: Vec<u32>) -> Compiled {
    compile_tries(enc, opts, Some(groups))
}

fn compile_tries(enc: &Encoding, opts: &CompileOptions, groups: Option<Vec<u32>>) -> Compiled {
    compile_on(enc, opts, groups, Schedule::for_tries(opts.tries.max(1)))
}

fn compile_on(
    enc: &Encoding,
    opts: &CompileOptions,
    groups: Option<Vec<u32>>,
    schedule: Schedule,
) -> Compiled {
    let start = Instant::now();
    let tries = opts.tries.max(1);
    let aligned_tries = if groups.is_some() { tries / 2 } else { 0 };
    let (chosen, chosen_aligned, dtree, dnnf, cache_entries, nodes_made, abandoned_tries) =
        match opts.selection {
            Selection::Size => {
                let race = Race::new();
                let best = Mutex::new(Best::default());
                // With one try there is nothing to race, and a cap would only redo it.
                let schedule = Schedule {
                    first_cap: if tries > 1 {
                        schedule.first_cap
                    } else {
                        usize::MAX
                    },
                    ..schedule
                };
                let makers = Makers::new(enc, opts, groups);
                race_on_every_core(
                    tries,
                    schedule,
                    &makers,
                    StdRng::seed_from_u64(opts.seed),
                    |origin, tree, cap| {
                        let (result, abandoned, capped) = {
                            let mut c = Conditioner::new(enc, &tree, opts.keep_zero_leaves)
                                .racing(&race, cap);
                            (c.compile_whole(), c.abandoned, c.capped)
                        };
                        if capped {
                            return None;
                        }
                        if abandoned {
                            tracing::debug!(try_ = origin.i, made = result.2, "abandoned a dtree");
                            return Some(None);
                        }
                        race.finished(result.2);
                        Some(Some(Finished {
                            i: origin.i,
                            tree,
                            aligned: origin.aligned,
                            dnnf: result.0,
                            cache: result.1,
                            made: result.2,
                        }))
                    },
                    |r| best.lock().expect("no compile thread panics").add(r),
                );
                let (f, abandoned) = best.into_inner().expect("no compile thread panics").take();
                (f.i, f.aligned, f.tree, f.dnnf, f.cache, f.made, abandoned)
            }
            Selection::Width => {
                // Built one after another, only the narrowest kept: the earliest on ties.
                let key = |t: &Dtree| {
                    let w: DtreeWidth = t.width(enc);
                    (w.log2_max_instances, w.max_context)
                };
                let mut make = candidates(enc, opts, groups);
                let mut best: Option<(usize, Dtree, bool)> = None;
                for i in 0..tries {
                    let (tree, aligned) = make(i);
                    if best.as_ref().is_none_or(|(_, b, _)| key(&tree) < key(b)) {
                        best = Some((i, tree, aligned));
                    }
                }
                let (i, tree, aligned) = best.expect("at least one try");
                let (dnnf, cache, made) = super::compile_dtree(enc, &tree, opts.keep_zero_leaves);
                (i, aligned, tree, dnnf, cache, made, 0)
            }
        };
    let w = dtree.width(enc);
    let stats = CompileStats {
        nodes: dnnf.node_count(),
        edges: dnnf.edge_count(),
        clauses: enc.clauses.len(),
        cnf_vars: enc.num_vars(),
        max_separator: w.max_separator,
        max_context: w.max_context,
        log2_max_instances: w.log2_max_instances,
        cache_entries,
        nodes_made,
        tries,
        chosen_try: chosen,
        aligned_tries,
        abandoned_tries,
        chosen_aligned,
        compile_ms: start.elapsed().as_secs_f64() * 1e3,
        pruned: None,
    };
    tracing::info!(
        nodes = stats.nodes,
        edges = stats.edges,
        clauses = stats.clauses,
        chosen = stats.chosen_try,
        abandoned = stats.abandoned_tries,
        ms = stats.compile_ms,
        "compiled a universal(n) plan"
    );
    Compiled { dnnf, dtree, stats }
}

/// A try that finished, with its dtree and DNNF.
struct Finished {
    i: usize,
    tree: Dtree,
    aligned: bool,
    dnnf: Dnnf,
    cache: usize,
    made: usize,
}

impl Finished {
    /// What the kept DNNF is the least of: its size, then the try (the earliest on ties).
    fn key(&self) -> (usize, usize) {
        (self.dnnf.node_count() + self.dnnf.edge_count(), self.i)
    }
}

/// The finished tries that may yet be kept, as they finish in any order, so that not every
/// try's DNNF is held to the end. Which try is kept depends on the fewest nodes that any
/// try made, known only at the end (module docs), so a try is dropped only once it can
/// no longer be kept whatever comes: when another made no more nodes and is smaller (it
/// contends whenever this one does, and wins), or when it made more than
/// [`Race::FACTOR`] times the nodes of one that finished. What is left is a staircase:
/// the more nodes made, the smaller the DNNF.
#[derive(Default)]
struct Best {
    frontier: Vec<Finished>,
    abandoned: usize,
}

impl Best {
    fn add(&mut self, r: Option<Finished>) {
        let Some(r) = r else {
            self.abandoned += 1;
            return;
        };
        tracing::debug!(
            try_ = r.i,
            aligned = r.aligned,
            nodes = r.dnnf.node_count(),
            edges = r.dnnf.edge_count(),
            made = r.made,
            cache = r.cache,
            "compiled a dtree"
        );
        if self
            .frontier
            .iter()
            .any(|f| f.made <= r.made && f.key() < r.key())
        {
            return;
        }
        self.frontier
            .retain(|f| !(r.made <= f.made && r.key() < f.key()));
        self.frontier.push(r);
        let least = self.frontier.iter().map(|f| f.made).min().unwrap_or(0);
        self.frontier
            .retain(|f| f.made <= least.saturating_mul(Race::FACTOR));
    }

    /// The try kept: the smallest of those within [`Race::FACTOR`] of the fewest nodes
    /// made, and how many tries were abandoned.
    fn take(self) -> (Finished, usize) {
        let made: Vec<Option<usize>> = self.frontier.iter().map(|f| Some(f.made)).collect();
        let kept = self
            .frontier
            .into_iter()
            .zip(Race::contenders(&made))
            .filter_map(|(f, contends)| contends.then_some(f))
            .min_by_key(Finished::key)
            .expect("the cheapest try finishes");
        (kept, self.abandoned)
    }
}

/// What makes the dtrees to try: with agent groups, tries 1, 3, ... are agent-aligned.
struct Makers<'a> {
    enc: &'a Encoding,
    plain: &'a DtreeOptions,
    aligned: Option<DtreeOptions>,
}

/// Where a try's dtree came from: the state of the seeded stream before it was drawn.
/// Made again from there, it is the same dtree, so a try can be put aside and resumed
/// without holding its dtree.
struct Origin {
    i: usize,
    aligned: bool,
    rng: StdRng,
}

impl<'a> Makers<'a> {
    fn new(enc: &'a Encoding, opts: &'a CompileOptions, groups: Option<Vec<u32>>) -> Self {
        let aligned = groups.map(|groups| DtreeOptions {
            groups: Some(groups),
            ..opts.dtree.clone()
        });
        Makers {
            enc,
            plain: &opts.dtree,
            aligned,
        }
    }

    fn options(&self, aligned: bool) -> &DtreeOptions {
        self.aligned
            .as_ref()
            .filter(|_| aligned)
            .unwrap_or(self.plain)
    }

    /// Try `i`'s dtree, drawn from `rng`, and its origin. Tries are drawn 0, 1, 2, ... in
    /// turn from one seeded stream, so that a try's dtree does not depend on the cores.
    fn next(&self, rng: &mut StdRng, i: usize) -> (Dtree, Origin) {
        let origin = Origin {
            i,
            aligned: self.aligned.is_some() && i % 2 == 1,
            rng: rng.clone(),
        };
        (
            Dtree::build(self.enc, self.options(origin.aligned), rng),
            origin,
        )
    }

    /// The dtree of `origin`, made again.
    fn again(&self, origin: &Origin) -> Dtree {
        let options = self.options(origin.aligned);
        Dtree::build(self.enc, options, &mut origin.rng.clone())
    }
}

/// The maker of the `opts.tries` dtrees to try, each with whether it is agent-aligned
/// ([`Makers`]), for tries 0, 1, 2, ... in turn.
fn candidates<'a>(
    enc: &'a Encoding,
    opts: &'a CompileOptions,
    groups: Option<Vec<u32>>,
) -> impl FnMut(usize) -> (Dtree, bool) + Send + 'a {
    let makers = Makers::new(enc, opts, groups);
    let mut rng = StdRng::seed_from_u64(opts.seed);
    move |i| {
        let (tree, origin) = makers.next(&mut rng, i);
        (tree, origin.aligned)
    }
}

/// How a race is run: on how many threads, and how many nodes a try may make while no
/// try has finished ([`race_on_every_core`]).
#[derive(Clone, Copy, Debug)]
struct Schedule {
    threads: usize,
    first_cap: usize,
}

impl Schedule {
    /// A try's first cap, in nodes made: a few milliseconds of compiling. Small, so that
    /// a hopeless try holds up little while no try has finished; not so small that a
    /// compile of a few hundred thousand nodes is redone many times.
    const FIRST_CAP: usize = 1 << 16;

    fn for_tries(tries: usize) -> Schedule {
        Schedule {
            threads: threads_for(tries),
            first_cap: Self::FIRST_CAP,
        }
    }
}

/// Run `count` tries on `schedule.threads` threads. `attempt(origin, dtree, cap)`
/// compiles one; `None` means it passed `cap` while no try had finished. Such a try is put
/// back in the queue with four times the cap, behind every try not yet begun, and made
/// again from its origin when its turn comes.
///
/// Without caps, the first tries would run with no limit until one finished: on one
/// core, a hopeless try 0 set the compile time alone (a 16-agent rovers star at n = 2:
/// over a minute and growing memory, against half a second on two cores). With them, the
/// tries climb the caps together, so the first to finish is one of the cheapest, within
/// four times the nodes of the fewest; after that the race's own limit holds. The kept
/// DNNF is the same (module docs): a capped try is not abandoned, only resumed later, and
/// each attempt compiles the same dtree to the same DNNF. Each try redoes at most a third
/// of its final attempt's work.
fn race_on_every_core<T>(
    count: usize,
    schedule: Schedule,
    makers: &Makers,
    rng: StdRng,
    attempt: impl Fn(&Origin, Dtree, usize) -> Option<T> + Sync,
    keep: impl Fn(T) + Sync,
) {
    struct Queue {
        next: usize,
        rng: StdRng,
        capped: std::collections::VecDeque<(Origin, usize)>,
        running: usize,
    }
    /// A try out of `running` however its attempt ends, a panic included: else the
    /// other threads would wait for ever for it to come back capped, and the panic would
    /// never reach the caller.
    struct Running<'q> {
        queue: &'q Mutex<Queue>,
        changed: &'q std::sync::Condvar,
    }
    impl Drop for Running<'_> {
        fn drop(&mut self) {
            let mut q = self.queue.lock().unwrap_or_else(|p| p.into_inner());
            q.running -= 1;
            drop(q);
            self.changed.notify_all();
        }
    }
    let queue = Mutex::new(Queue {
        next: 0,
        rng,
        capped: Default::default(),
        running: 0,
    });
    let changed = std::sync::Condvar::new();
    let (queue, changed, attempt, keep) = (&queue, &changed, &attempt, &keep);
    std::thread::scope(|scope| {
        for _ in 0..schedule.threads.max(1) {
            scope.spawn(move || loop {
                let job = {
                    let mut q = queue.lock().expect("no compile thread panics");
                    loop {
                        if q.next < count {
                            let i = q.next;
                            q.next += 1;
                            q.running += 1;
                            let (tree, origin) = makers.next(&mut q.rng, i);
                            break Some((Some(tree), origin, schedule.first_cap));
                        }
                        if let Some((origin, cap)) = q.capped.pop_front() {
                            q.running += 1;
                            break Some((None, origin, cap));
                        }
                        // A try still running may yet come back capped.
                        if q.running == 0 {
                            break None;
                        }
                        q = changed.wait(q).expect("no compile thread panics");
                    }
                };
                let Some((tree, origin, cap)) = job else {
                    changed.notify_all();
                    break;
                };
                let running = Running { queue, changed };
                let tree = tree.unwrap_or_else(|| makers.again(&origin));
                let done = attempt(&origin, tree, cap);
                if done.is_none() {
                    tracing::debug!(try_ = origin.i, cap, "resumes later, with a larger cap");
                    let mut q = queue.lock().expect("no compile thread panics");
                    // Queued before it is counted out, so that no thread sees neither.
                    q.capped.push_back((origin, cap.saturating_mul(4)));
                }
                drop(running);
                if let Some(t) = done {
                    keep(t);
                }
            });
        }
    });
}

/// `work(i, make(i))` for `i` in `0..count` on the available cores, each result handed to
/// `keep` as it comes. `make` is called in order, one call at a time, so that what it draws
/// from a seeded stream does not depend on the cores; only the items being worked on are
/// held at once, so that memory does not grow with `count` (`--tries 100000`).
pub(crate) fn stream_on_every_core<I, T>(
    count: usize,
    make: impl FnMut(usize) -> I + Send,
    work: impl Fn(usize, I) -> T + Sync,
    keep: impl Fn(usize, T) + Sync,
) {
    let threads = threads_for(count);
    let next = Mutex::new((0usize, make));
    let (next, work, keep) = (&next, &work, &keep);
    std::thread::scope(|scope| {
        for _ in 0..threads {
            scope.spawn(move || loop {
                let (i, item) = {
                    let mut next = next.lock().expect("no compile thread panics");
                    let (i, make) = &mut *next;
                    if *i >= count {
                        break;
                    }
                    *i += 1;
                    (*i - 1, make(*i - 1))
                };
                keep(i, work(i, item));
            });
        }
    });
}

/// Threads for `count` items of work: one per core, no more than the items, at least one.
fn threads_for(count: usize) -> usize {
    std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .min(count)
        .max(1)
}

/// `f(0), .., f(count - 1)`, spread over the available cores (each thread takes every
/// threads-th index), returned in index order.
pub(crate) fn on_every_core<T: Send>(count: usize, f: impl Fn(usize) -> T + Sync) -> Vec<T> {
    let threads = threads_for(count);
    let f = &f;
    let mut out: Vec<(usize, T)> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..threads)
            .map(|t| {
                scope.spawn(move || {
                    (t..count)
                        .step_by(threads)
                        .map(|i| (i, f(i)))
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().expect("compile thread"))
            .collect()
    });
    out.sort_by_key(|(i, _)| *i);
    out.into_iter().map(|(_, t)| t).collect()
}

#[cfg(test)]
mod tests;
