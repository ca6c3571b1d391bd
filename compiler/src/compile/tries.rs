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

use super::{CompileOptions, CompileStats, Compiled, Conditioner};
use crate::dnnf::Dnnf;
use crate::dtree::{Dtree, DtreeOptions, DtreeWidth};
use crate::encode::Encoding;
use rand::rngs::StdRng;
use rand::SeedableRng;
use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicUsize, Ordering};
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
    pub(crate) fn limit(&self) -> usize {
        self.least_made
            .load(Ordering::Relaxed)
            .saturating_mul(Self::FACTOR)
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
    let start = Instant::now();
    let tries = opts.tries.max(1);
    let trees = candidate_trees(enc, opts, groups);
    let aligned_tries = trees.iter().filter(|(_, aligned)| *aligned).count();
    let candidates: Vec<usize> = match opts.selection {
        Selection::Size => (0..tries).collect(),
        Selection::Width => {
            let key = |t: &Dtree| {
                let w: DtreeWidth = t.width(enc);
                (w.log2_max_instances, w.max_context)
            };
            vec![(0..tries).min_by_key(|&i| key(&trees[i].0)).unwrap()]
        }
    };
    let race = Race::new();
    let results: Vec<Option<(Dnnf, usize, usize)>> = on_every_core(candidates.len(), |j| {
        let i = candidates[j];
        let mut c = Conditioner::new(enc, &trees[i].0, opts.keep_zero_leaves).racing(&race);
        let result = c.compile_whole();
        if c.abandoned {
            tracing::debug!(try_ = i, made = result.2, "abandoned a dtree");
            return None;
        }
        race.finished(result.2);
        Some(result)
    });
    let made: Vec<Option<usize>> = results
        .iter()
        .map(|r| r.as_ref().map(|(_, _, made)| *made))
        .collect();
    let contenders = Race::contenders(&made);
    let abandoned_tries = made.iter().filter(|m| m.is_none()).count();
    let mut kept: Vec<(usize, Dnnf, usize, usize)> = Vec::new();
    for ((j, result), contends) in results.into_iter().enumerate().zip(contenders) {
        let Some((dnnf, cache, made)) = result else {
            continue;
        };
        tracing::debug!(
            try_ = candidates[j],
            aligned = trees[candidates[j]].1,
            nodes = dnnf.node_count(),
            edges = dnnf.edge_count(),
            made,
            cache,
            contends,
            "compiled a dtree"
        );
        if contends {
            kept.push((candidates[j], dnnf, cache, made));
        }
    }
    kept.sort_by_key(|(i, d, _, _)| (d.node_count() + d.edge_count(), *i));
    let (chosen, dnnf, cache_entries, nodes_made) =
        kept.into_iter().next().expect("the cheapest try finishes");
    let (dtree, chosen_aligned) = trees.into_iter().nth(chosen).unwrap();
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

/// The `opts.tries` dtrees to try, each with whether it is agent-aligned: with `groups`,
/// tries 1, 3, ... are. Built in sequence from one seeded stream, so that they do not
/// depend on the number of cores.
fn candidate_trees(
    enc: &Encoding,
    opts: &CompileOptions,
    groups: Option<Vec<u32>>,
) -> Vec<(Dtree, bool)> {
    let mut rng = StdRng::seed_from_u64(opts.seed);
    let aligned = groups.map(|groups| DtreeOptions {
        groups: Some(groups),
        ..opts.dtree.clone()
    });
    (0..opts.tries.max(1))
        .map(|i| match &aligned {
            Some(aligned) if i % 2 == 1 => (Dtree::build(enc, aligned, &mut rng), true),
            _ => (Dtree::build(enc, &opts.dtree, &mut rng), false),
        })
        .collect()
}

/// `f(0), .., f(count - 1)`, spread over the available cores (each thread takes every
/// threads-th index), returned in index order.
pub(crate) fn on_every_core<T: Send>(count: usize, f: impl Fn(usize) -> T + Sync) -> Vec<T> {
    let threads = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .min(count)
        .max(1);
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
mod tests {
    use super::*;
    use crate::compile::compile_dtree;
    use crate::distribute::clause_groups;
    use crate::domain::Semantics;
    use crate::encode::encode;
    use crate::parse::parse_domain;

    #[test]
    fn the_race_keeps_what_compiling_every_try_to_the_end_keeps() {
        // The module docs' claim: abandoning tries changes the time, not the result.
        let domains = [
            ("rovers.dom", include_str!("../../../domains/rovers.dom")),
            (
                "satellites.dom",
                include_str!("../../../domains/satellites.dom"),
            ),
            (
                "workshop2.dom",
                include_str!("../../../domains/workshop2.dom"),
            ),
        ];
        let mut abandoned = 0;
        for (name, text) in domains {
            let domain = parse_domain(name, text).unwrap();
            for semantics in [Semantics::Forall, Semantics::Sequential] {
                for levels in [2, 3] {
                    let what = format!("{name} {semantics:?} n={levels}");
                    let enc = encode(&domain, levels, semantics);
                    let groups = clause_groups(&domain, &enc);
                    let opts = CompileOptions::default();
                    let raced = compile_with_agents(&enc, &opts, groups.clone());
                    let full: Vec<(Dnnf, usize)> = candidate_trees(&enc, &opts, Some(groups))
                        .iter()
                        .map(|(dtree, _)| {
                            let (dnnf, _, made) = compile_dtree(&enc, dtree, false);
                            (dnnf, made)
                        })
                        .collect();
                    let made: Vec<Option<usize>> = full.iter().map(|(_, m)| Some(*m)).collect();
                    let contenders = Race::contenders(&made);
                    let best = (0..full.len())
                        .filter(|&i| contenders[i])
                        .min_by_key(|&i| (full[i].0.node_count() + full[i].0.edge_count(), i))
                        .unwrap();
                    assert_eq!(raced.stats.chosen_try, best, "{what}");
                    assert_eq!(raced.dnnf, full[best].0, "{what}");
                    assert_eq!(raced.stats.aligned_tries, opts.tries / 2, "{what}");
                    let outsiders = contenders.iter().filter(|&&c| !c).count();
                    assert!(raced.stats.abandoned_tries <= outsiders, "{what}");
                    abandoned += raced.stats.abandoned_tries;
                }
            }
        }
        assert!(
            abandoned > 0,
            "no try was abandoned: the race went untested"
        );
    }

    #[test]
    fn contenders_are_the_tries_within_the_factor_of_the_cheapest() {
        let f = Race::FACTOR;
        let made = [Some(10 * f + 1), None, Some(10), Some(10 * f), None];
        assert_eq!(
            Race::contenders(&made),
            vec![false, false, true, true, false]
        );
        assert_eq!(Race::contenders(&[None, Some(3)]), vec![false, true]);
    }

    #[test]
    fn the_limit_follows_the_cheapest_finished_try() {
        let race = Race::new();
        assert_eq!(race.limit(), usize::MAX, "nothing finished: no limit");
        race.finished(100);
        race.finished(300);
        assert_eq!(race.limit(), 100 * Race::FACTOR);
        race.finished(50);
        assert_eq!(race.limit(), 50 * Race::FACTOR);
    }
}
