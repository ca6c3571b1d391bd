//! Results saved with `bench scaling --json`, read back by `--from-json` to write the page.
//!
//! A saved file is data that another build may have written or a user may have edited, and
//! the page takes its records at their word: a run that ran has its sizes and what it
//! measured, a depth sets how far a figure's lines go, a K how many parts there are. So
//! every file is checked before any of it is drawn, and each inconsistency is invalid input
//! (exit status 2) naming the file, the record (its index in `runs` and its configuration)
//! and what is wrong, where it would otherwise have panicked, run out of memory or drawn
//! nonsense. A file of another wire protocol than this build's is refused, naming both: its
//! runs measured other agents. What follows from the runs (the ratios, fits and limits) is
//! worked out again rather than read.

use super::{Config, Record, Scaling, Status};
use crate::gen::Coupling;
use serde_json::Value;
use std::path::{Path, PathBuf};
use uplan_compiler::{names, Error, Result};

/// No measurement of a real run comes near this (as µs, 31 years; as bytes or nodes, a
/// petabyte), and below it nothing the page works out from one overflows to infinity.
const MEASURED_MAX: f64 = 1e15;

/// The results saved with `--json` in `files`, as one: the first file's sweep, with the
/// runs of the others after its own, and the command that made the page.
pub fn from_json(files: &[PathBuf], dir: &Path) -> Result<Scaling> {
    let mut parts = Vec::new();
    for file in files {
        let shown = uplan_compiler::error::path(file);
        let bytes = std::fs::read(file).map_err(|e| Error::io(&shown, e))?;
        parts.push((file.as_path(), parse(&shown, &bytes)?));
    }
    merge(parts, dir)
}

/// One saved result, checked; `shown` names its file.
fn parse(shown: &str, bytes: &[u8]) -> Result<Scaling> {
    let part: Scaling = serde_json::from_slice(bytes)
        .map_err(|e| Error::Invalid(format!("{shown}: not a bench scaling result: {e}")))?;
    check(&part).map_err(|e| Error::Invalid(format!("{shown}: {e}")))?;
    Ok(part)
}

/// The results of `parts` (each with its file) on one page written into `dir`.
fn merge(parts: Vec<(&Path, Scaling)>, dir: &Path) -> Result<Scaling> {
    let mut result: Option<Scaling> = None;
    // Each file's command and its path as given.
    let mut made: Vec<(String, String)> = Vec::new();
    // Each configuration once on a page, with the file and the record that measured it.
    let mut seen: Vec<(Config, String)> = Vec::new();
    for (file, part) in parts {
        let shown = uplan_compiler::error::path(file);
        for (i, r) in part.runs.iter().enumerate() {
            if let Some((_, first)) = seen.iter().find(|(c, _)| *c == r.config) {
                return Err(Error::Invalid(format!(
                    "{shown}: {}: measured already, by {first}: a page has one run of each \
                     configuration",
                    record(i, &r.config)
                )));
            }
            seen.push((r.config.clone(), format!("runs[{i}] of {shown}")));
        }
        made.push((part.command.clone(), shown));
        match &mut result {
            None => result = Some(part),
            Some(r) => {
                r.runs.extend(part.runs);
                r.wall_s += part.wall_s;
            }
        }
    }
    let mut result = result.ok_or_else(|| Error::Invalid("--from-json: no file".into()))?;
    // A run measured its own round trip; older ones use their sweep's, and the first
    // file's stands for all.
    result.work_out();
    // The page quotes how it was made, with the paths as given: measured, then written
    // from the saved results. A sweep that wrote its page into this same --out made the
    // very same page, and its command alone says so.
    let out = uplan_compiler::error::path(dir);
    result.command = match made.as_slice() {
        [(one, _)] if one.ends_with(&format!(" --out {}", dir.display())) => one.clone(),
        _ => {
            let measured: Vec<String> = made
                .iter()
                .map(|(command, file)| format!("{command} --json > {file}"))
                .collect();
            let files: Vec<&str> = made.iter().map(|(_, file)| file.as_str()).collect();
            format!(
                "{}` then `uplan bench scaling --from-json {} --out {out}",
                measured.join("` and `"),
                files.join(",")
            )
        }
    };
    Ok(result)
}

/// How a message names record `i`: its place in `runs` and its configuration.
fn record(i: usize, c: &Config) -> String {
    format!(
        "runs[{i}] ({} K = {} n = {})",
        names::quote(&c.label()),
        c.agents,
        c.levels
    )
}

