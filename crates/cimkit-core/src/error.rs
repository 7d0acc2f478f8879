//! Errors of the core: one enum, `Error`, whose variants say where a problem arose (the binding
//! maps each to its own Python exception under `CimkitError`); each message names the offending
//! item. `MapError` and `QueryError` keep the detail of the two most common kinds.

use thiserror::Error;

/// Anything the core refuses. Every public fallible function returns it or one of the two
/// detailed kinds below (which convert into it).
#[derive(Debug, Error, Clone, PartialEq)]
pub enum Error {
    /// A map file or map description that cannot be loaded or built.
    #[error(transparent)]
    Map(#[from] MapError),
    /// A query or call naming something unknown or passing a value out of range.
    #[error(transparent)]
    Query(#[from] QueryError),
    /// Vehicles a world cannot start with (ids, routes, start positions, speeds).
    #[error("{0}")]
    Scenario(String),
    /// An environment model a planner cannot plan on, or a planner used out of order.
    #[error("{0}")]
    Plan(String),
    /// A learned model (driver model, policy) that is malformed or does not fit.
    #[error("{0}")]
    Model(String),
    /// Settings out of their range (simulation, planner, training environment).
    #[error("{0}")]
    Config(String),
}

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
    #[error("unknown vehicle {0}")]
    UnknownVehicle(u32),
    #[error("non-finite {what}: {value}")]
    NonFinite { what: &'static str, value: f64 },
    #[error("no lane within {radius} m of ({x:.2}, {y:.2})")]
    OffMap { x: f64, y: f64, radius: f64 },
    /// Arguments of the wrong shape or out of range; the message says which.
    #[error("{0}")]
    Invalid(String),
}
