//! `uplan bench coverage`: the paper's Figure 1, measured.
//!
//! "As the parameter increases, the system's state-space coverage associated with reaching
//! each subgoal grows from the subgoal's associated action until some domain dependent
//! value M is reached, where the system contains a universal plan." For n = 1..max, each
//! domain is compiled and two things are measured:
//!
//! * **coverage**: the share of all complete states from which the universal(n) plan finds
//!   an n-level plan to a goal, averaged over the goals (every state is enumerated, so this
//!   is exact, not sampled);
//! * **failure signals** per 1000 ticks of the executive loop ([`super::simulate`]) with a
//!   fixed disturbance and seed, the same for every n.
//!
//! **Saturation.** Let R_n be the states from which an n-level plan reaches a goal. Levels
//! may be empty, so R_n ⊆ R_{n+1}, and R_{n+1} is the set of states one level away from
//! R_n: a function of R_n alone. So once R_n = R_{n+1} (equal counts, since one contains
//! the other) no larger n covers more. M is the first such n for every goal, or the first
//! n at which every goal covers all states; coverage below 100 % at M means that some
//! states reach a goal with no plan at all.

use super::report::{markdown, to_json};
use super::{parse_goals, show_goal, simulate, Outcome, Scenario};
use crate::input::read_domain;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use uplan_compiler::compile::CompileOptions;
use uplan_compiler::domain::{Domain, Semantics, ValueId};
use uplan_compiler::query::{Query, INFINITE};
use uplan_compiler::universal::UniversalPlan;
use uplan_compiler::{Error, Result};

/// More complete states than this are not enumerated.
pub const MAX_STATES: u128 = 1_000_000;

/// The bundled domains and the goal cycles measured on them when no domain is given: file,
/// display name, goals, and what the report says about the domain.
pub const BUNDLED: [(&str, &str, &str, &str); 4] = [
    (
        "robot.dom",
        "Robot",
        // Take a sample at the site, then come home and charge.
        "loc=site,arm=deployed;loc=dock,battery=full",
        "At the dock with a half or low battery the robot is stuck: only driving home \
         charges, and driving out needs a full battery. Those 4 of the 12 states reach \
         neither goal by any plan, so coverage stops at 8 of 12, and the executive signals \
         failure there until a disturbance moves it out.",
    ),
    (
        "coffee.dom",
        "Coffee",
        // Bring a full cup to the office, then serve it and switch the machine off.
        "robot=office,hand=full;user=served,machine=off",
        "Every state reaches both goals, the farthest in 7 levels: a waiting user and an \
         empty hand in the office need the kitchen, a cup and the machine, brewing, pouring, \
         switching off, the way back and serving, one level each.",
    ),
    (
        "wkshop.dom",
        "Wkshop",
        // Paint the part with the door open, then tidy up: lights off, drill idle, door closed.
        "part=painted,door=open;lights=off,drill=idle,door=closed",
        "Goal 2 is one level from anywhere; goal 1 is farthest from a raw part: lights, \
         drill, vent and door at once, then drilling, stopping the drill, painting (4 levels).",
    ),
    (
        "3blocks.dom",
        "3blocks",
        // Build the tower A on B on C, then the reverse tower C on B on A.
        "pos-A=B,pos-B=C,pos-C=table;pos-C=B,pos-B=A,pos-A=table",
        "Most of the 216 states are inconsistent (SPEC §2 assumes no invariants), and many \
         are dead ends: with every block marked not clear, for one, no move applies at all. \
         Disturbances throw the executive into such states often, which is why its failure \
         signals stay high after coverage saturates.",
    ),
];

/// Options of `uplan bench coverage`.
#[derive(clap::Args, Clone, Debug)]
#[command(after_help = "Example:\n  \
    uplan bench coverage domains/robot.dom --goals 'loc=site,arm=deployed;loc=dock' --max-n 4 \\\n    \
    --out robot-coverage     # writes robot-coverage/coverage.md and its pictures\n\n\
    Without a DOMAIN, measures the bundled robot, coffee, wkshop and 3blocks domains (from\n\
    --domains) with built-in goal cycles. Without --out, the page goes to docs/coverage.md,\n\
    which it regenerates.")]
