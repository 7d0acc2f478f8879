//! Cooperative maneuvers as the planner sends them to a CAV (the paper's eq. 1, and the
//! fields of the research group's maneuver coordination message, uulm-mrm/v2x_etsi_asn1): at most two waypoints per CAV.

use crate::error::Error;

/// mu = (p, t_min, t_max, preceding, following): cross route arc length `s` (the point p)
/// within [t_min, t_max] (simulation time [s]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Waypoint {
    /// Arc length of p on the CAV's route [m].
    pub s: f64,
    pub t_min: f64,
    pub t_max: f64,
    /// The vehicle to pass p after, and the one to pass it before (vehicle ids).
    pub preceding: Option<u32>,
    pub following: Option<u32>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Maneuver {
    /// Receiving CAV (vehicle id).
    pub vehicle: u32,
    pub maneuver_id: u32,
    /// Grows with every revision of the same maneuver.
    pub update_id: u32,
    pub waypoints: Vec<Waypoint>,
}

pub const MAX_WAYPOINTS: usize = 2;

impl Maneuver {
    /// A maneuver without waypoints withdraws the CAV's maneuver of the same id.
    pub fn is_withdrawal(&self) -> bool {
        self.waypoints.is_empty()
    }

    pub fn validate(&self) -> Result<(), Error> {
        if self.waypoints.len() > MAX_WAYPOINTS {
            return Err(Error::Plan(format!(
                "maneuver {} for vehicle {}: at most 2 waypoints, has {}",
                self.maneuver_id,
                self.vehicle,
                self.waypoints.len()
            )));
        }
        for w in &self.waypoints {
            if !(w.s.is_finite() && w.t_min.is_finite() && w.t_max.is_finite() && w.t_min <= w.t_max) {
                return Err(Error::Plan(format!(
                    "maneuver {} for vehicle {}: waypoint needs finite s and t_min <= t_max",
                    self.maneuver_id, self.vehicle
                )));
            }
        }
        Ok(())
    }

    /// Vehicles this CAV must let go first, and those it goes before.
    pub fn preceding(&self) -> impl Iterator<Item = u32> + '_ {
        self.waypoints.iter().filter_map(|w| w.preceding)
    }
    pub fn following(&self) -> impl Iterator<Item = u32> + '_ {
        self.waypoints.iter().filter_map(|w| w.following)
    }
}
