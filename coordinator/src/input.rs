//! Turning the command line's input argument into a universal(n) plan: compile a domain
//! (`.dom`, or Fast Downward's `.sas` translator output), or load a plan file.

use crate::SourceArgs;
use std::path::Path;
use uplan_compiler::compile::CompileOptions;
use uplan_compiler::domain::{Domain, Semantics};
use uplan_compiler::error::{DomainError, Pos};
use uplan_compiler::query::Query;
use uplan_compiler::universal::UniversalPlan;
use uplan_compiler::{parse, planfile, prune, sas, Error, Result};

/// What kind of file an input path names.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Source {
    Domain,
    PlanFile,
}

/// By its name: `*.unp` is a plan file, in any case (`P.UNP`), as a user on a
/// case-insensitive file system names it. A regular file of another name that begins
/// with a plan file's magic tag is one too: `compile -o plan.bin` writes what any name
/// holds, and reading it back as a domain said "a domain needs -n" or "not valid UTF-8".
/// Anything else is a domain. (Only a regular file is looked into: reading from a FIFO
/// would take the bytes from the reader after it.)
pub fn kind(path: &Path) -> Source {
    if has_extension(path, "unp") || (!is_sas(path) && begins_like_plan_file(path)) {
        Source::PlanFile
    } else {
        Source::Domain
    }
}

fn begins_like_plan_file(path: &Path) -> bool {
    use std::io::Read;
    if !std::fs::metadata(path).is_ok_and(|m| m.is_file()) {
        return false;
    }
    let len = planfile::magic_prefix_len();
    let mut prefix = Vec::with_capacity(len);
    std::fs::File::open(path)
        .and_then(|f| f.take(len as u64).read_to_end(&mut prefix))
        .is_ok_and(|_| planfile::begins_like_plan_file(&prefix))
}

/// Is `path` Fast Downward's translator output (`*.sas`, in any case)?
fn is_sas(path: &Path) -> bool {
    has_extension(path, "sas")
}

fn has_extension(path: &Path, ext: &str) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case(ext))
}

/// The byte-order mark that some editors write first: not part of the text.
pub const BOM: &[u8] = "\u{feff}".as_bytes();

fn read_text(path: &Path) -> Result<(String, String)> {
    let shown = path.display().to_string();
    let mut bytes = std::fs::read(path).map_err(|e| Error::io(&shown, e))?;
    if bytes.starts_with(BOM) {
        bytes.drain(..BOM.len());
    }
    let text = String::from_utf8(bytes).map_err(|e| not_text(&shown, &e))?;
    Ok((shown, text))
}

/// A domain that is not UTF-8 text is invalid input (SPEC §3), named where its first
/// bad byte is, as the parser names positions: line, and column in characters.
fn not_text(file: &str, e: &std::string::FromUtf8Error) -> Error {
    let valid = &e.as_bytes()[..e.utf8_error().valid_up_to()];
    let valid = std::str::from_utf8(valid).unwrap_or_default();
    let line = valid.matches('\n').count() + 1;
    let col = valid
        .rsplit('\n')
        .next()
        .unwrap_or_default()
        .chars()
        .count()
        + 1;
    Error::Domain(DomainError {
        file: file.to_string(),
        pos: Pos {
            line: line as u32,
            col: col as u32,
        },
        message: "not valid UTF-8; a domain file must be UTF-8 text".into(),
    })
}

/// Read and parse a domain file: `.sas` as SAS+, anything else as the domain language.
pub fn read_domain(path: &Path) -> Result<Domain> {
    let (shown, text) = read_text(path)?;
    if is_sas(path) {
        return Ok(sas::parse_sas(&shown, &text)?.domain);
    }
    Ok(parse::parse_domain(&shown, &text)?)
}

/// The query that the input itself poses, if any: a `.sas` task's initial state and goal.
pub fn task_query(path: &Path) -> Result<Option<Query>> {
    if !is_sas(path) {
        return Ok(None);
    }
    let (shown, text) = read_text(path)?;
    Ok(Some(sas::parse_sas(&shown, &text)?.query()))
}

pub fn semantics(s: &Option<String>) -> Result<Option<Semantics>> {
    s.as_deref()
        .map(|t| t.parse::<Semantics>().map_err(Error::Invalid))
        .transpose()
}