pub struct CoverageArgs {
    /// Domain files (default: the bundled robot, coffee, wkshop and 3blocks).
    pub domains: Vec<PathBuf>,
    /// One goal cycle per DOMAIN, in the same order: goals separated by ';', each V=C,...
    /// (may be left out for the bundled domains, which have built-in goals), escaped as
    /// `uplan run --goals`.
    #[arg(long, value_name = "V=C,...;V=C,...")]
    pub goals: Vec<String>,
    /// Where the bundled domains are, when no DOMAIN is given.
    #[arg(long = "domains", value_name = "DIR", default_value = "domains")]
    pub domains_dir: PathBuf,
    /// Measure n = 1..M, stopping early one level past saturation.
    #[arg(long, default_value_t = 8, value_name = "M")]
    pub max_n: u32,
    /// Ticks of the executive loop per (domain, n).
    #[arg(long, default_value_t = 10_000, value_parser = crate::at_least::<u64>(1))]
    pub ticks: u64,
    /// Per tick, the probability that a variable gets a uniformly random value.
    #[arg(long, default_value_t = 0.05, value_name = "P")]
    pub disturb: f64,
    /// Seed of the disturbances.
    #[arg(long, default_value_t = 1, value_name = "S")]
    pub disturb_seed: u64,
    /// Dtrees to try per compilation, 1 to 1000000 (coverage does not depend on it, sizes
    /// do).
    #[arg(long, default_value_t = 4, value_parser = crate::between::<usize>(1, crate::MAX_TRIES))]
    pub tries: usize,
    /// Seed of the randomised partitioning.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Write DIR/coverage.md and DIR/img/coverage.{svg,png}.
    #[arg(long, value_name = "DIR", default_value = "docs")]
    pub out: PathBuf,
    /// Print the measurements as one JSON object too.
    #[arg(long)]
    pub json: bool,
}

/// One (domain, n) measurement.
#[derive(Clone, Debug)]
pub struct Row {
    pub n: u32,
    pub nodes: usize,
    pub edges: usize,
    pub compile_ms: f64,
    /// States covered, per goal.
    pub covered: Vec<u64>,
    pub run: Outcome,
}

/// One domain's measurements.
#[derive(Clone, Debug)]
pub struct Series {
    pub file: String,
    pub name: String,
    /// The goal cycle as given.
    pub goals_text: String,
    pub goals: Vec<String>,
    pub states: u64,
    pub rows: Vec<Row>,
}

impl Row {
    /// Coverage averaged over the goals, in percent.
    pub fn coverage(&self, states: u64) -> f64 {
        100.0 * self.covered.iter().sum::<u64>() as f64
            / (self.covered.len() as u64 * states).max(1) as f64
    }
}

impl Series {
    /// The saturation level M (module docs), if it is seen within the measured n.
    pub fn saturation(&self) -> Option<u32> {
        self.rows.iter().enumerate().find_map(|(i, r)| {
            let full = r.covered.iter().all(|&c| c == self.states);
            let same_next = self
                .rows
                .get(i + 1)
                .is_some_and(|next| next.covered == r.covered);
            (full || same_next).then_some(r.n)
        })
    }
}

/// The number of complete states of `domain`, or the error that refuses more than
/// [`MAX_STATES`] of them.
fn countable_states(domain: &Domain) -> Result<u64> {
    let count = domain.state_count();
    if count > MAX_STATES {
        return Err(Error::Invalid(format!(
            "{} has {count} complete states; coverage enumerates them all and stops above {}",
            domain.name.as_deref().unwrap_or("the domain"),
            MAX_STATES
        )));
    }
    Ok(count as u64)
}

