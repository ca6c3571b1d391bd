//! `uplan`: compile planning domains into universal(n) plans, query them, measure them.
//!
//! Exit status (SPEC §3): 0 when everything asked was answered, 2 for invalid input (a
//! domain, a plan file, a query, a command line), 1 for anything else.

mod alignment;
mod bench;
mod executive;
mod exports;
mod gen;
mod input;
mod interrupt;
mod launch;
mod output;
mod plot;
mod scaling;
mod sink;

use clap::{Args, CommandFactory, FromArgMatches, Parser, Subcommand};
use input::{load, Source};
use std::io::{BufRead, Write};
use std::path::PathBuf;
use std::process::ExitCode;
use uplan_compiler::dtree::GroupSplit;
use uplan_compiler::query::{Answer, Query};
use uplan_compiler::{planfile, Error};

#[derive(Parser)]
#[command(
    name = "uplan",
    version,
    about = "Compile planning domains into universal(n) plans and query them",
    long_about = "uplan compiles a planning domain, for n levels, into a universal(n) plan: a DNNF \
                  that yields an optimal n-level plan from any current state to any goal in \
                  time linear in its size (Barrett, \"Domain Compilation for Embedded \
                  Real-Time Planning\").",
    after_help = "Examples:\n  \
        uplan compile domains/paper.dom -n 2 -o paper.unp\n  \
        uplan plan paper.unp --state at=a --goal at=b\n  \
        uplan stats domains/3blocks.dom -n 4 --json\n  \
        uplan bench eval domains/3blocks.dom -n 4"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Compile a domain into a universal(n) plan file (.unp).
    #[command(
        after_help = "Example:\n  uplan compile domains/3blocks.dom -n 4 -o 3blocks-4.unp",
        mut_arg("input", |a| a.help("A domain file (.dom, or Fast Downward's output.sas); \
            not a .unp, which is compiled already"))
    )]
    Compile {
        #[command(flatten)]
        source: SourceArgs,
        /// Where to write the plan (default: the domain file's name, its extension
        /// replaced by -N.unp, in the current directory); not the domain itself.
        #[arg(short, long)]
        output: Option<PathBuf>,
        /// Print the compile statistics as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Answer queries: the optimal n-level plan from a state to a goal.
    #[command(after_help = "Examples:\n  \
        uplan plan domains/paper.dom -n 2 --state at=a --goal at=b\n  \
        echo '{\"state\":{\"at\":\"a\"},\"goal\":{\"at\":\"b\"}}' | uplan plan paper.unp --queries -")]
    Plan {
        #[command(flatten)]
        source: SourceArgs,
        /// The current state: every variable, as V=C,V=C,... (in a name, `\,` is a comma
        /// and `\\` a backslash: a backslash takes the next character literally).
        #[arg(long, requires = "goal", conflicts_with = "queries")]
        state: Option<String>,
        /// The goal: any variables, as V=C,... (escaped as --state).
        #[arg(long, requires = "state")]
        goal: Option<String>,
        /// Read JSON-lines queries from FILE, or from standard input with '-'.
        #[arg(long, value_name = "FILE")]
        queries: Option<String>,
        /// Print answers as JSON lines.
        #[arg(long)]
        json: bool,
        /// Evaluate the compiled DNNF (default) or search online (the baseline).
        #[arg(long, default_value = "dnnf", value_parser = ["dnnf", "search"])]
        engine: String,
    },
    /// Print a plan's size and compile statistics.
    #[command(after_help = "Example:\n  uplan stats domains/satellites.dom -n 2 --agents")]
    Stats {
        #[command(flatten)]
        source: SourceArgs,
        /// Print the statistics as JSON.
        #[arg(long)]
        json: bool,
        /// Compile per agent (SPEC §5) and report each agent's part.
        #[arg(long)]
        agents: bool,
        /// With --agents: also compile the domain whole on dtrees that ignore the agents,
        /// and report what its dtree would send between agents (slow on large domains).
        #[arg(long, requires = "agents")]
        compare_unaligned: bool,
        /// With --agents: the agent tree's shape, as `uplan launch --agent-tree`.
        #[arg(
            long,
            requires = "agents",
            value_name = "balanced|flat",
            default_value = "balanced"
        )]
        agent_tree: GroupSplit,
    },
    /// Run the executive loop (paper, Figure 3): follow a cycle of subgoals under random
    /// disturbances and count failure signals (ticks with no n-level plan).
    #[command(after_help = "Example:\n  \
        uplan run domains/robot.dom -n 3 --goals 'loc=site,arm=deployed;loc=dock,battery=full' --ticks 10000 --disturb 0.05")]
    Run(executive::RunArgs),
    /// Export the CNF (DIMACS), the DNNF (c2d .nnf) or a picture of it (Graphviz).
    #[command(
        subcommand,
        after_help = "Examples:\n  \
            uplan export cnf domains/paper.dom -n 2 -o paper-2.cnf\n  \
            uplan export dot domains/paper.dom -n 2 --state at=a --goal at=b | dot -Tpng -o fig5.png"
    )]
    Export(exports::ExportCommand),
    /// Write a domain family for K agents.
    #[command(
        after_help = "Example:\n  uplan gen rovers --agents 8 --coupling chain -o rovers-8.dom"
    )]
    Gen(gen::GenArgs),
    /// Run a multi-agent domain distributed: one agent process per agent over Zenoh,
    /// and a simulated world.
    #[command(after_help = "Examples:\n  \
        uplan launch domains/rovers.dom -n 5 --goal sent-r1=t,sent-r2=t --ticks 7 \\\n    \
        --state pos-r1=ridge,sample-r1=t,sent-r1=f,pos-r2=crater,sample-r2=t,sent-r2=f,channel=free\n  \
        uplan launch domains/rovers.dom -n 5 --goal sent-r1=t --ticks 0   \
        # until Ctrl-C; steer it from Python (docs/python.md)")]
    Launch(Box<launch::LaunchArgs>),
    /// Measure: evaluation speed, coverage against n, scaling across agents, aligned
    /// partitions, the paper's Table 1; each report writes its page, which `--out` into
    /// docs/ regenerates.
    #[command(subcommand)]
    Bench(bench::BenchCommand),
}

