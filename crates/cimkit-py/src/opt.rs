//! Binding of the optimization-based planner: the driver model, the planner's cycle, the scene
//! prediction on its own, and the driver-model training environment.

use std::sync::Arc;

use numpy::{IntoPyArray, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use cimkit_core::driver::{DriverModel, ACC_INPUTS, GAP_INPUTS};
use cimkit_core::edge::{EmVehicle, Maneuver};
use cimkit_core::envs::{DriverEnv, EnvStep};
use cimkit_core::error::QueryError;
use cimkit_core::map::MapTables;
use cimkit_core::opt::{OptConfig, OptPlanner};
use cimkit_core::predict::{predict_known, KnownVehicle};
use cimkit_edge::resolution;

use crate::errors::{same_length, to_py, PlanError};
use crate::map::PyMap;

#[pyclass(name = "DriverModel", module = "cimkit._core", frozen)]
pub struct PyDriverModel {
    inner: DriverModel,
}

#[pymethods]
impl PyDriverModel {
    /// The model shipped in the package.
    #[staticmethod]
    fn builtin() -> Self {
        Self { inner: DriverModel::builtin() }
    }

    /// The model shipped until 2026-12-18 (MLP_gap trained with class weights).
    #[staticmethod]
    fn class_weighted() -> Self {
        Self { inner: DriverModel::class_weighted() }
    }

    #[staticmethod]
    fn from_json(text: &str) -> PyResult<Self> {
        DriverModel::from_json(text).map(|inner| Self { inner }).map_err(to_py)
    }

    /// MLP_acc on rows of observations (n x 11, table I order), clipped to the accel range.
    fn accel<'py>(
        &self,
        py: Python<'py>,
        obs: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<Bound<'py, numpy::PyArray1<f64>>> {
        let rows = rows::<{ ACC_INPUTS.len() }>(&obs)?;
        Ok(rows.iter().map(|o| self.inner.accel(o)).collect::<Vec<_>>().into_pyarray(py))
    }

    /// MLP_gap logits on rows of gap observations (n x 4): > 0 means "goes before".
    fn gap_logit<'py>(
        &self,
        py: Python<'py>,
        obs: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<Bound<'py, numpy::PyArray1<f64>>> {
        let rows = rows::<{ GAP_INPUTS.len() }>(&obs)?;
        Ok(rows.iter().map(|o| self.inner.gap_logit(o)).collect::<Vec<_>>().into_pyarray(py))
    }

    #[getter]
    fn accel_range(&self) -> (f64, f64) {
        (self.inner.accel_min, self.inner.accel_max)
    }
}

fn rows<const N: usize>(a: &PyReadonlyArray2<'_, f32>) -> PyResult<Vec<[f32; N]>> {
    let view = a.as_array();
    if view.ncols() != N {
        return Err(to_py(QueryError::Invalid(format!("observations need {N} columns, got {}", view.ncols()))));
    }
    Ok(view.rows().into_iter().map(|r| std::array::from_fn(|k| r[k])).collect())
}

pub fn model_or_builtin(model: Option<&PyDriverModel>) -> DriverModel {
    model.map_or_else(DriverModel::builtin, |m| m.inner.clone())
}

pub type WaypointTuple = (f64, f64, f64, Option<u32>, Option<u32>);
/// (vehicle, maneuver_id, update_id, waypoints).
pub type ManeuverTuple = (u32, u32, u32, Vec<WaypointTuple>);

pub fn maneuver_tuple(m: Maneuver) -> ManeuverTuple {
    let wps = m.waypoints.iter().map(|w| (w.s, w.t_min, w.t_max, w.preceding, w.following)).collect();
    (m.vehicle, m.maneuver_id, m.update_id, wps)
}

#[derive(FromPyObject)]
pub struct EmArrays<'py> {
    #[pyo3(item)]
    id: PyReadonlyArray1<'py, u32>,
    #[pyo3(item)]
    x: PyReadonlyArray1<'py, f64>,
    #[pyo3(item)]
    y: PyReadonlyArray1<'py, f64>,
    #[pyo3(item)]
    heading: PyReadonlyArray1<'py, f64>,
    #[pyo3(item)]
    speed: PyReadonlyArray1<'py, f64>,
    #[pyo3(item)]
    length: PyReadonlyArray1<'py, f64>,
    #[pyo3(item)]
    is_cav: PyReadonlyArray1<'py, bool>,
    /// Route index for CAVs, -1 for HDVs.
    #[pyo3(item)]
    route: PyReadonlyArray1<'py, i64>,
}

/// A cycle's environment model and time as a planner on the edge server has them: at the
/// messages' resolution (`cimkit_edge::resolution`), so that planning here and through
/// `cimkit serve` in lock-step are one computation.
pub fn as_received(a: &EmArrays<'_>, t: f64) -> PyResult<(Vec<EmVehicle>, f64)> {
    let em = em_vehicles(a)?;
    Ok((resolution::received(&em).map_err(plan_err)?, resolution::cycle_time(t).map_err(plan_err)?))
}

