//! Binding of the edge service's site (`cimkit_edge::site::Site`) and the client helpers
//! (`cimkit_edge::client`): bytes in, bytes out; the transport is the caller's (zenoh in Python).

use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};

use cimkit_edge::client::{self, RoadUser};
use cimkit_edge::convert::{self, Clock};
use cimkit_edge::etsi::{self, geo::SiteFrame};
use cimkit_edge::messages::{Answer, ManeuverContent, StationId, TimestampMs, Waypoint, Waypoints};
use cimkit_edge::site::{Site, SitePlanner};

use crate::errors::{to_py, PlanError};
use crate::map::PyMap;
use crate::opt::WaypointTuple;

fn client_err(e: client::ClientError) -> PyErr {
    PlanError::new_err(e.to_string())
}

/// One junction's planning service: `receive` the messages that arrive, `plan` every period.
#[pyclass(name = "EdgeSite", module = "cimkit._core")]
pub struct PyEdgeSite {
    inner: Site,
}

#[pymethods]
impl PyEdgeSite {
    #[new]
    #[pyo3(signature = (site, map, planner, epoch_ms=0, stale_after=1.0, retention=None, future_tolerance=None, reference=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        site: u16,
        map: &PyMap,
        planner: &str,
        epoch_ms: u64,
        stale_after: f64,
        retention: Option<f64>,
        future_tolerance: Option<f64>,
        reference: Option<(f64, f64, f64)>,
    ) -> PyResult<Self> {
        let tables = map.tables();
        let planner = match planner {
            "opt" => SitePlanner::opt(tables.clone()),
            "rl" => SitePlanner::rl(tables.clone()),
            other => return Err(PlanError::new_err(format!("unknown planner '{other}' for a site (opt, rl)"))),
        };
        let mut inner = Site::new(site, tables, planner, Clock { epoch_ms });
        inner.stale_after = stale_after;
        inner.retention = retention.unwrap_or(inner.retention);
        inner.future_tolerance = future_tolerance.unwrap_or(inner.future_tolerance);
        // Without a frame on the earth the site still reads cimkit's own messages; the
        // standard's are dropped as `no_site_frame`.
        inner.frame = match reference {
            Some(_) => Some(frame(map, reference)?),
            None => frame(map, None).ok(),
        };
        Ok(Self { inner })
    }

    /// Takes one ETSI message (CAM or CPM, UPER) at site time `now_ms` [Unix ms].
    fn receive_etsi(&mut self, message: &[u8], now_ms: u64) {
        self.inner.receive_etsi(message, TimestampMs(now_ms));
    }

    /// Takes one message off the wire at site time `now_ms` (what cannot be used is counted in
    /// `stats`; a word stamped beyond `now_ms` plus the future tolerance as `future`).
    /// With `station` (the station whose own key it came on), a status or CAM that speaks for
    /// another station is dropped as `wrong_station`.
    #[pyo3(signature = (message, now_ms, station=None))]
    fn receive(&mut self, message: &[u8], now_ms: u64, station: Option<u32>) {
        match station {
            Some(s) => self.inner.receive_from(message, TimestampMs(now_ms), s),
            None => self.inner.receive(message, TimestampMs(now_ms)),
        }
    }

    /// How many road users the site holds (heard of within its retention).
    #[getter]
    fn known(&self) -> usize {
        self.inner.known()
    }

    /// One planning cycle at site time `now_ms`: (station, maneuver message) to send; on what was
    /// heard of within `fresh` seconds (default: the site's `stale_after`; 0: a lock-step
    /// cycle's own messages only).
    #[pyo3(signature = (now_ms, fresh=None))]
    fn plan<'py>(&mut self, py: Python<'py>, now_ms: u64, fresh: Option<f64>) -> Vec<(u32, Bound<'py, PyBytes>)> {
        let site = &mut self.inner;
        let fresh = fresh.unwrap_or(site.stale_after);
        let out = py.allow_threads(|| site.plan_within(TimestampMs(now_ms), fresh));
        out.into_iter().map(|(s, b)| (s, PyBytes::new(py, &b))).collect()
    }

    /// The latest site time [ms] any road user was heard of at.
    #[getter]
    fn latest_ms(&self) -> u64 {
        self.inner.latest().0
    }

    /// Counts: messages in and out, cycles, planning time p50 / p99 / max [s], dropped by reason.
    #[getter]
    fn stats<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let s = &self.inner.stats;
        let d = PyDict::new(py);
        d.set_item("messages_in", s.messages_in)?;
        d.set_item("messages_out", s.messages_out)?;
        d.set_item("cycles", s.cycles)?;
        d.set_item("forgotten", s.forgotten)?;
        d.set_item("known", self.inner.known())?;
        d.set_item("planning_p50", s.planning_quantile(0.5))?;
        d.set_item("planning_p99", s.planning_quantile(0.99))?;
        d.set_item("planning_max", s.planning_quantile(1.0))?;
        let dropped = PyDict::new(py);
        for (k, v) in &s.dropped {
            dropped.set_item(*k, *v)?;
        }
        d.set_item("dropped", dropped)?;
        Ok(d)
    }
}

