//! The optimization-based planner: driver model file, scene prediction, the dependency rules
//! (one test each), the search on the pilot-site maneuver, maneuver derivation and bad input.

use std::sync::Arc;

use cimkit_core::driver::DriverModel;
use cimkit_core::edge::EmVehicle;
use cimkit_core::map::builtin::builtin_map;
use cimkit_core::map::MapTables;
use cimkit_core::opt::search::{judge_all, Judged};
use cimkit_core::opt::{OptConfig, OptPlanner};
use cimkit_core::predict::Predictor;
use cimkit_core::scene::{Scene, SceneVehicle};

fn ulm_lehr() -> Arc<MapTables> {
    Arc::new(MapTables::new(builtin_map("ulm-lehr").unwrap()))
}

fn route(map: &MapTables, id: &str) -> usize {
    map.map.routes.iter().position(|r| r.id == id).unwrap()
}

/// (route id, s, speed, cav); vehicle ids are the indices.
fn scene(map: &MapTables, vs: &[(&str, f64, f64, bool)]) -> Scene {
    let vehicles = vs
        .iter()
        .enumerate()
        .map(|(k, &(r, s, v, cav))| {
            let r = route(map, r);
            SceneVehicle { id: k as u32, cav, route: r, routes: 1 << r, s, v, length: 4.6 }
        })
        .collect();
    Scene { t: 0.0, vehicles }
}

fn judge(map: &MapTables, sc: &Scene, p: Vec<(usize, usize)>) -> Judged {
    let model = DriverModel::builtin();
    let predictor = Predictor::new(map, &model);
    judge_all(&predictor, sc, vec![p]).pop().unwrap()
}

fn refusal(j: &Judged) -> String {
    j.invalid.clone().unwrap_or_default()
}

#[test]
fn driver_model_files_are_checked_with_the_reason() {
    let m = DriverModel::builtin();
    assert!(m.accel_min < 0.0 && m.accel_max > 0.0);
    let text = include_str!("../models/driver-model.json");
    let err = |t: &str| DriverModel::from_json(t).unwrap_err().to_string();
    assert!(err("{}").contains("not a driver model"), "{}", err("{}"));
    assert!(err(&text.replacen("cimkit-driver-model", "other", 1)).contains("format"));
    assert!(err(&text.replacen("\"d_stop\"", "\"d_stopline\"", 1)).contains("acc: inputs"));
    assert!(err(&text.replacen("\"version\": 1", "\"version\": 9", 1)).contains("version 9"));
}

#[test]
fn prediction_drives_free_vehicles_near_the_limit_and_keeps_assigned_orders() {
    let map = ulm_lehr();
    let model = DriverModel::builtin();
    let predictor = Predictor::new(&map, &model);
    let free = predictor.predict(&scene(&map, &[("N_to_E", -80.0, 5.0, true)]), &[], true);
    let tr = free.trajectories.unwrap();
    let v_end = tr.v[100]; // after 10 s
    assert!(v_end > 6.0 && v_end < 9.5, "free vehicle at {v_end} m/s after 10 s (limit 8.33)");
    assert!(tr.s.windows(2).all(|w| w[1].is_nan() || w[1] >= w[0] - 1e-9), "never backwards");
    // Minor W->E and major N->E arriving together: assigned <W->E, N->E>, N->E waits for it.
    let sc = scene(&map, &[("W_to_E", -40.0, 8.0, true), ("N_to_E", -40.0, 8.0, true)]);
    let p = predictor.predict(&sc, &[(0, 1)], false);
    assert!(p.is_valid(0.0), "{p:?}");
    assert!(p.order[0].0 <= p.order[0].1 && p.order[0].0.is_finite());
    // Without the assignment the minor CAV waits for the major one: N->E reaches the join first.
    let base = predictor.predict(&sc, &[], true);
    assert!(base.is_valid(0.0));
    let tr = base.trajectories.unwrap();
    let join_w = (0..=150).find(|&k| tr.s[2 * k] >= 18.2).unwrap_or(999);
    let join_n = (0..=150).find(|&k| tr.s[2 * k + 1] >= 27.5).unwrap_or(999);
    assert!(join_n < join_w, "N->E first without an assignment ({join_n} vs {join_w} steps)");
}

