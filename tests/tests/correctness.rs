//! Correctness of universal(n) plans against an independent brute-force oracle
//! (`oracle.rs`, SPEC §2).
//!
//! * every bundled `domains/*.dom`, n = 1..=3, both semantics: the DNNF evaluator (and, on a
//!   smaller sample, the search baseline) agrees with the oracle on status and on the optimal
//!   `(cost, secondary)` pair, and every returned plan validates step by step;
//! * the same with `keep_zero_leaves` for n = 1..=2;
//! * the paper's worked example;
//! * (the oracle itself, on hand-computed optima, is checked in `oracle_cases.rs`);
//! * proptest: random small domains written as `.dom` text and parsed.

mod oracle;

use std::fmt::Write as _;
use std::path::PathBuf;
use std::time::Instant;

use oracle::{validate, Key, Model, Oracle};
use proptest::prelude::*;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use uplan_compiler::compile::CompileOptions;
use uplan_compiler::domain::{Domain, Semantics};
use uplan_compiler::parse::parse_domain;
use uplan_compiler::prune;
use uplan_compiler::query::{Answer, Query};
use uplan_compiler::universal::UniversalPlan;
use uplan_tests::random_domain::{check_parsed, config, gen_domain};

const SEMANTICS: [Semantics; 2] = [Semantics::Forall, Semantics::Sequential];
/// State spaces up to this size are checked exhaustively; larger ones are sampled.
const EXHAUSTIVE_STATES: u128 = 5000;
const SAMPLED_STATES: usize = 300;

// ---------------------------------------------------------------------------------------
// Helpers
// ---------------------------------------------------------------------------------------

fn domains_dir() -> PathBuf {
    match std::env::var_os("UPLAN_TEST_DOMAINS") {
        Some(d) => PathBuf::from(d),
        None => PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../domains"),
    }
}

/// `(file name, text)` of every `*.dom` in the domains directory, sorted by name.
fn bundled_domains() -> Vec<(String, String)> {
    let dir = domains_dir();
    let mut out: Vec<(String, String)> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", dir.display()))
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "dom"))
        .map(|p| {
            let text = std::fs::read_to_string(&p)
                .unwrap_or_else(|e| panic!("cannot read {}: {e}", p.display()));
            (p.file_name().unwrap().to_string_lossy().into_owned(), text)
        })
        .collect();
    out.sort();
    assert!(
        out.len() >= 7,
        "expected at least 7 .dom files in {}, found {}: {:?}",
        dir.display(),
        out.len(),
        out.iter().map(|(n, _)| n).collect::<Vec<_>>()
    );
    out
}

fn sem_name(s: Semantics) -> &'static str {
    match s {
        Semantics::Forall => "forall",
        Semantics::Sequential => "sequential",
    }
}

fn show_state(d: &Domain, s: &[u16]) -> String {
    d.variables
        .iter()
        .zip(s)
        .map(|(v, &c)| format!("{}={}", v.name, v.values[c as usize]))
        .collect::<Vec<_>>()
        .join(",")
}

fn show_goal(d: &Domain, g: &[Option<u16>]) -> String {
    let parts: Vec<String> = d
        .variables
        .iter()
        .zip(g)
        .filter_map(|(v, c)| c.map(|c| format!("{}={}", v.name, v.values[c as usize])))
        .collect();
    if parts.is_empty() {
        "(empty)".into()
    } else {
        parts.join(",")
    }
}

fn show_actions(d: &Domain, acts: &[(u32, usize)]) -> String {
    let parts: Vec<String> = acts
        .iter()
        .map(|&(l, o)| match d.operators.get(o) {
            Some(op) => format!("{l}:{}", op.name),
            None => format!("{l}:#{o}?"),
        })
        .collect();
    format!("[{}]", parts.join(" "))
}

