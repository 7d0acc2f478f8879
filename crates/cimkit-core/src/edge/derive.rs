//! From the chosen prediction to maneuvers (the paper's section III-E): for each assignment
//! <a, b>, b gets a waypoint at the entry of their conflict zone (at a merge: the join), not
//! before a is predicted to leave it, with a as preceding vehicle; a gets one at the zone's exit, to pass by then plus a
//! slack, with b as following vehicle. At most two waypoints per CAV.

use super::maneuver::{Waypoint, MAX_WAYPOINTS};
use crate::map::MapTables;
use crate::rules::ZONE_PAD;
use crate::scene::{Assignments, PairOrder, Scene};

/// How much later than predicted the prioritized CAV may leave the zone [s].
pub const EXIT_SLACK: f64 = 5.0;
/// The yielding CAV's window stays open this long after its earliest time [s].
pub const ENTRY_WINDOW: f64 = 30.0;

/// The constraints of one CAV: its waypoints and the vehicles they name.
#[derive(Debug, Clone, PartialEq)]
pub struct Constraints {
    pub vehicle: u32,
    pub preceding: Vec<u32>,
    pub following: Vec<u32>,
    pub waypoints: Vec<Waypoint>,
}

/// Constraints per constrained CAV (by vehicle id order), for assignments `p` whose prioritized
/// vehicle is predicted to leave its zone at `order[k].0` after scene time `scene.t` [s] (the
/// prediction's, or a rollout's); the other may enter `margin` seconds after that at the earliest
/// (the planner's safety margin). The rules guarantee at most two of each kind per CAV.
pub fn derive(
    map: &MapTables,
    scene: &Scene,
    p: &Assignments,
    order: &[(f64, f64)],
    horizon: f64,
    margin: f64,
) -> Vec<Constraints> {
    let t0 = scene.t;
    // (entry s, earliest time, preceding id) and (exit s, latest time, following id) per vehicle.
    let mut entries: Vec<Vec<(f64, f64, u32)>> = vec![Vec::new(); scene.vehicles.len()];
    let mut exits: Vec<Vec<(f64, f64, u32)>> = vec![Vec::new(); scene.vehicles.len()];
    for (&(a, b), &(leave_a, _)) in p.iter().zip(order) {
        let Some(o) = PairOrder::of(map, scene, a, b) else { continue };
        let leave = t0 + leave_a.min(horizon);
        // b's waypoint is its mark (at a merge the join), padded on the side away from a.
        let at_b = o.b_mark() + if o.merging { ZONE_PAD } else { -ZONE_PAD };
        entries[b].push((at_b, leave + margin, scene.vehicles[a].id));
        exits[a].push((o.a_through() + ZONE_PAD, leave + EXIT_SLACK, scene.vehicles[b].id));
    }
    let mut out = Vec::new();
    for (i, veh) in scene.vehicles.iter().enumerate() {
        let (en, ex) = (&entries[i], &exits[i]);
        if en.is_empty() && ex.is_empty() {
            continue;
        }
        // One waypoint per zone: entries not before their release, exits by their deadline.
        let mut waypoints: Vec<Waypoint> = en
            .iter()
            .map(|&(s, release, pre)| Waypoint {
                s,
                t_min: release,
                t_max: release + ENTRY_WINDOW,
                preceding: Some(pre),
                following: None,
            })
            .chain(ex.iter().map(|&(s, due, fol)| Waypoint {
                s,
                t_min: t0.min(due),
                t_max: due,
                preceding: None,
                following: Some(fol),
            }))
            .collect();
        waypoints.sort_by(|x, y| x.s.total_cmp(&y.s));
        // More than two (the rules allow two of each kind): merge the closest pair that has room
        // for both their vehicles, at the entry (not before its release) and the tighter window.
        while waypoints.len() > MAX_WAYPOINTS {
            let fits = |a: &Waypoint, b: &Waypoint| {
                !(a.preceding.is_some() && b.preceding.is_some() || a.following.is_some() && b.following.is_some())
            };
            let (a, b) = (0..waypoints.len())
                .flat_map(|a| (a + 1..waypoints.len()).map(move |b| (a, b)))
                .filter(|&(a, b)| fits(&waypoints[a], &waypoints[b]))
                .min_by(|&(a, b), &(c, d)| {
                    (waypoints[b].s - waypoints[a].s).total_cmp(&(waypoints[d].s - waypoints[c].s))
                })
                .expect("two of each kind fit on two waypoints");
            let (x, y) = (waypoints[a], waypoints.remove(b));
            let t_min = x.t_min.max(y.t_min);
            waypoints[a] = Waypoint {
                s: if x.preceding.is_some() { x.s } else { y.s },
                t_min,
                t_max: x.t_max.min(y.t_max).max(t_min),
                preceding: x.preceding.or(y.preceding),
                following: x.following.or(y.following),
            };
        }
        let mut preceding: Vec<u32> = en.iter().map(|e| e.2).collect();
        let mut following: Vec<u32> = ex.iter().map(|e| e.2).collect();
        preceding.sort_unstable();
        following.sort_unstable();
        out.push(Constraints { vehicle: veh.id, preceding, following, waypoints });
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::builtin::builtin_map;
    use crate::scene::SceneVehicle;

    fn setup(routes: &[&str]) -> (MapTables, Scene) {
        let map = MapTables::new(builtin_map("ulm-lehr").unwrap());
        let vehicles = routes
            .iter()
            .enumerate()
            .map(|(k, id)| {
                let r = map.map.routes.iter().position(|x| x.id == *id).unwrap();
                SceneVehicle { id: 10 + k as u32, cav: true, route: r, routes: 1 << r, s: -40.0, v: 8.0, length: 4.6 }
            })
            .collect();
        (map, Scene { t: 100.0, vehicles })
    }

    #[test]
    fn the_pilot_site_maneuver_waits_at_the_crossing_and_at_the_join() {
        let (map, scene) = setup(&["E_to_W", "W_to_E", "N_to_E"]);
        let out = derive(&map, &scene, &[(0, 2), (1, 2)], &[(5.0, 6.0), (7.0, 8.0)], 15.0, 0.0);
        let nu3 = out.iter().find(|c| c.vehicle == 12).unwrap();
        assert_eq!((nu3.preceding.clone(), nu3.following.clone()), (vec![10, 11], vec![]));
        let [cross, join] = nu3.waypoints[..] else { panic!("{:?}", nu3.waypoints) };
        // Crossing E->W: the zone's start on N->E (7.07 m) less the pad, not before nu_1 has left.
        assert!((cross.s - 6.07).abs() < 0.05 && cross.t_min == 105.0 && cross.preceding == Some(10));
        // Merging with W->E: nu_3 may follow nu_2 into the zone; it waits at the join (27.5 m).
        assert!((join.s - 28.5).abs() < 0.05 && join.t_min == 107.0 && join.preceding == Some(11));
        for (id, leave) in [(10, 105.0), (11, 107.0)] {
            let c = out.iter().find(|c| c.vehicle == id).unwrap();
            let [exit] = c.waypoints[..] else { panic!() };
            assert_eq!((exit.following, exit.t_max), (Some(12), leave + EXIT_SLACK));
        }
        // A safety margin delays each entry by as much, and nothing else.
        let later = derive(&map, &scene, &[(0, 2), (1, 2)], &[(5.0, 6.0), (7.0, 8.0)], 15.0, 1.5);
        let nu3_later = later.iter().find(|c| c.vehicle == 12).unwrap();
        for (a, b) in nu3.waypoints.iter().zip(&nu3_later.waypoints) {
            assert_eq!((b.s, b.t_min), (a.s, a.t_min + 1.5));
        }
    }

    #[test]
    fn three_constraints_share_two_waypoints_and_keep_every_vehicle() {
        // W->N waits for N->E and E->N and goes before E->W.
        let (map, scene) = setup(&["W_to_N", "N_to_E", "E_to_N", "E_to_W"]);
        let p = [(1, 0), (2, 0), (0, 3)];
        let out = derive(&map, &scene, &p, &[(4.0, 5.0), (6.0, 7.0), (8.0, 9.0)], 15.0, 0.0);
        let c = out.iter().find(|c| c.vehicle == 10).unwrap();
        assert_eq!(c.waypoints.len(), 2);
        let pre: Vec<u32> = c.waypoints.iter().filter_map(|w| w.preceding).collect();
        let fol: Vec<u32> = c.waypoints.iter().filter_map(|w| w.following).collect();
        assert_eq!((pre.len(), fol), (2, vec![13]));
        assert!(pre.contains(&11) && pre.contains(&12));
        assert!(c.waypoints.iter().all(|w| w.t_min <= w.t_max));
    }
}