/// Every complete state of `domain`, in mixed-radix order (the last variable fastest).
pub fn for_each_state(domain: &Domain, mut f: impl FnMut(&[ValueId])) -> Result<u64> {
    let count = countable_states(domain)?;
    let radix: Vec<ValueId> = domain
        .variables
        .iter()
        .map(|v| v.values.len() as ValueId)
        .collect();
    let mut s = vec![0 as ValueId; radix.len()];
    for _ in 0..count {
        f(&s);
        for v in (0..s.len()).rev() {
            s[v] += 1;
            if s[v] < radix[v] {
                break;
            }
            s[v] = 0;
        }
    }
    Ok(count)
}

/// States from which `plan` finds a plan to each goal.
pub fn covered(plan: &UniversalPlan, goals: &[Vec<Option<ValueId>>]) -> Result<Vec<u64>> {
    let mut eval = plan.evaluator();
    let mut out = vec![0u64; goals.len()];
    let mut q = Query {
        state: Vec::new(),
        goal: Vec::new(),
    };
    for_each_state(&plan.domain, |s| {
        q.state.clear();
        q.state.extend_from_slice(s);
        for (k, g) in goals.iter().enumerate() {
            q.goal.clone_from(g);
            if eval.propagate(&q) != INFINITE {
                out[k] += 1;
            }
        }
    })?;
    Ok(out)
}

/// A domain checked for measuring: the goals of its `--goals` text and the number of its
/// complete states.
pub struct Prepared {
    goals: Vec<Vec<Option<ValueId>>>,
    states: u64,
}

/// `domain` (read from `file`) with its goals, or why it cannot be measured. `coverage`
/// asks this of every domain before it measures any.
fn prepare(file: &str, domain: &Domain, goals_text: &str) -> Result<Prepared> {
    let goals =
        parse_goals(domain, goals_text).map_err(|e| Error::Query(format!("{file}: {e}")))?;
    let states = countable_states(domain)?;
    Ok(Prepared { goals, states })
}

/// Measure one domain for n = 1..=max_n, or until saturation is proven (module docs): at
/// the first n that covers every state, or one level past the last that covered more.
pub fn measure(
    file: &str,
    name: &str,
    domain: &Domain,
    goals_text: &str,
    Prepared { goals, states }: Prepared,
    args: &CoverageArgs,
) -> Result<Series> {
    let opts = CompileOptions {
        tries: args.tries,
        seed: args.seed,
        ..Default::default()
    };
    let mut series = Series {
        file: file.to_string(),
        name: name.to_string(),
        goals_text: goals_text.to_string(),
        goals: goals.iter().map(|g| show_goal(domain, g)).collect(),
        states,
        rows: Vec::new(),
    };
    for n in 1..=args.max_n {
        let plan = UniversalPlan::compile(domain.clone(), n, Semantics::Forall, &opts)?;
        let covered = covered(&plan, &goals)?;
        let scenario = Scenario {
            goals: goals.clone(),
            initial: super::first_values(domain),
            ticks: args.ticks,
            disturb: args.disturb,
            seed: args.disturb_seed,
        };
        let run = simulate(&plan, &scenario, |_| {});
        crate::sink::eprintln(format_args!(
            "coverage: {name} n={n}: {:.1}% covered, {:.1} failure signals per 1000 ticks",
            100.0 * covered.iter().sum::<u64>() as f64 / (covered.len() as u64 * states) as f64,
            run.failures_per_1000()
        ));
        series.rows.push(Row {
            n,
            nodes: plan.stats.nodes,
            edges: plan.stats.edges,
            compile_ms: plan.stats.compile_ms,
            covered,
            run,
        });
        if series.saturation().is_some() {
            break;
        }
    }
    Ok(series)
}

