//! Errors, each saying what is wrong and where.
//!
//! SPEC §3 sorts failures into *invalid input* (exit status 2: a domain, a plan file or a
//! query that is wrong) and everything else (exit status 1: an unreadable path, a full
//! disk). [`Error::is_invalid_input`] makes that split for the command line.

use std::borrow::Cow;
use std::fmt;

/// A position in an input file, 1-based.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord)]
pub struct Pos {
    pub line: u32,
    pub col: u32,
}

impl fmt::Display for Pos {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}:{}", self.line, self.col)
    }
}

/// Something wrong in a domain file, at `FILE:LINE:COLUMN`. The file is shown as
/// [`path`] shows it, when displayed: it is stored as given.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{}:{pos}: {message}", crate::names::quote(.file))]
pub struct DomainError {
    pub file: String,
    pub pos: Pos,
    pub message: String,
}

impl DomainError {
    /// An error at `file:pos`. Control characters that `message` quotes from the input are
    /// escaped (see [`escape_controls`]), so a NUL shows and an ESC cannot reach a terminal.
    pub fn new(file: &str, pos: Pos, message: &str) -> Self {
        DomainError {
            file: file.to_string(),
            pos,
            message: escape_controls(message).into_owned(),
        }
    }
}

/// `text` with its control characters written as escapes, for quoting input in a message:
/// tab, line feed and carriage return as `\t`, `\n`, `\r`, every other control character
/// (NUL, ESC, DEL, C1 controls) as `\u{HEX}` (`\u{0}`, `\u{1b}`), and so are the Unicode
/// bidirectional controls, which reorder what a terminal shows. A backslash is written
/// `\\`, so that a name that holds `\u{0}` as text cannot pass for one that holds a NUL.
/// This is [`names::show`](crate::names::show) with no list separators.
pub fn escape_controls(text: &str) -> Cow<'_, str> {
    crate::names::show(text, &[])
}

/// A path as a message shows it: as typed unless it holds a control character, which is
/// written as an escape ([`names::quote`](crate::names::quote)), so that a file name
/// cannot send an ESC sequence to the terminal. Quoting twice changes nothing, so a path
/// that reaches [`Error`] already shown is safe.
pub fn path(path: &std::path::Path) -> String {
    crate::names::quote(&path.to_string_lossy()).into_owned()
}

/// Every error the library reports. The paths it holds are stored as given and shown as
/// [`path`] shows them.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error("{0}")]
    Domain(#[from] DomainError),
    /// A plan (`.unp`) or part file that is foreign, truncated, damaged, newer or
    /// inconsistent.
    #[error("{}: {message}", crate::names::quote(.path))]
    PlanFile { path: String, message: String },
    /// A state, goal or query that names an unknown variable or value, or leaves one out.
    #[error("{0}")]
    Query(String),
    /// A request the library cannot honour (for example `-n 0`).
    #[error("{0}")]
    Invalid(String),
    #[error("{}: {source}", crate::names::quote(.path))]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
}

impl Error {
    /// SPEC §3: invalid input exits with status 2, anything else with 1.
    pub fn is_invalid_input(&self) -> bool {
        !matches!(self, Error::Io { .. })
    }

    pub fn io(path: impl Into<String>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            source,
        }
    }
}

pub type Result<T, E = Error> = std::result::Result<T, E>;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn control_characters_and_backslashes_are_escaped_and_the_rest_kept() {
        assert_eq!(escape_controls("found 'a\0b'"), "found 'a\\u{0}b'");
        assert_eq!(escape_controls("\x1b[31mred\x7f"), "\\u{1b}[31mred\\u{7f}");
        assert_eq!(escape_controls("\t\r\n\u{202e}"), "\\t\\r\\n\\u{202e}");
        assert_eq!(escape_controls("a\\u{0}b"), "a\\\\u{0}b");
        assert!(matches!(
            escape_controls("do[a->b] é ok"),
            Cow::Borrowed("do[a->b] é ok")
        ));
    }

    #[test]
    fn paths_show_their_control_characters_escaped() {
        let raw = "no\x1b[31mpe.dom";
        let io = Error::io(raw, std::io::Error::from(std::io::ErrorKind::NotFound));
        assert!(io.to_string().starts_with(r"no\u{1b}[31mpe.dom: "), "{io}");
        let plan = Error::PlanFile {
            path: "bad\x07.unp".into(),
            message: "truncated".into(),
        };
        assert_eq!(plan.to_string(), r"bad\u{7}.unp: truncated");
        let dom = DomainError::new("bad\x07.dom", Pos { line: 1, col: 1 }, "oops");
        assert_eq!(dom.to_string(), r"bad\u{7}.dom:1:1: oops");
        // A plain path, backslashes and all, is shown as typed, and once shown stays so.
        assert_eq!(path(std::path::Path::new(r"dir\x.dom")), r"dir\x.dom");
        let shown = path(std::path::Path::new(raw));
        assert_eq!(
            Error::io(shown, std::io::Error::other("x")).to_string(),
            r"no\u{1b}[31mpe.dom: x"
        );
    }
}
