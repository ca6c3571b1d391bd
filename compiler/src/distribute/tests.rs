//! The split is exact: all parts evaluated together answer like the whole DNNF.

use super::*;
use crate::parse::parse_domain;
use crate::query::{apply, Answer};
use rand::Rng;

fn bundled(name: &str) -> Domain {
    let path = format!("{}/../domains/{name}", env!("CARGO_MANIFEST_DIR"));
    parse_domain(&path, &std::fs::read_to_string(&path).unwrap()).unwrap()
}

/// Random queries over `d`, seeded.
fn queries(d: &Domain, count: usize, seed: u64) -> Vec<Query> {
    let mut rng = StdRng::seed_from_u64(seed);
    (0..count)
        .map(|_| Query {
            state: d
                .variables
                .iter()
                .map(|v| rng.gen_range(0..v.values.len()) as u16)
                .collect(),
            goal: d
                .variables
                .iter()
                .map(|v| {
                    rng.gen_bool(0.4)
                        .then(|| rng.gen_range(0..v.values.len()) as u16)
                })
                .collect(),
        })
        .collect()
}

/// Distributed answers equal the monolithic ones, and the joint plan is valid.
fn check_exact(d: Domain, levels: u32, semantics: Semantics) {
    let opts = CompileOptions {
        tries: 2,
        ..Default::default()
    };
    let dist = Distribution::compile(d.clone(), levels, semantics, &opts).unwrap();
    let mono = UniversalPlan::compile(d.clone(), levels, semantics, &opts).unwrap();
    let model = mono.cost_model();
    let mut mono_eval = mono.evaluator();
    let mut whole_eval = dist.plan.evaluator();
    for q in queries(&d, 150, levels as u64) {
        let decisions = dist.evaluate(&q);
        let root = &decisions[dist.root];
        let want = mono_eval.evaluate(&q);
        // The whole DNNF of the agent-aligned dtree answers alike too.
        let whole = whole_eval.evaluate(&q);
        let combined = |a: &Answer| match a {
            Answer::Plan(p) => p.combined,
            Answer::Unreachable => INFINITE,
        };
        assert_eq!(combined(&want), combined(&whole));
        assert_eq!(root.cost, combined(&want), "query {q:?}");
        if root.cost == INFINITE {
            continue;
        }
        // The union of every part's actions is one model: a valid plan of that cost.
        let mut joint: Vec<(u32, OpId)> =
            decisions.iter().flat_map(|p| p.actions.clone()).collect();
        joint.sort_unstable();
        let before = joint.len();
        joint.dedup();
        assert_eq!(before, joint.len(), "an action was decided by two parts");
        assert_eq!(model.of_plan(&d, &joint), root.cost);
        let mut state = q.state.clone();
        for level in 0..levels {
            let ops: Vec<OpId> = joint.iter().filter(|a| a.0 == level).map(|a| a.1).collect();
            for (i, &a) in ops.iter().enumerate() {
                assert!(
                    d.operators[a].applicable(&state),
                    "{} not applicable",
                    d.operators[a].name
                );
                for &b in &ops[i + 1..] {
                    assert!(semantics.compatible(&d.operators[a], &d.operators[b]));
                }
            }
            apply(&d, &mut state, ops);
        }
        assert!(q.goal_holds(&state));
        // Each agent executes exactly its own level-0 operators of the joint plan.
        for (a, dec) in decisions.iter().enumerate() {
            let mine: Vec<OpId> = joint
                .iter()
                .filter(|&&(l, o)| l == 0 && d.operators[o].agent == Some(a))
                .map(|&(_, o)| o)
                .collect();
            assert_eq!(dec.own_level0, mine, "agent {a}");
        }
    }
}

#[test]
fn bundled_multi_agent_domains_split_exactly() {
    for name in ["rovers.dom", "workshop2.dom", "satellites.dom"] {
        for n in 1..=3 {
            check_exact(bundled(name), n, Semantics::Forall);
        }
        check_exact(bundled(name), 2, Semantics::Sequential);
    }
}

#[test]
fn agent_tree_follows_the_agents() {
    let d = bundled("satellites.dom");
    let dist = Distribution::compile(d.clone(), 2, Semantics::Forall, &Default::default()).unwrap();
    assert_eq!(dist.parts.len(), d.agents.len());
    let roots = dist.parts.iter().filter(|p| p.parent.is_none()).count();
    assert_eq!(roots, 1);
    assert_eq!(dist.parts[dist.root].entries(), 1);
    for p in &dist.parts {
        for &c in &p.children {
            assert_eq!(dist.parts[c].parent, Some(p.agent));
        }
    }
    assert!(dist.depth() >= 2);
}

#[test]
fn independent_agents_need_no_separator() {
    let d = parse_domain(
        "t",
        "(make-var :name x :values (a b) :agent p)(make-var :name y :values (a b) :agent q)\n\
         (make-op :name fx :prec (x=a) :post (x=b))(make-op :name fy :prec (y=a) :post (y=b))",
    )
    .unwrap();
    let dist = Distribution::compile(d.clone(), 2, Semantics::Forall, &Default::default()).unwrap();
    for p in &dist.parts {
        assert!(p.separator.is_empty(), "{} has a separator", p.name);
        assert_eq!(p.entries(), 1);
    }
    check_exact(d, 2, Semantics::Forall);
}

#[test]
fn part_files_round_trip_and_refuse_garbage() {
    let dist = Distribution::compile(
        bundled("rovers.dom"),
        2,
        Semantics::Forall,
        &Default::default(),
    )
    .unwrap();
    let bytes = dist.parts[0].to_bytes();
    let back = Part::from_bytes(&bytes).unwrap();
    assert_eq!(back.dnnf, dist.parts[0].dnnf);
    assert!(Part::from_bytes(&bytes[..bytes.len() / 2]).is_err());
    assert!(Part::from_bytes(b"garbage").is_err());
    assert!(Distribution::compile(
        bundled("paper.dom"),
        1,
        Semantics::Forall,
        &Default::default()
    )
    .is_err());
}