/// (id, x, y, heading, speed, length, width) [m, rad, m/s].
type UserTuple = (u32, f64, f64, f64, f64, f64, f64);

fn road_user(u: UserTuple) -> RoadUser {
    RoadUser { id: u.0, x: u.1, y: u.2, heading: u.3, speed: u.4, length: u.5, width: u.6 }
}

/// A vehicle's status message, with its desired route as (x, y) waypoints [m] and its answer
/// (maneuver id, update id, "accept" | "reject" | "pending") to a maneuver.
#[pyfunction]
#[pyo3(signature = (site, now_ms, vehicle, automated, route, response=None))]
fn edge_status<'py>(
    py: Python<'py>,
    site: u16,
    now_ms: u64,
    vehicle: UserTuple,
    automated: bool,
    route: Vec<(f64, f64)>,
    response: Option<(u32, u32, String)>,
) -> PyResult<Bound<'py, PyBytes>> {
    let response = match response {
        None => None,
        Some((m, u, a)) => Some((
            m,
            u,
            match a.as_str() {
                "accept" => Answer::Accept,
                "reject" => Answer::Reject,
                "pending" => Answer::Pending,
                other => return Err(PlanError::new_err(format!("answer '{other}' is not accept, reject or pending"))),
            },
        )),
    };
    let b =
        client::status_message(site, now_ms, &road_user(vehicle), automated, &route, response).map_err(client_err)?;
    Ok(PyBytes::new(py, &b))
}

/// The perception's message of the road users it sees.
#[pyfunction]
fn edge_objects<'py>(
    py: Python<'py>,
    site: u16,
    now_ms: u64,
    sender: u32,
    users: Vec<UserTuple>,
) -> PyResult<Bound<'py, PyBytes>> {
    let users: Vec<RoadUser> = users.into_iter().map(road_user).collect();
    let b = client::objects_message(site, now_ms, sender, &users).map_err(client_err)?;
    Ok(PyBytes::new(py, &b))
}

/// The site frame of `map` (its georeference) or of a reference (latitude, longitude,
/// orientation [deg]).
fn frame(map: &PyMap, reference: Option<(f64, f64, f64)>) -> PyResult<SiteFrame> {
    SiteFrame::of_site(map.tables().map.spec.georeference.as_ref(), reference).map_err(PlanError::new_err)
}

fn etsi_err(e: etsi::EtsiError) -> PyErr {
    PlanError::new_err(e.to_string())
}

/// A vehicle's CAM at `now_ms` [Unix ms] (positions in `map`'s frame).
#[pyfunction]
#[pyo3(signature = (map, now_ms, vehicle, station_type=5, reference=None))] // 5: etsi::cam::PASSENGER_CAR
fn etsi_cam<'py>(
    py: Python<'py>,
    map: &PyMap,
    now_ms: u64,
    vehicle: UserTuple,
    station_type: u8,
    reference: Option<(f64, f64, f64)>,
) -> PyResult<Bound<'py, PyBytes>> {
    let b =
        etsi::cam::cam_message(&frame(map, reference)?, &road_user(vehicle), station_type, now_ms).map_err(etsi_err)?;
    Ok(PyBytes::new(py, &b))
}

/// A roadside unit's CPM at `now_ms` [Unix ms]: its reference position at site point `at`, the
/// road users as perceived cars with a 95 % position confidence [m] (None: unavailable).
#[pyfunction]
#[pyo3(signature = (map, now_ms, sender, at, users, confidence=None, reference=None))]
#[allow(clippy::too_many_arguments)]
fn etsi_cpm<'py>(
    py: Python<'py>,
    map: &PyMap,
    now_ms: u64,
    sender: u32,
    at: (f64, f64),
    users: Vec<UserTuple>,
    confidence: Option<f64>,
    reference: Option<(f64, f64, f64)>,
) -> PyResult<Bound<'py, PyBytes>> {
    let users: Vec<RoadUser> = users.into_iter().map(road_user).collect();
    let b =
        etsi::cpm::cpm_message(&frame(map, reference)?, sender, at, &users, confidence, now_ms).map_err(etsi_err)?;
    Ok(PyBytes::new(py, &b))
}

/// The map as a MAPEM of intersection `intersection`.
#[pyfunction]
#[pyo3(signature = (map, intersection=1, reference=None))]
fn map_to_mapem<'py>(
    py: Python<'py>,
    map: &PyMap,
    intersection: u16,
    reference: Option<(f64, f64, f64)>,
) -> PyResult<Bound<'py, PyBytes>> {
    let b =
        etsi::mapem::map_to_mapem(&map.tables().map.spec, &frame(map, reference)?, intersection).map_err(etsi_err)?;
    Ok(PyBytes::new(py, &b))
}

/// A MAPEM as a map file's JSON: in a tangent frame at `reference`, else in the WGS84 UTM zone
/// of its reference point (the map's georeference).
#[pyfunction]
#[pyo3(signature = (message, reference=None))]
fn map_from_mapem(message: &[u8], reference: Option<(f64, f64, f64)>) -> PyResult<String> {
    let frame = match reference {
        Some((lat, lon, orientation)) => {
            SiteFrame::tangent(lat, lon, orientation).map_err(|e| PlanError::new_err(e.to_string()))?
        }
        None => etsi::mapem::default_frame(message).map_err(etsi_err)?,
    };
    let spec = etsi::mapem::map_from_mapem(message, &frame).map_err(etsi_err)?;
    Ok(spec.to_json())
}

