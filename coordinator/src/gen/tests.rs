use super::*;
use std::collections::HashSet;
use uplan_compiler::domain::{Domain, Semantics, ValueId};
use uplan_compiler::parse::parse_domain;

const KS: [usize; 5] = [1, 2, 3, 8, 64];

fn gen(name: &str, k: usize, c: Coupling, seed: u64) -> (String, Domain) {
    let text = generate(name, k, c, seed).unwrap_or_else(|e| panic!("{name} {k} {c}: {e}"));
    let d = parse_domain("gen.dom", &text)
        .unwrap_or_else(|e| panic!("{name} {k} {c} does not parse: {e}\n{text}"));
    (text, d)
}

fn shared(d: &Domain) -> Vec<usize> {
    (0..d.variables.len()).filter(|&v| d.is_shared(v)).collect()
}

/// The agents whose operators mention `var`.
fn users(d: &Domain, var: usize) -> BTreeSet<usize> {
    d.operators
        .iter()
        .filter(|o| o.mentions(var))
        .map(|o| o.agent.unwrap())
        .collect()
}

#[test]
fn every_family_coupling_and_size_parses_with_the_promised_sharing() {
    for &fam in FAMILIES {
        for c in Coupling::ALL {
            for k in KS {
                let what = format!("{fam} K={k} {c}");
                let (_, d) = gen(fam, k, c, 0);
                assert_eq!(d.name.as_deref(), Some(format!("{fam}-{k}-{c}").as_str()));
                let names: Vec<String> = (0..k).map(|i| format!("a{i}")).collect();
                assert_eq!(d.agents, names, "{what}");
                for v in &d.variables {
                    assert!(v.agent.is_some(), "{what}: {} has no agent", v.name);
                    assert!((2..=3).contains(&v.values.len()), "{what}: {}", v.name);
                }
                for o in &d.operators {
                    assert!(o.agent.is_some(), "{what}: {} has no agent", o.name);
                }
                // Every agent has operators and variables of its own.
                for a in 0..k {
                    assert!(d.operators.iter().any(|o| o.agent == Some(a)), "{what}");
                    assert!(d.variables.iter().any(|v| v.agent == Some(a)), "{what}");
                }
                let sh = shared(&d);
                let effective = if k == 1 { Coupling::None } else { c };
                match effective {
                    Coupling::None => {
                        assert!(sh.is_empty(), "{what}: shared {sh:?}");
                        assert!((0..d.operators.len()).all(|o| d.is_private(o)), "{what}");
                    }
                    Coupling::Chain => {
                        assert_eq!(sh.len(), k - 1, "{what}");
                        // Link j is shared by exactly aj and aj+1, and owned by aj.
                        for j in 0..k - 1 {
                            let name = format!("{}-a{j}-a{}", spec(fam).resource, j + 1);
                            let v = d.var_by_name(&name).expect(&name);
                            assert!(sh.contains(&v), "{what}: {name}");
                            assert_eq!(users(&d, v), BTreeSet::from([j, j + 1]), "{what}");
                            assert_eq!(d.variables[v].agent, Some(j), "{what}");
                        }
                    }
                    Coupling::Star => {
                        assert_eq!(sh.len(), 1, "{what}");
                        for &v in &sh {
                            let u = users(&d, v);
                            assert!(u.contains(&0), "{what}: agent 0 does not mention it");
                            assert_eq!(u.len(), k, "{what}: every agent uses the hub");
                            assert_eq!(d.variables[v].agent, Some(0), "{what}");
                        }
                    }
                }
                if c == Coupling::Star && k > 1 {
                    let v = sh[0];
                    assert!(
                        d.operators
                            .iter()
                            .any(|o| o.agent == Some(0) && o.mentions(v)),
                        "{what}"
                    );
                }
            }
        }
    }
}

fn spec(name: &str) -> &'static FamilySpec {
    FAMILY_SPECS.iter().find(|f| f.name == name).unwrap()
}

