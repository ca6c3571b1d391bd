//! Where results go: standard output, and the files that options name.
//!
//! * Standard output is written whole and flushed; a failure (a reader that closed the pipe,
//!   a full disk) is an I/O error, exit status 1 (SPEC §3), never a panic as `println!`
//!   would make it.
//! * An output path that names an input of the same command (or another output) is refused
//!   before any work, exit status 2: the input would be lost.
//! * An output path is written atomically (a temporary file beside it, then a rename) when
//!   it is a regular file or does not exist yet; through a symbolic link, atomically to what
//!   it points at (the link stays); into a FIFO or a device directly, as a shell's `>` does.
//!   Every output a user asks for goes through [`write`](fn@write) or [`write_with`]
//!   (reports, pages, figures, traces, summaries): an interrupted or failed run leaves the
//!   old file or the whole new one, never half of one. Outputs that belong together (a
//!   page and its figures, a trace and its summary) go through one [`Batch`], which
//!   replaces all of them or, when one cannot be written, none. Files that record a live run as it goes (`uplan
//!   launch`'s `world.jsonl`, the agents' logs) are appended to in place instead, whole
//!   lines at a time, so that what happened before an interruption is kept.

use std::fmt::Display;
use std::io::Write;
use std::path::{Path, PathBuf};
use uplan_compiler::planfile::Staged;
use uplan_compiler::{Error, Result};

/// What errors say for standard output.
pub const STDOUT: &str = "standard output";

/// Write `text` to standard output and flush it.
pub fn print(text: impl AsRef<[u8]>) -> Result<()> {
    let mut out = std::io::stdout().lock();
    out.write_all(text.as_ref())
        .and_then(|()| out.flush())
        .map_err(|e| Error::io(STDOUT, e))
}

/// Write `line` and a newline to standard output and flush it.
pub fn println(line: impl Display) -> Result<()> {
    print(format!("{line}\n"))
}

/// Write `line` and a newline to standard error. A standard error that cannot be written
/// has nowhere left to report to, so its failure is ignored: not a panic, as `eprintln!`
/// makes it (exit status 101 for `uplan ... 2>/dev/full`), and not a change of the exit
/// status that the command's own outcome sets.
pub fn eprintln(line: impl Display) {
    let _ = writeln!(std::io::stderr().lock(), "{line}");
}

/// Symbolic links followed at most, as Linux's `open` does (ELOOP beyond).
const MAX_LINKS: usize = 40;

/// The path that writing `path` must change: `path` itself, or the end of its chain of
/// symbolic links (which need not exist yet).
fn resolve(path: &Path) -> Result<PathBuf> {
    let mut p = path.to_path_buf();
    for _ in 0..MAX_LINKS {
        match std::fs::symlink_metadata(&p) {
            Ok(m) if m.file_type().is_symlink() => {
                let target = std::fs::read_link(&p).map_err(|e| Error::io(shown(path), e))?;
                p = match p.parent() {
                    Some(dir) if target.is_relative() => dir.join(target),
                    _ => target,
                };
            }
            _ => return Ok(p),
        }
    }
    Err(Error::io(
        shown(path),
        std::io::Error::other("too many levels of symbolic links"),
    ))
}

fn shown(p: &Path) -> String {
    p.display().to_string()
}

/// Is `path` (already resolved) something to write into rather than replace: a FIFO, a
/// character or block device, a socket?
fn is_stream(path: &Path) -> bool {
    std::fs::metadata(path).is_ok_and(|m| !m.is_file() && !m.is_dir())
}

/// Write `bytes` to `path`, as the module docs say.
pub fn write(path: &Path, bytes: &[u8]) -> Result<()> {
    write_with(path, |w| w.write_all(bytes))
}

