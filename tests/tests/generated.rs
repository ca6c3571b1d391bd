//! The `uplan gen` families against the independent oracle (`oracle.rs`, SPEC §2), under
//! both semantics, compiled both ways: the monolithic universal(n) plan, and the
//! distribution into one part per agent evaluated DPOP-style (tables up, choices down, in
//! this process).
//!
//! `split.rs` shows that the distribution answers as the monolithic plan does, and
//! `correctness.rs` checks monolithic plans of the bundled domains against the oracle. The
//! generated families are what the scaling experiments and the launches run, and their
//! couplings (none, chain, star) are what shapes the agent-aligned dtree, so here both
//! compilations of them meet the oracle directly: the cost and tie-break of every answer
//! are the oracle's optimum, an unreachable goal is one that the oracle cannot reach
//! either, and the joint plan that the agents' decisions make up validates step by step
//! under the oracle's own semantics, its first level being what the agents execute.

mod oracle;

use oracle::{validate, Oracle, Reach};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use uplan_compiler::compile::CompileOptions;
use uplan_compiler::distribute::Distribution;
use uplan_compiler::domain::{Domain, Semantics};
use uplan_compiler::query::{Answer, Query, INFINITE};
use uplan_compiler::universal::UniversalPlan;
use uplan_tests::{generated_domain, joint_plan, own_level0};

/// States sampled per configuration, and random partial goals per state (besides the empty
/// goal and one goal per value of each variable, a sample of those for larger domains).
const STATES: usize = 12;
const RANDOM_GOALS: usize = 8;
const SINGLE_GOALS: usize = 12;

/// A seeded sample of queries: random states, each with the empty goal, some one-variable
/// goals and some random goals of one to three variables.
fn queries(d: &Domain, seed: u64) -> Vec<Query> {
    let mut rng = StdRng::seed_from_u64(seed);
    let radix: Vec<usize> = d.variables.iter().map(|v| v.values.len()).collect();
    let mut out = Vec::new();
    for _ in 0..STATES {
        let state: Vec<u16> = radix.iter().map(|&r| rng.gen_range(0..r) as u16).collect();
        let mut goals = vec![vec![None; radix.len()]];
        for _ in 0..SINGLE_GOALS {
            let mut g = vec![None; radix.len()];
            let v = rng.gen_range(0..radix.len());
            g[v] = Some(rng.gen_range(0..radix[v]) as u16);
            goals.push(g);
        }
        for _ in 0..RANDOM_GOALS {
            let mut g = vec![None; radix.len()];
            for _ in 0..rng.gen_range(1..=3) {
                let v = rng.gen_range(0..radix.len());
                g[v] = Some(rng.gen_range(0..radix[v]) as u16);
            }
            goals.push(g);
        }
        out.extend(goals.into_iter().map(|goal| Query {
            state: state.clone(),
            goal,
        }));
    }
    out
}

/// Both compilations of `d` for `levels` answer every sampled query with the oracle's
/// optimum. Returns how many queries had a plan.
fn check(what: &str, d: &Domain, levels: u32, semantics: Semantics) -> usize {
    let opts = CompileOptions {
        tries: 2,
        ..Default::default()
    };
    let mono = UniversalPlan::compile(d.clone(), levels, semantics, &opts).unwrap();
    let dist = Distribution::compile(d.clone(), levels, semantics, &opts).unwrap();
    let model = mono.cost_model();
    let mut eval = mono.evaluator();
    let mut oracle = Oracle::new(d, semantics);
    let mut reachable = 0;
    let mut reach: Option<(Vec<u16>, Reach)> = None;
    for q in queries(d, levels as u64) {
        let what = format!(
            "{what} n={levels} {semantics:?}: state {:?} goal {:?}",
            q.state, q.goal
        );
        // The queries come state by state: one forward search for each.
        if reach.as_ref().is_none_or(|(s, _)| *s != q.state) {
            reach = Some((q.state.clone(), oracle.reach(&q.state, levels)));
        }
        let best = reach.as_ref().unwrap().1.best(&q.goal);
        // The monolithic plan.
        match (eval.evaluate(&q), best) {
            (Answer::Unreachable, None) => {}
            (Answer::Plan(p), Some(key)) => {
                let valid = validate(&oracle.model, levels, &q.state, &q.goal, &p.actions)
                    .unwrap_or_else(|e| panic!("{what}: monolithic plan invalid: {e}"));
                assert_eq!(valid, key, "{what}: monolithic plan");
                assert_eq!(model.split(p.combined), key, "{what}: monolithic cost");
            }
            (got, want) => panic!("{what}: monolithic {got:?}, oracle {want:?}"),
        }
        // The distribution: the root's cost, and the plan that every part's share of the
        // chosen model makes up.
        let decisions = dist.evaluate(&q);
        let root = &decisions[dist.root];
        let Some(key) = best else {
            assert_eq!(root.cost, INFINITE, "{what}: the oracle reaches no goal");
            continue;
        };
        reachable += 1;
        assert_ne!(
            root.cost, INFINITE,
            "{what}: the oracle's optimum is {key:?}"
        );
        assert_eq!(model.split(root.cost), key, "{what}: distributed cost");
        let joint = joint_plan(&decisions);
        let valid = validate(&oracle.model, levels, &q.state, &q.goal, &joint)
            .unwrap_or_else(|e| panic!("{what}: the agents' joint plan is invalid: {e}"));
        assert_eq!(valid, key, "{what}: the agents' joint plan");
        // And what each agent executes now is its own share of the plan's first level.
        for (a, decision) in decisions.iter().enumerate() {
            let own = own_level0(d, &joint, a);
            assert_eq!(decision.own_level0, own, "{what}: agent {a} executes");
        }
    }
    reachable
}

#[test]
fn generated_families_agree_with_the_oracle_monolithic_and_distributed() {
    let mut reachable = 0;
    let mut queries = 0;
    for family in ["rovers", "workshop", "satellites"] {
        for coupling in ["none", "chain", "star"] {
            for (agents, levels) in [(2, 1), (2, 2), (2, 3), (3, 2), (3, 3), (4, 2), (4, 3)] {
                let d = generated_domain(family, agents, coupling);
                let what = format!("{family} K={agents} {coupling}");
                // One action per level too, at n ≥ 2: the monolithic compile of these
                // once took minutes (a clique of exclusions across all agents), until its
                // agent-aligned tries. Not at K = 4, n = 3, where the oracle's search of
                // each state takes half a second.
                let sequential =
                    (levels >= 2 && (agents < 4 || levels == 2)).then_some(Semantics::Sequential);
                for semantics in std::iter::once(Semantics::Forall).chain(sequential) {
                    reachable += check(&what, &d, levels, semantics);
                    queries += STATES * (1 + SINGLE_GOALS + RANDOM_GOALS);
                }
            }
        }
    }
    // The sample must meet both answers for the test to mean anything.
    assert!(
        reachable > queries / 10 && reachable < queries * 9 / 10,
        "{reachable} of {queries} queries reachable"
    );
}