fn plan_err(e: resolution::ResolutionError) -> PyErr {
    PlanError::new_err(e.to_string())
}

/// The cycle's maneuvers as the CAVs read them from their messages.
pub fn as_delivered(map: &MapTables, em: &[EmVehicle], out: Vec<Maneuver>) -> PyResult<Vec<ManeuverTuple>> {
    out.into_iter()
        .map(|m| {
            let m = match em.iter().find(|v| v.id == m.vehicle).and_then(|v| v.route) {
                Some(r) => resolution::delivered(map, r, &m).map_err(plan_err)?,
                None => m,
            };
            Ok(maneuver_tuple(m))
        })
        .collect()
}

pub fn em_vehicles(a: &EmArrays<'_>) -> PyResult<Vec<EmVehicle>> {
    let (id, x, y, h, v, l, c, r) = (
        a.id.as_slice()?,
        a.x.as_slice()?,
        a.y.as_slice()?,
        a.heading.as_slice()?,
        a.speed.as_slice()?,
        a.length.as_slice()?,
        a.is_cav.as_slice()?,
        a.route.as_slice()?,
    );
    let n =
        same_length("environment model", &[id.len(), x.len(), y.len(), h.len(), v.len(), l.len(), c.len(), r.len()])?;
    Ok((0..n)
        .map(|i| EmVehicle {
            id: id[i],
            x: x[i],
            y: y[i],
            heading: h[i],
            speed: v[i],
            length: l[i],
            cav: c[i],
            route: usize::try_from(r[i]).ok(),
        })
        .collect())
}

#[pyclass(name = "OptPlanner", module = "cimkit._core")]
pub struct PyOptPlanner {
    inner: OptPlanner,
    map: Arc<MapTables>,
}

#[pymethods]
impl PyOptPlanner {
    #[new]
    #[pyo3(signature = (map, model=None, max_candidates=100, horizon=15.0, dt=0.1, margin=0.0, closure=true, always_change=false))]
    #[allow(clippy::too_many_arguments)] // the Python keywords, one each
    fn new(
        map: &PyMap,
        model: Option<&PyDriverModel>,
        max_candidates: usize,
        horizon: f64,
        dt: f64,
        margin: f64,
        closure: bool,
        always_change: bool,
    ) -> PyResult<Self> {
        let config = OptConfig { max_candidates, horizon, dt, margin, closure, always_change };
        OptPlanner::new(map.tables(), model_or_builtin(model), config)
            .map(|inner| Self { inner, map: map.tables() })
            .map_err(to_py)
    }

    /// One cycle on the environment model at time t: maneuvers as
    /// (vehicle, maneuver_id, update_id, [(s, t_min, t_max, preceding, following)]).
    #[allow(clippy::type_complexity)]
    fn plan(&mut self, py: Python<'_>, em: EmArrays<'_>, t: f64) -> PyResult<Vec<ManeuverTuple>> {
        let (vehicles, t) = as_received(&em, t)?;
        let out = py.allow_threads(|| self.inner.plan(&vehicles, t)).map_err(to_py)?;
        as_delivered(&self.map, &vehicles, out)
    }

    /// What the last cycle did.
    #[getter]
    fn last_cycle<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let r = &self.inner.last;
        let d = PyDict::new(py);
        d.set_item("t", r.t)?;
        d.set_item("vehicles", r.vehicles)?;
        d.set_item("candidates", r.candidates)?;
        d.set_item("capped", r.capped)?;
        d.set_item("valid", r.valid)?;
        d.set_item("chosen", r.chosen.clone())?;
        d.set_item("efficiency", r.efficiency)?;
        d.set_item("judged", PyList::new(py, r.judged.clone())?)?;
        Ok(d)
    }
}

#[derive(FromPyObject)]
pub struct SceneArrays<'py> {
    #[pyo3(item)]
    id: PyReadonlyArray1<'py, u32>,
    #[pyo3(item)]
    route: PyReadonlyArray1<'py, u32>,
    #[pyo3(item)]
    s: PyReadonlyArray1<'py, f64>,
    #[pyo3(item)]
    speed: PyReadonlyArray1<'py, f64>,
    #[pyo3(item)]
    length: PyReadonlyArray1<'py, f64>,
    #[pyo3(item)]
    is_cav: PyReadonlyArray1<'py, bool>,
}

