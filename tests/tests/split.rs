//! The split is exact (SPEC §5): a universal(n) plan cut into one part per agent and
//! evaluated DPOP-style — tables up, choices down — answers every query with the cost and
//! tie-break of the monolithic plan, and the union of the agents' decisions is one valid
//! joint plan. Checked on the bundled multi-agent domains, on `uplan gen` families and on
//! random small domains (proptest).

use proptest::prelude::*;
use rand::rngs::StdRng;
use rand::SeedableRng;
use uplan_compiler::compile::CompileOptions;
use uplan_compiler::distribute::Distribution;
use uplan_compiler::domain::{Domain, OpId, Semantics};
use uplan_compiler::parse::parse_domain;
use uplan_compiler::query::{apply, Answer, Query, INFINITE};
use uplan_compiler::universal::UniversalPlan;
use uplan_tests::random_domain::{config, gen_domain, GenDomain};
use uplan_tests::{domain, generated_domain, joint_plan, own_level0};

/// Random queries over `d`, seeded.
fn queries(d: &Domain, count: usize, seed: u64) -> Vec<Query> {
    let mut rng = StdRng::seed_from_u64(seed);
    (0..count)
        .map(|_| Query::random(d, 0.4, &mut rng))
        .collect()
}

/// Distributed answers equal the monolithic ones, and the joint plan is valid.
fn check_exact(what: &str, d: Domain, levels: u32, semantics: Semantics, count: usize) {
    let opts = CompileOptions {
        tries: 2,
        ..Default::default()
    };
    let dist = Distribution::compile(d.clone(), levels, semantics, &opts).unwrap();
    let mono = UniversalPlan::compile(d.clone(), levels, semantics, &opts).unwrap();
    let model = mono.cost_model();
    let mut eval = mono.evaluator();
    for q in queries(&d, count, levels as u64) {
        let decisions = dist.evaluate(&q);
        let root = &decisions[dist.root];
        let want = match eval.evaluate(&q) {
            Answer::Plan(p) => p.combined,
            Answer::Unreachable => INFINITE,
        };
        assert_eq!(root.cost, want, "{what} n={levels}: query {q:?}");
        if root.cost == INFINITE {
            continue;
        }
        // The union of every part's actions is one model: a valid plan of that cost.
        let mut joint = joint_plan(&decisions);
        let before = joint.len();
        joint.dedup();
        assert_eq!(
            before,
            joint.len(),
            "{what}: an action was decided by two parts"
        );
        assert_eq!(model.of_plan(&d, &joint), root.cost, "{what}");
        let mut state = q.state.clone();
        for level in 0..levels {
            let ops: Vec<OpId> = joint.iter().filter(|a| a.0 == level).map(|a| a.1).collect();
            for (i, &a) in ops.iter().enumerate() {
                assert!(
                    d.operators[a].applicable(&state),
                    "{what}: {} not applicable",
                    d.operators[a].name
                );
                for &b in &ops[i + 1..] {
                    assert!(
                        semantics.compatible(&d.operators[a], &d.operators[b]),
                        "{what}"
                    );
                }
            }
            apply(&d, &mut state, ops);
        }
        assert!(
            q.goal_holds(&state),
            "{what}: the joint plan misses the goal"
        );
        // Each agent executes exactly its own level-0 operators of the joint plan.
        for (a, dec) in decisions.iter().enumerate() {
            assert_eq!(
                dec.own_level0,
                own_level0(&d, &joint, a),
                "{what}: agent {a}"
            );
        }
    }
}

fn bundled(name: &str) -> Domain {
    let path = domain(name);
    parse_domain(name, &std::fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn bundled_multi_agent_domains_split_exactly() {
    for name in ["rovers.dom", "workshop2.dom", "satellites.dom"] {
        for n in 1..=3 {
            check_exact(name, bundled(name), n, Semantics::Forall, 150);
        }
        check_exact(name, bundled(name), 2, Semantics::Sequential, 100);
    }
}

#[test]
fn generated_families_split_exactly() {
    for family in ["rovers", "workshop", "satellites"] {
        for coupling in ["none", "chain", "star"] {
            for k in [1, 2, 4] {
                let what = format!("{family} K={k} {coupling}");
                let d = generated_domain(family, k, coupling);
                for n in 1..=2 {
                    check_exact(&what, d.clone(), n, Semantics::Forall, 60);
                }
            }
        }
    }
}

/// An agent that owns none of the variables its operators touch, the audit's domain: its
/// part compiles to `true` under the instance that makes it act, and it must still be
/// told to act. (Before, no entry stood for such an instance, the agent stayed idle and
/// `go`, in the joint plan, was executed by no one.)
#[test]
fn an_agent_that_owns_no_variable_still_acts() {
    let d = parse_domain(
        "owned-elsewhere.dom",
        "(make-var :name x :values (a b) :agent a1)\n\
         (make-op :name go :prec (x=a) :post (x=b) :agent a2)\n\
         (make-op :name back :prec (x=b) :post (x=a) :agent a1)\n",
    )
    .unwrap();
    for semantics in [Semantics::Forall, Semantics::Sequential] {
        for n in 1..=3 {
            check_exact("owned elsewhere", d.clone(), n, semantics, 40);
        }
    }
}

proptest! {
    #![proptest_config(config())]

    /// Random small domains of up to three agents, some variables owned by an agent other
    /// than their writers': the split is exact and every agent executes its own share.
    #[test]
    fn random_multi_agent_domains_split_exactly(
        g in gen_domain().prop_map(|g| GenDomain { agents: true, ..g }),
        n in 1u32..=3,
        sequential in any::<bool>(),
    ) {
        let text = g.text();
        let d = parse_domain("random.dom", &text)
            .map_err(|e| TestCaseError::fail(format!("does not parse: {e}\n{text}")))?;
        let semantics = if sequential { Semantics::Sequential } else { Semantics::Forall };
        check_exact(&format!("random n={n} {semantics:?}\n{text}"), d, n, semantics, 40);
    }
}