/// The (file, display name, goals) triples that `args` ask for.
fn jobs(args: &CoverageArgs) -> Result<Vec<(PathBuf, String, String)>> {
    if args.domains.is_empty() {
        if !args.goals.is_empty() {
            return Err(Error::Invalid(
                "--goals needs the DOMAIN files it is for".into(),
            ));
        }
        return Ok(BUNDLED
            .iter()
            .map(|(f, name, g, _)| (args.domains_dir.join(f), name.to_string(), g.to_string()))
            .collect());
    }
    let bundled = |p: &Path| {
        let f = p.file_name()?.to_str()?;
        BUNDLED.iter().find(|b| b.0 == f)
    };
    let name = |p: &Path| {
        bundled(p)
            .map(|b| b.1.to_string())
            .unwrap_or_else(|| p.file_stem().unwrap_or_default().to_string_lossy().into())
    };
    if args.goals.is_empty() {
        return args
            .domains
            .iter()
            .map(|p| match bundled(p) {
                Some(b) => Ok((p.clone(), name(p), b.2.to_string())),
                None => Err(Error::Invalid(format!(
                    "{}: no built-in goals for this domain; give --goals once per DOMAIN",
                    uplan_compiler::error::path(p)
                ))),
            })
            .collect();
    }
    if args.goals.len() != args.domains.len() {
        return Err(Error::Invalid(format!(
            "{} DOMAIN files but {} --goals: give one goal cycle per domain, in order",
            args.domains.len(),
            args.goals.len()
        )));
    }
    Ok(args
        .domains
        .iter()
        .zip(&args.goals)
        .map(|(p, g)| (p.clone(), name(p), g.clone()))
        .collect())
}

/// The command that regenerates the report, as it would be typed.
pub fn command_line(args: &CoverageArgs) -> String {
    let q = crate::bench::shell_word;
    let mut c = String::from("uplan bench coverage");
    for (i, d) in args.domains.iter().enumerate() {
        write!(c, " {}", q(&d.display().to_string())).unwrap();
        if let Some(g) = args.goals.get(i) {
            write!(c, " --goals {}", q(g)).unwrap();
        }
    }
    if args.domains.is_empty() && args.domains_dir != Path::new("domains") {
        write!(
            c,
            " --domains {}",
            q(&args.domains_dir.display().to_string())
        )
        .unwrap();
    }
    write!(
        c,
        " --max-n {} --ticks {} --disturb {} --disturb-seed {} --tries {} --seed {} --out {}",
        args.max_n,
        args.ticks,
        args.disturb,
        args.disturb_seed,
        args.tries,
        args.seed,
        q(&args.out.display().to_string())
    )
    .unwrap();
    c
}