/// A domain with compile options, or a compiled plan file.
#[derive(Args, Clone, Debug)]
pub struct SourceArgs {
    /// A domain file (.dom, or Fast Downward's output.sas), or a compiled plan (.unp).
    pub input: PathBuf,
    /// Levels of the plan (required for a domain).
    #[arg(short = 'n', long = "levels")]
    pub levels: Option<u32>,
    /// forall (default): any non-interfering actions per level; sequential: at most one.
    #[arg(long, value_name = "forall|sequential")]
    pub semantics: Option<String>,
    // --seed, --tries and --keep-zero-leaves shape a compile, so a plan file, compiled
    // already, refuses them (`input::load`): options, not defaults, tell given from not.
    /// Seed of the randomised partitioning (default 0; a domain only).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Dtrees to try; the smallest compiled DNNF is kept. With two or more agents, every
    /// other one is agent-aligned (all of them in a per-agent compile), and a try that makes
    /// 4 times the nodes of the cheapest is abandoned. 1 to 1000000 (default 4; a domain
    /// only, but for `stats --agents` of a plan file, which distributes its domain anew).
    #[arg(long, value_parser = between::<usize>(1, MAX_TRIES))]
    pub tries: Option<usize>,
    /// Keep the always-zero leaves (false actions, intermediate states; a domain only).
    #[arg(long)]
    pub keep_zero_leaves: bool,
    /// Then remove what no query selects, found by running every query (small domains
    /// only; the paper's Future Work, docs/design.md). Answers stay the same.
    #[arg(long)]
    pub prune_unselected: bool,
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn")),
        )
        .with_writer(std::io::stderr)
        // A warning that cannot be written is lost, not a panic (tracing-subscriber's own
        // report of it is an `eprintln!`); SPEC §3's exit status stays the command's.
        .log_internal_errors(false)
        // No colour codes where standard error is a file.
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .init();
    let cli = match parse_cli(std::env::args_os()) {
        Ok(cli) => cli,
        Err(e) => return clap_exit(&e),
    };
    match run(cli) {
        Ok(code) => code,
        Err(e) => {
            // Zenoh's errors end in where in Zenoh they were made; a user needs none of it.
            crate::sink::eprintln(format_args!(
                "uplan: {}",
                uplan_agent::without_source_locations(&e.to_string())
            ));
            if e.is_invalid_input() {
                ExitCode::from(2)
            } else {
                ExitCode::from(1)
            }
        }
    }
}

