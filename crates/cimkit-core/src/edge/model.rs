//! The environment model as the edge server holds it (the paper's eq. 2 and section III-B), and
//! its association with the map: every planner's first step.

use crate::error::Error;
use crate::map::MapTables;
use crate::scene::{Scene, SceneVehicle, MAX_VEHICLES};

/// An HDV is on a route's lane when it is this close to its centerline [m] and heading [rad].
pub const ASSOCIATION_DISTANCE: f64 = 1.5;
pub const ASSOCIATION_HEADING: f64 = 0.6;

/// One vehicle of the environment model (the paper's eq. 2): pose, speed, CAV flag, and the
/// route for CAVs (they share it; HDV routes are unknown).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EmVehicle {
    pub id: u32,
    pub x: f64,
    pub y: f64,
    pub heading: f64,
    pub speed: f64,
    pub length: f64,
    pub cav: bool,
    pub route: Option<usize>,
}

/// Places the environment model's vehicles on the map: CAVs on their route, HDVs on every
/// route whose lane they are on (all routes of their approach until they turn). Vehicles on
/// no lane, or past where their route leaves the junction area, take no part.
pub fn associate(map: &MapTables, em: &[EmVehicle], t: f64) -> Result<Scene, Error> {
    let n_routes = map.map.routes.len();
    let mut vehicles = Vec::new();
    for v in em {
        let bad = |what: &str| Error::Plan(format!("environment model: vehicle {}: {what}", v.id));
        if ![v.x, v.y, v.heading, v.speed, v.length].iter().all(|x| x.is_finite()) {
            return Err(bad("non-finite pose, speed or length"));
        }
        if v.speed < 0.0 || v.length <= 0.0 {
            return Err(bad("negative speed or non-positive length"));
        }
        if vehicles.iter().any(|o: &SceneVehicle| o.id == v.id) {
            return Err(bad("appears twice"));
        }
        let on = |r: usize| {
            map.map
                .project_on_route(r, v.x, v.y, Some(v.heading))
                .ok()
                .filter(|p| p.distance < ASSOCIATION_DISTANCE && p.heading_error.abs() < ASSOCIATION_HEADING)
                .map(|p| p.s)
        };
        let (route, routes, s) = match (v.cav, v.route) {
            (true, Some(r)) if r < n_routes => match on(r) {
                Some(s) => (r, 1u64 << r, s),
                None => return Err(bad(&format!("not on its route {}", map.map.routes[r].id))),
            },
            (true, Some(r)) => return Err(bad(&format!("unknown route index {r}"))),
            (true, None) => return Err(bad("a CAV without a route")),
            (false, _) => {
                let found: Vec<(usize, f64)> = (0..n_routes).filter_map(|r| on(r).map(|s| (r, s))).collect();
                let Some(&(_, s)) = found.first() else { continue };
                let conflicts = |r: usize| map.conflict[r].iter().flatten().count();
                let route = found.iter().map(|f| f.0).max_by_key(|&r| conflicts(r)).unwrap();
                (route, found.iter().fold(0u64, |m, f| m | (1u64 << f.0)), s)
            }
        };
        if s > map.leave_s[route] {
            continue;
        }
        vehicles.push(SceneVehicle { id: v.id, cav: v.cav, route, routes, s, v: v.speed, length: v.length });
    }
    // The bit sets of the prediction hold 64 vehicles: the ones nearest the junction.
    if vehicles.len() > MAX_VEHICLES {
        vehicles.sort_by(|a, b| a.s.abs().total_cmp(&b.s.abs()));
        vehicles.truncate(MAX_VEHICLES);
    }
    Ok(Scene { t, vehicles })
}
