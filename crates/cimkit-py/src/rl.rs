//! Binding of the RL planner's core pieces: the batched multi-agent traffic environment, whose
//! observations are scene graphs as arrays for PyTorch Geometric.

use std::sync::Arc;

use numpy::{IntoPyArray, PyArray1, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use cimkit_core::edge::EmVehicle;
use cimkit_core::envs::{TrafficConfig, TrafficEnv, WorldView, REWARD_TERMS};
use cimkit_core::map::MapTables;
use cimkit_core::rl::planner::{Overrides, RlPlanner};
use cimkit_core::rl::policy::Policy;
use cimkit_core::rl::{SceneGraph, EDGE_FEATURES, NODE_FEATURES, NODE_SCALES};
use cimkit_core::sim::HumanDriver;

use cimkit_core::error::QueryError;

use crate::errors::to_py;
use crate::map::PyMap;
use crate::opt::{as_delivered, as_received, model_or_builtin, EmArrays, ManeuverTuple, PyDriverModel};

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
    let pose: Vec<f64> = v.pose.iter().flatten().copied().collect();
    d.set_item("pose", pose.into_pyarray(py).reshape([v.pose.len(), 3])?)?;
    let r = PyDict::new(py);
    for (name, values) in REWARD_TERMS.iter().zip(v.reward) {
        r.set_item(name, values.into_pyarray(py))?;
    }
    d.set_item("reward", r)?;
    d.set_item("reward_ids", v.reward_ids.into_pyarray(py))?;
    d.set_item("done", v.done)?;
    Ok(d)
}

/// A planning run's shield overrides: the CAVs' actions, those the shield capped by reason
/// (held for another vehicle, following a leader or stop point, other), and the acceleration
/// the caps cut off in all [m/s^2].
fn overrides_dict<'py>(py: Python<'py>, o: &Overrides) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("actions", o.actions)?;
    d.set_item("held", o.held)?;
    d.set_item("following", o.following)?;
    d.set_item("other", o.other)?;
    d.set_item("cut", o.cut)?;
    Ok(d)
}

#[pyclass(name = "TrafficEnv", module = "cimkit._core")]
pub struct PyTrafficEnv {
    inner: TrafficEnv,
}

