//! The conditioner against its own variants: with and without propagation, packed and
//! wide cache keys, caches everywhere or only where they can hit.

use super::*;
use crate::dnnf::Node;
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

/// Is `alpha` (a value for every CNF variable) a model of `dnnf`, in variable logic: a
/// literal holds when its variable has its value.
fn holds(dnnf: &Dnnf, alpha: &[u16]) -> bool {
    let mut value = vec![false; dnnf.nodes.len()];
    for (n, node) in dnnf.nodes.iter().enumerate() {
        value[n] = match *node {
            Node::False => false,
            Node::True => true,
            Node::Lit(l) => alpha[l.var as usize] == l.value,
            Node::And { .. } => dnnf.kids(n as NodeId).iter().all(|&k| value[k as usize]),
            Node::Or { .. } => dnnf.kids(n as NodeId).iter().any(|&k| value[k as usize]),
        };
    }
    value[dnnf.root as usize]
}

/// Two agents, one writing the other's variable.
const TWO_AGENTS: &str = "
    (make-var :name x :values (a b) :agent p)
    (make-var :name y :values (a b c) :agent q)
    (make-op :name px :prec (x=a) :post (x=b) :agent p)
    (make-op :name qy :prec (x=b y=a) :post (y=b) :agent q)
    (make-op :name qz :prec (y=b) :post (y=c x=a) :agent q)";

/// With every leaf kept (`keep_zero_leaves`), the compiled DNNF is the CNF: the paper's
/// "DNNF equivalent to the CNF", checked by enumerating every assignment of the
/// encoding's variables, each one value of its domain (variable logic), against the
/// clauses. Small encodings of bundled domains, of two agents and of a relay (write
/// trees), both semantics, dtrees plain (two seeds) and agent-grouped.
#[test]
fn with_every_leaf_kept_the_dnnf_has_the_cnfs_models() {
    let relay = crate::encode::relay_domain(3);
    let domains = [
        (
            "paper.dom",
            parse_domain("paper.dom", include_str!("../../../domains/paper.dom")).unwrap(),
            3,
        ),
        (
            "robot.dom",
            parse_domain("robot.dom", include_str!("../../../domains/robot.dom")).unwrap(),
            1,
        ),
        (
            "two-agents",
            parse_domain("two-agents", TWO_AGENTS).unwrap(),
            2,
        ),
        ("relay", relay, 1),
    ];
    let mut compared = 0u64;
    for (name, domain, levels) in domains {
        for semantics in [Semantics::Forall, Semantics::Sequential] {
            let enc = encode(&domain, levels, semantics);
            let assignments: u64 = enc.domain_sizes.iter().map(|&d| d as u64).product();
            assert!(assignments <= 1 << 22, "{name}: {assignments} to enumerate");
            let groups = crate::distribute::clause_groups(&domain, &enc);
            for (seed, grouped) in [(1, false), (2, false), (3, true)] {
                let opts = DtreeOptions {
                    groups: (grouped && !domain.agents.is_empty()).then(|| groups.clone()),
                    ..DtreeOptions::default()
                };
                let dtree = Dtree::build(&enc, &opts, &mut StdRng::seed_from_u64(seed));
                let (dnnf, _, _) = Conditioner::new(&enc, &dtree, true).compile_whole();
                let mut alpha = vec![0u16; enc.num_vars()];
                let mut models = 0u64;
                for _ in 0..assignments {
                    let cnf = enc
                        .clauses
                        .iter()
                        .all(|c| c.iter().any(|l| alpha[l.var as usize] == l.value));
                    assert_eq!(
                        holds(&dnnf, &alpha),
                        cnf,
                        "{name} n={levels} {semantics:?} seed {seed}: {alpha:?}"
                    );
                    models += u64::from(cnf);
                    // The next assignment, in mixed radix.
                    for (x, &size) in alpha.iter_mut().zip(&enc.domain_sizes) {
                        *x += 1;
                        if *x < size {
                            break;
                        }
                        *x = 0;
                    }
                }
                assert!(models > 0, "{name}: a test with models");
                compared += assignments;
            }
        }
    }
    assert!(compared > 1 << 20, "{compared}");
}