/// `uplan bench coverage`.
pub fn coverage(args: &CoverageArgs) -> Result<ExitCode> {
    if args.max_n == 0 {
        return Err(Error::Invalid("--max-n must be at least 1".into()));
    }
    super::check_probability(args.disturb)?;
    crate::sink::refuse_non_directory("--out", &args.out)?;
    let jobs = jobs(args)?;
    let md = args.out.join("coverage.md");
    let img = args.out.join("img");
    let pictures = ["svg", "png"].map(|ext| img.join(format!("coverage.{ext}")));
    let inputs: Vec<(&str, &Path)> = jobs.iter().map(|j| ("the domain", j.0.as_path())).collect();
    let outputs: Vec<(&str, &Path)> = std::iter::once(&md)
        .chain(&pictures)
        .map(|p| ("--out", p.as_path()))
        .collect();
    crate::sink::refuse_same_files(&inputs, &outputs)?;
    // Every domain is read, its goals and state count checked, and the directories made,
    // before anything is measured: any of them failing afterwards would lose the
    // measurements.
    let domains: Vec<Domain> = jobs
        .iter()
        .map(|(path, ..)| read_domain(path))
        .collect::<Result<_>>()?;
    let prepared: Vec<Prepared> = jobs
        .iter()
        .zip(&domains)
        .map(|((path, _, goals), domain)| prepare(&path.display().to_string(), domain, goals))
        .collect::<Result<_>>()?;
    crate::sink::make_directories("--out", &args.out, &["img"])?;
    let mut series = Vec::new();
    for (((path, name, goals), domain), p) in jobs.iter().zip(&domains).zip(prepared) {
        series.push(measure(
            &path.display().to_string(),
            name,
            domain,
            goals,
            p,
            args,
        )?);
    }
    // Printed first: a page that cannot be written must not lose the measurements.
    let printed = match args.json {
        true => crate::sink::println(to_json(args, &series)),
        false => Ok(()),
    };
    crate::sink::both(printed, || {
        let report = markdown(args, &series);
        // The page and its pictures are replaced together, or, if one cannot be drawn,
        // none.
        let mut batch = crate::sink::Batch::default();
        batch.write(&md, report.as_bytes())?;
        for path in &pictures {
            super::plot::draw(path, &series, args, &mut batch)?;
        }
        batch.commit()?;
        for path in std::iter::once(&md).chain(&pictures) {
            crate::sink::eprintln(format_args!(
                "coverage: wrote {}",
                uplan_compiler::error::path(path)
            ));
        }
        Ok(())
    })?;
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::input::read_domain;
    use clap::Parser;
    use uplan_compiler::parse::parse_domain;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        args: CoverageArgs,
    }

    fn args(max_n: u32) -> CoverageArgs {
        Cli::parse_from(["coverage", "--max-n", &max_n.to_string(), "--ticks", "200"]).args
    }

    fn bundled(file: &str) -> Domain {
        read_domain(
            &Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("../domains")
                .join(file),
        )
        .unwrap()
    }

    /// `measure`, prepared as `coverage` prepares it.
    fn measured(
        file: &str,
        name: &str,
        d: &Domain,
        goals: &str,
        a: &CoverageArgs,
    ) -> Result<Series> {
        measure(file, name, d, goals, prepare(file, d, goals)?, a)
    }

    fn percent(s: &Series) -> Vec<f64> {
        s.rows.iter().map(|r| r.coverage(s.states)).collect()
    }

    #[test]
    fn the_paper_domain_is_covered_at_n_1() {
        // at=b holds already, or do[a->b] reaches it: both states, one level.
        let d = bundled("paper.dom");
        let s = measured("paper.dom", "paper", &d, "at=b", &args(2)).unwrap();
        assert_eq!(s.states, 2);
        assert_eq!(s.rows[0].covered, vec![2]);
        // A universal plan at n = 1, so the measurement stops there.
        assert_eq!(percent(&s), vec![100.0]);
        assert_eq!(s.saturation(), Some(1));
        // Both goals at once, averaged.
        let s = measured("paper.dom", "paper", &d, "at=a;at=b", &args(1)).unwrap();
        assert_eq!(percent(&s), vec![100.0]);
    }

    #[test]
    fn a_one_way_domain_is_never_fully_covered() {
        // From x=b nothing leads back to x=a: half the states, whatever n.
        let d = parse_domain("t", "(make-op :name go :prec (x=a) :post (x=b))").unwrap();
        let s = measured("t", "t", &d, "x=a", &args(3)).unwrap();
        // n = 2 covers no more than n = 1, so nothing larger does either: stop.
        assert_eq!(percent(&s), vec![50.0, 50.0]);
        assert_eq!(s.saturation(), Some(1));
    }

    #[test]
    fn coverage_grows_one_state_per_level_along_a_chain() {
        // x: a -> b -> c -> d. Goal d is k steps from the k-th state before it.
        let d = parse_domain(
            "t",
            "(make-op :name ab :prec (x=a) :post (x=b))
             (make-op :name bc :prec (x=b) :post (x=c))
             (make-op :name cd :prec (x=c) :post (x=d))",
        )
        .unwrap();
        let s = measured("t", "t", &d, "x=d", &args(4)).unwrap();
        assert_eq!(percent(&s), vec![50.0, 75.0, 100.0]);
        assert_eq!(s.saturation(), Some(3));
        // Not seen when the run stops before the fixpoint shows.
        let s = measured("t", "t", &d, "x=d", &args(2)).unwrap();
        assert_eq!(s.saturation(), None);
    }

    #[test]
    fn the_robot_comes_home_from_two_thirds_of_its_states() {
        // Goal loc=dock,battery=full. n = 1: already there (2 arm values) or at the site
        // with the arm stowed (3 batteries), 5 of 12; stow-arm and drive-home interfere.
        // n = 2: also at the site with the arm deployed, 8 of 12. At the dock with a half
        // or low battery nothing helps (only driving home charges, and driving out needs a
        // full battery): those 4 states are dead ends, so M = 2.
        let d = bundled("robot.dom");
        let s = measured("robot.dom", "Robot", &d, "loc=dock,battery=full", &args(5)).unwrap();
        assert_eq!(s.states, 12);
        let covered: Vec<u64> = s.rows.iter().map(|r| r.covered[0]).collect();
        assert_eq!(covered, vec![5, 8, 8]);
        assert_eq!(s.saturation(), Some(2));
    }

    #[test]
    fn too_many_states_are_refused() {
        // 20 two-valued variables: 2^20 > 10^6 states.
        let text: String = (0..20)
            .map(|i| format!("(make-op :name o{i} :prec (v{i}=a) :post (v{i}=b))"))
            .collect();
        let d = parse_domain("t", &text).unwrap();
        let e = for_each_state(&d, |_| {}).unwrap_err().to_string();
        assert!(e.contains("1048576 complete states"), "{e}");
        let mut seen = std::collections::HashSet::new();
        let d = parse_domain("t", "(make-op :name o :prec (x=a y=c) :post (x=b y=d))").unwrap();
        let n = for_each_state(&d, |s| assert!(seen.insert(s.to_vec()))).unwrap();
        assert_eq!((n, seen.len()), (4, 4));
    }

    #[test]
    fn goals_pair_with_domains() {
        let parse = |v: &[&str]| {
            let mut all = vec!["coverage"];
            all.extend_from_slice(v);
            jobs(&Cli::try_parse_from(all).unwrap().args)
        };
        assert_eq!(parse(&[]).unwrap().len(), 4);
        assert_eq!(parse(&["d/robot.dom"]).unwrap()[0].1, "Robot");
        assert!(parse(&["x.dom"])
            .unwrap_err()
            .to_string()
            .contains("no built-in goals"));
        assert!(parse(&["x.dom", "y.dom", "--goals", "a=b"])
            .unwrap_err()
            .to_string()
            .contains("one goal cycle per domain"));
        let j = parse(&["x.dom", "--goals", "a=b"]).unwrap();
        assert_eq!((j[0].1.as_str(), j[0].2.as_str()), ("x", "a=b"));
        let a = Cli::parse_from(["c", "x.dom", "--goals", "a=b;c=d"]).args;
        assert!(
            command_line(&a).starts_with("uplan bench coverage x.dom --goals 'a=b;c=d' --max-n 8")
        );
    }

    #[test]
    fn the_report_and_plots_are_written() {
        let scratch = crate::sink::Dir::new("coverage");
        let dir = scratch.0.clone();
        let d = bundled("paper.dom");
        let mut a = args(2);
        a.out = dir.clone();
        let s = vec![measured("paper.dom", "Paper", &d, "at=b;at=a", &a).unwrap()];
        let md = markdown(&a, &s);
        assert!(md.contains("Saturates at **M = 1**"), "{md}");
        assert!(md.contains("| 1 | "));
        std::fs::create_dir_all(&dir).unwrap();
        for ext in ["svg", "png"] {
            let p = dir.join(format!("c.{ext}"));
            let mut batch = crate::sink::Batch::default();
            match super::super::plot::draw(&p, &s, &a, &mut batch) {
                Ok(()) => {
                    batch.commit().unwrap();
                    assert!(std::fs::metadata(&p).unwrap().len() > 1000)
                }
                // A machine without any font: the error says what to install.
                Err(e) => assert!(e.to_string().contains("UPLAN_FONT"), "{e}"),
            }
        }
        if let Ok(svg) = std::fs::read_to_string(dir.join("c.svg")) {
            assert!(svg.contains("Paper") && svg.contains("failure signals per 1000 ticks"));
        }
    }
}