#[test]
fn a_candidate_whose_prioritized_vehicle_cannot_be_let_go_first_is_invalid() {
    let map = ulm_lehr();
    // N->E is 1 m before its zone at 8 m/s: it cannot stop for the left-turner any more.
    let sc = scene(&map, &[("E_to_W", -10.0, 6.0, true), ("N_to_E", 5.0, 8.0, true)]);
    let reversed = judge(&map, &sc, vec![(0, 1)]);
    assert!(refusal(&reversed).contains("violation") || refusal(&reversed).contains("order"), "{reversed:?}");
    let free = judge(&map, &sc, vec![]);
    assert!(free.invalid.is_none(), "{free:?}");
}

#[test]
fn rule_cav_pairs_only() {
    let map = ulm_lehr();
    let sc = scene(&map, &[("W_to_E", -40.0, 8.0, true), ("N_to_E", -40.0, 8.0, false), ("E_to_W", -40.0, 8.0, true)]);
    assert!(refusal(&judge(&map, &sc, vec![(0, 1)])).starts_with("cav_pairs_only <0, 1>"), "priority over an HDV");
    assert!(refusal(&judge(&map, &sc, vec![(0, 2)])).starts_with("cav_pairs_only"), "W->E and E->W never meet");
}

#[test]
fn rule_no_hdv_ahead() {
    let map = ulm_lehr();
    let sc = scene(&map, &[("W_to_E", -40.0, 8.0, true), ("N_to_E", -40.0, 8.0, true), ("W_to_N", -20.0, 6.0, false)]);
    assert!(refusal(&judge(&map, &sc, vec![(0, 1)])).starts_with("no_hdv_ahead <0, 1>"));
    // Behind it, the human does not matter.
    let sc = scene(&map, &[("W_to_E", -40.0, 8.0, true), ("N_to_E", -40.0, 8.0, true), ("W_to_N", -70.0, 6.0, false)]);
    assert!(!refusal(&judge(&map, &sc, vec![(0, 1)])).starts_with("no_hdv_ahead"));
}

#[test]
fn rule_acyclic() {
    let map = ulm_lehr();
    // a1 ahead of a2 on the W approach, b on N: b before a1 and a2 before b is a deadlock.
    let sc = scene(&map, &[("W_to_E", -30.0, 8.0, true), ("W_to_E", -50.0, 8.0, true), ("N_to_E", -40.0, 8.0, true)]);
    assert!(refusal(&judge(&map, &sc, vec![(2, 0), (1, 2)])).starts_with("acyclic"));
    assert!(!refusal(&judge(&map, &sc, vec![(0, 2), (1, 2)])).starts_with("acyclic"));
}

#[test]
fn rule_expressible() {
    let map = ulm_lehr();
    // W->N conflicts with N->E, E->N and E->W: made to wait for all three it needs 3 waypoints.
    let sc = scene(
        &map,
        &[
            ("W_to_N", -60.0, 8.0, true),
            ("N_to_E", -40.0, 8.0, true),
            ("E_to_N", -40.0, 8.0, true),
            ("E_to_W", -60.0, 8.0, true),
        ],
    );
    assert!(refusal(&judge(&map, &sc, vec![(1, 0), (2, 0), (3, 0)])).starts_with("expressible"));
}

#[test]
fn rule_no_wait_for_hdv() {
    let map = ulm_lehr();
    let (ne, nw) = (route(&map, "N_to_E"), route(&map, "N_to_W"));
    let mut sc =
        scene(&map, &[("W_to_E", -30.0, 8.0, true), ("N_to_E", -60.0, 8.0, true), ("N_to_E", -25.0, 8.0, false)]);
    // The HDV ahead of b may turn either way (its route is unknown).
    sc.vehicles[2].routes = (1 << ne) | (1 << nw);
    let j = judge(&map, &sc, vec![(0, 1)]);
    assert!(refusal(&j).starts_with("no_wait_for_hdv <0, 1>"), "{:?}", j.invalid);
}

fn pilot_em(map: &MapTables) -> Vec<EmVehicle> {
    [("E_to_W", 0), ("W_to_E", 1), ("N_to_E", 2)]
        .iter()
        .map(|&(r, id)| {
            let r = route(map, r);
            let (x, y, heading) = map.tables[r].pose(-65.0);
            EmVehicle { id, x, y, heading, speed: 8.0, length: 4.6, cav: true, route: Some(r) }
        })
        .collect()
}

