//! Between messages and the core: SI values to the module's fixed-point units and back (each
//! out-of-range or non-finite value refused, naming the field), simulation time to the site's
//! clock, a CAV's maneuver (waypoints as route arc lengths) to a message (waypoints as
//! positions) and back, and a vehicle status or perceived object to the environment model.

use cimkit_core::edge::{EmVehicle, Maneuver, Waypoint as CoreWaypoint, MAX_WAYPOINTS};
use cimkit_core::map::MapTables;

use crate::messages::{
    Coordinate, Dimension, Heading, ManeuverContent, ManeuverId, ManeuverMessage, PerceivedObject, Position, Speed,
    StationId, StationType, TimestampMs, VehicleStatus, Waypoint, Waypoints, COORDINATE_LIMIT, DIMENSION_LIMIT,
    HEADING_LIMIT, MAX_TIMESTAMP_MS, SPEED_LIMIT,
};

/// A value that does not fit the module's field.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConvertError {
    #[error("{field} = {value} is not finite")]
    NonFinite { field: &'static str, value: f64 },
    #[error("{field} = {value} {unit} is outside [{min}, {max}] {unit}")]
    OutOfRange { field: &'static str, value: f64, min: f64, max: f64, unit: &'static str },
    #[error("maneuver {maneuver_id} for vehicle {vehicle}: {what}")]
    Maneuver { vehicle: u32, maneuver_id: u32, what: String },
}

pub(crate) fn fixed(
    field: &'static str,
    value: f64,
    scale: f64,
    min: f64,
    max: f64,
    unit: &'static str,
) -> Result<i64, ConvertError> {
    if !value.is_finite() {
        return Err(ConvertError::NonFinite { field, value });
    }
    if !(min..=max).contains(&value) {
        return Err(ConvertError::OutOfRange { field, value, min, max, unit });
    }
    Ok((value * scale).round() as i64)
}

/// [m] -> [0.01 m] in the site frame.
pub fn coordinate(field: &'static str, v: f64) -> Result<Coordinate, ConvertError> {
    let lim = f64::from(COORDINATE_LIMIT) / 100.0;
    Ok(Coordinate(fixed(field, v, 100.0, -lim, lim, "m")? as i32))
}

pub fn position(x: f64, y: f64) -> Result<Position, ConvertError> {
    Ok(Position { x: coordinate("x", x)?, y: coordinate("y", y)? })
}

/// [rad], wrapped to [-pi, pi] first -> [0.0001 rad].
pub fn heading(h: f64) -> Result<Heading, ConvertError> {
    if !h.is_finite() {
        return Err(ConvertError::NonFinite { field: "heading", value: h });
    }
    let w = cimkit_core::map::geometry::wrap_angle(h);
    Ok(Heading(((w * 1e4).round() as i64).clamp(-i64::from(HEADING_LIMIT), i64::from(HEADING_LIMIT)) as i16))
}

/// [m/s] -> [0.01 m/s].
pub fn speed(v: f64) -> Result<Speed, ConvertError> {
    Ok(Speed(fixed("speed", v, 100.0, 0.0, f64::from(SPEED_LIMIT) / 100.0, "m/s")? as u16))
}

/// [m] -> [0.01 m], at least 0.01 m.
pub fn dimension(field: &'static str, v: f64) -> Result<Dimension, ConvertError> {
    Ok(Dimension(fixed(field, v, 100.0, 0.01, f64::from(DIMENSION_LIMIT) / 100.0, "m")? as u16))
}

/// The site's clock: simulation (or planner) time [s] against the messages' [ms].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Clock {
    /// The site-clock time of t = 0 [ms].
    pub epoch_ms: u64,
}

impl Clock {
    pub fn stamp(&self, field: &'static str, t: f64) -> Result<TimestampMs, ConvertError> {
        let lo = -(self.epoch_ms as f64) / 1e3;
        let hi = (MAX_TIMESTAMP_MS - self.epoch_ms) as f64 / 1e3;
        Ok(TimestampMs((self.epoch_ms as i64 + fixed(field, t, 1e3, lo, hi, "s")?) as u64))
    }

    pub fn seconds(&self, stamp: TimestampMs) -> f64 {
        (stamp.0 as f64 - self.epoch_ms as f64) / 1e3
    }
}

