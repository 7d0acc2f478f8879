//! Binding of the simulator: a steppable `World` (for planners in the loop) and `simulate` (one
//! whole run, the GIL released), with records as numpy arrays and events as tuples.

use numpy::{IntoPyArray, PyReadonlyArray1};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use cimkit_core::edge::{Maneuver, Waypoint};
use cimkit_core::sim::{EventKind, HumanDriver, Outcome, SimConfig, VehicleKind, VehicleSpawn, World};

use crate::errors::{same_length, to_py};
use crate::map::PyMap;
use crate::opt::WaypointTuple;

#[derive(FromPyObject)]
pub struct SpawnArrays<'py> {
    #[pyo3(item)]
    id: PyReadonlyArray1<'py, u32>,
    #[pyo3(item)]
    route: PyReadonlyArray1<'py, u32>,
    #[pyo3(item)]
    s: PyReadonlyArray1<'py, f64>,
    #[pyo3(item)]
    speed: PyReadonlyArray1<'py, f64>,
    #[pyo3(item)]
    is_cav: PyReadonlyArray1<'py, bool>,
    #[pyo3(item)]
    t_spawn: PyReadonlyArray1<'py, f64>,
}

fn spawns(a: &SpawnArrays<'_>) -> PyResult<Vec<VehicleSpawn>> {
    let (id, route, s, speed, cav, t) = (
        a.id.as_slice()?,
        a.route.as_slice()?,
        a.s.as_slice()?,
        a.speed.as_slice()?,
        a.is_cav.as_slice()?,
        a.t_spawn.as_slice()?,
    );
    let n = same_length("spawn", &[id.len(), route.len(), s.len(), speed.len(), cav.len(), t.len()])?;
    Ok((0..n)
        .map(|i| VehicleSpawn {
            id: id[i],
            route: route[i] as usize,
            s: s[i],
            speed: speed[i],
            kind: if cav[i] { VehicleKind::Cav } else { VehicleKind::Hdv },
            t_spawn: t[i],
        })
        .collect())
}

/// A run's configuration: what a run may set, each left out at the core's default
/// (`SimConfig::default`; `World::new` checks them).
#[allow(clippy::too_many_arguments)]
fn config(
    seed: u64,
    t_max: Option<f64>,
    comm_latency: Option<f64>,
    record: bool,
    follow_time: Option<f64>,
    arrival_gap: Option<f64>,
    human_driver: Option<&str>,
    human_margin: Option<f64>,
) -> PyResult<SimConfig> {
    let d = SimConfig::default();
    let human = match human_driver {
        None => d.human_driver,
        Some(name) => HumanDriver::parse(name).map_err(to_py)?,
    };
    Ok(SimConfig {
        seed,
        t_max: t_max.unwrap_or(d.t_max),
        comm_latency: comm_latency.unwrap_or(d.comm_latency),
        record,
        human_driver: human,
        human_margin: human_margin.unwrap_or(d.human_margin),
        ..d
    }
    .with_cav_times(follow_time.unwrap_or(d.cav.follow_time), arrival_gap.unwrap_or(d.cav.arrival_gap)))
}

/// The run settings a user may set, at the core's defaults: the one definition that
/// `cimkit.simulation.SimConfig`, SUMO's, the evaluation's and the CLI read.
fn defaults(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    let d = SimConfig::default();
    let out = PyDict::new(py);
    out.set_item("t_max", d.t_max)?;
    out.set_item("comm_latency", d.comm_latency)?;
    out.set_item("follow_time", d.cav.follow_time)?;
    out.set_item("arrival_gap", d.cav.arrival_gap)?;
    out.set_item("human_driver", d.human_driver.name())?;
    out.set_item("human_margin", d.human_margin)?;
    Ok(out)
}

/// Checks run settings as a run would (`SimConfig::validate`), raising ConfigError naming the
/// one out of range.
#[pyfunction]
#[pyo3(signature = (t_max=None, comm_latency=None, follow_time=None, arrival_gap=None, human_driver=None, human_margin=None))]
pub fn check_sim_config(
    t_max: Option<f64>,
    comm_latency: Option<f64>,
    follow_time: Option<f64>,
    arrival_gap: Option<f64>,
    human_driver: Option<&str>,
    human_margin: Option<f64>,
) -> PyResult<()> {
    config(0, t_max, comm_latency, false, follow_time, arrival_gap, human_driver, human_margin)?
        .validate()
        .map_err(to_py)
}

fn outcome_str(o: Outcome) -> &'static str {
    match o {
        Outcome::Running => "running",
        Outcome::Completed => "completed",
        Outcome::TimedOut => "timeout",
    }
}

