//! Core errors mapped onto one small family of Python exceptions under `CimkitError`.

use pyo3::create_exception;
use pyo3::exceptions::PyException;
use pyo3::prelude::*;

create_exception!(_core, CimkitError, PyException, "Base class of every error cimkit raises on purpose.");
create_exception!(_core, MapError, CimkitError, "A map file or map description is invalid.");
create_exception!(_core, ModelError, CimkitError, "A driver model file is invalid.");
create_exception!(_core, QueryError, CimkitError, "A query names something unknown or passes a non-finite value.");

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("CimkitError", py.get_type::<CimkitError>())?;
    m.add("MapError", py.get_type::<MapError>())?;
    m.add("QueryError", py.get_type::<QueryError>())?;
    m.add("ModelError", py.get_type::<ModelError>())?;
    Ok(())
}

pub fn map_err(e: cimkit_core::MapError) -> PyErr {
    MapError::new_err(e.to_string())
}

pub fn query_err(e: cimkit_core::QueryError) -> PyErr {
    QueryError::new_err(e.to_string())
}

/// Columns of one table passed as separate arrays must have one length; `what` names the table.
pub fn same_length(what: &str, lengths: &[usize]) -> PyResult<usize> {
    let n = lengths.first().copied().unwrap_or(0);
    if lengths.iter().any(|&l| l != n) {
        return Err(QueryError::new_err(format!("{what} arrays differ in length: {lengths:?}")));
    }
    Ok(n)
}
