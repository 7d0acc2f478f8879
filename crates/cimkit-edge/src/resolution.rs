//! What the messages carry, for a planner in the simulator's process. On the edge server the
//! paper's planner knows the scene only from the vehicles' and the perception's messages, and
//! its maneuvers reach the CAVs only as messages; a planner beside the simulator gets and gives
//! exactly what those messages carry (0.01 m, 0.01 m/s, 0.0001 rad, 1 ms), through the same
//! conversions the clients and the site use, so that planning in process and through
//! `cimkit serve` in lock-step are one computation.

use cimkit_core::edge::{EmVehicle, Maneuver};
use cimkit_core::map::MapTables;

use crate::client::{object, status, RoadUser};
use crate::convert::{em_from_object, em_from_status, maneuver_from_message, maneuver_message, Clock, ConvertError};

/// Any epoch gives the same times (both ends count whole milliseconds from it).
const CLOCK: Clock = Clock { epoch_ms: 1 << 40 };

/// Not carried by the environment model, needed by the messages (and read by no planner) [m].
const WIDTH: f64 = 1.8;

/// What the messages cannot carry of an environment model or a maneuver.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ResolutionError {
    #[error("environment model: time: {0}")]
    Time(ConvertError),
    #[error("environment model: vehicle {vehicle}: {error}")]
    Vehicle { vehicle: u32, error: ConvertError },
    #[error(transparent)]
    Maneuver(ConvertError),
}

/// A cycle's time as the site's clock holds it (whole milliseconds) [s].
pub fn cycle_time(t: f64) -> Result<f64, ResolutionError> {
    let stamp = CLOCK.stamp("t", t).map_err(ResolutionError::Time)?;
    Ok(CLOCK.seconds(stamp))
}

/// The environment model as a site receives it: each CAV (with a route) through its status, on
/// the route it is on; every other vehicle through the perception's report. Sorted by id, as a
/// site builds it. A value no message can carry (a NaN, a speed of 1e9 m/s) is refused, naming
/// the vehicle and the field.
pub fn received(em: &[EmVehicle]) -> Result<Vec<EmVehicle>, ResolutionError> {
    let mut out = em
        .iter()
        .map(|v| {
            let user = RoadUser {
                id: v.id,
                x: v.x,
                y: v.y,
                heading: v.heading,
                speed: v.speed,
                length: v.length,
                width: WIDTH,
            };
            let as_sent = match (v.cav, v.route) {
                (true, Some(r)) => status(&user, true, &[], None).map(|s| em_from_status(&s, Some(r))),
                _ => object(&user, 0).map(|o| em_from_object(&o)),
            };
            as_sent.map_err(|error| ResolutionError::Vehicle { vehicle: v.id, error })
        })
        .collect::<Result<Vec<_>, ResolutionError>>()?;
    out.sort_by_key(|v| v.id);
    Ok(out)
}

/// A maneuver for the CAV on `route` as the CAV reads it from its message: each waypoint's
/// arc length through the point on the route's centerline (0.01 m) and back, its window in
/// whole milliseconds.
pub fn delivered(map: &MapTables, route: usize, m: &Maneuver) -> Result<Maneuver, ResolutionError> {
    let message = maneuver_message(map, route, m, &[], CLOCK).map_err(ResolutionError::Maneuver)?;
    maneuver_from_message(map, route, &message, CLOCK).map_err(ResolutionError::Maneuver)
}

#[cfg(test)]
mod tests {
    use super::*;
    use cimkit_core::edge::Waypoint;
    use cimkit_core::map::builtin::builtin_map;

    #[test]
    fn values_come_back_at_the_messages_resolution() {
        let map = MapTables::new(builtin_map("ulm-lehr").unwrap());
        assert_eq!(cycle_time(0.6000000000000001).unwrap(), 0.6);
        let cav = EmVehicle {
            id: 4,
            x: 1.234567,
            y: -2.0,
            heading: 0.1,
            speed: 8.0049,
            length: 4.6,
            cav: true,
            route: Some(0),
        };
        let hdv = EmVehicle { id: 2, cav: false, route: None, ..cav };
        let em = received(&[cav, hdv]).unwrap();
        assert_eq!(em.iter().map(|v| v.id).collect::<Vec<_>>(), [2, 4]);
        assert_eq!((em[1].x, em[1].speed, em[1].route), (1.23, 8.0, Some(0)));
        assert!(em[1].cav && !em[0].cav && em[0].route.is_none());
        let broken = received(&[EmVehicle { speed: f64::NAN, ..cav }]).unwrap_err().to_string();
        assert_eq!(broken, "environment model: vehicle 4: speed = NaN is not finite");
        let w = Waypoint { s: -12.345678, t_min: 1.0004, t_max: 2.5, preceding: Some(2), following: None };
        let m = Maneuver { vehicle: 4, maneuver_id: 1, update_id: 0, waypoints: vec![w] };
        let got = delivered(&map, 0, &m).unwrap().waypoints[0];
        assert!((got.s - w.s).abs() < 0.01 && got.s != w.s);
        assert_eq!((got.t_min, got.t_max, got.preceding), (1.0, 2.5, Some(2)));
    }
}