#[test]
fn at_the_pilot_site_the_planner_lets_the_side_road_and_left_turner_go_first() {
    let map = ulm_lehr();
    let mut planner = OptPlanner::new(map.clone(), DriverModel::builtin(), OptConfig::default()).unwrap();
    let mut em = pilot_em(&map);
    let first = planner.plan(&em, 0.0).unwrap();
    let chosen = planner.last.chosen.clone();
    assert!(!chosen.is_empty() && chosen.iter().all(|&(a, b)| b == 2 && a != 2), "{:?}", planner.last);
    for m in &first {
        assert!(!m.waypoints.is_empty() && m.waypoints.len() <= 2);
        assert!(m.waypoints.iter().all(|w| w.t_min <= w.t_max));
    }
    let nu3 = first.iter().find(|m| m.vehicle == 2).expect("nu_3 is constrained");
    assert!(nu3.preceding().all(|p| p != 2) && nu3.preceding().count() == chosen.len());
    for &(a, _) in &chosen {
        let m = first.iter().find(|m| m.vehicle == a).unwrap();
        assert_eq!(m.following().collect::<Vec<_>>(), vec![2]);
    }
    // The next cycle revises the same maneuvers.
    for v in &mut em {
        let r = v.route.unwrap();
        (v.x, v.y, v.heading) = map.tables[r].pose(-65.0 + 8.0 * 0.2);
    }
    let second = planner.plan(&em, 0.2).unwrap();
    for m in &second {
        if let Some(old) = first.iter().find(|o| o.vehicle == m.vehicle) {
            if !m.waypoints.is_empty() && m.maneuver_id == old.maneuver_id {
                assert_eq!(m.update_id, old.update_id + 1);
            }
        }
    }
}

#[test]
fn bad_environment_models_are_refused_naming_the_vehicle() {
    let map = ulm_lehr();
    let mut planner = OptPlanner::new(map.clone(), DriverModel::builtin(), OptConfig::default()).unwrap();
    let em = pilot_em(&map);
    let with = |f: &dyn Fn(&mut Vec<EmVehicle>)| {
        let mut e = em.clone();
        f(&mut e);
        e
    };
    let err = |e: Vec<EmVehicle>, planner: &mut OptPlanner| planner.plan(&e, 0.0).unwrap_err().to_string();
    assert!(err(with(&|e| e[1].speed = f64::NAN), &mut planner).contains("vehicle 1: non-finite"));
    assert!(err(with(&|e| e[0].route = Some(99)), &mut planner).contains("vehicle 0: unknown route index 99"));
    assert!(
        err(with(&|e| e[2].route = Some(route(&map, "E_to_N"))), &mut planner).contains("vehicle 2: not on its route")
    );
    assert!(err(with(&|e| e[2].id = 1), &mut planner).contains("vehicle 1: appears twice"));
    // An HDV on no lane (a car park, say) takes no part; one on the N approach may take both routes.
    let e = with(&|e| {
        e.push(EmVehicle { id: 7, x: 500.0, y: 500.0, heading: 0.0, speed: 3.0, length: 4.5, cav: false, route: None });
        e.push(EmVehicle { id: 8, cav: false, route: None, ..e[2] });
    });
    let scene = planner.scene_from(&e, 0.0).unwrap();
    assert!(scene.vehicles.iter().all(|v| v.id != 7));
    let hdv = scene.vehicles.iter().find(|v| v.id == 8).unwrap();
    assert_eq!(hdv.routes.count_ones(), 2, "N_to_E or N_to_W");
}

#[test]
fn predictions_that_reuse_a_memo_are_exactly_those_without() {
    let map = ulm_lehr();
    let model = DriverModel::builtin();
    let predictor = Predictor::new(&map, &model);
    let sc = scene(
        &map,
        &[
            ("N_to_E", -60.0, 8.0, true),
            ("E_to_W", -55.0, 8.0, true),
            ("W_to_E", -50.0, 8.0, true),
            ("W_to_N", -72.0, 8.0, false),
        ],
    );
    let cands = vec![vec![], vec![(1, 0)], vec![(2, 0)], vec![(1, 0), (2, 0)], vec![(0, 1)]];
    let together = predictor.predict_many(&sc, &cands);
    for (p, shared) in cands.iter().zip(&together) {
        assert_eq!(&predictor.predict(&sc, p, false), shared, "{p:?}");
    }
}