pub fn compile_options(a: &SourceArgs) -> CompileOptions {
    let default = CompileOptions::default();
    CompileOptions {
        keep_zero_leaves: a.keep_zero_leaves,
        tries: a.tries.unwrap_or(default.tries),
        seed: a.seed.unwrap_or(default.seed),
        ..default
    }
}

/// The compile options given with a plan file: they would change nothing, since it is
/// compiled already, so they are refused rather than ignored. `--tries` is not refused
/// where the plan's parts are compiled anew (`tries_apply`).
fn refuse_compile_options(a: &SourceArgs, tries_apply: bool) -> Result<()> {
    refuse_given(
        a,
        &[
            ("--seed", a.seed.is_some()),
            ("--tries", a.tries.is_some() && !tries_apply),
            ("--keep-zero-leaves", a.keep_zero_leaves),
        ],
    )
}

/// Refuse the first of `given`'s options that was given with the plan file `a.input`.
fn refuse_given(a: &SourceArgs, given: &[(&str, bool)]) -> Result<()> {
    match given.iter().find(|(_, given)| *given) {
        Some((option, _)) => Err(Error::Invalid(format!(
            "{option} shapes a compile, and {} is compiled already: give it with the \
             domain (uplan compile DOMAIN -n N {option} ...)",
            uplan_compiler::error::path(&a.input)
        ))),
        None => Ok(()),
    }
}

/// Refuse `-n` or `--semantics` given with the plan file at `path` when the file was
/// compiled otherwise (exit status 2): it holds one compile, and answering for another
/// would answer a question that was not asked.
pub fn check_compiled_as(
    path: &Path,
    plan: &UniversalPlan,
    levels: Option<u32>,
    semantics: Option<Semantics>,
) -> Result<()> {
    let shown = uplan_compiler::error::path(path);
    if let Some(n) = levels.filter(|&n| n != plan.levels()) {
        return Err(Error::Invalid(format!(
            "{shown} was compiled for -n {}, not -n {n}",
            plan.levels()
        )));
    }
    if let Some(s) = semantics.filter(|&s| s != plan.semantics()) {
        return Err(Error::Invalid(format!(
            "{shown} was compiled with --semantics {}, not {}",
            plan.semantics().name(),
            s.name()
        )));
    }
    Ok(())
}

/// An input read and checked against the levels and semantics given with it.
enum Opened {
    Plan(Box<UniversalPlan>),
    Domain {
        domain: Domain,
        levels: u32,
        semantics: Semantics,
    },
}

/// Read the domain or plan file at `path`: a plan file must have been compiled for the
/// `levels` and `semantics` given, if any ([`check_compiled_as`]); a domain needs levels.
fn open_at(path: &Path, levels: Option<u32>, semantics: Option<Semantics>) -> Result<Opened> {
    match kind(path) {
        Source::PlanFile => {
            let plan = planfile::read(path)?;
            check_compiled_as(path, &plan, levels, semantics)?;
            Ok(Opened::Plan(Box::new(plan)))
        }
        Source::Domain => {
            let Some(levels) = levels else {
                return Err(Error::Invalid(format!(
                    "{}: a domain needs -n LEVELS",
                    uplan_compiler::error::path(path)
                )));
            };
            Ok(Opened::Domain {
                domain: read_domain(path)?,
                levels,
                semantics: semantics.unwrap_or_default(),
            })
        }
    }
}

/// The input `a` names; with a plan file, compile options are refused first.
fn open(a: &SourceArgs) -> Result<Opened> {
    let sem = semantics(&a.semantics)?;
    if kind(&a.input) == Source::PlanFile {
        refuse_compile_options(a, false)?;
    }
    open_at(&a.input, a.levels, sem)
}

/// What `what` (`launch`, `stats --agents`) compiles anew, per agent, for the input at
/// `path`: a domain with `options`, or the domain inside a plan file for the levels,
/// semantics, seed and leaves it was compiled with (only the tries of `options` apply).
/// A domain without agents is refused ([`need_agents`]).
pub fn to_distribute(
    path: &Path,
    levels: Option<u32>,
    semantics: Option<Semantics>,
    options: CompileOptions,
    what: &str,
) -> Result<(Domain, u32, Semantics, CompileOptions)> {
    let (domain, levels, semantics, options) = match open_at(path, levels, semantics)? {
        Opened::Plan(plan) => {
            let opts = CompileOptions {
                keep_zero_leaves: plan.keep_zero_leaves,
                seed: plan.seed,
                tries: options.tries,
                ..Default::default()
            };
            let (levels, semantics) = (plan.levels(), plan.semantics());
            (plan.domain, levels, semantics, opts)
        }
        Opened::Domain {
            domain,
            levels,
            semantics,
        } => (domain, levels, semantics, options),
    };
    need_agents(path, &domain, what)?;
    Ok((domain, levels, semantics, options))
}