fn result_dict<'py>(py: Python<'py>, w: &World) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let r = &w.record;
    let rec = PyDict::new(py);
    rec.set_item("t", r.t.clone().into_pyarray(py))?;
    rec.set_item("id", r.id.clone().into_pyarray(py))?;
    rec.set_item("x", r.x.clone().into_pyarray(py))?;
    rec.set_item("y", r.y.clone().into_pyarray(py))?;
    rec.set_item("heading", r.heading.clone().into_pyarray(py))?;
    rec.set_item("speed", r.speed.clone().into_pyarray(py))?;
    rec.set_item("accel", r.accel.clone().into_pyarray(py))?;
    rec.set_item("route", r.route.clone().into_pyarray(py))?;
    rec.set_item("s", r.s.clone().into_pyarray(py))?;
    rec.set_item("is_cav", r.kind.iter().map(|k| *k == VehicleKind::Cav).collect::<Vec<_>>().into_pyarray(py))?;
    rec.set_item("length", r.length.clone().into_pyarray(py))?;
    rec.set_item("width", r.width.clone().into_pyarray(py))?;
    d.set_item("record", rec)?;
    let events = PyList::empty(py);
    for e in &w.events {
        let (kind, other, detail): (&str, Option<u32>, String) = match &e.kind {
            EventKind::Spawned => ("spawned", None, String::new()),
            EventKind::Left => ("left", None, String::new()),
            EventKind::Collision { other } => ("collision", Some(*other), String::new()),
            EventKind::ManeuverReceived { maneuver_id, update_id } => {
                ("maneuver_received", None, format!("{maneuver_id}.{update_id}"))
            }
            EventKind::ManeuverRejected { maneuver_id, reason } => {
                ("maneuver_rejected", None, format!("{maneuver_id}: {reason}"))
            }
            EventKind::ManeuverInfeasible { maneuver_id } => ("maneuver_infeasible", None, format!("{maneuver_id}")),
            EventKind::Timeout => ("timeout", None, String::new()),
        };
        events.append((e.t, e.vehicle, kind, other, detail))?;
    }
    d.set_item("events", events)?;
    d.set_item("outcome", outcome_str(w.outcome))?;
    d.set_item("t", w.t)?;
    d.set_item("steps", w.steps)?;
    Ok(d)
}

fn new_world(map: &PyMap, sp: Vec<VehicleSpawn>, cfg: SimConfig) -> PyResult<World> {
    World::new(map.tables(), cfg, sp).map_err(to_py)
}

/// Runs one scenario to its end (all vehicles left, or t_max).
#[pyfunction]
#[pyo3(signature = (map, spawn, seed=0, t_max=None, comm_latency=None, record=true, follow_time=None, arrival_gap=None, human_driver=None, human_margin=None))]
#[allow(clippy::too_many_arguments)]
pub fn simulate<'py>(
    py: Python<'py>,
    map: &PyMap,
    spawn: SpawnArrays<'py>,
    seed: u64,
    t_max: Option<f64>,
    comm_latency: Option<f64>,
    record: bool,
    follow_time: Option<f64>,
    arrival_gap: Option<f64>,
    human_driver: Option<&str>,
    human_margin: Option<f64>,
) -> PyResult<Bound<'py, PyDict>> {
    let cfg = config(seed, t_max, comm_latency, record, follow_time, arrival_gap, human_driver, human_margin)?;
    let mut w = new_world(map, spawns(&spawn)?, cfg)?;
    py.allow_threads(|| w.run());
    result_dict(py, &w)
}

#[pyclass(name = "World", module = "cimkit._core", unsendable)]
pub struct PyWorld {
    inner: World,
}

#[pymethods]
impl PyWorld {
    #[new]
    #[allow(clippy::too_many_arguments)]
    #[pyo3(signature = (map, spawn, seed=0, t_max=None, comm_latency=None, record=true, follow_time=None, arrival_gap=None, human_driver=None, human_margin=None))]
    fn new(
        map: &PyMap,
        spawn: SpawnArrays<'_>,
        seed: u64,
        t_max: Option<f64>,
        comm_latency: Option<f64>,
        record: bool,
        follow_time: Option<f64>,
        arrival_gap: Option<f64>,
        human_driver: Option<&str>,
        human_margin: Option<f64>,
    ) -> PyResult<Self> {
        let cfg = config(seed, t_max, comm_latency, record, follow_time, arrival_gap, human_driver, human_margin)?;
        Ok(Self { inner: new_world(map, spawns(&spawn)?, cfg)? })
    }

    #[getter]
    fn t(&self) -> f64 {
        self.inner.t
    }