/// The command line `args` (the program's name first) as uplan reads it: what `main`
/// runs, and what the tests check the examples against.
fn parse_cli<I, T>(args: I) -> Result<Cli, clap::Error>
where
    I: IntoIterator<Item = T>,
    T: Into<std::ffi::OsString> + Clone,
{
    negative_numbers_as_values(Cli::command())
        .try_get_matches_from(args)
        .and_then(|m| Cli::from_arg_matches(&m))
}

/// Let every option's value be a negative number, here and in every subcommand, so that
/// `--disturb -0.1` or `--ticks -1` reaches the option's own check ("--disturb must be a
/// probability between 0 and 1, not -0.1") rather than clap's "unexpected argument '-0'".
fn negative_numbers_as_values(cmd: clap::Command) -> clap::Command {
    cmd.mut_args(|a| match a.get_action().takes_values() {
        true => a.allow_negative_numbers(true),
        false => a,
    })
    .mut_subcommands(negative_numbers_as_values)
}

/// What clap's own outcome exits with. Help and version go to standard output, exit
/// status 0, or 1 with `uplan: standard output: …` when they cannot be written, as for any
/// other output (SPEC §3; `Cli::parse` would exit 0 regardless). A usage error goes to
/// standard error with clap's status, 2.
fn clap_exit(e: &clap::Error) -> ExitCode {
    if e.use_stderr() {
        // clap quotes a value as it was typed ("invalid value '...'"), and on a terminal
        // writes it raw, an ESC and all. When an argument holds a control character the
        // message is written plain instead: clap's plain rendering leaves out the escape
        // sequences, its own colours and the ones typed alike.
        let typed_controls =
            std::env::args_os().any(|a| a.to_string_lossy().chars().any(|c| c.is_control()));
        if typed_controls {
            sink::eprintln(e.render().to_string().trim_end());
        } else {
            // Nowhere is left to report a standard error that cannot be written.
            let _ = e.print();
        }
        return ExitCode::from(e.exit_code() as u8);
    }
    let printed = e.print();
    match printed.and_then(|()| std::io::stdout().flush()) {
        Ok(()) => ExitCode::from(e.exit_code() as u8),
        Err(io) => {
            sink::eprintln(format_args!("uplan: {}", Error::io(sink::STDOUT, io)));
            ExitCode::from(1)
        }
    }
}

