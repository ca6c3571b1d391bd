//! The encoding's unit tests: the paper's clauses, and write trees against the plain
//! encoding and against the search baseline.

use super::*;
use crate::parse::parse_domain;

fn paper() -> Domain {
    parse_domain(
        "paper.dom",
        "(make-op :name do[a->b] :prec (at=a) :post (at=b))\n\
         (make-op :name do[b->a] :prec (at=b) :post (at=a))",
    )
    .unwrap()
}

#[test]
fn papers_example_has_the_papers_clauses() {
    let d = paper();
    let enc = encode(&d, 2, Semantics::Forall);
    let mut shown: Vec<String> = enc
        .clauses
        .iter()
        .map(|c| {
            c.iter()
                .map(|&l| enc.lit_name(&d, l))
                .collect::<Vec<_>>()
                .join(" | ")
        })
        .collect();
    shown.sort();
    // Per level: two precondition, two effect, two frame and one exclusion clause. The
    // paper's disjunct (or do[a->b]_i=f (and at_i=a at_{i+1}=b)) gives the first two.
    let mut want = Vec::new();
    for i in 0..2 {
        let j = i + 1;
        want.push(format!("at@{i}=a | do[a->b]@{i}=f"));
        want.push(format!("at@{j}=b | do[a->b]@{i}=f"));
        want.push(format!("at@{i}=b | do[b->a]@{i}=f"));
        want.push(format!("at@{j}=a | do[b->a]@{i}=f"));
        want.push(format!(
            "at@{i}=b | at@{j}=a | do[a->b]@{i}=t | do[b->a]@{i}=t"
        ));
        want.push(format!(
            "at@{i}=a | at@{j}=b | do[a->b]@{i}=t | do[b->a]@{i}=t"
        ));
        want.push(format!("do[a->b]@{i}=f | do[b->a]@{i}=f"));
    }
    want.sort();
    assert_eq!(shown, want);
}

#[test]
fn simplify_drops_tautologies_and_subsumed_clauses() {
    let l = |var, value| Lit { var, value };
    let sizes = [2, 3];
    let out = simplify(
        vec![
            vec![l(0, 0), l(1, 2)],
            vec![l(1, 2), l(0, 0), l(0, 1)], // tautology on var 0
            vec![l(1, 0), l(1, 1), l(1, 2)], // tautology on var 1
            vec![l(1, 2)],
            vec![l(0, 1), l(1, 0)],
            vec![l(1, 0), l(0, 1)], // duplicate
        ],
        &sizes,
    );
    assert_eq!(out, vec![vec![l(1, 2)], vec![l(0, 1), l(1, 0)]]);
}

#[test]
fn variable_numbering_round_trips() {
    let d = paper();
    let enc = encode(&d, 3, Semantics::Sequential);
    for x in 0..enc.num_vars() as u32 {
        let back = match enc.kind(x) {
            VarKind::State { var, level } => enc.state(var, level),
            VarKind::Action { op, level } => enc.action(op, level),
            VarKind::Write { .. } | VarKind::Acting { .. } => {
                unreachable!("the paper's domain has no agents")
            }
        };
        assert_eq!(back, x);
    }
    assert_eq!(enc.num_vars(), 4 + 6);
}

/// With both kinds of tree, every variable still maps to its kind and back: write nodes
/// after the actions, acting nodes after the write nodes, each level by level.
#[test]
fn variable_numbering_round_trips_with_both_trees() {
    let d = relay(WRITE_TREE_AGENTS);
    let enc = encode(&d, 3, Semantics::Sequential);
    assert!(!enc.write_nodes.is_empty() && !enc.acting_nodes.is_empty());
    let (mut writes, mut actings) = (0, 0);
    for x in 0..enc.num_vars() as u32 {
        let back = match enc.kind(x) {
            VarKind::State { var, level } => enc.state(var, level),
            VarKind::Action { op, level } => enc.action(op, level),
            VarKind::Write { node, level, var } => {
                writes += 1;
                assert_eq!(var, enc.write_nodes[node as usize].var);
                enc.write(node, level)
            }
            VarKind::Acting { node, level } => {
                actings += 1;
                assert!(level < 3);
                enc.acting(node, level)
            }
        };
        assert_eq!(back, x);
    }
    assert_eq!(writes, 3 * enc.write_nodes.len());
    assert_eq!(actings, 3 * enc.acting_nodes.len());
}

fn relay(agents: usize) -> Domain {
    relay_domain(agents)
}

fn satisfies(enc: &Encoding, alpha: &[u16]) -> bool {
    enc.clauses
        .iter()
        .all(|c| c.iter().any(|l| alpha[l.var as usize] == l.value))
}