#[test]
fn the_prediction_keeps_a_vehicle_standing_in_a_zones_padding_waiting_as_the_simulator_does() {
    // The simulator's twin (tests/simulation.rs): a left turner from the east stands 0.7 m into
    // the padding of its zone with N->E, short of the zone itself (padded from 5.1 m, geometric
    // from 6.1 m). The prediction took it as committed, or the oncoming car once inside as
    // inside too, and sent it beside that car. Oncoming inside its padded zone (from 6.07 m), or
    // arriving (a CAV then yields as the rules say; an HDV's gap is MLP_gap's to judge).
    let map = ulm_lehr();
    let model = DriverModel::builtin();
    let predictor = Predictor::new(&map, &model);
    for (cav, oncoming_s) in [(false, 6.5), (true, 6.5), (true, -12.0)] {
        let sc = scene(&map, &[("E_to_W", 5.8, 0.0, cav), ("N_to_E", oncoming_s, 8.0, cav)]);
        let p = predictor.predict(&sc, &[], true);
        assert!(p.violation.is_none(), "cav {cav}, oncoming at {oncoming_s} m: {p:?}");
        let tr = p.trajectories.unwrap();
        let entered = (0..tr.steps).find(|&k| tr.s[2 * k] >= 6.12).expect("the turner goes");
        let passed = (0..tr.steps).find(|&k| tr.s[2 * k + 1] >= 15.47).expect("the oncoming car passes");
        assert!(
            entered > passed,
            "cav {cav}, oncoming at {oncoming_s} m: in the zone at step {entered}, the oncoming car through at {passed}"
        );
    }
}

#[test]
fn the_prediction_keeps_a_vehicle_standing_behind_a_standing_leader() {
    // A left turner from the east stands at its stop point for the oncoming N->E car; the one
    // behind it stands 1.5 m back. MLP_acc creeps on from a stand whatever the gap, and closed
    // it to -0.03 m (touching) while the leader waited 6 s; the simulator's drivers keep it.
    let map = ulm_lehr();
    let model = DriverModel::builtin();
    let predictor = Predictor::new(&map, &model);
    for cav in [false, true] {
        let (lead_s, gap) = (4.6, 1.5);
        let sc = scene(
            &map,
            &[("E_to_W", lead_s, 0.0, cav), ("E_to_W", lead_s - 4.6 - gap, 0.0, cav), ("N_to_E", -30.0, 8.0, cav)],
        );
        let p = predictor.predict(&sc, &[], true);
        assert!(p.violation.is_none(), "cav {cav}: {p:?}");
        let tr = p.trajectories.unwrap();
        let n = 3;
        let waiting = (0..tr.steps).take_while(|&k| tr.s[n * k] < lead_s + 0.1).count();
        assert!(waiting > 20, "cav {cav}: the leader waits for the oncoming car ({waiting} steps)");
        let closest = (0..waiting).map(|k| tr.s[n * k] - tr.s[n * k + 1] - 4.6).fold(f64::INFINITY, f64::min);
        assert!(closest >= 0.9, "cav {cav}: the follower crept to {closest:.2} m behind the standing leader");
    }
}

#[test]
fn the_prediction_keeps_a_car_behind_a_sibling_turned_off_ahead_as_the_simulator_does() {
    // rand-117: a left turner from the east stands at its wait point 4.6 m past the entry,
    // turned off onto its own lane but still in the way of the E->N car behind it until it has
    // cleared the diverge. The simulator's drivers and the RL shield hold that car behind it
    // (`rules::turning_off_ahead`); the prediction let it pass, and so misjudged the order.
    let map = ulm_lehr();
    let model = DriverModel::builtin();
    let predictor = Predictor::new(&map, &model);
    let (turner, behind) = (route(&map, "E_to_W"), route(&map, "E_to_N"));
    let clear = map.diverge_clear[turner][behind];
    for cav in [false, true] {
        let sc = scene(&map, &[("E_to_W", 4.6, 0.0, cav), ("E_to_N", -12.0, 6.0, cav), ("N_to_E", -25.0, 8.0, cav)]);
        let p = predictor.predict(&sc, &[], true);
        assert!(p.violation.is_none(), "cav {cav}: {p:?}");
        let tr = p.trajectories.unwrap();
        let n = 3;
        let waiting = (0..tr.steps).take_while(|&k| tr.s[n * k] <= clear).count();
        assert!(waiting > 10, "cav {cav}: the turner waits for the oncoming car ({waiting} steps)");
        let furthest = (0..waiting).map(|k| tr.s[n * k + 1] - tr.s[n * k]).fold(f64::NEG_INFINITY, f64::max);
        assert!(furthest < -4.6, "cav {cav}: the car behind came to {furthest:.2} m of the turner, past it");
    }
}
