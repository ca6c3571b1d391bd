//! The run directory: what a launch writes into `--out`, by name, and what it clears of
//! a run that wrote there before.
//!
//! A run's record is the live records ([`output::RECORDS`]), `summary.json`,
//! `agents.json`, and each agent's part (`parts/N.part`) and log (`logs/N.log`), N the
//! agent's number in the domain. A launch into a directory that holds an earlier run's
//! record first removes that record — every file of those names, for any N — so that
//! whatever this run leaves, ended or failed, is its own: never an old `summary.json`
//! beside new parts, nor an old `agents.json` whose pids a reader would signal. Nothing
//! else in the directory is touched, and no input is among what is removed.

use super::{output, LaunchArgs};
use std::path::{Path, PathBuf};
use uplan_compiler::{Error, Result};

pub const SUMMARY: &str = "summary.json";
pub const PIDS: &str = "agents.json";

const PARTS: &str = "parts";
const LOGS: &str = "logs";
pub const SUBDIRECTORIES: [&str; 2] = [PARTS, LOGS];

/// Where agent `a`'s part goes in the run directory `dir`.
pub fn part_file(dir: &Path, a: usize) -> PathBuf {
    dir.join(PARTS).join(format!("{a}.part"))
}

/// Where agent `a`'s log goes in the run directory `dir`.
pub fn log_file(dir: &Path, a: usize) -> PathBuf {
    dir.join(LOGS).join(format!("{a}.log"))
}

/// Every file a run writes into its directory `dir`: the record of the run, and the part
/// and log of each of `agents`.
pub fn run_files(dir: &Path, agents: &[usize]) -> Vec<PathBuf> {
    let record = output::RECORDS.iter().chain(&[SUMMARY, PIDS]);
    let mut files: Vec<PathBuf> = record.map(|f| dir.join(f)).collect();
    for &a in agents {
        files.push(part_file(dir, a));
        files.push(log_file(dir, a));
    }
    files
}

/// The files of an earlier run's record in `dir`, as they are there now: those of
/// [`run_files`] that exist, for every agent number found under `parts/` and `logs/`.
fn earlier_record(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut agents = Vec::new();
    for (sub, ext) in SUBDIRECTORIES.into_iter().zip(["part", "log"]) {
        let d = dir.join(sub);
        let entries = match std::fs::read_dir(&d) {
            Ok(e) => e,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => continue,
            Err(e) => return Err(Error::io(uplan_compiler::error::path(&d), e)),
        };
        for entry in entries {
            let entry = entry.map_err(|e| Error::io(uplan_compiler::error::path(&d), e))?;
            let name = entry.file_name();
            let number = name
                .to_str()
                .and_then(|n| n.strip_suffix(ext)?.strip_suffix('.'))
                // As `part_file` writes it: digits, no sign, no leading zero.
                .filter(|n| n.bytes().all(|b| b.is_ascii_digit()))
                .and_then(|n| n.parse::<usize>().ok().filter(|a| a.to_string() == n));
            agents.extend(number);
        }
    }
    agents.sort_unstable();
    agents.dedup();
    Ok(run_files(dir, &agents)
        .into_iter()
        .filter(|f| f.symlink_metadata().is_ok_and(|m| !m.is_dir()))
        .collect())
}

/// Make `dir` ready for a run of `agents`: refuse it if the run's files or an earlier
/// run's there include one of the inputs (exit status 2), then remove that earlier record
/// and make the subdirectories. Called before anything of the run is written.
pub fn prepare(a: &LaunchArgs, dir: &Path, agents: &[usize]) -> Result<()> {
    let earlier = earlier_record(dir)?;
    let ours = run_files(dir, agents);
    let theirs = earlier.iter().filter(|f| !ours.contains(f)).cloned();
    refuse_inputs_among(a, &ours.iter().cloned().chain(theirs).collect::<Vec<_>>())?;
    refuse_directories_among(dir, &ours)?;
    for f in &earlier {
        match std::fs::remove_file(f) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(Error::io(uplan_compiler::error::path(f), e)),
        }
    }
    crate::sink::make_directories("--out", dir, &SUBDIRECTORIES)
}

/// Refuse a run one of whose `files` in `dir` is a directory (exit status 2): found only
/// when written, `summary.json` as a directory failed the run after its last tick, hours
/// into a `--ticks 0` run.
fn refuse_directories_among(dir: &Path, files: &[PathBuf]) -> Result<()> {
    match files
        .iter()
        .find(|f| f.metadata().is_ok_and(|m| m.is_dir()))
    {
        Some(f) => Err(Error::Invalid(format!(
            "--out {}: {} is a directory, where the run writes a file of that name",
            uplan_compiler::error::path(dir),
            uplan_compiler::error::path(f.strip_prefix(dir).unwrap_or(f))
        ))),
        None => Ok(()),
    }
}

/// Refuse a run whose `files` include one of its inputs (exit status 2).
pub fn refuse_inputs_among(a: &LaunchArgs, files: &[PathBuf]) -> Result<()> {
    let mut inputs = vec![("the input", a.input.as_path())];
    inputs.extend(a.zenoh_config.as_deref().map(|p| ("--zenoh-config", p)));
    let outputs: Vec<(&str, &Path)> = files.iter().map(|f| ("--out", f.as_path())).collect();
    crate::sink::refuse_same_files(&inputs, &outputs)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_earlier_record_is_its_files_by_name_only() {
        // Removed when the test ends, passed or failed.
        let scratch = crate::sink::Dir::new("rundir");
        let dir = scratch.0.clone();
        for sub in [PARTS, LOGS] {
            std::fs::create_dir_all(dir.join(sub)).unwrap();
        }
        let ours = [
            "summary.json",
            "world.jsonl",
            "parts/0.part",
            "parts/12.part",
            "logs/12.log",
        ];
        let theirs = [
            "notes.txt",
            "parts/notes.txt",
            "parts/012.part",
            "parts/+1.part",
            "parts/1.log",
            "logs/x.log",
        ];
        for f in ours.iter().chain(&theirs) {
            std::fs::write(dir.join(f), "x").unwrap();
        }
        let mut found: Vec<String> = earlier_record(&dir)
            .unwrap()
            .iter()
            .map(|f| f.strip_prefix(&dir).unwrap().display().to_string())
            .collect();
        found.sort();
        let mut want: Vec<String> = ours.iter().map(|s| s.to_string()).collect();
        want.sort();
        assert_eq!(found, want);
        // One of the run's files as a directory is refused, naming it.
        std::fs::create_dir(dir.join("decisions.jsonl")).unwrap();
        let e = refuse_directories_among(&dir, &run_files(&dir, &[0])).unwrap_err();
        assert!(e.is_invalid_input(), "{e}");
        assert!(
            e.to_string().ends_with(
                ": decisions.jsonl is a directory, where the run writes a file of that name"
            ),
            "{e}"
        );
        std::fs::remove_dir(dir.join("decisions.jsonl")).unwrap();
        std::fs::create_dir(dir.join("logs/3.log")).unwrap();
        let e = refuse_directories_among(&dir, &run_files(&dir, &[3])).unwrap_err();
        assert!(e.to_string().contains(": logs/3.log is a directory"), "{e}");
        std::fs::remove_dir(dir.join("logs/3.log")).unwrap();
        assert!(refuse_directories_among(&dir, &run_files(&dir, &[3])).is_ok());
        // A directory that does not exist yet holds no record.
        assert!(earlier_record(&dir.join("new")).unwrap().is_empty());
    }
}