fn run(cli: Cli) -> Result<ExitCode, Error> {
    match cli.command {
        Command::Compile {
            source,
            output,
            json,
        } => {
            // A plan file is compiled already (`<INPUT>` of compile is a domain).
            if source_kind(&source) == Source::PlanFile {
                return Err(Error::Invalid(format!(
                    "{}: compile needs a domain file, not a plan file (.unp, or one that begins \
                     as one does: it is compiled already)",
                    uplan_compiler::error::path(&source.input)
                )));
            }
            // The file's name as it is, bytes and all, not a lossy rendering of it.
            let default_out = |n: u32| {
                let mut name = source.input.file_stem().unwrap_or_default().to_os_string();
                name.push(format!("-{n}.unp"));
                PathBuf::from(name)
            };
            // Without -n the domain is refused below; with it, the output is known now.
            let out = output.or_else(|| source.levels.map(default_out));
            if let Some(out) = &out {
                sink::refuse_same_files(&[("the input", &source.input)], &[("-o", out)])?;
                sink::refuse_unwritable_file("-o", out)?;
            }
            let plan = load(&source)?;
            let out = out.unwrap_or_else(|| default_out(plan.levels()));
            sink::write(&out, &planfile::to_bytes(&plan))?;
            if json {
                sink::println(output::stats_json(&plan))?;
            } else {
                sink::println(format_args!(
                    "wrote {} ({} nodes, {} edges, {:.1} ms)",
                    uplan_compiler::error::path(&out),
                    plan.stats.nodes,
                    plan.stats.edges,
                    plan.stats.compile_ms
                ))?;
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Stats {
            source,
            json,
            agents: true,
            compare_unaligned,
            agent_tree,
        } => {
            alignment::stats(&source, json, compare_unaligned, agent_tree)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Run(args) => executive::run(&args),
        Command::Export(args) => {
            exports::run(&args)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Gen(args) => {
            gen::run(&args)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Stats { source, json, .. } => {
            let plan = load(&source)?;
            if json {
                sink::println(output::stats_json(&plan))?;
            } else {
                sink::print(output::stats_text(&plan))?;
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Plan {
            source,
            state,
            goal,
            queries,
            json,
            engine,
        } => {
            let plan = load(&source)?;
            let mut answer = answerer(&plan, &engine);
            let single = match (state, goal) {
                // With --json a bad query is an answer line too (SPEC §3), and still exit 2.
                (Some(s), Some(g)) => match Query::parse(&plan.domain, &s, &g) {
                    Ok(q) => Some(q),
                    Err(e) => {
                        if json {
                            sink::println(output::error_json(&e))?;
                        }
                        return Err(e);
                    }
                },
                // A SAS+ task poses its own query (initial state to goal) when none is given.
                _ if queries.is_none() => input::task_query(&source.input)?,
                _ => None,
            };
            if let Some(q) = single {
                let a = answer(&q);
                if json {
                    sink::println(output::answer_json(&plan, &a))?;
                } else {
                    sink::print(output::answer_text(&plan, &a))?;
                }
                return Ok(ExitCode::SUCCESS);
            }
            let Some(path) = queries else {
                return Err(Error::Invalid(
                    "plan needs --state and --goal, or --queries FILE".into(),
                ));
            };
            let mut reader: Box<dyn BufRead> = if path == "-" {
                Box::new(std::io::stdin().lock())
            } else {
                let f = std::fs::File::open(&path).map_err(|e| Error::io(&path, e))?;
                Box::new(std::io::BufReader::new(f))
            };
            let stdout = std::io::stdout();
            let mut out = std::io::BufWriter::new(stdout.lock());
            let mut bad = 0usize;
            let mut bytes = Vec::new();
            for line in 1.. {
                bytes.clear();
                if reader
                    .read_until(b'\n', &mut bytes)
                    .map_err(|e| Error::io(&path, e))?
                    == 0
                {
                    break;
                }
                // A byte-order mark before the first line is not part of a query. A
                // line that is not UTF-8 is one malformed query: answered with an error,
                // and the batch goes on (SPEC §3).
                let raw = match line {
                    1 => bytes.strip_prefix(input::BOM).unwrap_or(&bytes),
                    _ => &bytes[..],
                };
                let parsed = std::str::from_utf8(raw)
                    .map_err(|e| {
                        Error::Query(format!(
                            "not UTF-8 text (byte {} of the line)",
                            e.valid_up_to() + 1
                        ))
                    })
                    .map(|l| l.trim_end_matches(['\n', '\r']));
                if parsed.as_ref().is_ok_and(|l| l.trim().is_empty()) {
                    continue;
                }
                let text = match parsed.and_then(|l| output::parse_query_line(&plan.domain, l)) {
                    Ok(q) => output::answer_json(&plan, &answer(&q)),
                    Err(e) => {
                        bad += 1;
                        crate::sink::eprintln(format_args!("uplan: {path}:{line}: {e}"));
                        output::error_json(&e)
                    }
                };
                writeln!(out, "{text}").map_err(|e| Error::io("standard output", e))?;
            }
            out.flush().map_err(|e| Error::io("standard output", e))?;
            Ok(if bad == 0 {
                ExitCode::SUCCESS
            } else {
                ExitCode::from(2)
            })
        }
        Command::Bench(cmd) => bench::run(cmd),
        Command::Launch(args) => launch::run(*args),
    }
}

/// A count option's parser: a number of at least `min` (`--queries`, `--tries`, ...). A
/// smaller one is refused as clap refuses any bad value, exit status 2, rather than quietly
/// raised.
pub fn at_least<T>(min: u64) -> impl Fn(&str) -> Result<T, String> + Clone + Send + Sync + 'static
where
    T: std::str::FromStr + TryFrom<u64> + PartialOrd,
    <T as std::str::FromStr>::Err: std::fmt::Display,
{
    between(min, u64::MAX)
}

/// As [`at_least`], and at most `max`: refused the same way, naming the limit.
pub fn between<T>(
    min: u64,
    max: u64,
) -> impl Fn(&str) -> Result<T, String> + Clone + Send + Sync + 'static
where
    T: std::str::FromStr + TryFrom<u64> + PartialOrd,
    <T as std::str::FromStr>::Err: std::fmt::Display,
{
    move |s| {
        let v: T = s.parse().map_err(|e| format!("{e}"))?;
        match (T::try_from(min), T::try_from(max)) {
            (Ok(m), _) if v < m => Err(format!("must be at least {min}")),
            (_, Ok(m)) if v > m => Err(format!("must be at most {max}")),
            _ => Ok(v),
        }
    }
}

/// The most dtrees `--tries` may ask for (its help says so). Each try is compiled and dropped in turn (only
/// the best so far is kept), so this bounds the time, not the memory: a million tries of a
/// small domain take minutes, and a typo of a few more zeros is refused, not run for days.
pub const MAX_TRIES: u64 = 1_000_000;

/// The most random queries `bench eval` and `bench report` may time (their help says
/// so): they are drawn and held first, to be timed over repeated rounds, so memory grows
/// with them (a million queries of the bundled 3blocks take about 130 MB).
pub const MAX_QUERIES: u64 = 1_000_000;

/// The longest time option, s (about 31 years): a deadline that is never reached, and far
/// from what would overflow a `Duration` or the clock it is added to (a panic).
const MAX_SECONDS: f64 = 1e9;

/// A time option's parser: a finite number of seconds, at least `min` (or more than it,
/// when `min` itself is not allowed: a budget of 0 s for what must run at all) and at most
/// [`MAX_SECONDS`]. Refused like [`at_least`]; `inf`, `NaN`, a negative or a huge number
/// would otherwise make `Duration::from_secs_f64` panic.
pub fn seconds(
    min: f64,
    min_allowed: bool,
) -> impl Fn(&str) -> Result<f64, String> + Clone + Send + Sync + 'static {
    move |s| {
        let v: f64 = s.parse().map_err(|e| format!("{e}"))?;
        if !v.is_finite() {
            return Err("must be a finite number of seconds".into());
        }
        match (min_allowed, v < min, v <= min) {
            (true, true, _) => Err(format!("must be at least {min} s")),
            (false, _, true) => Err(format!("must be more than {min} s")),
            _ if v > MAX_SECONDS => Err(format!("must be at most {MAX_SECONDS} s")),
            _ => Ok(v),
        }
    }
}

fn source_kind(s: &SourceArgs) -> Source {
    input::kind(&s.input)
}

/// The chosen engine as a closure from query to answer.
fn answerer<'p>(
    plan: &'p uplan_compiler::universal::UniversalPlan,
    engine: &str,
) -> Box<dyn FnMut(&Query) -> Answer + 'p> {
    if engine == "search" {
        let search = plan.search();
        Box::new(move |q| search.answer(q))
    } else {
        let mut eval = plan.evaluator();
        Box::new(move |q| eval.evaluate(q))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The `uplan ...` commands in `text`'s example lines, as argument lists: a trailing
    /// `\` continues a line, `#` after a space starts a comment, `|` and `&&` end a
    /// command, and '...' and "..." quote as a shell does.
    fn example_commands(text: &str) -> Vec<Vec<String>> {
        let mut commands = Vec::new();
        let mut line = String::new();
        for l in text.lines() {
            line.push_str(l.trim());
            if let Some(joined) = line.strip_suffix('\\') {
                line = format!("{joined} ");
                continue;
            }
            let mut stages = vec![Vec::new()];
            let (mut word, mut quote, mut in_word) = (String::new(), None, false);
            for c in std::mem::take(&mut line).chars().chain([' ']) {
                match (quote, c) {
                    (Some(q), c) if c == q => quote = None,
                    (Some(_), '\\') if quote == Some('"') => {}
                    (Some(_), c) => word.push(c),
                    (None, '\'' | '"') => (quote, in_word) = (Some(c), true),
                    (None, '#') if !in_word => break,
                    (None, '|' | '&') if !in_word => stages.push(Vec::new()),
                    (None, c) if c.is_whitespace() => {
                        if in_word {
                            stages.last_mut().unwrap().push(std::mem::take(&mut word));
                        }
                        in_word = false;
                    }
                    (None, c) => (word, in_word) = (word + &c.to_string(), true),
                }
            }
            for mut stage in stages.into_iter().filter(|s| !s.is_empty()) {
                if stage[0].ends_with("target/release/uplan") {
                    stage[0] = "uplan".into();
                }
                // `cargo run --release -p uplan -- bench ...` runs `uplan bench ...`.
                if let Some(dashes) = stage.iter().position(|w| w == "--") {
                    if stage.starts_with(&["cargo".to_string(), "run".to_string()]) {
                        stage.drain(..dashes);
                        stage[0] = "uplan".into();
                    }
                }
                if stage.first().is_some_and(|w| w == "uplan") {
                    commands.push(stage);
                }
            }
        }
        commands
    }

    /// The command lines of a Markdown page's `sh` and `console` blocks (in a console
    /// block, the lines after `$ ` and their continuations; the rest is output). Other
    /// blocks (`text`, `lisp`, ...) hold no commands.
    fn page_command_lines(page: &str) -> String {
        // Outside a block: None; inside one, whether it is a console block, or None for
        // a block of another kind.
        let (mut lines, mut block, mut continued) = (String::new(), None, false);
        for l in page.lines() {
            match (block, l.strip_prefix("```")) {
                (None, Some(kind)) => {
                    block = Some(match kind.trim() {
                        "console" => Some(true),
                        "sh" => Some(false),
                        _ => None,
                    })
                }
                (Some(_), Some(_)) => block = None,
                (Some(None), None) => {}
                (Some(Some(console)), None) => {
                    let command = match l.strip_prefix("$ ") {
                        Some(c) if console => Some(c),
                        _ if continued || !console => Some(l),
                        _ => None,
                    };
                    if let Some(c) = command {
                        lines += c;
                        lines += "\n";
                    }
                    continued = command.is_some() && l.ends_with('\\');
                }
                (None, None) => {}
            }
        }
        lines
    }

    fn every_command(cmd: &clap::Command, out: &mut Vec<(String, String)>) {
        if let Some(help) = cmd.get_after_help() {
            out.push((cmd.get_name().to_string(), help.to_string()));
        }
        for sub in cmd.get_subcommands() {
            every_command(sub, out);
        }
    }

    /// The workspace root, where the examples' `domains/...` are.
    fn root() -> PathBuf {
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
    }

    /// `args` parses as uplan's command line, and every bundled domain it names exists;
    /// `whose` says where the example is shown.
    fn check_example(whose: &str, args: &[String]) {
        if let Err(e) = parse_cli(args) {
            panic!("{whose} {args:?}: {e}");
        }
        for file in args.iter().filter(|a| a.starts_with("domains/")) {
            assert!(root().join(file).is_file(), "{whose} {args:?} names {file}");
        }
    }

    /// Every example that `--help` shows parses as the command line it claims to be,
    /// and every bundled domain it names exists: an example that a renamed option or
    /// file broke is found here, not by the user who copies it.
    #[test]
    fn every_help_example_parses_and_names_files_that_exist() {
        let mut helps = Vec::new();
        every_command(&Cli::command(), &mut helps);
        let mut checked = 0;
        for (name, help) in &helps {
            for args in example_commands(help) {
                check_example(&format!("{name}'s example"), &args);
                checked += 1;
            }
        }
        // Every subcommand with examples, and the top level's four.
        assert!(checked >= 20, "only {checked} examples found in {helps:?}");
    }

    /// So does every command the README shows, from building and testing to the fault
    /// and Python examples.
    #[test]
    fn every_readme_command_parses_and_names_files_that_exist() {
        let readme = std::fs::read_to_string(root().join("README.md")).unwrap();
        let commands = example_commands(&page_command_lines(&readme));
        for args in &commands {
            check_example("README's", args);
        }
        assert!(commands.len() >= 12, "only {commands:?}");
    }

    #[test]
    fn example_lines_split_as_a_shell_splits_them() {
        let help = "Examples:\n  uplan run d.dom --goals 'a=b;c=d' \\\n    --ticks 3   # note\n  \
                    echo '{\"a\": 1}' | uplan plan p.unp --queries -\n  \
                    cargo run --release -p uplan -- bench eval x.dom\n\nuplan is not it";
        assert_eq!(
            example_commands(help),
            [
                vec!["uplan", "run", "d.dom", "--goals", "a=b;c=d", "--ticks", "3"],
                vec!["uplan", "plan", "p.unp", "--queries", "-"],
                vec!["uplan", "bench", "eval", "x.dom"],
                vec!["uplan", "is", "not", "it"],
            ]
        );
        let page = "text\n```console\n$ uplan a \\\n  --b\noutput\n```\n\
                    ```sh\n# c\ncargo build && target/release/uplan c\n```\n$ uplan d\n\
                    ```text\nuplan: an error\n```\n";
        assert_eq!(
            example_commands(&page_command_lines(page)),
            [vec!["uplan", "a", "--b"], vec!["uplan", "c"]]
        );
    }
}
