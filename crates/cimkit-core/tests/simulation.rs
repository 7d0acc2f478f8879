//! The simulator's physics and bookkeeping, on the built-in junction and generated ones.

use cimkit_core::map::builder::JunctionParams;
use cimkit_core::map::builtin::ulm_lehr;
use cimkit_core::map::MapTables;
use cimkit_core::sim::*;
use cimkit_core::Map;

fn spawn(map: &Map, id: u32, route: &str, s: f64, kind: VehicleKind) -> VehicleSpawn {
    VehicleSpawn { id, route: map.route_index(route).unwrap(), s, speed: 8.0, kind, t_spawn: 0.0 }
}

fn run(map: Map, spawns: Vec<VehicleSpawn>) -> World {
    let mut w = World::new(MapTables::new(map), SimConfig::default(), spawns).unwrap();
    w.run();
    w
}

fn rows(w: &World, id: u32) -> Vec<usize> {
    (0..w.record.id.len()).filter(|&k| w.record.id[k] == id).collect()
}

#[test]
fn a_lone_driver_on_the_main_road_settles_near_the_speed_limit() {
    let map =
        Map::build(JunctionParams::t_junction([0.0, 180.0, 270.0], [13.9, 13.9, 8.3]).build_spec().unwrap()).unwrap();
    for kind in [VehicleKind::Hdv, VehicleKind::Cav] {
        let w = run(map.clone(), vec![spawn(&map, 0, "A_to_B", -140.0, kind)]);
        let ks = rows(&w, 0);
        // 100 m before the junction it cruises: within the drivers' 0.92-1.05 desired-speed spread.
        let k = *ks.iter().find(|&&k| w.record.s[k] > -40.0).unwrap();
        let v = w.record.speed[k];
        assert!((0.9 * 13.9..=1.06 * 13.9).contains(&v), "{kind:?} at {v} m/s");
        assert_eq!(w.outcome, Outcome::Completed);
    }
}

#[test]
fn a_follower_keeps_a_gap_behind_a_leader_that_stops_for_the_main_road() {
    let map = ulm_lehr();
    let w = run(
        map.clone(),
        vec![
            spawn(&map, 0, "N_to_E", -70.0, VehicleKind::Hdv),
            spawn(&map, 1, "W_to_N", -65.0, VehicleKind::Hdv),
            spawn(&map, 2, "W_to_N", -80.0, VehicleKind::Hdv),
        ],
    );
    let (lead, follow) = (rows(&w, 1), rows(&w, 2));
    let mut min_gap = f64::INFINITY;
    for &kf in &follow {
        if let Some(&kl) = lead.iter().find(|&&kl| w.record.t[kl] == w.record.t[kf]) {
            min_gap = min_gap.min(w.record.s[kl] - w.record.s[kf] - 4.8);
        }
    }
    let stopped = lead.iter().any(|&k| w.record.speed[k] < 0.5);
    assert!(stopped, "the minor-road leader stops for the main-road vehicle");
    assert!(min_gap > 1.0, "bumper gap shrank to {min_gap} m");
    assert!(w.events.iter().all(|e| !matches!(e.kind, EventKind::Collision { .. })));
}

#[test]
fn the_cav_tracks_its_lane_through_the_left_turn_within_30_cm() {
    let map = ulm_lehr();
    let r = map.route_index("W_to_N").unwrap();
    let w = run(map.clone(), vec![spawn(&map, 0, "W_to_N", -65.0, VehicleKind::Cav)]);
    let worst = rows(&w, 0)
        .iter()
        .map(|&k| map.project_on_route(r, w.record.x[k], w.record.y[k], None).unwrap().distance)
        .fold(0.0, f64::max);
    assert!(worst < 0.3, "lateral error {worst} m");
}

#[test]
fn overlapping_boxes_are_recorded_as_a_collision_and_the_run_goes_on() {
    let map = ulm_lehr();
    let w = run(
        map.clone(),
        vec![spawn(&map, 0, "E_to_N", -60.0, VehicleKind::Hdv), spawn(&map, 1, "E_to_N", -62.0, VehicleKind::Hdv)],
    );
    let collisions: Vec<_> = w.events.iter().filter(|e| matches!(e.kind, EventKind::Collision { other: 1 })).collect();
    assert_eq!(collisions.len(), 1, "one event per contact, not one per step");
    assert_eq!(w.outcome, Outcome::Completed);
}

#[test]
fn same_scenario_and_seed_give_bit_identical_runs_and_another_seed_another_driver() {
    let map = ulm_lehr();
    let spawns =
        || vec![spawn(&map, 0, "W_to_N", -65.0, VehicleKind::Hdv), spawn(&map, 1, "N_to_E", -80.0, VehicleKind::Hdv)];
    let a = run(map.clone(), spawns());
    let b = run(map.clone(), spawns());
    assert_eq!(a.record.x, b.record.x);
    assert_eq!(a.record.speed, b.record.speed);
    let mut c =
        World::new(MapTables::new(map.clone()), SimConfig { seed: 9, ..SimConfig::default() }, spawns()).unwrap();
    c.run();
    assert_ne!(a.record.speed, c.record.speed);
}

#[test]
fn no_vehicles_and_many_vehicles_both_work() {
    let map = ulm_lehr();
    let mut empty = World::new(MapTables::new(map.clone()), SimConfig::default(), vec![]).unwrap();
    assert_eq!(empty.run(), Outcome::Completed);
    let spawns = (0..12)
        .map(|k| {
            spawn(
                &map,
                k,
                ["N_to_E", "E_to_W", "W_to_N"][k as usize % 3],
                -65.0 - 15.0 * (k / 3) as f64,
                VehicleKind::Cav,
            )
        })
        .collect();
    let w = run(map, spawns);
    assert_eq!(w.outcome, Outcome::Completed);
    assert!(w.events.iter().all(|e| !matches!(e.kind, EventKind::Collision { .. })));
}

#[test]
fn bad_spawns_are_refused_with_a_reason() {
    let map = ulm_lehr();
    let sm = || MapTables::new(map.clone());
    let err = |s: Vec<VehicleSpawn>| {
        let e = World::new(sm(), SimConfig::default(), s).err().unwrap();
        assert!(matches!(e, cimkit_core::Error::Scenario(_)), "{e:?}");
        e.to_string()
    };
    for speed in [-1.0, 1e9] {
        let mut bad = spawn(&map, 0, "W_to_N", -65.0, VehicleKind::Cav);
        bad.speed = speed;
        assert!(err(vec![bad]).contains("outside the plausible range [0, 40] m/s"));
    }
    let mut nan = spawn(&map, 0, "W_to_N", -65.0, VehicleKind::Cav);
    nan.s = f64::NAN;
    assert!(err(vec![nan]).contains("non-finite"));
    let far = err(vec![spawn(&map, 0, "W_to_N", -900.0, VehicleKind::Cav)]);
    assert!(far.contains("s = -900 m lies before the start of route W_to_N"), "{far}");
    assert!(err(vec![
        spawn(&map, 3, "W_to_N", -65.0, VehicleKind::Cav),
        spawn(&map, 3, "N_to_E", -65.0, VehicleKind::Cav)
    ])
    .contains("vehicle id 3 appears twice"));
    let config = SimConfig { t_max: f64::NAN, ..SimConfig::default() };
    assert!(matches!(World::new(sm(), config, vec![]), Err(cimkit_core::Error::Config(_))));
}
