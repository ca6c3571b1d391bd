use super::*;
use crate::compile::CompileOptions;
use crate::domain::Semantics;
use crate::encode::{VarKind, TRUE};
use crate::parse::parse_domain;
use crate::query::Answer;

fn compiled(file: &str, levels: u32, semantics: Semantics) -> UniversalPlan {
    let path = format!("{}/../domains/{file}", env!("CARGO_MANIFEST_DIR"));
    let domain = parse_domain(file, &std::fs::read_to_string(&path).unwrap()).unwrap();
    UniversalPlan::compile(domain, levels, semantics, &CompileOptions::default()).unwrap()
}

/// Every query's answer, in the order [`mark`] runs them.
fn every_answer(plan: &UniversalPlan) -> Vec<Answer> {
    let sizes = domain_sizes(&plan.domain);
    let states: u64 = sizes.iter().map(|&d| d as u64).product();
    let mut eval = plan.evaluator();
    let mut out = Vec::new();
    each_query(&sizes, 0..states, |q| out.push(eval.evaluate(q)));
    out
}

/// Prune and check every query's answer — cost and plan — against the unpruned plan.
fn check(file: &str, levels: u32, semantics: Semantics) {
    let mut plan = compiled(file, levels, semantics);
    let before = every_answer(&plan);
    let p = prune_unselected(&mut plan).unwrap();
    let what = format!("{file} n={levels} {}", semantics.name());
    assert_eq!(p.queries, before.len() as u64, "{what}");
    let with_plan = before.iter().filter(|a| matches!(a, Answer::Plan(_)));
    assert_eq!(p.with_plan, with_plan.count() as u64, "{what}");
    assert!(
        plan.dnnf.validate(&plan.encoding.domain_sizes).is_ok(),
        "{what}"
    );
    assert!(plan.dnnf.check_decomposable().is_ok(), "{what}");
    assert!(plan.dnnf.node_count() <= p.nodes_before, "{what}");
    assert!(plan.dnnf.edge_count() <= p.edges_before, "{what}");
    assert_eq!(plan.stats.nodes, plan.dnnf.node_count(), "{what}");
    assert!(every_answer(&plan) == before, "{what}: an answer changed");
}

#[test]
fn every_query_gets_the_same_answer_from_a_smaller_dnnf() {
    for file in [
        "paper.dom",
        "robot.dom",
        "refuel.dom",
        "coffee.dom",
        "wkshop.dom",
    ] {
        for levels in 1..=3 {
            for semantics in [Semantics::Forall, Semantics::Sequential] {
                check(file, levels, semantics);
            }
        }
    }
}

#[test]
fn every_3blocks_query_gets_the_same_answer() {
    // 373 248 queries each way.
    check("3blocks.dom", 2, Semantics::Forall);
}

#[test]
fn the_papers_higher_level_actions_go() {
    // Future Work: in the example's universal(2) plan, the level-1 actions (cost 10 there)
    // are never selected: every state reaches every goal in one level.
    let mut plan = compiled("paper.dom", 2, Semantics::Forall);
    let level = |plan: &UniversalPlan, want: u32| {
        plan.dnnf
            .nodes
            .iter()
            .filter(|n| match n {
                Node::Lit(l) if l.value == TRUE => {
                    matches!(plan.encoding.kind(l.var), VarKind::Action { level, .. } if level == want)
                }
                _ => false,
            })
            .count()
    };
    assert_eq!(
        level(&plan, 1),
        2,
        "both operators at level 1 before pruning"
    );
    prune_unselected(&mut plan).unwrap();
    assert_eq!(level(&plan, 1), 0);
    assert_eq!(level(&plan, 0), 2);
}

#[test]
fn too_many_queries_are_refused() {
    let ops: String = (0..16)
        .map(|i| format!("(make-op :name o{i} :prec (v{i}=a) :post (v{i}=b))\n"))
        .collect();
    let domain = parse_domain("wide.dom", &ops).unwrap();
    assert_eq!(query_count(&domain), Some(6u64.pow(16)));
    let mut plan =
        UniversalPlan::compile(domain, 1, Semantics::Forall, &CompileOptions::default()).unwrap();
    let e = prune_unselected(&mut plan).unwrap_err();
    assert!(e.to_string().contains("every query"), "{e}");
    assert!(plan.stats.pruned.is_none());
}

#[test]
fn each_query_is_every_state_with_every_partial_goal_once() {
    // What pruning's exactness rests on: no query is skipped. Counted independently of
    // the enumeration: |D| values per state variable, |D| + 1 choices per goal variable.
    for file in ["robot.dom", "wkshop.dom"] {
        let domain = compiled(file, 1, Semantics::Forall).domain;
        let sizes = domain_sizes(&domain);
        let want: u64 = sizes.iter().map(|&d| (d * (d + 1)) as u64).product();
        let mut seen = std::collections::HashSet::new();
        let mut calls = 0u64;
        let states: u64 = sizes.iter().map(|&d| d as u64).product();
        each_query(&sizes, 0..states, |q| {
            calls += 1;
            let in_range = q.state.iter().zip(&sizes).all(|(&s, &d)| (s as usize) < d)
                && q.goal
                    .iter()
                    .zip(&sizes)
                    .all(|(g, &d)| g.is_none_or(|g| (g as usize) < d));
            assert!(in_range, "{file}: {q:?}");
            seen.insert((q.state.clone(), q.goal.clone()));
        });
        assert_eq!(calls, want, "{file}");
        assert_eq!(seen.len() as u64, want, "{file}: a query came twice");
        assert_eq!(query_count(&domain), Some(want), "{file}");
    }
}
