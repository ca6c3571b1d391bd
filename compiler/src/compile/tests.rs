//! The conditioner against its own variants: with and without propagation, packed and
//! wide cache keys, caches everywhere or only where they can hit.

use super::*;
use crate::domain::Semantics;
use crate::encode::encode;
use crate::parse::parse_domain;
use crate::query::{CostModel, Query};
use rand::rngs::StdRng;
use rand::SeedableRng;

/// Bundled single-agent domains and their levels, small enough to compile quickly.
const BUNDLED: [(&str, &str, u32); 5] = [
    ("paper.dom", include_str!("../../../domains/paper.dom"), 3),
    ("robot.dom", include_str!("../../../domains/robot.dom"), 3),
    ("coffee.dom", include_str!("../../../domains/coffee.dom"), 2),
    (
        "3blocks.dom",
        include_str!("../../../domains/3blocks.dom"),
        2,
    ),
    ("rovers.dom", include_str!("../../../domains/rovers.dom"), 2),
];

#[test]
fn unit_propagation_changes_nothing_but_the_work() {
    let mut rng = StdRng::seed_from_u64(7);
    for (name, text, levels) in BUNDLED {
        let domain = parse_domain(name, text).unwrap();
        for semantics in [Semantics::Forall, Semantics::Sequential] {
            let enc = encode(&domain, levels, semantics);
            let dtree = Dtree::build(&enc, &DtreeOptions::default(), &mut rng);
            let compiled = |propagate: bool| {
                let mut c = Conditioner::new(&enc, &dtree, false);
                if !propagate {
                    c = c.without_propagation();
                }
                c.compile_whole()
            };
            let ((with, cache_with, _), (plain, cache_plain, _)) =
                (compiled(true), compiled(false));
            assert_eq!(with.node_count(), plain.node_count(), "{name}");
            assert_eq!(with.edge_count(), plain.edge_count(), "{name}");
            assert!(cache_with <= cache_plain, "{name}: propagation adds work");
            // And the same costs: the same function of every query.
            let costs: Vec<u64> = domain.operators.iter().map(|o| o.cost).collect();
            let model = CostModel::new(&domain, levels).unwrap();
            let mut a = crate::eval::Evaluator::new(&with, &enc, &costs, model);
            let mut b = crate::eval::Evaluator::new(&plain, &enc, &costs, model);
            for _ in 0..200 {
                let q = Query::random(&domain, 0.5, &mut rng);
                assert_eq!(a.propagate(&q), b.propagate(&q), "{name}");
            }
        }
    }
}

#[test]
fn wide_caches_compile_what_packed_caches_compile() {
    // Only large domains have contexts wider than 64 bits; here every cache is made
    // wide. A wide cache once filed each result under the last key that a descendant
    // had put in the shared scratch: entries under the wrong values, never found
    // again, and a wrong result wherever another node's values matched them.
    let mut rng = StdRng::seed_from_u64(11);
    for (name, text, levels) in BUNDLED {
        let domain = parse_domain(name, text).unwrap();
        let enc = encode(&domain, levels, Semantics::Forall);
        let dtree = Dtree::build(&enc, &DtreeOptions::default(), &mut rng);
        let mut packed = Conditioner::new(&enc, &dtree, false);
        assert!(packed
            .cache
            .iter()
            .all(|c| !matches!(c, ContextCache::Cached(ContextMap::Many { .. }))));
        let mut wide = Conditioner::new(&enc, &dtree, false).with_wide_keys();
        let ((p, p_entries, _), (w, w_entries, _)) = (packed.compile_whole(), wide.compile_whole());
        assert_eq!(p, w, "{name}: the same DNNF");
        assert_eq!(p_entries, w_entries, "{name}: the same cache entries");
    }
}

#[test]
fn a_node_left_uncached_is_never_asked_twice_for_the_same_values() {
    // Agent groups put an agent's shared variables in the context of its whole
    // subtree, where most uncached nodes are; both kinds of dtree are checked.
    let domains = [
        ("paper.dom", include_str!("../../../domains/paper.dom"), 3),
        ("rovers.dom", include_str!("../../../domains/rovers.dom"), 2),
        (
            "3blocks-star.dom",
            include_str!("../../../domains/3blocks-star.dom"),
            2,
        ),
        (
            "satellites.dom",
            include_str!("../../../domains/satellites.dom"),
            2,
        ),
    ];
    let mut rng = StdRng::seed_from_u64(5);
    let mut uncached = 0;
    for (name, text, levels) in domains {
        let domain = parse_domain(name, text).unwrap();
        let enc = encode(&domain, levels, Semantics::Forall);
        let groups = crate::distribute::clause_groups(&domain, &enc);
        for grouped in [false, true] {
            let opts = DtreeOptions {
                groups: grouped.then(|| groups.clone()),
                ..DtreeOptions::default()
            };
            let dtree = Dtree::build(&enc, &opts, &mut rng);
            let never = cache::never_repeated(&dtree);
            let mut c = Conditioner::new(&enc, &dtree, false);
            c.uncached_contexts = Some(never.iter().map(|&u| u.then(Default::default)).collect());
            let (with, _, _) = c.compile_whole();
            for n in (0..dtree.nodes.len()).filter(|&n| never[n]) {
                if let DtreeKind::Internal { .. } = dtree.nodes[n].kind {
                    uncached += 1;
                    assert_eq!(c.contexts_reached(n), c.calls[n], "{name}: node {n}");
                }
            }
            let mut every = Conditioner::new(&enc, &dtree, false).caching_every_node();
            let (without, _, _) = every.compile_whole();
            assert_eq!(with, without, "{name}: the same DNNF");
        }
    }
    assert!(uncached > 0, "no node was left uncached");
}
