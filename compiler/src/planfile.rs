//! Plan files (`.unp`, SPEC §3): a universal(n) plan as CBOR.
//!
//! The file is one CBOR map: `magic` (the string [`MAGIC`]), `version` ([`VERSION`]),
//! `fingerprint` (the domain's, hex) and `plan` (the [`UniversalPlan`]). Reading checks them
//! in that order, so a file from elsewhere, from a newer uplan, cut short or altered is
//! refused with a message that says which — before anything in it is trusted. A loaded
//! plan is then checked as a structure: it must be the encoding of its own domain, and its
//! DNNF must be a well-formed DAG, so evaluation cannot be led out of bounds.
//!
//! Writing goes to a temporary file beside the target, then renames it into place: an
//! interrupted write never leaves a half-written plan under the user's name.

use crate::domain::Domain;
use crate::encode::encode;
use crate::error::{Error, Result};
use crate::query::CostModel;
use crate::universal::UniversalPlan;
use ciborium::Value;
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::Path;

/// The magic tag that opens every plan file.
pub const MAGIC: &str = "uplan universal(n) plan";
/// The newest format version this build reads and the one it writes. Version 2 came with
/// write trees ([`crate::encode`]), version 3 with the acting tree
/// ([`crate::encode::acting`]): an older file whose domain the newer encoding encodes
/// differently is refused with a request to compile again; any other older file is read
/// as before.
pub const VERSION: u32 = 3;

#[derive(Serialize, Deserialize)]
struct PlanFile {
    magic: String,
    version: u32,
    fingerprint: String,
    plan: UniversalPlan,
}

/// Serialize `plan` to bytes.
pub fn to_bytes(plan: &UniversalPlan) -> Vec<u8> {
    let file = PlanFile {
        magic: MAGIC.into(),
        version: VERSION,
        fingerprint: plan.domain_fingerprint(),
        plan: plan.clone(),
    };
    let mut out = Vec::new();
    ciborium::into_writer(&file, &mut out).expect("in-memory CBOR cannot fail");
    out
}

/// Write `plan` to `path` atomically.
pub fn write(path: &Path, plan: &UniversalPlan) -> Result<()> {
    write_atomically(path, &to_bytes(plan))
}

/// Write `bytes` to a temporary file beside `path`, sync it, then rename it into place: a
/// reader never sees half a file, and a failed write leaves what was there alone.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<()> {
    let shown = path.display().to_string();
    let dir = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .ok_or_else(|| Error::Invalid(format!("{shown}: not a file name")))?;
    let tmp = dir.join(format!(
        ".{}.tmp{}",
        name.to_string_lossy(),
        std::process::id()
    ));
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(Error::io(shown, e));
    }
    Ok(())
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
    if bytes.is_empty() {
        return Err("empty file, not a uplan plan".into());
    }
    let mut reader = bytes;
    let value: Value = ciborium::from_reader(&mut reader).map_err(|e| match e {
        ciborium::de::Error::Io(_) => "truncated: the file ends inside its data".to_string(),
        other => format!("not a uplan plan file (not valid CBOR: {other})"),
    })?;
    let Value::Map(fields) = &value else {
        return Err("not a uplan plan file (no magic tag)".into());
    };
    let field = |k: &str| {
        fields
            .iter()
            .find(|(key, _)| key.as_text() == Some(k))
            .map(|(_, v)| v)
    };
    if field("magic").and_then(Value::as_text) != Some(MAGIC) {
        return Err("not a uplan plan file (no magic tag)".into());
    }
    if !reader.is_empty() {
        return Err(format!(
            "corrupt: {} unexpected bytes after the plan",
            reader.len()
        ));
    }
    let version = field("version")
        .and_then(Value::as_integer)
        .and_then(|i| u32::try_from(i).ok())
        .ok_or("corrupt: no format version")?;
    if version > VERSION {
        return Err(format!(
            "written by a newer uplan (format version {version}; this build reads up to {VERSION})"
        ));
    }
    if version == 0 {
        return Err("corrupt: format version 0".into());
    }
    let file: PlanFile = value.deserialized().map_err(|e| format!("corrupt: {e}"))?;
    let plan = file.plan;
    if file.fingerprint != plan.domain_fingerprint() {
        return Err("corrupt: the domain does not match the file's fingerprint".into());
    }
    check(&plan, version)?;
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
        return Err(if version < VERSION {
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

    fn file_bytes(plan: &UniversalPlan, version: u32) -> Vec<u8> {
        let file = PlanFile {
            magic: MAGIC.into(),
            version,
            fingerprint: plan.domain_fingerprint(),
            plan: plan.clone(),
        };
        let mut out = Vec::new();
        ciborium::into_writer(&file, &mut out).unwrap();
        out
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
        let forged = from_bytes(&file_bytes(&plan, VERSION)).unwrap_err();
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
}
