//! Core errors mapped onto one small family of Python exceptions under `CimkitError`: one
//! subclass per variant of `cimkit_core::Error`.

use pyo3::create_exception;
use pyo3::exceptions::PyException;
use pyo3::prelude::*;

use cimkit_core::error::QueryError as CoreQueryError;
use cimkit_core::Error;

create_exception!(_core, CimkitError, PyException, "Base class of every error cimkit raises on purpose.");
create_exception!(_core, MapError, CimkitError, "A map file or map description is invalid.");
create_exception!(_core, QueryError, CimkitError, "A query names something unknown or passes a value out of range.");
create_exception!(_core, ScenarioError, CimkitError, "A scenario (its vehicles, routes, starts) is invalid.");
create_exception!(_core, PlanError, CimkitError, "An environment model or maneuver a planner cannot work with.");
create_exception!(_core, ModelError, CimkitError, "A learned model file (driver model, policy) is invalid.");
create_exception!(_core, ConfigError, CimkitError, "A setting (simulation, planner, environment) is out of range.");

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("CimkitError", py.get_type::<CimkitError>())?;
    m.add("MapError", py.get_type::<MapError>())?;
    m.add("QueryError", py.get_type::<QueryError>())?;
    m.add("ScenarioError", py.get_type::<ScenarioError>())?;
    m.add("PlanError", py.get_type::<PlanError>())?;
    m.add("ModelError", py.get_type::<ModelError>())?;
    m.add("ConfigError", py.get_type::<ConfigError>())?;
    Ok(())
}

/// The Python exception of a core error.
pub fn to_py(e: impl Into<Error>) -> PyErr {
    let e = e.into();
    let msg = e.to_string();
    match e {
        Error::Map(_) => MapError::new_err(msg),
        Error::Query(_) => QueryError::new_err(msg),
        Error::Scenario(_) => ScenarioError::new_err(msg),
        Error::Plan(_) => PlanError::new_err(msg),
        Error::Model(_) => ModelError::new_err(msg),
        Error::Config(_) => ConfigError::new_err(msg),
    }
}

/// Columns of one table passed as separate arrays must have one length; `what` names the table.
pub fn same_length(what: &str, lengths: &[usize]) -> PyResult<usize> {
    let n = lengths.first().copied().unwrap_or(0);
    if lengths.iter().any(|&l| l != n) {
        return Err(to_py(CoreQueryError::Invalid(format!("{what} arrays differ in length: {lengths:?}"))));
    }
    Ok(n)
}