/// Write what `fill` writes to `path`, as the module docs say: for an output made as it
/// is written (a trace, say), so that it need not be held whole in memory first. When
/// `fill` fails, a regular file keeps what it held and no temporary file is left.
pub fn write_with(
    path: &Path,
    fill: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> Result<()> {
    match stage_with(path, fill)? {
        Some(staged) => staged.commit(),
        None => Ok(()),
    }
}

/// A regular file's new content staged beside it, or `None` for a stream (a FIFO, a
/// device), which is written at once: it has nothing to keep and nothing to rename.
fn stage_with(
    path: &Path,
    fill: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> Result<Option<Staged>> {
    let target = resolve(path)?;
    if is_stream(&target) {
        let result = std::fs::OpenOptions::new()
            .write(true)
            .open(&target)
            .and_then(|f| {
                let mut w = std::io::BufWriter::new(f);
                fill(&mut w)?;
                w.flush()
            });
        return result.map(|()| None).map_err(|e| Error::io(shown(path), e));
    }
    uplan_compiler::planfile::stage_with(&target, fill).map(Some)
}

/// Outputs that belong together — a page and its figures, a trace and its summary —
/// replaced together: each is written in full beside its file first ([`Batch::write`],
/// [`Batch::write_with`]), and only [`Batch::commit`] renames them into place. An output
/// that cannot be written, or a batch dropped before its commit, leaves every file as it
/// was, so the set is never half old and half new. (A stream among them is written at
/// once, as [`write_with`] writes it.)
#[derive(Default)]
#[must_use = "nothing is replaced unless the batch is committed"]
pub struct Batch {
    staged: Vec<Staged>,
}

impl Batch {
    /// Stage `bytes` for `path`.
    pub fn write(&mut self, path: &Path, bytes: &[u8]) -> Result<()> {
        self.write_with(path, |w| w.write_all(bytes))
    }

    /// Stage what `fill` writes for `path`.
    pub fn write_with(
        &mut self,
        path: &Path,
        fill: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
    ) -> Result<()> {
        self.staged.extend(stage_with(path, fill)?);
        Ok(())
    }

    /// Rename every staged file into place, in the order staged. Only a rename within
    /// one directory can fail here, which leaves the files before it replaced.
    pub fn commit(self) -> Result<()> {
        self.staged.into_iter().try_for_each(Staged::commit)
    }
}

/// What a file is, for telling two paths of one file apart from two files.
#[derive(Debug, PartialEq, Eq)]
enum Identity {
    /// An existing file: its device and inode.
    Inode(u64, u64),
    /// A file still to be made: its absolute path, through existing directories'
    /// canonical paths.
    Path(PathBuf),
}

fn identity(path: &Path) -> Identity {
    use std::os::unix::fs::MetadataExt;
    let p = resolve(path).unwrap_or_else(|_| path.to_path_buf());
    if let Ok(m) = std::fs::metadata(&p) {
        return Identity::Inode(m.dev(), m.ino());
    }
    let absolute = std::path::absolute(&p).unwrap_or(p);
    let canonical = match (absolute.parent(), absolute.file_name()) {
        (Some(dir), Some(name)) => std::fs::canonicalize(dir)
            .map(|d| d.join(name))
            .unwrap_or_else(|_| absolute.clone()),
        _ => absolute,
    };
    Identity::Path(canonical)
}

/// Refuse, as invalid input and before any work, an output directory (`--out`, named by
/// `what`) that exists as something else: `create_dir_all` would fail only once the work
/// is done, with a bare "File exists". A directory, or nothing yet, passes; what cannot be
/// made is left to `create_dir_all` to report.
pub fn refuse_non_directory(what: &str, dir: &Path) -> Result<()> {
    if is_non_directory(dir) {
        return Err(Error::Invalid(format!(
            "{what} {}: not a directory; {what} names a directory to write into (made if missing)",
            uplan_compiler::error::path(dir)
        )));
    }
    Ok(())
}

fn is_non_directory(p: &Path) -> bool {
    std::fs::metadata(p).is_ok_and(|m| !m.is_dir())
}

/// Refuse, before any work, an output file `path` (named by `what`) that cannot be
/// written: checked only when written, a compile's result would be lost. A directory, or
/// a name that ends in `/`, is invalid input; a directory to hold the file that is
/// missing or not a directory is the I/O error that the write would meet.
pub fn refuse_unwritable_file(what: &str, path: &Path) -> Result<()> {
    use std::os::unix::ffi::OsStrExt;
    let target = resolve(path)?;
    let is_dir = std::fs::metadata(&target).is_ok_and(|m| m.is_dir());
    // A name that ends in `/` but is not a directory (yet) says so, not "a directory":
    // `-o plan.unp/` beside the file plan.unp is a typo, not a directory.
    let why = match (is_dir, path.as_os_str().as_bytes().ends_with(b"/")) {
        (true, _) => "a directory",
        (false, true) => "names a directory (it ends in '/')",
        (false, false) => "",
    };
    if !why.is_empty() {
        return Err(Error::Invalid(format!(
            "{what} {}: {why}; {what} names a file to write",
            uplan_compiler::error::path(path)
        )));
    }
    let dir = target
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    // `dir/.` exists only for a directory, and fails with the system's own error else.
    std::fs::metadata(dir.join("."))
        .map(drop)
        .map_err(|e| Error::io(shown(path), e))
}

/// Refuse, as invalid input, an output directory `dir` (named by `what`) or one of its
/// subdirectories `subs` that exists as something other than a directory: the check of
/// [`make_directories`], for a command that makes them only later, once its input is
/// known to be good.
pub fn refuse_non_directories(what: &str, dir: &Path, subs: &[&str]) -> Result<()> {
    refuse_non_directory(what, dir)?;
    let shown = uplan_compiler::error::path;
    if let Some(sub) = subs.iter().find(|s| is_non_directory(&dir.join(s))) {
        return Err(Error::Invalid(format!(
            "{what} {}: {} is not a directory; {what} DIR writes into DIR/{sub} (made if missing)",
            shown(dir),
            shown(&dir.join(sub))
        )));
    }
    Ok(())
}

/// Make the output directory `dir` (named by `what`) and its subdirectories `subs`, before
/// any work: made only once the results are in, a directory that cannot be made would
/// lose them all. One of them that exists as something other than a directory is invalid
/// input ([`refuse_non_directory`]); one that the system cannot make (`dir` under a
/// regular file, say) is an I/O error that names it.
pub fn make_directories(what: &str, dir: &Path, subs: &[&str]) -> Result<()> {
    refuse_non_directories(what, dir, subs)?;
    let shown = uplan_compiler::error::path;
    let made: Vec<PathBuf> = match subs {
        [] => vec![dir.to_path_buf()],
        _ => subs.iter().map(|s| dir.join(s)).collect(),
    };
    for p in made {
        std::fs::create_dir_all(&p).map_err(|e| {
            Error::io(
                format!("{what} {}: cannot make {}", shown(dir), shown(&p)),
                e,
            )
        })?;
    }
    Ok(())
}

/// Write the outputs of one result in turn — standard output, then the pages, say — the
/// second even when the first failed, so that neither failure loses the other. The first
/// error is the command's; a second one is reported on standard error.
pub fn both(first: Result<()>, second: impl FnOnce() -> Result<()>) -> Result<()> {
    match (first, second()) {
        (Err(a), Err(b)) => {
            eprintln(format_args!("uplan: {b}"));
            Err(a)
        }
        (a, b) => a.and(b),
    }
}

/// Refuse, as invalid input, an output that is one of the inputs or another output. Each
/// path comes with what names it on the command line (`-o`, `--labels`, `the input`).
pub fn refuse_same_files(inputs: &[(&str, &Path)], outputs: &[(&str, &Path)]) -> Result<()> {
    let ids: Vec<Identity> = inputs
        .iter()
        .chain(outputs)
        .map(|(_, p)| identity(p))
        .collect();
    let (input_ids, output_ids) = ids.split_at(inputs.len());
    for (i, (what, path)) in outputs.iter().enumerate() {
        let clash = input_ids
            .iter()
            .position(|id| *id == output_ids[i])
            .map(|j| (inputs[j], "an input"))
            .or_else(|| {
                output_ids[..i]
                    .iter()
                    .position(|id| *id == output_ids[i])
                    .map(|j| (outputs[j], "another output"))
            });
        if let Some(((other_what, other), kind)) = clash {
            return Err(Error::Invalid(format!(
                "{what} {} is the same file as {other_what} {}: writing it would lose {kind}",
                uplan_compiler::error::path(path),
                uplan_compiler::error::path(other)
            )));
        }
    }
    Ok(())
}

/// A fresh directory for a unit test's files, removed when dropped.
#[cfg(test)]
pub struct Dir(pub PathBuf);

#[cfg(test)]
impl Dir {
    pub fn new(tag: &str) -> Dir {
        let d = std::env::temp_dir().join(format!("uplan-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        Dir(d)
    }
}

#[cfg(test)]
impl Drop for Dir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_same_file_by_another_name_is_refused() {
        let d = Dir::new("sink-same");
        let a = d.0.join("a.dom");
        std::fs::write(&a, "x").unwrap();
        let link = d.0.join("link.dom");
        std::os::unix::fs::symlink("a.dom", &link).unwrap();
        let hard = d.0.join("hard.dom");
        std::fs::hard_link(&a, &hard).unwrap();
        let dotted = d.0.join(".").join("a.dom");
        for out in [&a, &link, &hard, &dotted] {
            let e = refuse_same_files(&[("the input", &a)], &[("-o", out)]).unwrap_err();
            assert!(e.is_invalid_input(), "{e}");
            assert!(e.to_string().contains("lose an input"), "{e}");
        }
        // Two outputs that do not exist yet, one path spelled two ways.
        let x = d.0.join("x.nnf");
        let x2 = d.0.join("sub/../x.nnf");
        std::fs::create_dir(d.0.join("sub")).unwrap();
        let e =
            refuse_same_files(&[("the input", &a)], &[("-o", &x), ("--labels", &x2)]).unwrap_err();
        assert!(e.to_string().contains("--labels"), "{e}");
        assert!(e.to_string().contains("another output"), "{e}");
        // A dangling link to an output still to be made.
        let dangling = d.0.join("dangling");
        std::os::unix::fs::symlink("x.nnf", &dangling).unwrap();
        assert!(refuse_same_files(&[], &[("-o", &x), ("--labels", &dangling)]).is_err());
        // Different files are fine.
        let y = d.0.join("y.json");
        refuse_same_files(&[("the input", &a)], &[("-o", &x), ("--labels", &y)]).unwrap();
    }

    #[test]
    fn an_output_file_that_cannot_be_one_is_refused_before_any_work() {
        let d = Dir::new("sink-unwritable");
        let sub = d.0.join("sub");
        std::fs::create_dir(&sub).unwrap();
        let file = d.0.join("file");
        std::fs::write(&file, "x").unwrap();
        let to_sub = d.0.join("to-sub");
        std::os::unix::fs::symlink("sub", &to_sub).unwrap();
        let slash = |p: &Path| PathBuf::from(format!("{}/", p.display()));
        // A directory, by name, with a slash, through a link: invalid.
        for out in [sub.clone(), slash(&sub), to_sub] {
            let e = refuse_unwritable_file("-o", &out).unwrap_err();
            assert!(e.is_invalid_input(), "{}: {e}", out.display());
            let want = format!("-o {}: a directory; -o names a file", out.display());
            assert!(e.to_string().contains(&want), "{e}");
        }
        // A directory by its name alone, yet to be made or a file: invalid, said so.
        for out in [slash(&d.0.join("new")), slash(&file)] {
            let e = refuse_unwritable_file("-o", &out).unwrap_err();
            assert!(e.is_invalid_input(), "{}: {e}", out.display());
            let want = format!(
                "-o {}: names a directory (it ends in '/'); -o names",
                out.display()
            );
            assert!(e.to_string().contains(&want), "{e}");
        }
        // Nowhere to put it: the write's own I/O error, not invalid input.
        for (out, why) in [
            (d.0.join("missing/x.unp"), "No such file or directory"),
            (file.join("x.unp"), "Not a directory"),
        ] {
            let e = refuse_unwritable_file("-o", &out).unwrap_err();
            assert!(!e.is_invalid_input(), "{e}");
            assert!(e.to_string().contains(why), "{e}");
        }
        // A file to replace, one to make, a device.
        for out in [
            file.clone(),
            d.0.join("new.unp"),
            PathBuf::from("/dev/null"),
        ] {
            refuse_unwritable_file("-o", &out).unwrap();
        }
        assert_eq!(names(&d.0), ["file", "sub", "to-sub"], "nothing made");
    }

    /// The names in `dir`, sorted: what a failed write might have left behind.
    fn names(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn a_write_that_fails_midway_leaves_the_old_file_and_no_temporary() {
        let d = Dir::new("sink-midway");
        let old = d.0.join("report.md");
        std::fs::write(&old, "old").unwrap();
        // More than a buffer's worth first, so that some of it reached the temporary file.
        let half = |w: &mut dyn Write| {
            w.write_all(&[b'x'; 64 * 1024])?;
            Err(std::io::Error::other("the writer gave up"))
        };
        let e = write_with(&old, half).unwrap_err();
        assert!(!e.is_invalid_input(), "{e}");
        assert!(e.to_string().contains("the writer gave up"), "{e}");
        assert_eq!(std::fs::read(&old).unwrap(), b"old");
        // A file that did not exist is not made.
        let new = d.0.join("new.md");
        write_with(&new, half).unwrap_err();
        assert!(!new.exists());
        // Through a link: the link and what it points at both stay as they were.
        let link = d.0.join("link.md");
        std::os::unix::fs::symlink("report.md", &link).unwrap();
        write_with(&link, half).unwrap_err();
        assert!(std::fs::symlink_metadata(&link)
            .unwrap()
            .file_type()
            .is_symlink());
        assert_eq!(std::fs::read(&old).unwrap(), b"old");
        // A panic in the middle of a write leaves nothing behind either.
        let panicked = std::panic::catch_unwind(|| {
            let _ = write_with(&old, |w| {
                w.write_all(b"part")?;
                panic!("in the middle of a write")
            });
        });
        assert!(panicked.is_err());
        assert_eq!(std::fs::read(&old).unwrap(), b"old");
        assert_eq!(names(&d.0), ["link.md", "report.md"]);
        // And a write that completes replaces the file whole.
        write_with(&link, |w| w.write_all(b"new")).unwrap();
        assert_eq!(std::fs::read(&old).unwrap(), b"new");
        assert_eq!(names(&d.0), ["link.md", "report.md"]);
    }

    /// A page and its figure: when the figure cannot be written, or the batch is never
    /// committed, both files keep what they held; committed, both are new.
    #[test]
    fn a_batch_replaces_all_of_its_files_or_none() {
        let d = Dir::new("sink-batch");
        let (page, figure) = (d.0.join("page.md"), d.0.join("figure.svg"));
        std::fs::write(&page, "old page").unwrap();
        std::fs::write(&figure, "old figure").unwrap();
        let olds = || {
            assert_eq!(std::fs::read(&page).unwrap(), b"old page");
            assert_eq!(std::fs::read(&figure).unwrap(), b"old figure");
            assert_eq!(names(&d.0), ["figure.svg", "page.md"]);
        };

        let mut batch = Batch::default();
        batch.write(&page, b"new page").unwrap();
        let e = batch
            .write_with(&figure, |_| Err(std::io::Error::other("no font")))
            .unwrap_err();
        assert!(e.to_string().contains("figure.svg"), "{e}");
        // The page is written in full beside its file, and not yet in place.
        assert_eq!(names(&d.0).len(), 3);
        drop(batch);
        olds();

        let mut batch = Batch::default();
        batch.write(&page, b"new page").unwrap();
        batch.write(&figure, b"new figure").unwrap();
        drop(batch);
        olds();

        let mut batch = Batch::default();
        batch.write(&page, b"new page").unwrap();
        batch.write(&d.0.join("new.png"), b"png").unwrap();
        batch.write(&figure, b"new figure").unwrap();
        assert_eq!(std::fs::read(&page).unwrap(), b"old page");
        assert!(!d.0.join("new.png").exists());
        batch.commit().unwrap();
        assert_eq!(std::fs::read(&page).unwrap(), b"new page");
        assert_eq!(std::fs::read(&figure).unwrap(), b"new figure");
        assert_eq!(names(&d.0), ["figure.svg", "new.png", "page.md"]);
    }

    /// The second output is written even when the first failed; the first error stands.
    #[test]
    fn both_outputs_are_tried_and_the_first_error_stands() {
        let fail = |what: &str| Err(Error::io(what, std::io::Error::other("full")));
        let mut tried = false;
        let e = both(fail("standard output"), || {
            tried = true;
            fail("page.md")
        })
        .unwrap_err();
        assert!(tried);
        assert!(e.to_string().starts_with("standard output: "), "{e}");
        let e = both(Ok(()), || fail("page.md")).unwrap_err();
        assert!(e.to_string().starts_with("page.md: "), "{e}");
        both(Ok(()), || Ok(())).unwrap();
    }

    #[test]
    fn a_replaced_file_keeps_its_permissions() {
        use std::os::unix::fs::PermissionsExt;
        let d = Dir::new("sink-mode");
        let kept = d.0.join("plan.unp");
        std::fs::write(&kept, "old").unwrap();
        // A mode no umask gives a new file, so the check cannot pass by default.
        std::fs::set_permissions(&kept, std::fs::Permissions::from_mode(0o604)).unwrap();
        write(&kept, b"new").unwrap();
        assert_eq!(std::fs::read(&kept).unwrap(), b"new");
        let mode = std::fs::metadata(&kept).unwrap().permissions().mode();
        assert_eq!(mode & 0o777, 0o604);
    }

    #[test]
    fn a_link_is_written_through_and_kept() {
        let d = Dir::new("sink-link");
        let target = d.0.join("target.unp");
        std::fs::write(&target, "old").unwrap();
        let link = d.0.join("link.unp");
        std::os::unix::fs::symlink("target.unp", &link).unwrap();
        write(&link, b"new").unwrap();
        assert!(std::fs::symlink_metadata(&link)
            .unwrap()
            .file_type()
            .is_symlink());
        assert_eq!(std::fs::read(&target).unwrap(), b"new");
        // A link to a file still to be made makes it.
        let ahead = d.0.join("ahead");
        std::os::unix::fs::symlink("made.unp", &ahead).unwrap();
        write(&ahead, b"made").unwrap();
        assert_eq!(std::fs::read(d.0.join("made.unp")).unwrap(), b"made");
        // A loop is an error, not a hang.
        let l1 = d.0.join("l1");
        std::os::unix::fs::symlink("l1", &l1).unwrap();
        assert!(!write(&l1, b"x").unwrap_err().is_invalid_input());
    }
}