/// Is `s` a result this build can draw? What is wrong, if not.
fn check(s: &Scaling) -> std::result::Result<(), String> {
    let ours = uplan_agent::wire::PROTOCOL;
    if s.protocol != Some(ours) {
        let theirs = s
            .protocol
            .map_or("3 or earlier (not recorded)".into(), |p| p.to_string());
        return Err(format!(
            "measured with wire protocol {theirs}, and this build's agents speak protocol \
             {ours}: measure again with this build, or write the page with the uplan that \
             measured them"
        ));
    }
    if s.cores == 0 {
        return Err("cores is 0; a run had at least one".into());
    }
    if !(1..=MEASURED_MAX as u64).contains(&s.ticks) {
        return Err(format!(
            "ticks is {}; a sweep runs 1 to {MEASURED_MAX:e} ticks",
            s.ticks
        ));
    }
    measured("rtt", &s.rtt)?;
    if s.rtt.p50_us <= 0.0 {
        return Err("rtt.p50_us is 0; every latency is put against it".into());
    }
    for (i, r) in s.runs.iter().enumerate() {
        check_record(r).map_err(|e| format!("{}: {e}", record(i, &r.config)))?;
    }
    Ok(())
}

/// Is `r` a record that a run of this build could have made? What is wrong, if not.
fn check_record(r: &Record) -> std::result::Result<(), String> {
    let c = &r.config;
    c.coupling.parse::<Coupling>()?;
    let k = c.agents;
    if !(1..=crate::gen::MAX_AGENTS).contains(&k) {
        return Err(format!(
            "agents is {k}; K is 1 to {}",
            crate::gen::MAX_AGENTS
        ));
    }
    if !(1..=super::MAX_LEVELS).contains(&c.levels) {
        return Err(format!(
            "levels is {}; n is 1 to {}",
            c.levels,
            super::MAX_LEVELS
        ));
    }
    let ran = r.status == Status::Ran;
    let missing = |what: &str| format!("status is '{}' but {what} is null", r.status);
    match (&r.sizes, &r.run) {
        (None, _) if ran => return Err(missing("sizes")),
        (_, None) if ran => return Err(missing("run")),
        (_, Some(_)) if !ran => {
            return Err(format!(
                "status is '{}' but it has a run; only a record that ran has one",
                r.status
            ))
        }
        (Some(_), _) if r.status == Status::Skipped => {
            return Err(
                "status is 'skipped' but it has sizes; a skipped one was not compiled".into(),
            )
        }
        _ => {}
    }
    if let Some(z) = &r.sizes {
        measured("sizes", z)?;
        if !(1..=k).contains(&z.depth) {
            return Err(format!(
                "sizes.depth is {}; with K = {k} an agent tree is 1 to {k} deep",
                z.depth
            ));
        }
        let lengths = [
            ("part_nodes", z.part_nodes.len(), k, "one per agent"),
            (
                "edge_entries",
                z.edge_entries.len(),
                k - 1,
                "one per tree edge",
            ),
        ];
        for (what, len, want, why) in lengths {
            if len != want {
                return Err(format!(
                    "sizes.{what} has {len} entries for K = {k}; it has {why}, {want}"
                ));
            }
        }
        if !z.edge_instances.is_empty() && z.edge_instances.len() != k - 1 {
            return Err(format!(
                "sizes.edge_instances has {} entries for K = {k}; it has one per tree edge, \
                 {}, or none in results from before",
                z.edge_instances.len(),
                k - 1
            ));
        }
    }
    if let Some(m) = &r.run {
        measured("run", m)?;
        if m.ticks == 0 {
            return Err("run.ticks is 0; a run that ran had at least one tick".into());
        }
        let counts = [
            ("coordinated_ticks", m.coordinated_ticks),
            ("cost_matches", m.cost_matches),
            ("plan_ticks", m.plan_ticks),
            ("wire.observed_ticks", m.wire.observed_ticks),
        ];
        if let Some((what, n)) = counts.iter().find(|(_, n)| *n > m.ticks) {
            return Err(format!(
                "run.{what} is {n}, more than the run's {} ticks",
                m.ticks
            ));
        }
        if !m.agent_rss_kib.is_empty() && m.agent_rss_kib.len() != k {
            return Err(format!(
                "run.agent_rss_kib has {} entries for K = {k}; it has one per agent, or none",
                m.agent_rss_kib.len()
            ));
        }
        if m.rtt_p50_us == Some(0.0) {
            return Err("run.rtt_p50_us is 0; the run's latency bound is put against it".into());
        }
    }
    Ok(())
}

