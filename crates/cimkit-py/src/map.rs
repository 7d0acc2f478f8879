//! Binding of the junction map: construction, summary, route sampling and pose projection.

use numpy::{IntoPyArray, PyArray1, PyReadonlyArray1};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use cimkit_core::map::builder::JunctionParams;
use std::sync::{Arc, OnceLock};

use cimkit_core::map::builtin;
use cimkit_core::map::info::{MapInfo, RouteSamples};
use cimkit_core::map::MapTables;
use cimkit_core::MapError;

use crate::errors::{same_length, to_py};

#[pyclass(name = "Map", module = "cimkit._core", frozen)]
pub struct PyMap {
    pub inner: cimkit_core::Map,
    /// The map's runtime tables, built on first use and shared by every world and planner.
    tables: OnceLock<Arc<MapTables>>,
}

impl PyMap {
    fn of(inner: cimkit_core::Map) -> Self {
        Self { inner, tables: OnceLock::new() }
    }

    pub fn tables(&self) -> Arc<MapTables> {
        self.tables.get_or_init(|| Arc::new(MapTables::new(self.inner.clone()))).clone()
    }
}

/// One field of many results as a numpy array.
fn column<'py, T>(py: Python<'py>, items: &[T], field: impl Fn(&T) -> f64) -> Bound<'py, PyArray1<f64>> {
    items.iter().map(field).collect::<Vec<_>>().into_pyarray(py)
}

fn samples_dict<'py>(py: Python<'py>, s: RouteSamples) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("s", s.s.into_pyarray(py))?;
    d.set_item("x", s.x.into_pyarray(py))?;
    d.set_item("y", s.y.into_pyarray(py))?;
    d.set_item("heading", s.heading.into_pyarray(py))?;
    d.set_item("curvature", s.curvature.into_pyarray(py))?;
    d.set_item("speed_limit", s.speed_limit.into_pyarray(py))?;
    d.set_item("width_left", s.width_left.into_pyarray(py))?;
    d.set_item("width_right", s.width_right.into_pyarray(py))?;
    Ok(d)
}

#[pymethods]
impl PyMap {
    #[staticmethod]
    fn from_json(py: Python<'_>, text: &str) -> PyResult<Self> {
        let text = text.to_owned();
        py.allow_threads(|| cimkit_core::Map::from_json(&text)).map(Self::of).map_err(to_py)
    }

    #[staticmethod]
    fn builtin(py: Python<'_>, name: &str) -> PyResult<Self> {
        py.allow_threads(|| builtin::builtin_map(name)).map(Self::of).map_err(to_py)
    }

    #[staticmethod]
    fn builtin_names() -> Vec<&'static str> {
        builtin::builtin_names()
    }

    /// Builds a parametric junction from the JSON form of `JunctionParams`.
    #[staticmethod]
    fn junction(py: Python<'_>, params_json: &str) -> PyResult<Self> {
        let params: JunctionParams = serde_json::from_str(params_json)
            .map_err(|e| to_py(MapError::Invalid(format!("junction parameters: {e}"))))?;
        let spec = params.build_spec().map_err(to_py)?;
        py.allow_threads(|| cimkit_core::Map::build(spec)).map(Self::of).map_err(to_py)
    }

    #[getter]
    fn name(&self) -> &str {
        self.inner.name()
    }

    fn to_json(&self) -> String {
        self.inner.to_json()
    }

    fn info_json(&self) -> String {
        MapInfo::of(&self.inner).to_json()
    }

    /// Route attributes every `step` metres (s = 0 at the intersection entry).
    fn sample_route<'py>(&self, py: Python<'py>, route: &str, step: f64) -> PyResult<Bound<'py, PyDict>> {
        let out = py.allow_threads(|| RouteSamples::along_route(&self.inner, route, step)).map_err(to_py)?;
        samples_dict(py, out)
    }

    /// Route attributes at the given arc lengths.
    fn route_points<'py>(
        &self,
        py: Python<'py>,
        route: &str,
        s: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let s = s.as_slice()?;
        let out = py.allow_threads(|| RouteSamples::at_route(&self.inner, route, s)).map_err(to_py)?;
        samples_dict(py, out)
    }

    /// Projects world poses onto the nearest lanes; heading may be NaN for "unknown".
    fn project<'py>(
        &self,
        py: Python<'py>,
        x: PyReadonlyArray1<'py, f64>,
        y: PyReadonlyArray1<'py, f64>,
        heading: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let (x, y, h) = (x.as_slice()?, y.as_slice()?, heading.as_slice()?);
        same_length("x, y and heading", &[x.len(), y.len(), h.len()])?;
        let res: Result<Vec<_>, _> = py.allow_threads(|| {
            (0..x.len()).map(|i| self.inner.project(x[i], y[i], (!h[i].is_nan()).then_some(h[i]))).collect()
        });
        let res = res.map_err(to_py)?;
        let d = PyDict::new(py);
        let lanes: Vec<String> = res.iter().map(|p| self.inner.lanes[p.lane].id.clone()).collect();
        d.set_item("lane", lanes)?;
        d.set_item("s", column(py, &res, |p| p.s))?;
        d.set_item("offset", column(py, &res, |p| p.offset))?;
        d.set_item("distance", column(py, &res, |p| p.distance))?;
        d.set_item("heading_error", column(py, &res, |p| p.heading_error))?;
        Ok(d)
    }

    /// Projects world poses onto one route, in route arc length.
    fn project_on_route<'py>(
        &self,
        py: Python<'py>,
        route: &str,
        x: PyReadonlyArray1<'py, f64>,
        y: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let r = self.inner.route_index(route).map_err(to_py)?;
        let (x, y) = (x.as_slice()?, y.as_slice()?);
        same_length("x and y", &[x.len(), y.len()])?;
        let res: Result<Vec<_>, _> =
            py.allow_threads(|| (0..x.len()).map(|i| self.inner.project_on_route(r, x[i], y[i], None)).collect());
        let res = res.map_err(to_py)?;
        let d = PyDict::new(py);
        d.set_item("s", column(py, &res, |p| p.s))?;
        d.set_item("offset", column(py, &res, |p| p.offset))?;
        d.set_item("distance", column(py, &res, |p| p.distance))?;
        Ok(d)
    }

    /// Centerline samples of one lane, for drawing: (x, y, heading) arrays.
    fn lane_centerline<'py>(&self, py: Python<'py>, lane: &str) -> PyResult<Bound<'py, PyDict>> {
        let l = &self.inner.lanes[self.inner.lane_index(lane).map_err(to_py)?];
        let s = l.samples();
        let d = PyDict::new(py);
        d.set_item("s", s.s.clone().into_pyarray(py))?;
        d.set_item("x", s.x.clone().into_pyarray(py))?;
        d.set_item("y", s.y.clone().into_pyarray(py))?;
        d.set_item("heading", s.heading.clone().into_pyarray(py))?;
        Ok(d)
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyMap>()?;
    Ok(())
}
