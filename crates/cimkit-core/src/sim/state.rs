//! The simulator's state and what it hands out: vehicles as one array per field, the spawns
//! that start a run, the record of every step, events and the outcome. The world steps it; the
//! interaction rules read it.

use super::params::VehicleKind;
use crate::error::Error;
use crate::map::MapTables;

#[derive(Debug, Clone, PartialEq)]
pub struct VehicleSpawn {
    pub id: u32,
    pub route: usize,
    /// Initial arc length [m] (0 at the intersection entry) and speed [m/s].
    pub s: f64,
    pub speed: f64,
    pub kind: VehicleKind,
    /// When it enters [s]; it waits if its start is occupied.
    pub t_spawn: f64,
}

/// The fastest plausible start [m/s]: well above any urban speed limit; faster starts are input
/// errors (a scenario in km/h, a stray exponent).
pub const MAX_SPAWN_SPEED: f64 = 40.0;
/// A vehicle starts at least this far after its route's first point [m] (room for its box).
pub const SPAWN_MARGIN: f64 = 3.0;

/// Refuses spawns a world cannot start with, naming the vehicle and the problem: repeated ids,
/// unknown routes, non-finite values, speeds outside [0, MAX_SPAWN_SPEED], starts off the route.
pub fn check_spawns(map: &MapTables, spawns: &[VehicleSpawn]) -> Result<(), Error> {
    let mut ids: Vec<u32> = spawns.iter().map(|v| v.id).collect();
    ids.sort_unstable();
    if let Some(w) = ids.windows(2).find(|w| w[0] == w[1]) {
        return Err(Error::Scenario(format!("vehicle id {} appears twice: ids must be unique", w[0])));
    }
    for v in spawns {
        let bad = |what: String| Error::Scenario(format!("vehicle {}: {what}", v.id));
        let Some(route) = map.map.routes.get(v.route) else {
            return Err(bad(format!("unknown route index {} (map has {})", v.route, map.map.routes.len())));
        };
        if !(v.s.is_finite() && v.speed.is_finite() && v.t_spawn.is_finite()) {
            return Err(bad(format!("non-finite start (s {}, speed {}, t_spawn {})", v.s, v.speed, v.t_spawn)));
        }
        if !(0.0..=MAX_SPAWN_SPEED).contains(&v.speed) {
            return Err(bad(format!(
                "speed {} m/s is outside the plausible range [0, {MAX_SPAWN_SPEED}] m/s",
                v.speed
            )));
        }
        if v.t_spawn < 0.0 {
            return Err(bad(format!("t_spawn must be >= 0 s, got {}", v.t_spawn)));
        }
        let (first, last) = (route.s_min + SPAWN_MARGIN, map.leave_s[v.route]);
        if v.s < first {
            return Err(bad(format!(
                "start s = {} m lies before the start of route {} (s must be in [{first:.1}, {last:.1}] m)",
                v.s, route.id
            )));
        }
        if v.s > last {
            return Err(bad(format!(
                "start s = {} m lies past where route {} leaves the world (s must be in [{first:.1}, {last:.1}] m)",
                v.s, route.id
            )));
        }
    }
    Ok(())
}

#[derive(Debug, Clone, PartialEq)]
pub enum EventKind {
    Spawned,
    Left,
    Collision { other: u32 },
    ManeuverReceived { maneuver_id: u32, update_id: u32 },
    ManeuverRejected { maneuver_id: u32, reason: String },
    ManeuverInfeasible { maneuver_id: u32 },
    Timeout,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Event {
    pub t: f64,
    pub vehicle: u32,
    pub kind: EventKind,
}

/// Vehicle state, one array per field.
#[derive(Debug, Clone, Default)]
pub struct Vehicles {
    pub id: Vec<u32>,
    pub kind: Vec<VehicleKind>,
    pub route: Vec<usize>,
    /// Route arc length [m], speed [m/s], acceleration [m/s^2].
    pub s: Vec<f64>,
    pub v: Vec<f64>,
    pub a: Vec<f64>,
    /// Pose of the box centre [m, m, rad].
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub heading: Vec<f64>,
    pub length: Vec<f64>,
    pub width: Vec<f64>,
    pub collided: Vec<bool>,
}

impl Vehicles {
    pub fn len(&self) -> usize {
        self.id.len()
    }
    pub fn is_empty(&self) -> bool {
        self.id.is_empty()
    }
    pub(super) fn remove(&mut self, i: usize) {
        macro_rules! rm { ($($f:ident),*) => { $( self.$f.remove(i); )* } }
        rm!(id, kind, route, s, v, a, x, y, heading, length, width, collided);
    }
}

/// Every recorded step of every vehicle, one array per field.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Record {
    pub t: Vec<f64>,
    pub id: Vec<u32>,
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub heading: Vec<f64>,
    pub speed: Vec<f64>,
    pub accel: Vec<f64>,
    pub route: Vec<u32>,
    pub s: Vec<f64>,
    pub kind: Vec<VehicleKind>,
    /// The vehicle's box [m] (what the metrics measure gaps and overlaps with).
    pub length: Vec<f64>,
    pub width: Vec<f64>,
}

/// Why a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    Running,
    /// Every vehicle entered and left.
    Completed,
    TimedOut,
}
