//! Plan files (`.unp`, SPEC §3): a universal(n) plan as CBOR.
//!
//! The file is one CBOR map: `magic` (the string [`MAGIC`]), `version` ([`VERSION`]),
//! `fingerprint` (the domain's, hex), `plan` (the [`UniversalPlan`]) and `checksum`, a
//! CRC-32 of every byte before it (the frame, `planfile/frame.rs`, shared with part files).
//! Reading checks the frame first — the magic tag, then the checksum, then the CBOR,
//! trailing bytes and the version — so a file from elsewhere, cut short, damaged or from a
//! newer uplan is refused with a message that says which, before anything in it is decoded
//! as a plan. Files of versions 1 to 3 have no checksum and are read as before, unchecked.
//! A loaded plan is then checked as a structure: its fingerprint must be its domain's, it
//! must be the encoding of its own domain, and its DNNF must be a well-formed DAG, so
//! evaluation cannot be led out of bounds.
//!
//! Writing goes to a temporary file beside the target, then renames it into place: an
//! interrupted write never leaves a half-written plan under the user's name.

use crate::domain::Domain;
use crate::encode::encode;
use crate::error::{Error, Result};
use crate::query::CostModel;
use crate::universal::UniversalPlan;
use frame::{Checksum, Format};
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::Path;

pub(crate) mod frame;

/// The magic tag that opens every plan file.
pub const MAGIC: &str = "uplan universal(n) plan";
/// The newest format version this build reads and the one it writes. Version 2 came with
/// write trees ([`crate::encode`]), version 3 with the acting tree
/// ([`crate::encode::acting`]): an older file whose domain the newer encoding encodes
/// differently is refused with a request to compile again; any other older file is read
/// as before. Version 4 added the checksum (`planfile/frame.rs`); older files have none
/// and are read unchecked.
pub const VERSION: u32 = 4;

/// The version since which files hold the encoding this build makes: an older file whose
/// encoding is not its domain's was written by an older encoder, a newer one is corrupt.
const ENCODING_SINCE: u32 = 3;

const FORMAT: Format = Format {
    magic: MAGIC,
    what: "plan",
    newest: VERSION,
    checked_since: 4,
};

/// Does a file that begins with `prefix` begin as a plan file does? Enough of a prefix is
/// [`magic_prefix_len`] bytes; a shorter one is not a plan file's.
pub fn begins_like_plan_file(prefix: &[u8]) -> bool {
    frame::begins_with_magic(prefix, &FORMAT)
}

/// How many bytes [`begins_like_plan_file`] needs to tell.
pub fn magic_prefix_len() -> usize {
    frame::magic_prefix_len(&FORMAT)
}

/// What a plan file holds, as read (the checksum was checked in the frame).
#[derive(Deserialize)]
struct PlanFile {
    fingerprint: String,
    plan: UniversalPlan,
}

/// What a plan file holds, as written: the magic tag first, the checksum last.
#[derive(Serialize)]
struct PlanFileOut<'a> {
    magic: &'a str,
    version: u32,
    fingerprint: String,
    plan: &'a UniversalPlan,
    checksum: Checksum,
}

/// Serialize `plan` to bytes.
pub fn to_bytes(plan: &UniversalPlan) -> Vec<u8> {
    frame::seal(&PlanFileOut {
        magic: MAGIC,
        version: VERSION,
        fingerprint: plan.domain_fingerprint(),
        plan,
        checksum: Checksum,
    })
}

/// Write `plan` to `path` atomically.
pub fn write(path: &Path, plan: &UniversalPlan) -> Result<()> {
    write_atomically(path, &to_bytes(plan))
}

/// Write `bytes` to `path` as [`write_atomically_with`] does.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<()> {
    write_atomically_with(path, |w| w.write_all(bytes))
}