#[test]
fn sizes_grow_linearly_and_per_agent_size_is_constant() {
    for &fam in FAMILIES {
        for c in Coupling::ALL {
            let counts: Vec<(usize, usize, usize)> = KS
                .iter()
                .map(|&k| {
                    let (_, d) = gen(fam, k, c, 0);
                    (k, d.variables.len(), d.operators.len())
                })
                .collect();
            // Exactly affine for K >= 2: the slope from K=2..3 predicts K=8 and K=64.
            let (_, v2, o2) = counts[1];
            let (_, v3, o3) = counts[2];
            let (dv, dop) = (v3 - v2, o3 - o2);
            assert!(dv > 0 && dop > 0, "{fam} {c}");
            for &(k, v, o) in &counts[1..] {
                assert_eq!(v, v2 + dv * (k - 2), "{fam} {c} vars at K={k}: {counts:?}");
                assert_eq!(o, o2 + dop * (k - 2), "{fam} {c} ops at K={k}: {counts:?}");
            }
            // K=1 is the same domain shape whatever the coupling.
            let (_, none1) = gen(fam, 1, Coupling::None, 0);
            let (_, d1) = gen(fam, 1, c, 0);
            assert_eq!(d1.variables, none1.variables, "{fam} {c}");
            assert_eq!(d1.operators, none1.operators, "{fam} {c}");
            // Per agent: at most 5 owned variables and 10 operators, whatever K.
            let mut widest = Vec::new();
            for k in [3, 8, 64] {
                let (_, d) = gen(fam, k, c, 0);
                let ops_of = |a| d.operators.iter().filter(|o| o.agent == Some(a)).count();
                let vars_of = |a| d.variables.iter().filter(|v| v.agent == Some(a)).count();
                let max_ops = (0..k).map(ops_of).max().unwrap();
                let max_vars = (0..k).map(vars_of).max().unwrap();
                assert!(max_ops <= 10 && max_vars <= 5, "{fam} {c} K={k}");
                widest.push((max_vars, max_ops));
            }
            assert!(
                widest.windows(2).all(|w| w[0] == w[1]),
                "{fam} {c}: {widest:?}"
            );
        }
    }
}

#[test]
fn output_is_deterministic_and_the_seed_changes_only_costs_and_choices() {
    for &fam in FAMILIES {
        for c in Coupling::ALL {
            let (a, da) = gen(fam, 8, c, 7);
            let (b, _) = gen(fam, 8, c, 7);
            assert_eq!(a, b, "{fam} {c}");
            let mut differs = false;
            for seed in [0, 1, 2, 3, u64::MAX] {
                let (t, d) = gen(fam, 8, c, seed);
                differs |= t != a;
                assert_eq!(d.variables, da.variables, "{fam} {c} seed {seed}");
                let names = |d: &Domain| -> Vec<String> {
                    d.operators.iter().map(|o| o.name.clone()).collect()
                };
                assert_eq!(names(&d), names(&da), "{fam} {c} seed {seed}");
                assert_eq!(shared(&d), shared(&da), "{fam} {c} seed {seed}");
            }
            assert!(differs, "{fam} {c}: the seed changes nothing");
        }
    }
}

#[test]
fn an_agent_does_not_depend_on_how_many_agents_there_are() {
    for &fam in FAMILIES {
        let (_, small) = gen(fam, 2, Coupling::Star, 5);
        let (_, large) = gen(fam, 64, Coupling::Star, 5);
        for o in small.operators.iter() {
            let p = &large.operators[large.op_by_name(&o.name).unwrap()];
            assert_eq!(o.cost, p.cost, "{fam}: {}", o.name);
        }
    }
}

/// Explore every state reachable from the all-first-values state with one operator at
/// a time; check `inv` in each and report whether `goal` held in any.
fn explore(
    d: &Domain,
    inv: impl Fn(&[ValueId]) -> bool,
    goal: impl Fn(&[ValueId]) -> bool,
) -> bool {
    let start = vec![0 as ValueId; d.variables.len()];
    let mut seen = HashSet::from([start.clone()]);
    let mut todo = vec![start];
    let mut reached = false;
    while let Some(s) = todo.pop() {
        assert!(inv(&s), "invariant broken in {s:?}");
        reached |= goal(&s);
        for o in &d.operators {
            if o.applicable(&s) {
                let mut t = s.clone();
                for a in &o.post {
                    t[a.var] = a.value;
                }
                if seen.insert(t.clone()) {
                    todo.push(t);
                }
            }
        }
    }
    reached
}