/// A maneuver for a CAV on `route` as its message: each waypoint's arc length becomes the point
/// on the route's centerline, its window the site clock's.
pub fn maneuver_message(
    map: &MapTables,
    route: usize,
    m: &Maneuver,
    participants: &[u32],
    clock: Clock,
) -> Result<ManeuverMessage, ConvertError> {
    let bad = |what: String| ConvertError::Maneuver { vehicle: m.vehicle, maneuver_id: m.maneuver_id, what };
    m.validate().map_err(|e| bad(e.to_string()))?;
    if route >= map.map.routes.len() {
        return Err(bad(format!("unknown route index {route}")));
    }
    let waypoints = m
        .waypoints
        .iter()
        .map(|w| {
            // The centerline's exact point (not the runtime table's interpolation): the receiver
            // projects it back onto its route, to within the 0.01 m of the message.
            let p = map.map.route_point(route, w.s);
            let (x, y) = (p.x, p.y);
            Ok(Waypoint {
                position: position(x, y)?,
                min_arrival: clock.stamp("t_min", w.t_min)?,
                max_arrival: clock.stamp("t_max", w.t_max)?,
                preceding: w.preceding.map(StationId),
                following: w.following.map(StationId),
            })
        })
        .collect::<Result<Vec<_>, ConvertError>>()?;
    Ok(ManeuverMessage {
        target_station: StationId(m.vehicle),
        maneuver_id: ManeuverId(m.maneuver_id),
        update_id: ManeuverId(m.update_id),
        participants: participants.iter().map(|&p| StationId(p)).collect(),
        content: ManeuverContent::Waypoints(Waypoints(waypoints)),
    })
}

/// A received maneuver message for the CAV on `route` as the core's maneuver: each waypoint's
/// position projected onto the route. A termination ends the maneuver (no waypoints).
pub fn maneuver_from_message(
    map: &MapTables,
    route: usize,
    msg: &ManeuverMessage,
    clock: Clock,
) -> Result<Maneuver, ConvertError> {
    let (vehicle, maneuver_id) = (msg.target_station.0, msg.maneuver_id.0);
    let bad = |what: String| ConvertError::Maneuver { vehicle, maneuver_id, what };
    let waypoints = match &msg.content {
        ManeuverContent::Termination(_) => Vec::new(),
        ManeuverContent::Waypoints(Waypoints(wps)) if wps.len() > MAX_WAYPOINTS => {
            return Err(bad(format!("{} waypoints, at most {MAX_WAYPOINTS}", wps.len())))
        }
        ManeuverContent::Waypoints(Waypoints(wps)) => wps
            .iter()
            .map(|w| waypoint_on_route(map, route, w, clock).map_err(|e| bad(e.to_string())))
            .collect::<Result<Vec<_>, ConvertError>>()?,
    };
    let m = Maneuver { vehicle, maneuver_id, update_id: msg.update_id.0, waypoints };
    m.validate().map_err(|e| bad(e.to_string()))?;
    Ok(m)
}

/// A received waypoint as the core's on the CAV's `route`: its position projected onto the route,
/// its window in seconds on `clock`. The one reading of a waypoint, for every client.
pub fn waypoint_on_route(
    map: &MapTables,
    route: usize,
    w: &Waypoint,
    clock: Clock,
) -> Result<CoreWaypoint, cimkit_core::error::QueryError> {
    let (x, y) = (f64::from(w.position.x.0) / 100.0, f64::from(w.position.y.0) / 100.0);
    let p = map.map.project_on_route(route, x, y, None)?;
    Ok(CoreWaypoint {
        s: p.s,
        t_min: clock.seconds(w.min_arrival),
        t_max: clock.seconds(w.max_arrival),
        preceding: w.preceding.map(|s| s.0),
        following: w.following.map(|s| s.0),
    })
}

/// The environment model's entry for a connected vehicle (a CAV with its route when the
/// status says it is automated and its route is known).
pub fn em_from_status(s: &VehicleStatus, route: Option<usize>) -> EmVehicle {
    EmVehicle {
        id: s.station_id.0,
        x: f64::from(s.position.x.0) / 100.0,
        y: f64::from(s.position.y.0) / 100.0,
        heading: f64::from(s.heading.0) / 1e4,
        speed: f64::from(s.speed.0) / 100.0,
        length: f64::from(s.length.0) / 100.0,
        cav: s.station_type == StationType::ConnectedAutomatedVehicle && route.is_some(),
        route,
    }
}

/// The environment model's entry for a station heard of by its CAM: the state the CAM gives, a
/// connected human-driven vehicle (a CAM says nothing of automation or route; a station's
/// status, where it has one, does).
pub fn em_from_cam(c: &crate::etsi::cam::CamStatus) -> EmVehicle {
    let s = &c.state;
    EmVehicle {
        id: s.id,
        x: s.x,
        y: s.y,
        heading: s.heading,
        speed: s.speed,
        length: s.length,
        cav: false,
        route: None,
    }
}

/// The environment model's entry for a perceived object (a human-driven vehicle: no route).
pub fn em_from_object(o: &PerceivedObject) -> EmVehicle {
    let (vx, vy) = (f64::from(o.velocity_x.0) / 100.0, f64::from(o.velocity_y.0) / 100.0);
    EmVehicle {
        id: o.object_id.0,
        x: f64::from(o.position.x.0) / 100.0,
        y: f64::from(o.position.y.0) / 100.0,
        heading: f64::from(o.heading.0) / 1e4,
        speed: vx.hypot(vy),
        length: f64::from(o.length.0) / 100.0,
        cav: false,
        route: None,
    }
}