#[pymethods]
impl PyTrafficEnv {
    #[new]
    #[pyo3(signature = (maps, worlds, demand=(200.0, 700.0), cav_share=(0.5, 1.0), episode=60.0, action_period=0.1, seed=0, human_driver=None, platoons=0.0))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        maps: Vec<PyRef<'_, PyMap>>,
        worlds: usize,
        demand: (f64, f64),
        cav_share: (f64, f64),
        episode: f64,
        action_period: f64,
        seed: u64,
        human_driver: Option<&str>,
        platoons: f64,
    ) -> PyResult<Self> {
        let human_driver = human_driver.map_or(Ok(HumanDriver::default()), HumanDriver::parse).map_err(to_py)?;
        let config = TrafficConfig {
            demand: [demand.0, demand.1],
            cav_share: [cav_share.0, cav_share.1],
            episode,
            action_period,
            human_driver,
            platoons,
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

    /// One action period with every CAV driving by its own planner (the non-cooperative
    /// baseline); rewards as after `step`.
    fn step_own_planners<'py>(&mut self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        let out = py.allow_threads(|| self.inner.step_own_planners()).map_err(to_py)?;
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

/// A scene graph's arrays as PyG holds them (`graph_dict`'s keys).
#[derive(FromPyObject)]
pub struct GraphArrays<'py> {
    #[pyo3(item)]
    x: PyReadonlyArray2<'py, f32>,
    #[pyo3(item)]
    edge_index: PyReadonlyArray2<'py, i64>,
    #[pyo3(item)]
    edge_type: PyReadonlyArray1<'py, i64>,
    #[pyo3(item)]
    edge_attr: PyReadonlyArray2<'py, f32>,
}

fn rows<const N: usize>(a: &PyReadonlyArray2<'_, f32>, what: &str) -> PyResult<Vec<[f32; N]>> {
    let v = a.as_array();
    if v.ncols() != N && v.nrows() > 0 {
        return Err(to_py(QueryError::Invalid(format!("{what} needs {N} columns, got {}", v.ncols()))));
    }
    Ok(v.rows().into_iter().map(|r| std::array::from_fn(|k| r[k])).collect())
}

fn scene_graph(g: &GraphArrays<'_>) -> PyResult<SceneGraph> {
    let ei = g.edge_index.as_array();
    let index = |v: i64| u32::try_from(v).unwrap_or(u32::MAX);
    let (src, dst) = if ei.nrows() == 2 {
        (ei.row(0).iter().map(|&v| index(v)).collect(), ei.row(1).iter().map(|&v| index(v)).collect())
    } else {
        return Err(to_py(QueryError::Invalid(format!("edge_index needs 2 rows, got {}", ei.nrows()))));
    };
    let edge_type = g.edge_type.as_slice()?.iter().map(|&t| u8::try_from(t).unwrap_or(u8::MAX)).collect();
    SceneGraph::from_parts(rows(&g.x, "x")?, src, dst, edge_type, rows(&g.edge_attr, "edge_attr")?).map_err(to_py)
}

/// The trained policy network, evaluated in the core.
#[pyclass(name = "RlPolicy", module = "cimkit._core", frozen)]
pub struct PyRlPolicy {
    inner: Policy,
}

#[pymethods]
impl PyRlPolicy {
    /// The policy shipped in the package.
    #[staticmethod]
    fn builtin() -> Self {
        Self { inner: Policy::builtin() }
    }

    /// The shipped policy's file (safetensors), e.g. to fine-tune it.
    #[staticmethod]
    fn builtin_file(py: Python<'_>) -> Bound<'_, pyo3::types::PyBytes> {
        pyo3::types::PyBytes::new(py, cimkit_core::rl::policy::BUILTIN)
    }

    /// A `cimkit-rl-policy` file (safetensors), checked on load.
    #[staticmethod]
    fn from_file(path: std::path::PathBuf) -> PyResult<Self> {
        Policy::from_file(&path).map(|inner| Self { inner }).map_err(to_py)
    }

    /// An acceleration for every vertex of a scene graph [m/s^2].
    fn accelerations<'py>(&self, py: Python<'py>, graph: GraphArrays<'py>) -> PyResult<Bound<'py, PyArray1<f32>>> {
        let g = scene_graph(&graph)?;
        Ok(py.allow_threads(|| self.inner.accelerations(&g)).into_pyarray(py))
    }

    #[getter]
    fn accel_range(&self) -> (f64, f64) {
        (self.inner.accel_range[0], self.inner.accel_range[1])
    }

    /// tau [s] of the speed governor min(accel, (v_max - v) / tau); None: none.
    #[getter]
    fn speed_governor(&self) -> Option<f64> {
        self.inner.speed_governor
    }
}

/// The RL planner: `plan` runs the whole rollout with the policy in the core; `begin`, then
/// `graph` / `step` with another policy's accelerations, then `finish` drive it from outside.
#[pyclass(name = "RlPlanner", module = "cimkit._core")]
pub struct PyRlPlanner {
    inner: RlPlanner,
    policy: Policy,
    map: Arc<MapTables>,
    /// The environment model of the run `begin` started, for `finish`.
    begun: Vec<EmVehicle>,
}

#[pymethods]
impl PyRlPlanner {
    #[new]
    #[pyo3(signature = (map, model=None, policy=None))]
    fn new(map: &PyMap, model: Option<&PyDriverModel>, policy: Option<&PyRlPolicy>) -> Self {
        let policy = policy.map_or_else(Policy::builtin, |p| p.inner.clone());
        Self {
            inner: RlPlanner::new(map.tables(), model_or_builtin(model)),
            policy,
            map: map.tables(),
            begun: Vec::new(),
        }
    }

    /// One planning run at time t: the maneuvers, and the rollout steps taken (at most
    /// horizon / 0.1 s, fewer once every CAV pair is through).
    #[pyo3(signature = (em, t, horizon=cimkit_core::rl::planner::HORIZON))]
    #[allow(clippy::type_complexity)]
    fn plan<'py>(
        &mut self,
        py: Python<'py>,
        em: EmArrays<'_>,
        t: f64,
        horizon: f64,
    ) -> PyResult<(Vec<ManeuverTuple>, usize, Bound<'py, PyDict>)> {
        let (vehicles, t) = as_received(&em, t)?;
        let (inner, policy) = (&mut self.inner, &self.policy);
        let (out, report) = py.allow_threads(|| inner.plan(policy, &vehicles, t, horizon)).map_err(to_py)?;
        Ok((as_delivered(&self.map, &vehicles, out)?, report.steps, overrides_dict(py, &report.overrides)?))
    }

    /// How often the shield has overridden the policy in the rollout so far (`plan`'s third
    /// value for a whole run).
    fn overrides<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        overrides_dict(py, &self.inner.overrides().map_err(to_py)?)
    }

    fn begin(&mut self, em: EmArrays<'_>, t: f64) -> PyResult<()> {
        let (vehicles, t) = as_received(&em, t)?;
        self.inner.begin(&vehicles, t).map_err(to_py)?;
        self.begun = vehicles;
        Ok(())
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
    fn finish(&mut self) -> PyResult<Vec<ManeuverTuple>> {
        let out = self.inner.finish().map_err(to_py)?;
        as_delivered(&self.map, &self.begun, out)
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyTrafficEnv>()?;
    m.add_class::<PyRlPlanner>()?;
    m.add_class::<PyRlPolicy>()?;
    m.add("NODE_FEATURES", NODE_FEATURES.to_vec())?;
    m.add("NODE_SCALES", NODE_SCALES.to_vec())?;
    m.add("EDGE_FEATURES", EDGE_FEATURES.to_vec())?;
    m.add("REWARD_TERMS", REWARD_TERMS.to_vec())?;
    let edge_types = pyo3::types::PyDict::new(m.py());
    edge_types.set_item("same_lane", cimkit_core::rl::graph::SAME_LANE)?;
    edge_types.set_item("crossing", cimkit_core::rl::graph::CROSSING)?;
    m.add("EDGE_TYPES", edge_types)?;
    m.add("RL_PERIOD", cimkit_core::rl::planner::PERIOD)?;
    m.add("RL_LATENCY", cimkit_core::rl::planner::LATENCY)?;
    m.add("RL_HORIZON", cimkit_core::rl::planner::HORIZON)?;
    Ok(())
}