#[test]
fn write_trees_go_to_variables_that_enough_agents_write() {
    // One agent fewer than the rule asks: nothing changes.
    let few = relay(WRITE_TREE_AGENTS - 1);
    let enc = encode(&few, 2, Semantics::Forall);
    assert!(enc.write_nodes.is_empty());
    assert_eq!(enc, encode_without_write_trees(&few, 2, Semantics::Forall));
    // Enough: one tree over relay's two writers per agent.
    let many = relay(WRITE_TREE_AGENTS);
    let enc = encode(&many, 2, Semantics::Forall);
    assert_eq!(enc.write_nodes.len(), 2 * WRITE_TREE_AGENTS - 1);
    assert_eq!(
        enc.write_nodes.last().unwrap().writers as usize,
        2 * WRITE_TREE_AGENTS
    );
    // Three agents, with trees from three on: five nodes over relay's six writers,
    // each agent's pair below one of them, the root over all six.
    let d = relay(3);
    let enc = encode_with_write_trees_from(&d, 2, Semantics::Forall, 3);
    assert_eq!(enc.write_nodes.len(), 5);
    let relay = d.var_by_name("relay").unwrap();
    assert!(enc.write_nodes.iter().all(|n| n.var == relay));
    let root = enc.write_nodes.last().unwrap();
    assert_eq!(root.writers, 6);
    for a in 1..=3 {
        let (acq, rel) = (
            d.op_by_name(&format!("acquire[{a}]")).unwrap(),
            d.op_by_name(&format!("release[{a}]")).unwrap(),
        );
        assert!(enc
            .write_nodes
            .iter()
            .any(|n| n.writers == 2 && n.first == acq && n.last == rel));
    }
    // Their variables come after the actions, level by level, and name themselves.
    for level in 0..2 {
        for node in 0..5 {
            let x = enc.write(node, level);
            assert_eq!(
                enc.kind(x),
                VarKind::Write {
                    var: relay,
                    node,
                    level
                }
            );
            assert_eq!(enc.domain_sizes[x as usize], 2);
        }
    }
    assert_eq!(enc.num_vars(), 3 * 5 + 2 * 7 + 2 * 5);
    assert_eq!(
        enc.var_name(&d, enc.write(4, 1)),
        "written(relay:acquire[1]..release[3])@1"
    );
    // No clause names all six writers any more; the plain frame clauses did.
    let writers = |c: &Vec<Lit>| {
        c.iter()
            .filter(|l| matches!(enc.kind(l.var), VarKind::Action { .. }) && l.value == TRUE)
            .count()
    };
    assert!(enc.clauses.iter().all(|c| writers(c) <= 2));
    let plain = encode_without_write_trees(&d, 2, Semantics::Forall);
    assert!(plain.clauses.iter().any(|c| c.len() >= 6));
}

/// Every model of `plain` extends to exactly one model of `with` (which has the same
/// variables first, then tree nodes), and every model of `with` restricts to a model of
/// `plain`: the same plans, one for one. Checked by enumerating every assignment, of
/// binary variables only. Returns how many models `plain` has.
fn same_models(with: &Encoding, plain: &Encoding, what: &str) -> usize {
    let base = plain.num_vars();
    assert!(with.num_vars() > base, "{what}: no tree");
    assert_eq!(with.domain_sizes[..base], plain.domain_sizes[..]);
    assert!(with.domain_sizes.iter().all(|&s| s == 2));
    let extra = with.num_vars() - base;
    let mut plain_models = 0;
    for bits in 0u64..1 << base {
        let mut alpha: Vec<u16> = (0..base).map(|x| (bits >> x & 1) as u16).collect();
        let is_plain_model = satisfies(plain, &alpha);
        plain_models += usize::from(is_plain_model);
        alpha.resize(with.num_vars(), 0);
        let extensions = (0u64..1 << extra)
            .filter(|aux| {
                for j in 0..extra {
                    alpha[base + j] = (aux >> j & 1) as u16;
                }
                satisfies(with, &alpha)
            })
            .count();
        assert_eq!(
            extensions,
            usize::from(is_plain_model),
            "{what}: assignment {bits:#b}"
        );
    }
    plain_models
}

/// Write trees keep the models one for one ([`same_models`]): 17 variables of the plain
/// encoding at one level, times 5 nodes, for both semantics.
#[test]
fn write_trees_keep_the_models_one_for_one() {
    let d = relay(3);
    for semantics in [Semantics::Forall, Semantics::Sequential] {
        let with = encode_with_write_trees_from(&d, 1, semantics, 3);
        let plain = encode_without_write_trees(&d, 1, semantics);
        let models = same_models(&with, &plain, &format!("{semantics:?}"));
        assert!(models > 1, "a test with models to compare");
    }
}