/// Write what `fill` writes (into a buffer, flushed here) to a temporary file beside
/// `path`, sync it, then rename it into place: a reader never sees half a file, and a
/// failed write — `fill`'s own error, a full disk, a panic — leaves what was there alone
/// and no temporary file behind. A file that was there keeps its permissions, as it would
/// have if it had been written in place.
pub fn write_atomically_with(
    path: &Path,
    fill: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> Result<()> {
    stage_with(path, fill)?.commit()
}

/// The first half of [`write_atomically_with`]: the temporary file written in full and
/// synced, not yet renamed. Several files staged before any is committed are replaced
/// together or not at all when one of them cannot be written, so that a set of outputs
/// (a page and its figures) is never half old and half new.
pub fn stage_with(
    path: &Path,
    fill: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> Result<Staged> {
    let shown = path.display().to_string();
    let dir = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .ok_or_else(|| Error::Invalid(format!("{}: not a file name", crate::error::path(path))))?;
    // Beside the target, so that the rename stays on one file system and is atomic.
    let tmp = Temporary {
        path: dir.join(format!(
            ".{}.tmp{}",
            name.to_string_lossy(),
            std::process::id()
        )),
        renamed: false,
    };
    let mut w = std::io::BufWriter::new(
        std::fs::File::create(&tmp.path).map_err(|e| Error::io(&shown, e))?,
    );
    fill(&mut w)
        .and_then(|()| w.into_inner().map_err(std::io::IntoInnerError::into_error))
        .and_then(|f| {
            if let Ok(old) = std::fs::metadata(path) {
                f.set_permissions(old.permissions())?;
            }
            f.sync_all()
        })
        .map_err(|e| Error::io(&shown, e))?;
    Ok(Staged {
        tmp,
        path: path.to_path_buf(),
        dir: dir.to_path_buf(),
    })
}

/// A file written in full beside its target ([`stage_with`]), which [`Staged::commit`]
/// renames into place; dropped uncommitted, it is removed and the target left alone.
#[must_use = "a staged file is removed unless it is committed"]
pub struct Staged {
    tmp: Temporary,
    path: std::path::PathBuf,
    dir: std::path::PathBuf,
}

impl Staged {
    /// Rename the staged file into place.
    pub fn commit(mut self) -> Result<()> {
        std::fs::rename(&self.tmp.path, &self.path)
            .map_err(|e| Error::io(self.path.display().to_string(), e))?;
        self.tmp.renamed = true;
        // The rename is durable once the directory is: sync it too. Best effort, since
        // not every file system lets a directory be opened and synced, and the file is
        // whole.
        if let Ok(d) = std::fs::File::open(&self.dir) {
            let _ = d.sync_all();
        }
        Ok(())
    }
}

/// A temporary file, removed when dropped unless it was renamed into place: after a
/// failed write, or a panic in the middle of one.
struct Temporary {
    path: std::path::PathBuf,
    renamed: bool,
}

impl Drop for Temporary {
    fn drop(&mut self) {
        if !self.renamed {
            let _ = std::fs::remove_file(&self.path);
        }
    }
}

/// Read a plan file.
pub fn read(path: &Path) -> Result<UniversalPlan> {
    let shown = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| Error::io(&shown, e))?;
    from_bytes(&bytes).map_err(|message| Error::PlanFile {
        path: shown,
        message,
    })
}

/// Decode and check a plan file's bytes; the error says what is wrong.
pub fn from_bytes(bytes: &[u8]) -> std::result::Result<UniversalPlan, String> {
    let opened = frame::open(bytes, &FORMAT)?;
    let file: PlanFile = opened.decoded().map_err(|e| format!("corrupt: {e}"))?;
    let plan = file.plan;
    if file.fingerprint != plan.domain_fingerprint() {
        return Err("corrupt: the domain does not match the file's fingerprint".into());
    }
    check(&plan, opened.version)?;
    Ok(plan)
}

/// What a domain read from a file must pass before it is encoded for `levels` levels:
/// levels, costs, and operators that name real values.
pub(crate) fn check_domain(d: &Domain, levels: u32) -> std::result::Result<(), String> {
    if levels == 0 {
        return Err("0 levels".into());
    }
    CostModel::new(d, levels).map_err(|e| e.to_string())?;
    for o in &d.operators {
        for a in o.prec.iter().chain(&o.post) {
            if a.var >= d.variables.len() || a.value as usize >= d.variables[a.var].values.len() {
                return Err(format!("operator '{}' names no real value", o.name));
            }
        }
    }
    Ok(())
}

/// The structural checks a loaded plan must pass before it is evaluated.
fn check(plan: &UniversalPlan, version: u32) -> std::result::Result<(), String> {
    let enc = &plan.encoding;
    let d = &plan.domain;
    check_domain(d, enc.levels).map_err(|e| format!("corrupt: {e}"))?;
    if *enc != encode(d, enc.levels, enc.semantics) {
        return Err(if version < ENCODING_SINCE {
            format!(
                "written by an older uplan (format version {version}), which encoded this \
                 domain differently: compile it again"
            )
        } else {
            "corrupt: the encoding is not that of the file's domain".into()
        });
    }
    plan.dnnf
        .validate(&enc.domain_sizes)
        .map_err(|e| format!("corrupt: {e}"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::domain::Semantics;
    use crate::encode::encode_without_write_trees;
    use crate::parse::parse_domain;
    use ciborium::Value;

    /// A file as versions 1 to 3 wrote it: no checksum.
    fn file_bytes(plan: &UniversalPlan, version: u32) -> Vec<u8> {
        assert!(version < 4, "version {version} has a checksum");
        #[derive(Serialize)]
        struct Legacy<'a> {
            magic: &'a str,
            version: u32,
            fingerprint: String,
            plan: &'a UniversalPlan,
        }
        let file = Legacy {
            magic: MAGIC,
            version,
            fingerprint: plan.domain_fingerprint(),
            plan,
        };
        let mut out = Vec::new();
        ciborium::into_writer(&file, &mut out).unwrap();
        out
    }

    /// A file as this version writes it, with any version number and a valid checksum.
    fn sealed_bytes(plan: &UniversalPlan, version: u64) -> Vec<u8> {
        #[derive(Serialize)]
        struct Any<'a> {
            magic: &'a str,
            version: u64,
            fingerprint: String,
            plan: &'a UniversalPlan,
            checksum: Checksum,
        }
        frame::seal(&Any {
            magic: MAGIC,
            version,
            fingerprint: plan.domain_fingerprint(),
            plan,
            checksum: Checksum,
        })
    }

    /// A file whose frame and checksum are whole but whose plan lacks a field is
    /// corrupt, said in plain words: not ciborium's `Custom("missing field `x`")`.
    #[test]
    fn a_well_framed_file_of_the_wrong_shape_is_corrupt_in_plain_words() {
        #[derive(Serialize)]
        struct NoPlan<'a> {
            magic: &'a str,
            version: u32,
            fingerprint: &'a str,
            checksum: Checksum,
        }
        let bytes = frame::seal(&NoPlan {
            magic: MAGIC,
            version: VERSION,
            fingerprint: "f",
            checksum: Checksum,
        });
        let e = from_bytes(&bytes).err().unwrap();
        assert_eq!(e, "corrupt: missing field 'plan'");
    }

    fn compiled(text: &str) -> UniversalPlan {
        let d = parse_domain("t.dom", text).unwrap();
        UniversalPlan::compile(d, 2, Default::default(), &Default::default()).unwrap()
    }

    #[test]
    fn a_version_1_file_is_read_unless_write_trees_changed_its_encoding() {
        // No write tree: what version 1 wrote is what version 2 writes.
        let paper = compiled(
            "(make-op :name do[a->b] :prec (at=a) :post (at=b))\n\
             (make-op :name do[b->a] :prec (at=b) :post (at=a))",
        );
        assert!(from_bytes(&file_bytes(&paper, 1)).is_ok());
        // Enough agents write `relay` for a tree: version 1 encoded it without.
        let mut text = String::from("(make-var :name relay :values (free busy) :agent hub)\n");
        for a in 1..=crate::encode::WRITE_TREE_AGENTS {
            text += &format!(
                "(make-op :name take[{a}] :prec (relay=free) :post (relay=busy) :agent a{a})\n"
            );
        }
        let mut plan = compiled(&text);
        assert!(!plan.encoding.write_nodes.is_empty());
        assert!(from_bytes(&file_bytes(&plan, 2)).is_ok());
        let e = &plan.encoding;
        plan.encoding = encode_without_write_trees(&plan.domain, e.levels, e.semantics);
        let old = from_bytes(&file_bytes(&plan, 1)).unwrap_err();
        assert!(old.contains("older uplan (format version 1)"), "{old}");
        assert!(old.contains("compile it again"), "{old}");
        let forged = from_bytes(&sealed_bytes(&plan, VERSION.into())).unwrap_err();
        assert!(forged.contains("corrupt: the encoding"), "{forged}");
    }

    /// Version 2 encoded `sequential` domains of several agents without the acting tree:
    /// such a file is refused with a request to compile again, and a `forall` file of the
    /// same domain, or a `sequential` one without agents, is read as before.
    #[test]
    fn a_version_2_file_is_read_unless_the_acting_tree_changed_its_encoding() {
        let text = "(make-var :name p :values (f t) :agent a)\n\
                    (make-var :name q :values (f t) :agent b)\n\
                    (make-op :name set-p :prec (p=f) :post (p=t) :agent a)\n\
                    (make-op :name clear-p :prec (p=t) :post (p=f) :agent a)\n\
                    (make-op :name set-q :prec (q=f) :post (q=t) :agent b)\n\
                    (make-op :name clear-q :prec (q=t) :post (q=f) :agent b)\n";
        let d = parse_domain("t.dom", text).unwrap();
        let forall = UniversalPlan::compile(d.clone(), 2, Semantics::Forall, &Default::default());
        assert!(from_bytes(&file_bytes(&forall.unwrap(), 2)).is_ok());
        let mut plan =
            UniversalPlan::compile(d, 2, Semantics::Sequential, &Default::default()).unwrap();
        assert_eq!(
            plan.encoding.acting_nodes.len(),
            2,
            "a block node per agent"
        );
        let e = &plan.encoding;
        plan.encoding = encode_without_write_trees(&plan.domain, e.levels, e.semantics);
        let old = from_bytes(&file_bytes(&plan, 2)).unwrap_err();
        assert!(old.contains("older uplan (format version 2)"), "{old}");
        assert!(old.contains("compile it again"), "{old}");
        let paper = parse_domain(
            "paper.dom",
            "(make-op :name do[a->b] :prec (at=a) :post (at=b))\n\
             (make-op :name do[b->a] :prec (at=b) :post (at=a))",
        )
        .unwrap();
        let paper = UniversalPlan::compile(paper, 2, Semantics::Sequential, &Default::default());
        assert!(from_bytes(&file_bytes(&paper.unwrap(), 1)).is_ok());
    }

    const PAPER: &str = "(make-op :name do[a->b] :prec (at=a) :post (at=b))\n\
                         (make-op :name do[b->a] :prec (at=b) :post (at=a))";

    /// `from_bytes`, with a panic turned into a failure that says which input caused it.
    fn refused(bytes: &[u8], what: &str) -> String {
        match std::panic::catch_unwind(|| from_bytes(bytes)) {
            Ok(Ok(_)) => panic!("{what}: accepted"),
            Ok(Err(e)) => e,
            Err(_) => panic!("{what}: the reader panicked"),
        }
    }

    /// Every single-bit flip of a plan file is refused, and all but those in the magic tag
    /// or the checksum's own key are refused by the checksum. (Before it, 57 of 500 random
    /// flips of a 3blocks file were accepted, some answering wrongly.)
    #[test]
    fn every_single_bit_flip_is_refused() {
        let bytes = to_bytes(&compiled(PAPER));
        assert!(from_bytes(&bytes).is_ok());
        let (by_checksum, flips) = frame::flip_every_bit(&bytes, &FORMAT, refused);
        assert_eq!(flips, 8 * bytes.len());
        assert!(
            by_checksum >= flips - 8 * (31 + 10),
            "{by_checksum} of {flips}"
        );
    }

    #[test]
    fn truncation_at_every_length_is_refused() {
        let bytes = to_bytes(&compiled(PAPER));
        assert!(refused(&[], "empty").contains("empty file"));
        for len in 1..bytes.len() {
            let e = refused(&bytes[..len], &format!("{len} bytes"));
            assert!(e.starts_with("truncated:"), "{len} bytes: {e}");
        }
        let mut longer = bytes.clone();
        longer.extend_from_slice(b"\0\0");
        let e = refused(&longer, "trailing bytes");
        assert!(e.contains("2 unexpected bytes after the plan"), "{e}");
    }

    /// A file that does not open with the magic tag is not a plan file — JSON and PNG
    /// used to be "truncated", since their first bytes read as long CBOR items.
    #[test]
    fn foreign_files_are_not_plan_files() {
        let mut cbor_map = Vec::new();
        ciborium::into_writer(
            &Value::Map(vec![("magic".into(), "x".into())]),
            &mut cbor_map,
        )
        .unwrap();
        let mut part = Vec::new();
        ciborium::into_writer(
            &Value::Map(vec![("magic".into(), "uplan agent part".into())]),
            &mut part,
        )
        .unwrap();
        let foreign: [(&str, &[u8]); 7] = [
            ("JSON", b"{\"magic\":\"x\"}\n"),
            ("PNG", b"\x89PNG\r\n\x1a\n\0\0\0\rIHDR"),
            ("zip", b"PK\x03\x04 this is a zip file"),
            ("one byte", b"x"),
            ("a CBOR map of another magic", &cbor_map),
            ("a part file's tag", &part),
            ("CBOR, not a map", b"\x82\x01\x02"),
        ];
        for (what, bytes) in foreign {
            let e = refused(bytes, what);
            assert!(e.starts_with("not a uplan plan file"), "{what}: {e}");
        }
    }

    #[test]
    fn versions_newer_than_this_build_are_refused_by_name() {
        let plan = compiled(PAPER);
        for v in [
            u64::from(VERSION) + 1,
            99,
            u64::from(u32::MAX) + 1,
            u64::MAX,
        ] {
            let e = refused(&sealed_bytes(&plan, v), &format!("version {v}"));
            assert!(
                e.contains("written by a newer uplan") && e.contains(&format!("version {v};")),
                "{v}: {e}"
            );
        }
        assert!(refused(&sealed_bytes(&plan, 0), "0").contains("corrupt: format version 0"));
        assert!(from_bytes(&sealed_bytes(&plan, VERSION.into())).is_ok());
    }

    /// Versions 1 to 3 have no checksum: they are read as before, unchecked. A file that
    /// says version 4 (or later) but has no checksum is refused.
    #[test]
    fn files_before_version_4_are_read_unchecked() {
        let plan = compiled(PAPER);
        let v3 = file_bytes(&plan, 3);
        assert_eq!(from_bytes(&v3).unwrap().dnnf, plan.dnnf);
        // Unchecked indeed: some flip in the DNNF is accepted, as it was in version 3.
        let at = v3.windows(4).position(|w| w == b"dnnf").unwrap();
        let accepted = (at..v3.len())
            .flat_map(|i| (0..8).map(move |bit| (i, bit)))
            .filter(|&(i, bit)| {
                let mut b = v3.clone();
                b[i] ^= 1 << bit;
                from_bytes(&b).is_ok_and(|p| p.dnnf != plan.dnnf)
            })
            .count();
        assert!(accepted > 0, "no flip of a version-3 DNNF is accepted");
        // The same map labelled version 4: a checksum is due and missing.
        let mut v4: Value = ciborium::from_reader(v3.as_slice()).unwrap();
        if let Value::Map(fields) = &mut v4 {
            fields[1].1 = Value::Integer(4.into());
        }
        let mut unsealed = Vec::new();
        ciborium::into_writer(&v4, &mut unsealed).unwrap();
        let e = refused(&unsealed, "version 4 without a checksum");
        assert!(e.contains("corrupt: checksum missing"), "{e}");
    }

    /// Under a valid checksum, the contents are still checked: a file written with a
    /// fingerprint that is not its domain's is corrupt.
    #[test]
    fn a_sealed_file_is_still_checked_against_its_fingerprint() {
        let plan = compiled(PAPER);
        let wrong = frame::seal(&PlanFileOut {
            magic: MAGIC,
            version: VERSION,
            fingerprint: "0".repeat(64),
            plan: &plan,
            checksum: Checksum,
        });
        let e = refused(&wrong, "wrong fingerprint");
        assert!(e.contains("corrupt: the domain does not match"), "{e}");
    }
}