/// Is every number in `x` (at `path`) one that a run can measure: 0 to [`MEASURED_MAX`]?
fn measured(path: &str, x: &impl serde::Serialize) -> std::result::Result<(), String> {
    let v = serde_json::to_value(x).map_err(|e| format!("{path}: {e}"))?;
    numbers_measured(path, &v)
}

fn numbers_measured(path: &str, v: &Value) -> std::result::Result<(), String> {
    match v {
        Value::Number(n) => match n.as_f64() {
            Some(x) if (0.0..=MEASURED_MAX).contains(&x) => Ok(()),
            _ => Err(format!(
                "{path} is {n}; a measurement is 0 to {MEASURED_MAX:e}"
            )),
        },
        Value::Array(items) => items
            .iter()
            .enumerate()
            .try_for_each(|(i, x)| numbers_measured(&format!("{path}[{i}]"), x)),
        Value::Object(fields) => fields
            .iter()
            .try_for_each(|(k, x)| numbers_measured(&format!("{path}.{k}"), x)),
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::sink::Dir;

    /// `v` saved as `name` in `d`.
    fn save(d: &Dir, name: &str, v: &Value) -> PathBuf {
        let p = d.0.join(name);
        std::fs::write(&p, v.to_string()).unwrap();
        p
    }

    /// The sweep that docs/scaling.md was written from.
    fn committed() -> Value {
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/scaling.json");
        serde_json::from_slice(&std::fs::read(p).unwrap()).unwrap()
    }

    /// Each record that no run of this build makes, and a file of another protocol, is
    /// refused as invalid input that names the file, the record and what is wrong — where
    /// the page once panicked (a run that ran without its measurements), ran out of memory
    /// (a depth of ten million set a loop of a figure) or drew it anyway.
    #[test]
    fn a_record_that_no_run_makes_is_refused_naming_it() {
        let d = Dir::new("saved-refused");
        type Edit = fn(&mut Value);
        let cases: [(Edit, &str); 14] = [
            (
                |v| v["runs"][3]["run"] = Value::Null,
                "runs[3] (none K = 8 n = 1): status is 'ran' but run is null",
            ),
            (
                |v| v["runs"][3]["sizes"] = Value::Null,
                "runs[3] (none K = 8 n = 1): status is 'ran' but sizes is null",
            ),
            (
                |v| v["runs"][0]["sizes"]["depth"] = 10_000_000.into(),
                "runs[0] (none K = 1 n = 1): sizes.depth is 10000000; with K = 1 an agent \
                 tree is 1 to 1 deep",
            ),
            (
                |v| v["runs"][2]["sizes"]["depth"] = 0.into(),
                "runs[2] (none K = 4 n = 1): sizes.depth is 0; with K = 4",
            ),
            (
                |v| v["protocol"] = 999.into(),
                "measured with wire protocol 999, and this build's agents speak protocol 5",
            ),
            (
                |v| drop(v.as_object_mut().unwrap().remove("protocol")),
                "measured with wire protocol 3 or earlier (not recorded), and this build's",
            ),
            (
                |v| v["runs"][5]["run"]["wire"]["tables"] = (-1.0).into(),
                "runs[5] (none K = 32 n = 1): run.wire.tables is -1.0; a measurement is 0 \
                 to 1e15",
            ),
            (
                |v| v["rtt"]["p50_us"] = 0.0.into(),
                "rtt.p50_us is 0; every latency is put against it",
            ),
            (
                |v| v["runs"][1]["sizes"]["part_nodes"] = Value::Array(Vec::new()),
                "runs[1] (none K = 2 n = 1): sizes.part_nodes has 0 entries for K = 2; it \
                 has one per agent, 2",
            ),
            (
                |v| v["runs"][1]["run"]["cost_matches"] = 101.into(),
                "runs[1] (none K = 2 n = 1): run.cost_matches is 101, more than the run's \
                 100 ticks",
            ),
            (
                |v| v["runs"][1]["status"] = "done".into(),
                "not a bench scaling result: unknown variant `done`, expected one of `ran`, \
                 `compile-timeout`, `compile-memory`, `compile-error`, `run-failed`, `skipped` \
                 at line",
            ),
            (
                |v| v["runs"][1]["coupling"] = "ring".into(),
                "runs[1] (ring K = 2 n = 1): unknown coupling 'ring'",
            ),
            (
                |v| v["runs"][1]["agents"] = 300.into(),
                "runs[1] (none K = 300 n = 1): agents is 300; K is 1 to 256",
            ),
            (
                |v| v["runs"][1]["status"] = "run-failed".into(),
                "runs[1] (none K = 2 n = 1): status is 'run-failed' but it has a run",
            ),
        ];
        for (i, (edit, wanted)) in cases.iter().enumerate() {
            let mut v = committed();
            edit(&mut v);
            let file = save(&d, &format!("case{i}.json"), &v);
            let e = from_json(std::slice::from_ref(&file), &d.0).unwrap_err();
            assert!(e.is_invalid_input(), "{e}");
            let e = e.to_string();
            let at = format!("{}: ", file.display());
            assert!(e.starts_with(&at) && e.contains(wanted), "case {i}: {e}");
        }
        // One configuration twice on a page, from two files.
        let (a, b) = (
            save(&d, "a.json", &committed()),
            save(&d, "b.json", &committed()),
        );
        let e = from_json(&[a.clone(), b.clone()], &d.0)
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            format!(
                "{}: runs[0] (none K = 1 n = 1): measured already, by runs[0] of {}: a page \
                 has one run of each configuration",
                b.display(),
                a.display()
            )
        );
        // And the file itself passes.
        assert_eq!(from_json(&[a], &d.0).unwrap().runs.len(), 168);
    }

    /// The page says what was run, with the paths as given: the measuring command, where
    /// its JSON went, and the `--from-json` that wrote the page into this `--out` (not
    /// `docs`, whatever it was); the figures are in that `--out`'s img. A sweep that wrote
    /// its page into the same `--out` made this very page, and is quoted alone.
    #[test]
    fn the_page_quotes_what_was_run_with_the_paths_as_given() {
        let d = Dir::new("saved-quoted");
        let file = save(&d, "sweep.json", &committed());
        let out = Path::new("site/pages");
        let s = from_json(std::slice::from_ref(&file), out).unwrap();
        let measured = committed()["command"].as_str().unwrap().to_string();
        assert_eq!(
            s.command,
            format!(
                "{measured} --json > {}` then `uplan bench scaling --from-json {} --out \
                 site/pages",
                file.display(),
                file.display()
            )
        );
        let page = crate::scaling::report::markdown(&s, out, &Err("not drawn".into()));
        assert!(
            page.contains("the figures in `site/pages/img/scaling-*` come from the same run"),
            "{page}"
        );
        assert!(!page.contains("docs/img"), "{page}");
        let mut own = committed();
        own["command"] = format!("{measured} --out site/pages").into();
        let own = save(&d, "own.json", &own);
        let s = from_json(&[own], out).unwrap();
        assert_eq!(s.command, format!("{measured} --out site/pages"));
    }

    /// A page leaves out what it has no runs for, and says so in a line: the figure of
    /// independent agents without a run of coupling none (it was drawn with an empty
    /// legend and the same K label over and over), the latency lines with too few runs
    /// per coupling (a header without rows), and when nothing ran, the figures of latency
    /// and bytes and the tables of runs.
    #[test]
    fn a_page_leaves_out_what_it_has_no_runs_for() {
        let d = Dir::new("saved-left-out");
        let page = |keep: fn(&Value) -> bool| {
            let mut v = committed();
            v["runs"].as_array_mut().unwrap().retain(keep);
            let s = from_json(&[save(&d, "some.json", &v)], &d.0).unwrap();
            let wanting = crate::scaling::figures::wanting(&s.undelayed().balanced());
            let figures = crate::scaling::figures::Figures {
                drawn: Vec::new(),
                left_out: wanting.iter().flatten().copied().collect(),
            };
            let md = crate::scaling::report::markdown(&s, &d.0, &Ok(figures));
            (wanting.map(|w| w.is_some()), md)
        };
        let lines = "Least-squares lines of the tick latency p50";
        let (wanting, md) = page(|r| {
            r["coupling"] == "chain" && r["agents"].as_u64() <= Some(2) && r["levels"] == 1
        });
        assert_eq!(wanting, [true, false, false]);
        assert!(md.contains(
            "No run of independent agents (coupling none) compiled: no figure of their DNNF \
             nodes against K."
        ));
        assert!(!md.contains(lines), "{md}");
        assert!(
            md.contains("No coupling ran at three configurations or more: no least-squares lines")
        );
        assert!(md.contains("| chain | 2 | 2 |"), "{md}");
        // Nothing ran: the two that did not compile, and the one skipped after them.
        let (wanting, md) = page(|r| r["status"] != "ran");
        assert_eq!(wanting, [true, true, true]);
        assert!(md.contains("No run ran: no figure of the tick latency."));
        assert!(md.contains("No run with an agent-tree edge (K ≥ 2) ran: no figure of bytes"));
        assert!(md.contains("Per depth, the runs' median tick latency: no run ran.\n"));
        assert!(md.contains("### Runs\n\nNo configuration ran.\n"), "{md}");
        // With them all, all of it, as on the committed page.
        let (wanting, md) = page(|_| true);
        assert_eq!(wanting, [false; 3]);
        assert!(md.contains(lines) && !md.contains("No run"), "{md}");
    }

    /// Every number of `v` but the ratios (worked out again) and the fits and limits (the
    /// same): the JSON pointer of each.
    fn numbers(v: &Value, at: String, out: &mut Vec<String>) {
        match v {
            Value::Number(_) => out.push(at),
            Value::Array(items) => {
                for (i, x) in items.iter().enumerate() {
                    numbers(x, format!("{at}/{i}"), out);
                }
            }
            Value::Object(fields) => {
                for (k, x) in fields {
                    if !["derived", "fits", "limits"].contains(&k.as_str()) {
                        numbers(x, format!("{at}/{k}"), out);
                    }
                }
            }
            _ => {}
        }
    }

    /// No saved result that parses makes the page panic, whatever its numbers: each of
    /// them, in a sweep small enough to try them all (K up to 4 at n = 1, both trees), is
    /// set in turn to 0, to a tiny and to the largest measurement, and past it; the result
    /// is refused as invalid input or the page is written. The figures are drawn (on a
    /// host with a font) for the same values in every run at once, and in the first run
    /// alone.
    #[test]
    fn no_saved_numbers_make_the_page_panic() {
        let d = Dir::new("saved-numbers");
        std::fs::create_dir_all(d.0.join("img")).unwrap();
        let mut base = committed();
        base["runs"]
            .as_array_mut()
            .unwrap()
            .retain(|r| r["agents"].as_u64() <= Some(4) && r["levels"] == 1);
        assert_eq!(base["runs"].as_array().unwrap().len(), 18);
        let mut leaves = Vec::new();
        numbers(&base, String::new(), &mut leaves);
        let values: [Value; 4] = [
            0.into(),
            1e-300.into(),
            (MEASURED_MAX as u64).into(),
            u64::MAX.into(),
        ];
        let page = |v: &Value, figures: bool| {
            let bytes = v.to_string().into_bytes();
            let s = match parse("fuzz.json", &bytes)
                .and_then(|s| merge(vec![(Path::new("fuzz.json"), s)], &d.0))
            {
                Ok(s) => s,
                Err(e) => return assert!(e.is_invalid_input(), "{e}"),
            };
            let drawn = match figures {
                true => {
                    let mut batch = crate::sink::Batch::default();
                    crate::scaling::figures::draw_all(&d.0.join("img"), &s, &mut batch).unwrap()
                }
                false => Err("not drawn".to_string()),
            };
            crate::scaling::report::markdown(&s, &d.0, &drawn);
        };
        for leaf in &leaves {
            for x in &values {
                let mut v = base.clone();
                *v.pointer_mut(leaf).unwrap() = x.clone();
                page(&v, false);
            }
        }
        // The same number in every run: every leaf of the first run, in all of them.
        let first: Vec<&String> = leaves
            .iter()
            .filter(|l| l.starts_with("/runs/0/"))
            .collect();
        for leaf in first {
            for x in &values {
                let mut all = base.clone();
                for r in 0..18 {
                    let at = leaf.replacen("/runs/0/", &format!("/runs/{r}/"), 1);
                    if let Some(slot) = all.pointer_mut(&at) {
                        *slot = x.clone();
                    }
                }
                page(&all, true);
                let mut one = base.clone();
                *one.pointer_mut(leaf).unwrap() = x.clone();
                page(&one, true);
            }
        }
    }
}