/// Compare one answer with the oracle's optimum. `who` names the answering component.
fn check_answer(
    who: &str,
    plan: &UniversalPlan,
    model: &Model,
    q: &Query,
    expected: Option<Key>,
    got: &Answer,
) -> Result<(), String> {
    let d = &plan.domain;
    let n = plan.levels();
    let ctx = || {
        format!(
            "{who}: n={n} semantics={} state={} goal={}",
            sem_name(plan.semantics()),
            show_state(d, &q.state),
            show_goal(d, &q.goal)
        )
    };
    match (expected, got) {
        (None, Answer::Unreachable) => Ok(()),
        (None, Answer::Plan(p)) => Err(format!(
            "{}: oracle says unreachable, got plan {} cost {}",
            ctx(),
            show_actions(d, &p.actions),
            p.cost
        )),
        (Some(k), Answer::Unreachable) => Err(format!(
            "{}: got unreachable, oracle optimum is (cost {}, secondary {})",
            ctx(),
            k.0,
            k.1
        )),
        (Some(k), Answer::Plan(p)) => {
            let valid = validate(model, n, &q.state, &q.goal, &p.actions).map_err(|e| {
                format!(
                    "{}: invalid plan {}: {e}",
                    ctx(),
                    show_actions(d, &p.actions)
                )
            })?;
            let sum: u64 = p.actions.iter().map(|&(_, o)| d.operators[o].cost).sum();
            if p.cost != sum {
                return Err(format!(
                    "{}: plan {} reports cost {} but its operators cost {sum}",
                    ctx(),
                    show_actions(d, &p.actions),
                    p.cost
                ));
            }
            if valid != k {
                return Err(format!(
                    "{}: plan {} has (cost {}, secondary {}), oracle optimum is (cost {}, secondary {})",
                    ctx(),
                    show_actions(d, &p.actions),
                    valid.0,
                    valid.1,
                    k.0,
                    k.1
                ));
            }
            let split = plan.cost_model().split(p.combined);
            if split != valid {
                return Err(format!(
                    "{}: plan {} has combined cost {} which splits into {split:?}, expected {valid:?}",
                    ctx(),
                    show_actions(d, &p.actions),
                    p.combined
                ));
            }
            Ok(())
        }
    }
}

fn random_goal(rng: &mut StdRng, radix: &[u16], max_vars: usize) -> Vec<Option<u16>> {
    let mut goal = vec![None; radix.len()];
    if radix.is_empty() {
        return goal;
    }
    let k = rng.gen_range(1..=max_vars.min(radix.len()));
    let mut vars: Vec<usize> = (0..radix.len()).collect();
    for i in 0..k {
        let j = rng.gen_range(i..vars.len());
        vars.swap(i, j);
        goal[vars[i]] = Some(rng.gen_range(0..radix[vars[i]]));
    }
    goal
}

/// How much to check for one compiled plan.
#[derive(Clone, Copy, Debug)]
struct Budget {
    /// Random partial goals (1–3 variables) per state, besides the empty and single goals.
    random_goals: usize,
    /// Check the search baseline on every `search_every`-th state (0: never)...
    search_every: usize,
    /// ...on at most this many of its goals.
    search_goals: usize,
    /// Sample at most this many states even when the space is small (0: no limit).
    max_states: usize,
}

#[derive(Default, Debug)]
struct Tally {
    queries: usize,
    search_queries: usize,
}

/// Check a compiled plan against the oracle on a seeded sample of states and goals.
/// Returns the first disagreement, with full context.
fn check_plan(
    plan: &UniversalPlan,
    seed: u64,
    budget: Budget,
    tally: &mut Tally,
) -> Result<(), String> {
    let n = plan.levels();
    let mut oracle = Oracle::new(&plan.domain, plan.semantics());
    let model = oracle.model.clone();
    let mut rng = StdRng::seed_from_u64(seed);
    let count = model.state_count();
    let states: Vec<Vec<u16>> = if count <= EXHAUSTIVE_STATES
        && (budget.max_states == 0 || count <= budget.max_states as u128)
    {
        (0..count).map(|i| model.state_at(i)).collect()
    } else {
        let take = if budget.max_states == 0 {
            SAMPLED_STATES
        } else {
            budget.max_states.min(SAMPLED_STATES)
        };
        (0..take)
            .map(|_| model.state_at(rng.gen_range(0..count)))
            .collect()
    };
    let mut evaluator = plan.evaluator();
    let search = plan.search();
    for (si, state) in states.iter().enumerate() {
        let reach = oracle.reach(state, n);
        let mut goals: Vec<Vec<Option<u16>>> = vec![vec![None; model.radix.len()]];
        for v in 0..model.radix.len() {
            for c in 0..model.radix[v] {
                let mut g = vec![None; model.radix.len()];
                g[v] = Some(c);
                goals.push(g);
            }
        }
        for _ in 0..budget.random_goals {
            goals.push(random_goal(&mut rng, &model.radix, 3));
        }
        let with_search = budget.search_every > 0 && si % budget.search_every == 0;
        for (gi, goal) in goals.into_iter().enumerate() {
            let q = Query {
                state: state.clone(),
                goal,
            };
            let expected = reach.best(&q.goal);
            let got = evaluator.evaluate(&q);
            tally.queries += 1;
            check_answer("DNNF evaluator", plan, &model, &q, expected, &got)?;
            if with_search && gi < budget.search_goals {
                let got = search.answer(&q);
                tally.search_queries += 1;
                check_answer("search baseline", plan, &model, &q, expected, &got)?;
            }
        }
    }
    Ok(())
}