/// (x, y, min_arrival_ms, max_arrival_ms, preceding, following).
type WaypointOut = (f64, f64, u64, u64, Option<u32>, Option<u32>);

/// A maneuver message: (target, maneuver_id, update_id, participants, waypoints, termination).
#[pyfunction]
#[allow(clippy::type_complexity)]
fn edge_read_maneuver(message: &[u8]) -> PyResult<(u32, u32, u32, Vec<u32>, Vec<WaypointOut>, Option<String>)> {
    let m = client::read_maneuver(message).map_err(client_err)?;
    let (waypoints, termination) = match &m.content {
        ManeuverContent::Waypoints(Waypoints(w)) => (
            w.iter()
                .map(|w| {
                    (
                        f64::from(w.position.x.0) / 100.0,
                        f64::from(w.position.y.0) / 100.0,
                        w.min_arrival.0,
                        w.max_arrival.0,
                        w.preceding.map(|s| s.0),
                        w.following.map(|s| s.0),
                    )
                })
                .collect(),
            None,
        ),
        ManeuverContent::Termination(t) => (Vec::new(), Some(format!("{t:?}"))),
    };
    Ok((
        m.target_station.0,
        m.maneuver_id.0,
        m.update_id.0,
        m.participants.iter().map(|s| s.0).collect(),
        waypoints,
        termination,
    ))
}

/// A received maneuver's waypoints (`edge_read_maneuver`'s) as the simulator's on the CAV's
/// route: (s, t_min, t_max, preceding, following), arc lengths projected, times in seconds since
/// `epoch_ms`: the site's own reading (`convert::waypoint_on_route`), so that a lock-step client
/// lands each waypoint where the in-process planner's land.
#[pyfunction]
fn edge_waypoints_on_route(
    map: &PyMap,
    route: &str,
    waypoints: Vec<WaypointOut>,
    epoch_ms: u64,
) -> PyResult<Vec<WaypointTuple>> {
    let r = map.inner.route_index(route).map_err(to_py)?;
    let (tables, clock) = (map.tables(), Clock { epoch_ms });
    waypoints
        .into_iter()
        .map(|(x, y, min_arrival, max_arrival, preceding, following)| {
            let w = Waypoint {
                position: convert::position(x, y).map_err(|e| PlanError::new_err(e.to_string()))?,
                min_arrival: TimestampMs(min_arrival),
                max_arrival: TimestampMs(max_arrival),
                preceding: preceding.map(StationId),
                following: following.map(StationId),
            };
            let c = convert::waypoint_on_route(&tables, r, &w, clock).map_err(to_py)?;
            Ok((c.s, c.t_min, c.t_max, c.preceding, c.following))
        })
        .collect()
}

/// Messages as one payload, each behind its length.
#[pyfunction]
fn edge_frame<'py>(py: Python<'py>, messages: Vec<Vec<u8>>) -> Bound<'py, PyBytes> {
    PyBytes::new(py, &client::frame(&messages))
}

/// The messages of a framed payload.
#[pyfunction]
fn edge_unframe<'py>(py: Python<'py>, payload: &[u8]) -> PyResult<Vec<Bound<'py, PyBytes>>> {
    Ok(client::unframe(payload).map_err(client_err)?.into_iter().map(|m| PyBytes::new(py, m)).collect())
}

/// The service's key expression for `parts` of `site` (`cimkit_edge::client::key`).
#[pyfunction]
#[pyo3(signature = (site, *parts))]
fn edge_key(site: u16, parts: Vec<String>) -> String {
    client::key(site, &parts.iter().map(String::as_str).collect::<Vec<_>>())
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyEdgeSite>()?;
    m.add_function(wrap_pyfunction!(edge_status, m)?)?;
    m.add_function(wrap_pyfunction!(etsi_cam, m)?)?;
    m.add_function(wrap_pyfunction!(etsi_cpm, m)?)?;
    m.add_function(wrap_pyfunction!(map_to_mapem, m)?)?;
    m.add_function(wrap_pyfunction!(map_from_mapem, m)?)?;
    m.add_function(wrap_pyfunction!(edge_objects, m)?)?;
    m.add_function(wrap_pyfunction!(edge_read_maneuver, m)?)?;
    m.add_function(wrap_pyfunction!(edge_waypoints_on_route, m)?)?;
    m.add_function(wrap_pyfunction!(edge_frame, m)?)?;
    m.add_function(wrap_pyfunction!(edge_unframe, m)?)?;
    m.add("EDGE_PROTOCOL_VERSION", cimkit_edge::PROTOCOL_VERSION)?;
    m.add_function(wrap_pyfunction!(edge_key, m)?)?;
    m.add("EDGE_SILENCE_TIMEOUT_MS", client::SILENCE_TIMEOUT_MS)?;
    Ok(())
}