/// Compiled with write trees, the plan answers as the search baseline does, which knows
/// nothing of encodings: three and four agents with trees from three on (compiled as
/// `UniversalPlan::compile` would, agent-aligned tries included), and the rule's own
/// threshold through `UniversalPlan::compile`; both semantics, n = 2.
#[test]
fn write_trees_answer_as_the_search_baseline_does() {
    use crate::compile::{compile_with_agents, CompileOptions};
    use crate::query::Answer;
    use crate::universal::UniversalPlan;
    use rand::SeedableRng;
    let combined = |a: Answer| match a {
        Answer::Plan(p) => Some(p.combined),
        Answer::Unreachable => None,
    };
    for semantics in [Semantics::Forall, Semantics::Sequential] {
        let mut plans = Vec::new();
        for agents in [3, 4] {
            let d = relay(agents);
            let encoding = encode_with_write_trees_from(&d, 2, semantics, 3);
            assert!(!encoding.write_nodes.is_empty());
            let groups = crate::distribute::clause_groups(&d, &encoding);
            let c = compile_with_agents(&encoding, &CompileOptions::default(), groups);
            plans.push(UniversalPlan {
                domain: d,
                encoding,
                dnnf: c.dnnf,
                keep_zero_leaves: false,
                seed: 0,
                stats: c.stats,
            });
        }
        let d = relay(WRITE_TREE_AGENTS);
        let plan = UniversalPlan::compile(d, 2, semantics, &Default::default()).unwrap();
        assert!(!plan.encoding.write_nodes.is_empty());
        plans.push(plan);
        for plan in &plans {
            let search = plan.search();
            let mut eval = plan.evaluator();
            let mut reachable = 0;
            let mut rng = rand::rngs::StdRng::seed_from_u64(5);
            for _ in 0..60 {
                let q = crate::query::Query::random(&plan.domain, 0.4, &mut rng);
                let want = combined(search.answer(&q));
                reachable += usize::from(want.is_some());
                assert_eq!(combined(eval.evaluate(&q)), want, "{semantics:?} {q:?}");
            }
            assert!(
                reachable > 5 && reachable < 60,
                "{reachable} of 60 reachable"
            );
        }
    }
}

/// Three agents with a switch each (two operators), and a fourth with one operator.
fn switches() -> Domain {
    let mut text = String::new();
    for a in ["a", "b", "c"] {
        text += &format!(
            "(make-var :name x-{a} :values (f t) :agent {a})\n\
             (make-op :name on-{a} :prec (x-{a}=f) :post (x-{a}=t) :agent {a})\n\
             (make-op :name off-{a} :prec (x-{a}=t) :post (x-{a}=f) :agent {a})\n"
        );
    }
    text += "(make-var :name lamp :values (off on) :agent d)\n\
             (make-op :name light :prec (lamp=off) :post (lamp=on) :agent d)\n";
    parse_domain("switches.dom", &text).unwrap()
}

