//! Binding of the criticality metrics: pairwise 2-D TTC over arrays, and a run's TTC/DRAC/PET.

use numpy::{IntoPyArray, PyArray1, PyReadonlyArray1};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use cimkit_core::geometry::Vec2;
use cimkit_core::metrics::ttc::{ttc_2d as core_ttc, MovingBox};
use cimkit_core::metrics::{criticality as core_criticality, Trajectories};

use crate::errors::QueryError;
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
    let cols = [
        &x_i, &y_i, &vx_i, &vy_i, &hx_i, &hy_i, &length_i, &width_i, &x_j, &y_j, &vx_j, &vy_j, &hx_j, &hy_j, &length_j,
        &width_j,
    ];
    let c: Vec<&[f64]> = cols.iter().map(|a| a.as_slice()).collect::<Result<_, _>>()?;
    let n = c[0].len();
    if c.iter().any(|a| a.len() != n) {
        return Err(QueryError::new_err("ttc_2d: all columns must have the same length"));
    }
    if let Some(k) = c.iter().position(|a| a.iter().any(|v| !v.is_finite())) {
        return Err(QueryError::new_err(format!(
            "ttc_2d: column {} has non-finite values",
            [
                "x_i", "y_i", "vx_i", "vy_i", "hx_i", "hy_i", "length_i", "width_i", "x_j", "y_j", "vx_j", "vy_j",
                "hx_j", "hy_j", "length_j", "width_j"
            ][k]
        )));
    }
    let out: Vec<f64> = py.allow_threads(|| {
        (0..n)
            .map(|k| {
                let b = |o: usize| MovingBox {
                    center: Vec2::new(c[o][k], c[o + 1][k]),
                    velocity: Vec2::new(c[o + 2][k], c[o + 3][k]),
                    heading: Vec2::new(c[o + 4][k], c[o + 5][k]),
                    length: c[o + 6][k],
                    width: c[o + 7][k],
                };
                core_ttc(&b(0), &b(8))
            })
            .collect()
    });
    Ok(out.into_pyarray(py))
}

/// TTC, DRAC and PET of one run's record (as `simulate` returns it).
#[pyfunction]
pub fn criticality<'py>(py: Python<'py>, map: &PyMap, record: &Bound<'py, PyDict>) -> PyResult<Bound<'py, PyDict>> {
    let get_f = |k: &str| -> PyResult<PyReadonlyArray1<'py, f64>> {
        record.get_item(k)?.ok_or_else(|| QueryError::new_err(format!("record lacks '{k}'")))?.extract()
    };
    let get_u = |k: &str| -> PyResult<PyReadonlyArray1<'py, u32>> {
        record.get_item(k)?.ok_or_else(|| QueryError::new_err(format!("record lacks '{k}'")))?.extract()
    };
    let (t, s, speed, x, y, heading) =
        (get_f("t")?, get_f("s")?, get_f("speed")?, get_f("x")?, get_f("y")?, get_f("heading")?);
    let (id, route) = (get_u("id")?, get_u("route")?);
    let is_cav: PyReadonlyArray1<'py, bool> =
        record.get_item("is_cav")?.ok_or_else(|| QueryError::new_err("record lacks 'is_cav'"))?.extract()?;
    let n = t.len()?;
    let nroutes = map.inner.routes.len() as u32;
    if route.as_slice()?.iter().any(|&r| r >= nroutes) {
        return Err(QueryError::new_err("record names a route the map does not have"));
    }
    let tr = Trajectories {
        t: t.as_slice()?,
        id: id.as_slice()?,
        route: route.as_slice()?,
        s: s.as_slice()?,
        speed: speed.as_slice()?,
        x: x.as_slice()?,
        y: y.as_slice()?,
        heading: heading.as_slice()?,
        is_cav: is_cav.as_slice()?,
    };
    if [
        tr.id.len(),
        tr.route.len(),
        tr.s.len(),
        tr.speed.len(),
        tr.x.len(),
        tr.y.len(),
        tr.heading.len(),
        tr.is_cav.len(),
    ]
    .iter()
    .any(|&l| l != n)
    {
        return Err(QueryError::new_err("record columns differ in length"));
    }
    let c = py.allow_threads(|| core_criticality(&map.inner, &tr));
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
    m.add("STOP_SPEED", cimkit_core::sim::params::STOP_SPEED)?;
    Ok(())
}