/// [`to_distribute`] for `stats --agents`. Of a plan file's compile options, the seed and
/// the leaves are the file's to refuse; `--tries` applies to the parts, which are compiled
/// anew and of which the file records nothing, as it does for `launch`.
pub fn recompile_source(a: &SourceArgs) -> Result<(Domain, u32, Semantics, CompileOptions)> {
    if kind(&a.input) == Source::PlanFile {
        refuse_compile_options(a, true)?;
    }
    let sem = semantics(&a.semantics)?;
    to_distribute(
        &a.input,
        a.levels,
        sem,
        compile_options(a),
        "stats --agents",
    )
}

/// Refuse a domain without agents for `what` (`launch`, `stats --agents`, ...), which
/// distributes it: invalid input, naming the file.
pub fn need_agents(path: &Path, domain: &Domain, what: &str) -> Result<()> {
    if domain.agents.is_empty() {
        return Err(Error::Invalid(format!(
            "{}: {what} needs a domain whose variables or operators have :agent owners",
            uplan_compiler::error::path(path)
        )));
    }
    Ok(())
}

/// Compile the domain, or load the plan file, that `a` names.
pub fn load(a: &SourceArgs) -> Result<UniversalPlan> {
    let mut plan = load_unpruned(a)?;
    if a.prune_unselected && plan.stats.pruned.is_none() {
        refuse_unprunable(a, &plan.domain)?;
        let _spinner = Spinner::start("pruning: running every query".into());
        prune::prune_unselected(&mut plan)?;
    }
    Ok(plan)
}

/// Refuse `--prune-unselected` for a domain with too many queries to run them all,
/// naming the file it came from.
fn refuse_unprunable(a: &SourceArgs, domain: &Domain) -> Result<()> {
    match prune::queries_to_run(domain) {
        Ok(_) => Ok(()),
        Err(Error::Invalid(m)) => Err(Error::Invalid(format!(
            "{}: {m}",
            uplan_compiler::error::path(&a.input)
        ))),
        Err(e) => Err(e),
    }
}

fn load_unpruned(a: &SourceArgs) -> Result<UniversalPlan> {
    match open(a)? {
        Opened::Plan(plan) => Ok(*plan),
        Opened::Domain {
            domain,
            levels,
            semantics,
        } => {
            if a.prune_unselected {
                // Refuse before the compile, which can take minutes, not after it.
                refuse_unprunable(a, &domain)?;
            }
            let _spinner = Spinner::start(format!(
                "compiling {} for n = {levels}",
                uplan_compiler::error::path(&a.input)
            ));
            UniversalPlan::compile(domain, levels, semantics, &compile_options(a))
        }
    }
}

/// A spinner on standard error for work that takes more than a moment: it appears only
/// after half a second (and only on a terminal), and clears itself when dropped.
pub struct Spinner {
    bar: indicatif::ProgressBar,
    done: std::sync::Arc<std::sync::atomic::AtomicBool>,
}

impl Spinner {
    pub fn start(message: String) -> Spinner {
        let bar = indicatif::ProgressBar::hidden();
        bar.set_style(
            indicatif::ProgressStyle::with_template("{spinner} {msg} ({elapsed})")
                .expect("static template"),
        );
        bar.set_message(message);
        let done = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let (b, d) = (bar.clone(), done.clone());
        std::thread::spawn(move || {
            std::thread::sleep(std::time::Duration::from_millis(500));
            if !d.load(std::sync::atomic::Ordering::Relaxed) {
                b.set_draw_target(indicatif::ProgressDrawTarget::stderr());
                b.enable_steady_tick(std::time::Duration::from_millis(120));
            }
        });
        Spinner { bar, done }
    }
}

impl Drop for Spinner {
    fn drop(&mut self) {
        self.done.store(true, std::sync::atomic::Ordering::Relaxed);
        self.bar.finish_and_clear();
    }
}
