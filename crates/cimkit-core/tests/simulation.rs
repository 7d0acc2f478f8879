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
    run_with(map, spawns, SimConfig::default())
}

fn run_with(map: Map, spawns: Vec<VehicleSpawn>, config: SimConfig) -> World {
    let mut w = World::new(MapTables::new(map), config, spawns).unwrap();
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
fn the_predictive_driver_rolls_through_behind_the_oncoming_car_slower_than_the_gap_accepting_one_brakes() {
    // A left turner from the east meets the oncoming car from the north at the junction.
    let map = ulm_lehr();
    let spawns =
        || vec![spawn(&map, 0, "N_to_E", -60.0, VehicleKind::Hdv), spawn(&map, 1, "E_to_W", -60.0, VehicleKind::Hdv)];
    let slowest = |human: HumanDriver| {
        let w = run_with(map.clone(), spawns(), SimConfig { human_driver: human, ..SimConfig::default() });
        assert_eq!(w.outcome, Outcome::Completed, "{human:?}");
        assert!(w.events.iter().all(|e| !matches!(e.kind, EventKind::Collision { .. })), "{human:?}");
        // The oncoming car goes first either way: it is through the junction first.
        let left = |id: u32| w.events.iter().find(|e| e.vehicle == id && e.kind == EventKind::Left).unwrap().t;
        assert!(left(0) < left(1), "{human:?}: the left turner went first");
        rows(&w, 1).iter().map(|&k| w.record.speed[k]).fold(f64::INFINITY, f64::min)
    };
    let (gap_accepting, predictive) = (slowest(HumanDriver::GapAcceptance), slowest(HumanDriver::Predictive));
    // Measured 1.1 and 2.6 m/s: the predictive driver times its turn behind the oncoming car.
    assert!(
        predictive > gap_accepting + 0.5,
        "slowest speeds: predictive {predictive}, gap-accepting {gap_accepting} m/s"
    );
}

#[test]
fn a_human_driver_or_margin_out_of_range_is_refused_naming_it() {
    let e = HumanDriver::parse("reckless").unwrap_err().to_string();
    assert!(e.contains("reckless") && e.contains("predictive") && e.contains("gap-acceptance"), "{e}");
    for margin in [0.0, -1.0, f64::NAN] {
        let config = SimConfig { human_margin: margin, ..SimConfig::default() };
        let e = World::new(MapTables::new(ulm_lehr()), config, vec![]).err().expect("refused").to_string();
        assert!(e.contains("human_margin"), "{e}");
    }
    for name in HumanDriver::NAMES {
        assert_eq!(HumanDriver::parse(name).unwrap().name(), name);
    }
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
fn a_vehicle_standing_in_a_zones_padding_waits_there_for_the_one_it_yields_to() {
    // A left turner from the east has crept 0.7 m into the padding of its zone with N->E, short
    // of the zone itself (E->W's padded zone begins at 5.1 m, the geometric one at 6.1 m). It
    // counted itself as committed (more than 1 m past where it would have stopped) or, the
    // oncoming car once inside, as inside too, and went beside it (demand-1500-3, rand-116).
    let map = ulm_lehr();
    for kind in [VehicleKind::Hdv, VehicleKind::Cav] {
        let standing = VehicleSpawn { speed: 0.0, ..spawn(&map, 0, "E_to_W", 5.8, kind) };
        let w = run(map.clone(), vec![standing, spawn(&map, 1, "N_to_E", -25.0, kind)]);
        assert!(
            !w.events.iter().any(|e| matches!(e.kind, EventKind::Collision { .. })),
            "{kind:?}: the turner went beside the oncoming car"
        );
        // The turner does not reach the zone itself before the oncoming car has passed it.
        let (turner, oncoming) = (rows(&w, 0), rows(&w, 1));
        let entered = turner.iter().find(|&&k| w.record.s[k] >= 6.12).map(|&k| w.record.t[k]).unwrap();
        let passed = oncoming.iter().find(|&&k| w.record.s[k] >= 15.47).map(|&k| w.record.t[k]).unwrap();
        assert!(entered > passed, "{kind:?}: in the zone at {entered} s, the oncoming car through at {passed} s");
        assert_eq!(w.outcome, Outcome::Completed);
    }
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

#[test]
fn a_vehicle_driven_by_another_simulator_moves_only_by_sync_and_the_world_cav_stops_behind_it() {
    let map = ulm_lehr();
    let mut w = World::new(
        MapTables::new(map.clone()),
        SimConfig::default(),
        vec![spawn(&map, 0, "E_to_W", -40.0, VehicleKind::Hdv), spawn(&map, 1, "E_to_W", -70.0, VehicleKind::Cav)],
    )
    .unwrap();
    w.drive_externally(0).unwrap();
    // The other simulator holds vehicle 0 standing 20 m before the junction, pose off by 0.5 m.
    let (x, y, h) = w.map.tables[map.route_index("E_to_W").unwrap()].pose(-20.0);
    let (ox, oy) = (x - 0.5 * h.sin(), y + 0.5 * h.cos());
    for _ in 0..400 {
        w.sync(0, (ox, oy, h), 0.0, 0.0).unwrap();
        w.step();
    }
    let (lead, cav) = (w.index_of(0).unwrap(), w.index_of(1).unwrap());
    assert!((w.vehicles.s[lead] + 20.0).abs() < 1e-6, "synced arc length {}", w.vehicles.s[lead]);
    assert_eq!((w.vehicles.x[lead], w.vehicles.y[lead]), (ox, oy), "the world never moves it");
    let gap = w.vehicles.s[lead] - w.vehicles.s[cav] - 0.5 * (w.vehicles.length[lead] + w.vehicles.length[cav]);
    assert!(w.vehicles.v[cav] < 0.1 && (0.5..6.0).contains(&gap), "CAV at {} m/s, gap {gap} m", w.vehicles.v[cav]);
    assert!(w.command(0, Some(1.0)).is_err(), "an externally driven vehicle takes no command");
    w.remove_vehicle(0).unwrap();
    assert!(w.index_of(0).is_none() && w.events.last().unwrap().kind == EventKind::Left);
}

#[test]
fn later_entries_wait_for_insert_when_another_simulator_decides_when_they_enter() {
    let map = ulm_lehr();
    let late = VehicleSpawn { t_spawn: 1.0, ..spawn(&map, 1, "W_to_E", -65.0, VehicleKind::Cav) };
    let spawns = vec![spawn(&map, 0, "E_to_W", -65.0, VehicleKind::Cav), late];
    let mut own = World::new(MapTables::new(map.clone()), SimConfig::default(), spawns.clone()).unwrap();
    let mut external = World::new(MapTables::new(map), SimConfig::default(), spawns).unwrap();
    external.enter_externally();
    own.run_until(2.0);
    external.run_until(2.0);
    assert!(own.index_of(1).is_some(), "by its own rule it entered at t = 1 s");
    assert!(external.index_of(1).is_none(), "it waits for insert");
    assert!(external.insert(7).is_err() && external.insert(0).is_err(), "only a waiting vehicle enters");
    external.insert(1).unwrap();
    let i = external.index_of(1).unwrap();
    assert!((external.vehicles.s[i] + 65.0).abs() < 1e-9, "at its start");
    assert!(external.events.iter().any(|e| e.vehicle == 1 && e.kind == EventKind::Spawned && (e.t - 2.0).abs() < 1e-6));
}

#[test]
fn sync_refuses_unknown_vehicles_non_finite_states_and_poses_off_the_route() {
    let map = ulm_lehr();
    let mut w = World::new(
        MapTables::new(map.clone()),
        SimConfig::default(),
        vec![spawn(&map, 0, "N_to_E", -40.0, VehicleKind::Hdv)],
    )
    .unwrap();
    let (x, y, h) = (w.vehicles.x[0], w.vehicles.y[0], w.vehicles.heading[0]);
    let msg = |r: Result<(), cimkit_core::Error>| r.unwrap_err().to_string();
    assert_eq!(msg(w.sync(7, (x, y, h), 1.0, 0.0)), "unknown vehicle 7");
    assert!(msg(w.sync(0, (x, f64::NAN, h), 1.0, 0.0)).contains("non-finite y"));
    assert!(msg(w.sync(0, (x, y, h), -1.0, 0.0)).contains("negative"));
    let off = msg(w.sync(0, (x + 10.0 * h.sin(), y - 10.0 * h.cos(), h), 1.0, 0.0));
    assert!(off.contains("m off its route N_to_E"), "{off}");
    assert_eq!(w.vehicles.x[0], x, "a refused sync changes nothing");
    assert!(w.remove_vehicle(7).is_err());
}
