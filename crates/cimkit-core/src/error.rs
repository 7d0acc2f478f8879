//! Errors of the core, split by where they arise; each message names the offending item.

use thiserror::Error;

/// A map that cannot be loaded or built. Recoverable: the caller gets a message to show.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum MapError {
    #[error("map file is not valid JSON: {0}")]
    Syntax(String),
    #[error("map file has format '{found}', expected 'cimkit-map'")]
    Format { found: String },
    #[error("map file version {found} is not supported (this cimkit reads version {supported})")]
    Version { found: u32, supported: u32 },
    #[error("{0}")]
    Invalid(String),
}

/// A query that refers to something the map does not have, or to a value out of range.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum QueryError {
    #[error("unknown route '{0}'")]
    UnknownRoute(String),
    #[error("unknown lane '{0}'")]
    UnknownLane(String),
    #[error("non-finite {what}: {value}")]
    NonFinite { what: &'static str, value: f64 },
    #[error("no lane within {radius} m of ({x:.2}, {y:.2})")]
    OffMap { x: f64, y: f64, radius: f64 },
}