#[test]
fn every_agent_can_finish_its_mission_and_the_hub_is_exclusive() {
    for &fam in FAMILIES {
        let f = spec(fam);
        for c in Coupling::ALL {
            let (_, d) = gen(fam, 3, c, 11);
            let missions: Vec<(usize, ValueId)> = (0..3)
                .map(|i| {
                    let v = d.var_by_name(&format!("{}-a{i}", f.mission.0)).unwrap();
                    (v, d.value_by_name(v, f.mission.1).unwrap())
                })
                .collect();
            let flags: Vec<usize> = (0..3)
                .filter_map(|i| d.var_by_name(&format!("has-{}-a{i}", f.resource)))
                .collect();
            let hub = d.var_by_name(f.resource);
            // Under star, exactly one of "the hub is free" and "aI holds it" holds.
            let inv = |s: &[ValueId]| match hub {
                Some(h) => {
                    let held = flags.iter().filter(|&&v| s[v] == 1).count();
                    held + usize::from(s[h] == 0) == 1
                }
                None => true,
            };
            let done = explore(&d, inv, |s| missions.iter().all(|&(v, c)| s[v] == c));
            assert!(done, "{fam} {c}: the joint mission is unreachable");
        }
    }
}

#[test]
fn generated_domains_compile_and_the_plan_agrees_with_search() {
    use uplan_compiler::compile::CompileOptions;
    use uplan_compiler::query::{Answer, Query};
    use uplan_compiler::universal::UniversalPlan;
    for &fam in FAMILIES {
        for c in [Coupling::Chain, Coupling::Star] {
            let (_, d) = gen(fam, 2, c, 3);
            let plan = UniversalPlan::compile(d, 2, Semantics::Forall, &CompileOptions::default())
                .unwrap();
            let mut eval = plan.evaluator();
            let search = plan.search();
            let dom = &plan.domain;
            for v in 0..dom.variables.len() {
                for c in 0..dom.variables[v].values.len() {
                    let mut goal = vec![None; dom.variables.len()];
                    goal[v] = Some(c as ValueId);
                    let q = Query {
                        state: vec![0; dom.variables.len()],
                        goal,
                    };
                    let cost = |a: Answer| match a {
                        Answer::Plan(p) => Some(p.cost),
                        Answer::Unreachable => None,
                    };
                    assert_eq!(cost(eval.evaluate(&q)), cost(search.answer(&q)), "{fam}");
                }
            }
        }
    }
}

#[test]
fn bad_requests_are_refused_clearly() {
    let e = generate("blocks", 2, Coupling::Chain, 0).unwrap_err();
    assert!(
        e.contains("unknown domain family 'blocks'") && e.contains("rovers"),
        "{e}"
    );
    let e = generate("rovers", 0, Coupling::Chain, 0).unwrap_err();
    assert!(e.contains("at least 1"), "{e}");
    let e = generate("rovers", 257, Coupling::Chain, 0).unwrap_err();
    assert!(e.contains("at most 256"), "{e}");
    assert!(generate("rovers", 256, Coupling::Chain, 0).is_ok());
    let e = "ring".parse::<Coupling>().unwrap_err();
    assert_eq!(e, "unknown coupling 'ring' (expected none, chain or star)");
    for c in Coupling::ALL {
        assert_eq!(c.name().parse::<Coupling>(), Ok(c));
    }
}

#[derive(clap::Parser)]
struct Cli {
    #[command(flatten)]
    gen: GenArgs,
}

#[test]
fn run_writes_the_file_atomically_and_reports_errors() {
    use clap::Parser as _;
    let scratch = crate::sink::Dir::new("gen-test");
    let dir = scratch.0.clone();
    let path = dir.join("sat.dom");
    let cli = Cli::try_parse_from([
        "t",
        "satellites",
        "--agents",
        "3",
        "--coupling",
        "star",
        "--seed",
        "4",
        "-o",
        path.to_str().unwrap(),
    ])
    .unwrap();
    run(&cli.gen).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    assert_eq!(text, generate("satellites", 3, Coupling::Star, 4).unwrap());
    assert!(text.contains("(domain satellites-3-star)"));
    let left: Vec<_> = std::fs::read_dir(&dir).unwrap().collect();
    assert_eq!(left.len(), 1, "a temporary file was left behind");

    let defaults = Cli::try_parse_from(["t", "rovers"]).unwrap().gen;
    assert_eq!(
        (defaults.agents, defaults.coupling.as_str(), defaults.seed),
        (2, "chain", 0)
    );
    assert!(defaults.output.is_none());

    let mut bad = cli.gen.clone();
    bad.coupling = "ring".into();
    let e = run(&bad).unwrap_err();
    assert!(
        e.is_invalid_input() && e.to_string().contains("ring"),
        "{e}"
    );
    let mut bad = cli.gen.clone();
    bad.name = "nope".into();
    assert!(run(&bad).unwrap_err().is_invalid_input());
    let mut bad = cli.gen.clone();
    bad.output = Some(dir.join("missing-dir").join("x.dom"));
    assert!(!run(&bad).unwrap_err().is_invalid_input());
}