fn header(file: &str, n: u32, sem: Semantics, opts: &CompileOptions) -> String {
    format!(
        "{file}: n={n} semantics={} keep_zero_leaves={} tries={} seed={}",
        sem_name(sem),
        opts.keep_zero_leaves,
        opts.tries,
        opts.seed
    )
}

/// Run `check_plan` over every bundled domain for the given levels and semantics;
/// panic listing every failing configuration.
fn check_bundled(levels: &[u32], semantics: &[Semantics], opts: &CompileOptions, budget: Budget) {
    let domains = bundled_domains();
    let mut failures: Vec<String> = Vec::new();
    let mut log = String::new();
    let mut tally = Tally::default();
    for (file, text) in &domains {
        let domain = match parse_domain(file, text) {
            Ok(d) => d,
            Err(e) => {
                failures.push(format!("{file}: does not parse: {e}"));
                continue;
            }
        };
        for &sem in semantics {
            for &n in levels {
                let head = header(file, n, sem, opts);
                let t0 = Instant::now();
                let plan = match UniversalPlan::compile(domain.clone(), n, sem, opts) {
                    Ok(p) => p,
                    Err(e) => {
                        failures.push(format!("{head}: does not compile: {e}"));
                        continue;
                    }
                };
                let t1 = Instant::now();
                let seed = 0x5eed ^ ((n as u64) << 8) ^ file.len() as u64;
                let before = tally.queries;
                if let Err(e) = check_plan(&plan, seed, budget, &mut tally) {
                    failures.push(format!("{head}\n    {e}\n    domain text:\n{text}"));
                }
                let line = format!(
                    "{head}: nodes={} compile {:?}, {} queries checked in {:?}",
                    plan.stats.nodes,
                    t1 - t0,
                    tally.queries - before,
                    t1.elapsed()
                );
                if std::env::var_os("UPLAN_TEST_VERBOSE").is_some() {
                    eprintln!("{line}");
                }
                let _ = writeln!(log, "{line}");
            }
        }
    }
    eprintln!("{log}total: {tally:?}");
    if !failures.is_empty() {
        panic!(
            "{} failing configuration(s):\n\n{}",
            failures.len(),
            failures.join("\n\n")
        );
    }
}

// ---------------------------------------------------------------------------------------
// Bundled domains
// ---------------------------------------------------------------------------------------

const FULL: Budget = Budget {
    random_goals: 20,
    search_every: 7,
    search_goals: 6,
    max_states: 0,
};

#[test]
fn domains_directory_is_populated() {
    bundled_domains();
}

#[test]
fn bundled_domains_forall_agree_with_oracle() {
    check_bundled(
        &[1, 2, 3],
        &[Semantics::Forall],
        &CompileOptions::default(),
        FULL,
    );
}

#[test]
fn bundled_domains_sequential_agree_with_oracle() {
    check_bundled(
        &[1, 2, 3],
        &[Semantics::Sequential],
        &CompileOptions::default(),
        FULL,
    );
}

