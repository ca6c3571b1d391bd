//! Errors, each saying what is wrong and where.
//!
//! SPEC §3 sorts failures into *invalid input* (exit status 2: a domain, a plan file or a
//! query that is wrong) and everything else (exit status 1: an unreadable path, a full
//! disk). [`Error::is_invalid_input`] makes that split for the command line.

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

/// Something wrong in a domain file, at `FILE:LINE:COLUMN`.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{file}:{pos}: {message}")]
pub struct DomainError {
    pub file: String,
    pub pos: Pos,
    pub message: String,
}

/// Every error the library reports.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error("{0}")]
    Domain(#[from] DomainError),
    /// A plan (`.unp`) or part file that is foreign, truncated, damaged, newer or
    /// inconsistent.
    #[error("{path}: {message}")]
    PlanFile { path: String, message: String },
    /// A state, goal or query that names an unknown variable or value, or leaves one out.
    #[error("{0}")]
    Query(String),
    /// A request the library cannot honour (for example `-n 0`).
    #[error("{0}")]
    Invalid(String),
    #[error("{path}: {source}")]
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
