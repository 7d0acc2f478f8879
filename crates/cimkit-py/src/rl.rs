//! Binding of the RL planner's core pieces: the batched multi-agent traffic environment, whose
//! observations are scene graphs as arrays for PyTorch Geometric.

use numpy::{IntoPyArray, PyArrayMethods, PyReadonlyArray1};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use cimkit_core::envs::{TrafficConfig, TrafficEnv, WorldView, REWARD_TERMS};
use cimkit_core::rl::planner::RlPlanner;
use cimkit_core::rl::{SceneGraph, EDGE_FEATURES, NODE_FEATURES};

use crate::errors::to_py;
use crate::map::PyMap;
use crate::opt::{em_vehicles, maneuver_tuple, model_or_builtin, EmArrays, PyDriverModel, WaypointTuple};

/// A scene graph as PyG arrays: x (n x 17), edge_index (2 x E), edge_type (E), edge_attr (E x 9).
pub fn graph_dict<'py>(py: Python<'py>, g: &SceneGraph, d: &Bound<'py, PyDict>) -> PyResult<()> {
    let x: Vec<f32> = g.x.iter().flatten().copied().collect();
    d.set_item("x", x.into_pyarray(py).reshape([g.x.len(), NODE_FEATURES.len()])?)?;
    let ei: Vec<i64> = g.src.iter().chain(&g.dst).map(|&k| k as i64).collect();
    d.set_item("edge_index", ei.into_pyarray(py).reshape([2, g.src.len()])?)?;
    d.set_item("edge_type", g.edge_type.iter().map(|&t| t as i64).collect::<Vec<_>>().into_pyarray(py))?;
    let ea: Vec<f32> = g.edge_attr.iter().flatten().copied().collect();
    d.set_item("edge_attr", ea.into_pyarray(py).reshape([g.edge_attr.len(), EDGE_FEATURES.len()])?)?;
    Ok(())
}

fn view_dict<'py>(py: Python<'py>, v: WorldView) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    graph_dict(py, &v.graph, &d)?;
    d.set_item("ids", v.ids.into_pyarray(py))?;
    d.set_item("is_cav", v.cav.into_pyarray(py))?;
    let r = PyDict::new(py);
    for (name, values) in REWARD_TERMS.iter().zip(v.reward) {
        r.set_item(name, values.into_pyarray(py))?;
    }
    d.set_item("reward", r)?;
    d.set_item("reward_ids", v.reward_ids.into_pyarray(py))?;
    d.set_item("done", v.done)?;
    Ok(d)
}

#[pyclass(name = "TrafficEnv", module = "cimkit._core")]
pub struct PyTrafficEnv {
    inner: TrafficEnv,
}

#[pymethods]
impl PyTrafficEnv {
    #[new]
    #[pyo3(signature = (maps, worlds, demand=(200.0, 700.0), cav_share=(0.5, 1.0), episode=60.0, action_period=0.1, seed=0))]
    fn new(
        maps: Vec<PyRef<'_, PyMap>>,
        worlds: usize,
        demand: (f64, f64),
        cav_share: (f64, f64),
        episode: f64,
        action_period: f64,
        seed: u64,
    ) -> PyResult<Self> {
        let config = TrafficConfig {
            demand: [demand.0, demand.1],
            cav_share: [cav_share.0, cav_share.1],
            episode,
            action_period,
        };
        TrafficEnv::new(maps.iter().map(|m| m.tables()).collect(), worlds, config, seed)
            .map(|inner| Self { inner })
            .map_err(to_py)
    }

    /// Each world's scene graph now (rewards zero).
    fn observe<'py>(&mut self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        self.inner.observe().into_iter().map(|v| view_dict(py, v)).collect()
    }

    /// One action period: per world an array with an acceleration for each vehicle of its last
    /// view (entries of HDVs are ignored). Worlds whose episode ended start over (done).
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: Vec<PyReadonlyArray1<'py, f64>>,
    ) -> PyResult<Vec<Bound<'py, PyDict>>> {
        let acts: Vec<Vec<f64>> =
            actions.iter().map(|a| a.as_slice().map(<[f64]>::to_vec)).collect::<Result<_, _>>()?;
        let out = py.allow_threads(|| self.inner.step(&acts)).map_err(to_py)?;
        out.into_iter().map(|v| view_dict(py, v)).collect()
    }

    /// The demonstrations' actions for every world's last view (the teacher: IDM's free-road
    /// acceleration within the safety shield's caps).
    fn teacher_actions<'py>(&self, py: Python<'py>) -> Vec<Bound<'py, numpy::PyArray1<f64>>> {
        self.inner.teacher_actions().into_iter().map(|a| a.into_pyarray(py)).collect()
    }

    #[getter]
    fn worlds(&self) -> usize {
        self.inner.worlds()
    }
}

/// The RL planner's rollout: `begin` from an environment model, then `graph` / `step` with the
/// policy's accelerations, then `finish` for the maneuvers.
#[pyclass(name = "RlPlanner", module = "cimkit._core")]
pub struct PyRlPlanner {
    inner: RlPlanner,
}

#[pymethods]
impl PyRlPlanner {
    #[new]
    #[pyo3(signature = (map, model=None))]
    fn new(map: &PyMap, model: Option<&PyDriverModel>) -> Self {
        Self { inner: RlPlanner::new(map.tables(), model_or_builtin(model)) }
    }

    fn begin(&mut self, em: EmArrays<'_>, t: f64) -> PyResult<()> {
        let vehicles = em_vehicles(&em)?;
        self.inner.begin(&vehicles, t).map_err(to_py)
    }

    /// The scene graph now (PyG arrays) and `is_cav`: the vertices the policy drives.
    fn graph<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let (g, cav) = self.inner.graph().map_err(to_py)?;
        let d = PyDict::new(py);
        graph_dict(py, &g, &d)?;
        d.set_item("is_cav", cav.into_pyarray(py))?;
        Ok(d)
    }

    /// Every pair of CAVs that can meet is through its conflict: nothing more to derive.
    fn settled(&self) -> PyResult<bool> {
        self.inner.settled().map_err(to_py)
    }

    fn step(&mut self, accel: PyReadonlyArray1<'_, f64>) -> PyResult<()> {
        self.inner.step(accel.as_slice()?).map_err(to_py)
    }

    #[allow(clippy::type_complexity)]
    fn finish(&mut self) -> PyResult<Vec<(u32, u32, u32, Vec<WaypointTuple>)>> {
        Ok(self.inner.finish().map_err(to_py)?.into_iter().map(maneuver_tuple).collect())
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyTrafficEnv>()?;
    m.add_class::<PyRlPlanner>()?;
    m.add("NODE_FEATURES", NODE_FEATURES.to_vec())?;
    m.add("EDGE_FEATURES", EDGE_FEATURES.to_vec())?;
    m.add("REWARD_TERMS", REWARD_TERMS.to_vec())?;
    Ok(())
}
