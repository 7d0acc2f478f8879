//! Binding of the criticality metrics: pairwise 2-D TTC over arrays, and a run's TTC/DRAC/PET.

use numpy::{IntoPyArray, PyArray1, PyReadonlyArray1};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use cimkit_core::error::QueryError;
use cimkit_core::metrics::ttc::{ttc_2d_pairs, BoxColumns};
use cimkit_core::metrics::{criticality as core_criticality, Trajectories, Window};

use crate::errors::to_py;
use crate::map::PyMap;

type F<'py> = PyReadonlyArray1<'py, f64>;

/// Two-dimensional TTC of box pairs (i, j), one array per column.
#[pyfunction]
#[allow(clippy::too_many_arguments)]
pub fn ttc_2d<'py>(
    py: Python<'py>,
    x_i: F<'py>,
    y_i: F<'py>,
    vx_i: F<'py>,
    vy_i: F<'py>,
    hx_i: F<'py>,
    hy_i: F<'py>,
    length_i: F<'py>,
    width_i: F<'py>,
    x_j: F<'py>,
    y_j: F<'py>,
    vx_j: F<'py>,
    vy_j: F<'py>,
    hx_j: F<'py>,
    hy_j: F<'py>,
    length_j: F<'py>,
    width_j: F<'py>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let i = BoxColumns {
        x: x_i.as_slice()?,
        y: y_i.as_slice()?,
        vx: vx_i.as_slice()?,
        vy: vy_i.as_slice()?,
        hx: hx_i.as_slice()?,
        hy: hy_i.as_slice()?,
        length: length_i.as_slice()?,
        width: width_i.as_slice()?,
    };
    let j = BoxColumns {
        x: x_j.as_slice()?,
        y: y_j.as_slice()?,
        vx: vx_j.as_slice()?,
        vy: vy_j.as_slice()?,
        hx: hx_j.as_slice()?,
        hy: hy_j.as_slice()?,
        length: length_j.as_slice()?,
        width: width_j.as_slice()?,
    };
    let out = py.allow_threads(|| ttc_2d_pairs(&i, &j)).map_err(to_py)?;
    Ok(out.into_pyarray(py))
}

/// The arrays of one run's record (as `simulate` returns it), by column name.
#[derive(FromPyObject)]
pub struct RecordArrays<'py> {
    #[pyo3(item)]
    t: F<'py>,
    #[pyo3(item)]
    id: PyReadonlyArray1<'py, u32>,
    #[pyo3(item)]
    route: PyReadonlyArray1<'py, u32>,
    #[pyo3(item)]
    s: F<'py>,
    #[pyo3(item)]
    speed: F<'py>,
    #[pyo3(item)]
    x: F<'py>,
    #[pyo3(item)]
    y: F<'py>,
    #[pyo3(item)]
    heading: F<'py>,
    #[pyo3(item)]
    length: F<'py>,
    #[pyo3(item)]
    width: F<'py>,
}

/// TTC, DRAC and PET of one run's record, on the vehicles' evaluation segments ("segments",
/// the paper's) or over the whole run ("run").
#[pyfunction]
#[pyo3(signature = (map, record, window="segments"))]
pub fn criticality<'py>(
    py: Python<'py>,
    map: &PyMap,
    record: RecordArrays<'py>,
    window: &str,
) -> PyResult<Bound<'py, PyDict>> {
    let window = match window {
        "segments" => Window::Segments,
        "run" => Window::Run,
        other => {
            return Err(to_py(QueryError::Invalid(format!("criticality window '{other}' is not segments or run"))))
        }
    };
    let tr = Trajectories {
        t: record.t.as_slice()?,
        id: record.id.as_slice()?,
        route: record.route.as_slice()?,
        s: record.s.as_slice()?,
        speed: record.speed.as_slice()?,
        x: record.x.as_slice()?,
        y: record.y.as_slice()?,
        heading: record.heading.as_slice()?,
        length: record.length.as_slice()?,
        width: record.width.as_slice()?,
    };
    let c = py.allow_threads(|| core_criticality(&map.inner, &tr, window)).map_err(to_py)?;
    let d = PyDict::new(py);
    d.set_item("ttc_min", c.ttc_min)?;
    d.set_item("drac_max", c.drac_max)?;
    d.set_item("pet_min", c.pet_min)?;
    d.set_item("pets", c.pets)?;
    Ok(d)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(ttc_2d, m)?)?;
    m.add_function(wrap_pyfunction!(criticality, m)?)?;
    m.add("TTC_OVERLAPPING", cimkit_core::metrics::ttc::OVERLAPPING)?;
    // The thresholds and the stop speed have one definition, in the core.
    m.add("TTC_CRITICAL", cimkit_core::metrics::TTC_CRITICAL)?;
    m.add("DRAC_CRITICAL", cimkit_core::metrics::DRAC_CRITICAL)?;
    m.add("PET_CRITICAL", cimkit_core::metrics::PET_CRITICAL)?;
    m.add("SEGMENT_BEFORE", cimkit_core::metrics::SEGMENT_BEFORE)?;
    m.add("SEGMENT_AFTER", cimkit_core::metrics::SEGMENT_AFTER)?;
    m.add("STOP_SPEED", cimkit_core::sim::params::STOP_SPEED)?;
    Ok(())
}