/// Under `sequential`, the operators of different agents are kept apart by the acting
/// tree and not pairwise; within an agent the pairs stay; `forall`, and domains of one
/// agent, are encoded as before.
#[test]
fn the_acting_tree_replaces_exclusions_across_agents() {
    let d = switches();
    let enc = encode(&d, 2, Semantics::Sequential);
    // Blocks a, b, c (two operators each; `light` alone is its own child), joins over
    // [a, b] and [c, reset], and the top without a variable.
    assert_eq!(enc.acting_nodes.len(), 5, "{:?}", enc.acting_nodes);
    assert_eq!(enc.num_vars(), 3 * 4 + 2 * 7 + 2 * 5);
    let names: Vec<String> = (0..5).map(|j| enc.var_name(&d, enc.acting(j, 1))).collect();
    assert_eq!(
        names,
        [
            "acting(on-a..off-a)@1",
            "acting(on-b..off-b)@1",
            "acting(on-c..off-c)@1",
            "acting(on-a..off-b)@1",
            "acting(on-c..light)@1"
        ]
    );
    let agent_of = |x: CnfVar| match enc.kind(x) {
        VarKind::Action { op, .. } => Some(d.operators[op].agent),
        _ => None,
    };
    let shown = |c: &Vec<Lit>| {
        c.iter()
            .map(|&l| enc.lit_name(&d, l))
            .collect::<Vec<_>>()
            .join(" | ")
    };
    // Exclusion clauses `o=f ∨ p=f` between two operators.
    let op_pairs = |enc: &Encoding| -> Vec<Vec<Lit>> {
        enc.clauses
            .iter()
            .filter(|c| {
                c.len() == 2
                    && c.iter().all(|l| {
                        matches!(enc.kind(l.var), VarKind::Action { .. }) && l.value == FALSE
                    })
            })
            .cloned()
            .collect()
    };
    let pairs = op_pairs(&enc);
    assert!(
        pairs
            .iter()
            .all(|c| agent_of(c[0].var) == agent_of(c[1].var)),
        "{:?}",
        pairs.iter().map(&shown).collect::<Vec<_>>()
    );
    assert_eq!(pairs.len(), 2 * 3, "on-X with off-X, per agent and level");
    // Clauses are sorted by variable: actions before tree nodes.
    let all: Vec<String> = enc.clauses.iter().map(shown).collect();
    for want in [
        "acting(on-a..off-a)@0=f | acting(on-b..off-b)@0=f",
        "acting(on-a..off-b)@0=f | acting(on-c..light)@0=f",
        "light@0=f | acting(on-c..off-c)@0=f",
        "on-a@0=t | off-a@0=t | acting(on-a..off-a)@0=f",
    ] {
        assert!(all.iter().any(|c| c == want), "no clause {want}: {all:#?}");
    }
    // The plain encoding had a pair for every two operators: 7 · 6 ÷ 2 per level.
    let plain = encode_without_write_trees(&d, 2, Semantics::Sequential);
    assert_eq!(op_pairs(&plain).len(), 2 * 21);
    // Under `forall` only interfering pairs exclude each other: on-X with off-X, the
    // very pairs the tree left.
    let forall = encode(&d, 2, Semantics::Forall);
    assert!(forall.acting_nodes.is_empty());
    assert_eq!(op_pairs(&forall), pairs);
    assert_eq!(forall, encode_without_write_trees(&d, 2, Semantics::Forall));
    let one_agent = parse_domain(
        "one.dom",
        "(make-var :name x :values (f t) :agent a)\n\
         (make-op :name on :prec (x=f) :post (x=t) :agent a)\n\
         (make-op :name off :prec (x=t) :post (x=f) :agent a)\n",
    )
    .unwrap();
    assert!(encode(&one_agent, 2, Semantics::Sequential)
        .acting_nodes
        .is_empty());
}

/// The acting tree keeps the models one for one ([`same_models`]): 15 variables of the
/// plain encoding at one level, times 5 nodes.
#[test]
fn the_acting_tree_keeps_the_models_one_for_one() {
    let d = switches();
    let with = encode_with_trees(&d, 1, Semantics::Sequential, None, Some(2));
    let plain = encode_without_write_trees(&d, 1, Semantics::Sequential);
    assert_eq!(with.acting_nodes.len(), 5);
    let models = same_models(&with, &plain, "sequential");
    assert!(models > 1, "a test with models to compare");
}

/// Compiled with the acting tree, whole and split per agent, the plan answers as the
/// search baseline does (the generated families are checked against the oracle in the
/// end-to-end tests, `tests/generated.rs`).
#[test]
fn the_acting_tree_answers_as_the_search_baseline_does() {
    use crate::distribute::Distribution;
    use crate::query::{Answer, Query, INFINITE};
    use crate::universal::UniversalPlan;
    use rand::SeedableRng;
    let d = switches();
    let opts = Default::default();
    let plan = UniversalPlan::compile(d.clone(), 3, Semantics::Sequential, &opts).unwrap();
    assert!(!plan.encoding.acting_nodes.is_empty());
    let dist = Distribution::compile(d, 3, Semantics::Sequential, &opts).unwrap();
    let (search, mut eval) = (plan.search(), plan.evaluator());
    let mut rng = rand::rngs::StdRng::seed_from_u64(9);
    let mut reachable = 0;
    for _ in 0..80 {
        let q = Query::random(&plan.domain, 0.5, &mut rng);
        let want = match search.answer(&q) {
            Answer::Plan(p) => Some(p.combined),
            Answer::Unreachable => None,
        };
        reachable += usize::from(want.is_some());
        let got = match eval.evaluate(&q) {
            Answer::Plan(p) => Some(p.combined),
            Answer::Unreachable => None,
        };
        assert_eq!(got, want, "{q:?}");
        let root = dist.evaluate(&q)[dist.root].cost;
        assert_eq!(
            (root != INFINITE).then_some(root),
            want,
            "distributed {q:?}"
        );
    }
    assert!(
        reachable > 5 && reachable < 80,
        "{reachable} of 80 reachable"
    );
}