#[test]
fn bundled_domains_with_zero_leaves_agree_with_oracle() {
    let opts = CompileOptions {
        keep_zero_leaves: true,
        ..CompileOptions::default()
    };
    check_bundled(
        &[1, 2],
        &SEMANTICS,
        &opts,
        Budget {
            random_goals: 10,
            search_every: 0,
            search_goals: 0,
            max_states: 1000,
        },
    );
}

// ---------------------------------------------------------------------------------------
// The paper's worked example
// ---------------------------------------------------------------------------------------

const PAPER: &str = "
(make-op :name do[a->b]
         :prec (at=a)
         :post (at=b))
(make-op :name do[b->a]
         :prec (at=b)
         :post (at=a))
";

fn paper_texts() -> Vec<(String, String)> {
    let mut out = vec![("inline paper example".to_string(), PAPER.to_string())];
    let file = domains_dir().join("paper.dom");
    if let Ok(text) = std::fs::read_to_string(&file) {
        out.push((file.display().to_string(), text));
    }
    out
}

/// The evaluator's and the search baseline's answers, labelled.
fn answer(plan: &UniversalPlan, state: &str, goal: &str) -> [(&'static str, Answer); 2] {
    let q = Query::parse(&plan.domain, state, goal).unwrap();
    [
        ("evaluator", plan.evaluator().evaluate(&q)),
        ("search", plan.search().answer(&q)),
    ]
}

fn op(plan: &UniversalPlan, name: &str) -> usize {
    plan.domain
        .operators
        .iter()
        .position(|o| o.name == name)
        .unwrap_or_else(|| panic!("no operator {name}"))
}

#[test]
fn paper_worked_example() {
    for (what, text) in paper_texts() {
        let domain = parse_domain(&what, &text).unwrap();
        for sem in SEMANTICS {
            for keep in [false, true] {
                let opts = CompileOptions {
                    keep_zero_leaves: keep,
                    ..CompileOptions::default()
                };
                let ctx = format!("{what} semantics={} keep_zero_leaves={keep}", sem_name(sem));
                let p2 = UniversalPlan::compile(domain.clone(), 2, sem, &opts).unwrap();
                let ab = op(&p2, "do[a->b]");
                let ba = op(&p2, "do[b->a]");
                for (who, a) in answer(&p2, "at=a", "at=b") {
                    let Answer::Plan(p) = a else {
                        panic!("{ctx} {who}: n=2 at=a -> at=b unreachable")
                    };
                    assert_eq!(p.actions, vec![(0, ab)], "{ctx} {who}: n=2 at=a -> at=b");
                    assert_eq!(p.levels(2), vec![vec![ab], vec![]], "{ctx} {who}");
                    assert_eq!(p.cost, 1, "{ctx} {who}");
                }
                for (who, a) in answer(&p2, "at=a", "at=a") {
                    let Answer::Plan(p) = a else {
                        panic!("{ctx} {who}: n=2 at=a -> at=a unreachable")
                    };
                    assert_eq!(p.actions, vec![], "{ctx} {who}: n=2 at=a -> at=a");
                    assert_eq!(p.cost, 0, "{ctx} {who}");
                }
                for (who, a) in answer(&p2, "at=b", "at=a") {
                    let Answer::Plan(p) = a else {
                        panic!("{ctx} {who}")
                    };
                    assert_eq!(p.actions, vec![(0, ba)], "{ctx} {who}: n=2 at=b -> at=a");
                }
                for (who, a) in answer(&p2, "at=a", "") {
                    let Answer::Plan(p) = a else {
                        panic!("{ctx} {who}")
                    };
                    assert_eq!(p.actions, vec![], "{ctx} {who}: n=2 at=a -> (no goal)");
                }

                let p1 = UniversalPlan::compile(domain.clone(), 1, sem, &opts).unwrap();
                let ab = op(&p1, "do[a->b]");
                for (who, a) in answer(&p1, "at=a", "at=b") {
                    let Answer::Plan(p) = a else {
                        panic!("{ctx} {who}")
                    };
                    assert_eq!(p.actions, vec![(0, ab)], "{ctx} {who}: n=1 at=a -> at=b");
                    assert_eq!(p.levels(1), vec![vec![ab]], "{ctx} {who}");
                }
                for (who, a) in answer(&p1, "at=b", "at=b") {
                    let Answer::Plan(p) = a else {
                        panic!("{ctx} {who}")
                    };
                    assert_eq!(p.actions, vec![], "{ctx} {who}: n=1 at=b -> at=b");
                }

                // With three levels a->b->a takes two steps (at levels 0 and 1) — earliest.
                let p3 = UniversalPlan::compile(domain.clone(), 3, sem, &opts).unwrap();
                let ab = op(&p3, "do[a->b]");
                let ba = op(&p3, "do[b->a]");
                for (who, a) in answer(&p3, "at=a", "at=b") {
                    let Answer::Plan(p) = a else {
                        panic!("{ctx} {who}")
                    };
                    assert_eq!(p.actions, vec![(0, ab)], "{ctx} {who}: n=3 at=a -> at=b");
                    assert_eq!(p.levels(3), vec![vec![ab], vec![], vec![]], "{ctx} {who}");
                }
                let _ = ba;
            }
        }
    }
}

// ---------------------------------------------------------------------------------------
// Random small domains
// ---------------------------------------------------------------------------------------

proptest! {
    #![proptest_config(config())]

    #[test]
    fn random_domains_agree_with_oracle(
        g in gen_domain(),
        n in 1u32..=3,
        sequential in any::<bool>(),
        seed in any::<u64>(),
        tries in 1usize..=3,
        keep_zero_leaves in any::<bool>(),
        goal_seed in any::<u64>(),
    ) {
        let text = g.text();
        let sem = if sequential { Semantics::Sequential } else { Semantics::Forall };
        let domain = parse_domain("random.dom", &text)
            .map_err(|e| TestCaseError::fail(format!("does not parse: {e}\n{text}")))?;
        check_parsed(&g, &domain)
            .map_err(|e| TestCaseError::fail(format!("parsed wrongly: {e}\n{text}")))?;
        let opts = CompileOptions { keep_zero_leaves, tries, seed, ..CompileOptions::default() };
        let head = header("random.dom", n, sem, &opts);
        let plan = UniversalPlan::compile(domain, n, sem, &opts)
            .map_err(|e| TestCaseError::fail(format!("{head}: does not compile: {e}\n{text}")))?;
        let budget = Budget { random_goals: 3, search_every: 1, search_goals: 3, max_states: 0 };
        let mut tally = Tally::default();
        if let Err(e) = check_plan(&plan, goal_seed, budget, &mut tally) {
            return Err(TestCaseError::fail(format!("{head}\n{e}\ndomain text:\n{text}")));
        }
        // The paper's Future Work pruning keeps every answer: the pruned plan must agree
        // with the oracle too (the compiler's own tests compare it with the unpruned plan
        // on every query).
        let mut pruned = plan;
        prune::prune_unselected(&mut pruned)
            .map_err(|e| TestCaseError::fail(format!("{head}: does not prune: {e}\n{text}")))?;
        if let Err(e) = check_plan(&pruned, goal_seed, budget, &mut tally) {
            return Err(TestCaseError::fail(format!("{head} (pruned)\n{e}\ndomain text:\n{text}")));
        }
    }
}

/// The random domains reach the acting tree often enough for the property above to test
/// it: of 200 drawn (seeded), encoded under `sequential`, some have one and some do not.
#[test]
fn random_domains_include_acting_trees() {
    use proptest::strategy::ValueTree;
    use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};
    use uplan_compiler::encode::encode;
    let rng = TestRng::from_seed(RngAlgorithm::ChaCha, &[7; 32]);
    let mut runner = TestRunner::new_with_rng(Config::default(), rng);
    let strategy = gen_domain();
    let mut with_tree = 0;
    for _ in 0..200 {
        let g = strategy.new_tree(&mut runner).unwrap().current();
        let d = parse_domain("random.dom", &g.text()).unwrap();
        with_tree += usize::from(!encode(&d, 2, Semantics::Sequential).acting_nodes.is_empty());
    }
    assert!(
        (20..180).contains(&with_tree),
        "{with_tree} of 200 with an acting tree"
    );
}
