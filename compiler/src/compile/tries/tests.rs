//! The race against compiling every try to the end, the caps, and the streams of tries.

use super::*;
use crate::compile::compile_dtree;
use crate::distribute::clause_groups;
use crate::domain::Semantics;
use crate::encode::encode;
use crate::parse::parse_domain;

/// The oracle for the race: every try compiled to the end, then the smallest of the
/// contenders kept. Returns that try, its DNNF, and which tries contended.
fn every_try_to_the_end(
    enc: &Encoding,
    opts: &CompileOptions,
    groups: Vec<u32>,
) -> (usize, Dnnf, Vec<bool>) {
    let mut make = candidates(enc, opts, Some(groups));
    let mut full: Vec<(Dnnf, usize)> = (0..opts.tries)
        .map(|i| {
            let (dtree, _) = make(i);
            let (dnnf, _, made) = compile_dtree(enc, &dtree, false);
            (dnnf, made)
        })
        .collect();
    let made: Vec<Option<usize>> = full.iter().map(|(_, m)| Some(*m)).collect();
    let contenders = Race::contenders(&made);
    let best = (0..full.len())
        .filter(|&i| contenders[i])
        .min_by_key(|&i| (full[i].0.node_count() + full[i].0.edge_count(), i))
        .unwrap();
    (best, full.swap_remove(best).0, contenders)
}

/// The race's test cases: bundled domains with agents whose tries differ, in both
/// semantics at n = 2 and 3, each named, encoded and with its clauses' agents.
fn raced() -> Vec<(String, Encoding, Vec<u32>)> {
    let domains = [
        ("rovers.dom", include_str!("../../../../domains/rovers.dom")),
        (
            "satellites.dom",
            include_str!("../../../../domains/satellites.dom"),
        ),
        (
            "workshop2.dom",
            include_str!("../../../../domains/workshop2.dom"),
        ),
    ];
    let mut cases = Vec::new();
    for (name, text) in domains {
        let domain = parse_domain(name, text).unwrap();
        for semantics in [Semantics::Forall, Semantics::Sequential] {
            for levels in [2, 3] {
                let enc = encode(&domain, levels, semantics);
                let groups = clause_groups(&domain, &enc);
                cases.push((format!("{name} {semantics:?} n={levels}"), enc, groups));
            }
        }
    }
    cases
}

#[test]
fn the_race_keeps_what_compiling_every_try_to_the_end_keeps() {
    // The module docs' claim: abandoning tries changes the time, not the result.
    let mut abandoned = 0;
    for (what, enc, groups) in raced() {
        let opts = CompileOptions::default();
        let raced = compile_with_agents(&enc, &opts, groups.clone());
        let (best, dnnf, contenders) = every_try_to_the_end(&enc, &opts, groups);
        assert_eq!(raced.stats.chosen_try, best, "{what}");
        assert_eq!(raced.dnnf, dnnf, "{what}");
        assert_eq!(raced.stats.aligned_tries, opts.tries / 2, "{what}");
        let outsiders = contenders.iter().filter(|&&c| !c).count();
        assert!(raced.stats.abandoned_tries <= outsiders, "{what}");
        abandoned += raced.stats.abandoned_tries;
    }
    assert!(
        abandoned > 0,
        "no try was abandoned: the race went untested"
    );
}

#[test]
fn caps_change_the_work_not_the_result() {
    // On one thread and on two, with caps from one node up and with none: the try and
    // the DNNF that compiling every try to the end keeps. On one thread without caps
    // try 0 always finishes, as it runs with no limit; with them, a try 0 that is no
    // contender is left behind like any other.
    let mut hopeless_first = 0;
    for (what, enc, groups) in raced() {
        let opts = CompileOptions::default();
        let (best, dnnf, contenders) = every_try_to_the_end(&enc, &opts, groups.clone());
        // One thread without caps, then with them; then two threads.
        let mut abandoned = Vec::new();
        for (threads, first_cap) in [1, 2]
            .into_iter()
            .flat_map(|t| [usize::MAX, 1, 1 << 10].map(|cap| (t, cap)))
        {
            let with = format!("{what}, {threads} threads, cap {first_cap}");
            let schedule = Schedule { threads, first_cap };
            let c = compile_on(&enc, &opts, Some(groups.clone()), schedule);
            assert_eq!(c.stats.chosen_try, best, "{with}");
            assert_eq!(c.dnnf, dnnf, "{with}");
            abandoned.push(c.stats.abandoned_tries);
        }
        if !contenders[0] {
            hopeless_first += 1;
            assert!(abandoned[1] > abandoned[0], "{what}: {abandoned:?}");
            assert!(abandoned[2] > abandoned[0], "{what}: {abandoned:?}");
        }
    }
    assert!(hopeless_first > 0, "no first try to leave behind");
}