    #[getter]
    fn outcome(&self) -> &'static str {
        outcome_str(self.inner.outcome)
    }

    /// Steps until time `t` [s] or the end of the run; returns the outcome.
    fn run_until(&mut self, py: Python<'_>, t: f64) -> &'static str {
        let w = &mut self.inner;
        outcome_str(py.allow_threads(|| w.run_until(t)))
    }

    /// The environment model an edge server would see now, one array per field.
    fn snapshot<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let v = &self.inner.vehicles;
        let d = PyDict::new(py);
        d.set_item("t", self.inner.t)?;
        d.set_item("id", v.id.clone().into_pyarray(py))?;
        d.set_item("x", v.x.clone().into_pyarray(py))?;
        d.set_item("y", v.y.clone().into_pyarray(py))?;
        d.set_item("heading", v.heading.clone().into_pyarray(py))?;
        d.set_item("speed", v.v.clone().into_pyarray(py))?;
        d.set_item("accel", v.a.clone().into_pyarray(py))?;
        d.set_item("length", v.length.clone().into_pyarray(py))?;
        d.set_item("width", v.width.clone().into_pyarray(py))?;
        d.set_item("route", v.route.iter().map(|&r| r as u32).collect::<Vec<_>>().into_pyarray(py))?;
        d.set_item("s", v.s.clone().into_pyarray(py))?;
        d.set_item("is_cav", v.kind.iter().map(|k| *k == VehicleKind::Cav).collect::<Vec<_>>().into_pyarray(py))?;
        Ok(d)
    }

    /// Sends maneuvers: (vehicle, maneuver_id, update_id, [(s, t_min, t_max, preceding, following)]).
    #[pyo3(signature = (maneuvers, extra_latency=0.0))]
    fn submit_maneuvers(&mut self, maneuvers: Vec<(u32, u32, u32, Vec<WaypointTuple>)>, extra_latency: f64) {
        let ms = maneuvers
            .into_iter()
            .map(|(vehicle, maneuver_id, update_id, wps)| Maneuver {
                vehicle,
                maneuver_id,
                update_id,
                waypoints: wps
                    .into_iter()
                    .map(|(s, t_min, t_max, preceding, following)| Waypoint { s, t_min, t_max, preceding, following })
                    .collect(),
            })
            .collect();
        self.inner.submit_maneuvers(ms, extra_latency);
    }

    fn result<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        result_dict(py, &self.inner)
    }

    /// Hands vehicle `id` to another simulator (co-simulation): it moves only by `sync`.
    fn drive_externally(&mut self, id: u32) -> PyResult<()> {
        self.inner.drive_externally(id).map_err(to_py)
    }

    /// Sets vehicles' poses, speeds and accelerations as another simulator has them (one array
    /// per field, one entry per vehicle); stops at the first vehicle it refuses.
    fn sync(&mut self, state: SyncArrays<'_>) -> PyResult<()> {
        let (id, x, y, h) = (state.id.as_slice()?, state.x.as_slice()?, state.y.as_slice()?, state.heading.as_slice()?);
        let (v, a) = (state.speed.as_slice()?, state.accel.as_slice()?);
        let n = same_length("sync", &[id.len(), x.len(), y.len(), h.len(), v.len(), a.len()])?;
        for k in 0..n {
            self.inner.sync(id[k], (x[k], y[k], h[k]), v[k], a[k]).map_err(to_py)?;
        }
        Ok(())
    }

    /// Takes vehicle `id` out (it left the other simulator).
    fn remove_vehicle(&mut self, id: u32) -> PyResult<()> {
        self.inner.remove_vehicle(id).map_err(to_py)
    }

    /// Later entries wait for `insert` (co-simulation: the other simulator decides when).
    fn enter_externally(&mut self) {
        self.inner.enter_externally();
    }

    /// The waiting vehicle `id` enters now, at its start.
    fn insert(&mut self, id: u32) -> PyResult<()> {
        self.inner.insert(id).map_err(to_py)
    }
}

/// The state `World.sync` takes from another simulator.
#[derive(FromPyObject)]
pub struct SyncArrays<'py> {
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
    accel: PyReadonlyArray1<'py, f64>,
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(simulate, m)?)?;
    m.add_function(wrap_pyfunction!(check_sim_config, m)?)?;
    m.add("SIM_DEFAULTS", defaults(m.py())?)?;
    m.add("HUMAN_DRIVERS", HumanDriver::NAMES.to_vec())?;
    m.add_class::<PyWorld>()?;
    m.add("SIM_STEP", cimkit_core::sim::DT)?;
    m.add("MAX_SPAWN_SPEED", cimkit_core::sim::state::MAX_SPAWN_SPEED)?;
    m.add("SPAWN_MARGIN", cimkit_core::sim::state::SPAWN_MARGIN)?;
    m.add("HDV_SIZE", (cimkit_core::sim::HDV_LENGTH, cimkit_core::sim::HDV_WIDTH))?;
    let cav = cimkit_core::sim::CavParams::default();
    m.add("CAV_SIZE", (cav.length, cav.width))?;
    Ok(())
}