/// Predicts a scene whose routes are known (one per vehicle) under priority assignments given as
/// (prioritized id, yielding id). Returns efficiency, validity and the trajectories.
#[pyfunction]
#[pyo3(signature = (map, scene, assignments=Vec::new(), model=None, horizon=15.0, dt=0.1))]
fn predict_scene<'py>(
    py: Python<'py>,
    map: &PyMap,
    scene: SceneArrays<'py>,
    assignments: Vec<(u32, u32)>,
    model: Option<&PyDriverModel>,
    horizon: f64,
    dt: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let (id, route, s, v, l, c) = (
        scene.id.as_slice()?,
        scene.route.as_slice()?,
        scene.s.as_slice()?,
        scene.speed.as_slice()?,
        scene.length.as_slice()?,
        scene.is_cav.as_slice()?,
    );
    let n = same_length("scene", &[id.len(), route.len(), s.len(), v.len(), l.len(), c.len()])?;
    let vehicles: Vec<KnownVehicle> = (0..n)
        .map(|i| KnownVehicle { id: id[i], cav: c[i], route: route[i] as usize, s: s[i], v: v[i], length: l[i] })
        .collect();
    let (tables, model) = (map.tables(), model_or_builtin(model));
    let pred =
        py.allow_threads(|| predict_known(&tables, &model, &vehicles, &assignments, horizon, dt)).map_err(to_py)?;
    let tr = pred.trajectories.as_ref().expect("recorded");
    let shape = |x: &Vec<f64>| PyArray2::from_vec2(py, &x.chunks(n.max(1)).map(<[f64]>::to_vec).collect::<Vec<_>>());
    let d = PyDict::new(py);
    d.set_item("efficiency", pred.efficiency)?;
    d.set_item("valid", pred.is_valid(0.0))?;
    d.set_item("violation", pred.violation.map(|(t, i, j)| (t, id[i], id[j])))?;
    d.set_item("order", pred.order.clone())?;
    if n > 0 {
        d.set_item("s", shape(&tr.s)?)?;
        d.set_item("speed", shape(&tr.v)?)?;
    }
    d.set_item("dt", dt)?;
    Ok(d)
}

#[pyclass(name = "DriverEnv", module = "cimkit._core")]
pub struct PyDriverEnv {
    inner: DriverEnv,
}

fn env_dict<'py>(py: Python<'py>, out: EnvStep) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let obs: Vec<f32> = out.obs.iter().flatten().copied().collect();
    let obs = obs.into_pyarray(py).reshape([out.obs.len(), ACC_INPUTS.len()])?;
    d.set_item("obs", obs)?;
    d.set_item("mask", out.mask.into_pyarray(py))?;
    d.set_item("teacher", out.teacher.into_pyarray(py))?;
    d.set_item("reward", out.reward.into_pyarray(py))?;
    d.set_item("done", out.done.into_pyarray(py))?;
    d.set_item("collided", out.collided.into_pyarray(py))?;
    Ok(d)
}

#[pymethods]
impl PyDriverEnv {
    #[new]
    #[pyo3(signature = (maps, worlds, slots, gap_model=None, seed=0))]
    fn new(
        maps: Vec<PyRef<'_, PyMap>>,
        worlds: usize,
        slots: usize,
        gap_model: Option<&PyDriverModel>,
        seed: u64,
    ) -> PyResult<Self> {
        let maps = maps.iter().map(|m| m.tables()).collect();
        DriverEnv::new(maps, worlds, slots, gap_model.map(|m| m.inner.gap.clone()), seed)
            .map(|inner| Self { inner })
            .map_err(to_py)
    }

    /// Observations of the current state: obs (n x 11), mask, teacher.
    fn observe<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let out = self.inner.observe();
        env_dict(py, out)
    }

    /// One step with an acceleration per slot: reward, done, collided, and the next obs.
    fn step<'py>(&mut self, py: Python<'py>, actions: PyReadonlyArray1<'py, f64>) -> PyResult<Bound<'py, PyDict>> {
        let a = actions.as_slice()?.to_vec();
        let out = py.allow_threads(|| self.inner.step(&a)).map_err(to_py)?;
        env_dict(py, out)
    }

    #[getter]
    fn slots(&self) -> usize {
        self.inner.slots
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyDriverModel>()?;
    m.add_class::<PyOptPlanner>()?;
    m.add_class::<PyDriverEnv>()?;
    m.add_function(wrap_pyfunction!(predict_scene, m)?)?;
    m.add("ACC_INPUTS", ACC_INPUTS.to_vec())?;
    m.add("GAP_INPUTS", GAP_INPUTS.to_vec())?;
    m.add("ZONE_PAD", cimkit_core::rules::ZONE_PAD)?;
    m.add("OPT_PERIOD", cimkit_core::opt::planner::PERIOD)?;
    m.add("OPT_LATENCY", cimkit_core::opt::planner::LATENCY)?;
    m.add("ACCEL_RANGE", (cimkit_core::driver::ACCEL_RANGE[0], cimkit_core::driver::ACCEL_RANGE[1]))?;
    m.add("COMMIT_RANGE", cimkit_core::scene::COMMIT_RANGE)?;
    m.add("MAX_VEHICLES", cimkit_core::scene::MAX_VEHICLES)?;
    m.add("LEAD_RANGE", cimkit_core::driver::observation::LEAD_RANGE)?;
    m.add("STOP_BEHIND", cimkit_core::driver::observation::STOP_BEHIND)?;
    Ok(())
}