#[test]
fn a_try_that_panics_ends_the_race_with_its_panic() {
    // Another thread waiting for a capped try to come back must not wait for ever on
    // one that panicked: the panic reaches the caller, as a panicking thread's would.
    let domain =
        parse_domain("rovers.dom", include_str!("../../../../domains/rovers.dom")).unwrap();
    let enc = encode(&domain, 1, Semantics::Forall);
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let opts = CompileOptions::default();
        let makers = Makers::new(&enc, &opts, None);
        let schedule = Schedule {
            threads: 2,
            first_cap: 1,
        };
        let ran = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            race_on_every_core(
                4,
                schedule,
                &makers,
                StdRng::seed_from_u64(0),
                // Try 0 panics; the others come back capped twice, then finish.
                |origin, _, cap| match origin.i {
                    0 => panic!("a compile bug"),
                    _ => (cap > 4).then_some(()),
                },
                |()| {},
            )
        }));
        let _ = tx.send(ran.is_err());
    });
    let panicked = rx.recv_timeout(std::time::Duration::from_secs(60));
    assert_eq!(panicked, Ok(true), "the race hung or swallowed the panic");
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

#[test]
fn streamed_tries_hold_only_the_ones_in_progress() {
    // What `--tries 100000` needs: every try made in order and worked on once, with
    // no more alive at a time than there are threads.
    struct Item<'a>(&'a AtomicUsize);
    impl Drop for Item<'_> {
        fn drop(&mut self) {
            self.0.fetch_sub(1, Ordering::SeqCst);
        }
    }
    let (live, peak) = (AtomicUsize::new(0), AtomicUsize::new(0));
    let mut order = Vec::new();
    let seen = Mutex::new(vec![0u32; 1000]);
    stream_on_every_core(
        1000,
        |i| {
            order.push(i);
            let now = live.fetch_add(1, Ordering::SeqCst) + 1;
            peak.fetch_max(now, Ordering::SeqCst);
            Item(&live)
        },
        |i, item| {
            drop(item);
            2 * i
        },
        |i, r| {
            assert_eq!(r, 2 * i);
            seen.lock().unwrap()[i] += 1;
        },
    );
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    assert!(peak.load(Ordering::SeqCst) <= threads);
    assert_eq!(order, (0..1000).collect::<Vec<_>>());
    assert!(seen.into_inner().unwrap().iter().all(|&n| n == 1));
}

#[test]
fn many_tries_keep_what_compiling_them_all_keeps() {
    // The kept try, found while the others' DNNFs are dropped as they finish, is the
    // one that comparing all of them at the end finds.
    let domain =
        parse_domain("rovers.dom", include_str!("../../../../domains/rovers.dom")).unwrap();
    let enc = encode(&domain, 2, Semantics::Sequential);
    let groups = clause_groups(&domain, &enc);
    let opts = CompileOptions {
        tries: 40,
        ..Default::default()
    };
    let raced = compile_with_agents(&enc, &opts, groups.clone());
    let (best, dnnf, _) = every_try_to_the_end(&enc, &opts, groups);
    assert_eq!(raced.stats.chosen_try, best);
    assert_eq!(raced.dnnf, dnnf);
    assert_eq!(raced.stats.tries, 40);
    assert_eq!(raced.stats.aligned_tries, 20);
}
