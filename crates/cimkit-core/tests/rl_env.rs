//! The RL planner's core pieces: the scene graph (edge types, unknown HDV routes, pruning) and
//! the multi-agent traffic environment over the simulator's world.

use std::sync::Arc;

use cimkit_core::envs::{TrafficConfig, TrafficEnv};
use cimkit_core::map::builtin::builtin_map;
use cimkit_core::map::MapTables;
use cimkit_core::rl::{scene_graph, shield, ShieldView, CROSSING, NODE_FEATURES, SAME_LANE};
use cimkit_core::scene::{GapPolicy, Scene, SceneIndex, SceneState, SceneVehicle};
use cimkit_core::sim::{SimConfig, VehicleKind, VehicleSpawn, World};

const RULE: GapPolicy<'static> = GapPolicy::Rule { margin: 1.0, arrival_gap: 0.0 };

fn ulm_lehr() -> Arc<MapTables> {
    Arc::new(MapTables::new(builtin_map("ulm-lehr").unwrap()))
}

fn route(map: &MapTables, id: &str) -> usize {
    map.map.routes.iter().position(|r| r.id == id).unwrap()
}

/// (source, target, type) of every edge, sorted, and the node features.
type Edges = (Vec<(u32, u32, u8)>, Vec<[f32; NODE_FEATURES.len()]>);

fn edges(map: &MapTables, vs: Vec<SceneVehicle>) -> Edges {
    let scene = Scene { t: 0.0, vehicles: vs };
    let (index, mut st) = (SceneIndex::new(map, &scene), SceneState::new(map, &scene));
    let mut views = Vec::new();
    let caps = shield::caps(map, &scene, &index, &mut st, RULE, &mut views, 0.1);
    let shield = ShieldView { views: &views, caps: &caps };
    let g = scene_graph(map, &scene, &index, &st, &vec![0.0; scene.vehicles.len()], shield);
    let mut e: Vec<(u32, u32, u8)> = (0..g.src.len()).map(|k| (g.src[k], g.dst[k], g.edge_type[k])).collect();
    e.sort_unstable();
    (e, g.x)
}

fn veh(map: &MapTables, id: u32, r: &str, s: f64, cav: bool) -> SceneVehicle {
    let r = route(map, r);
    SceneVehicle { id, cav, route: r, routes: 1 << r, s, v: 8.0, length: 4.6 }
}

#[test]
fn crossing_and_same_lane_edges_follow_the_map() {
    let map = ulm_lehr();
    // 0 E->W, 1 W->E, 2 N->E, 3 N->E behind 2.
    let vs = vec![
        veh(&map, 0, "E_to_W", -40.0, true),
        veh(&map, 1, "W_to_E", -40.0, true),
        veh(&map, 2, "N_to_E", -40.0, true),
        veh(&map, 3, "N_to_E", -60.0, true),
    ];
    let (e, x) = edges(&map, vs);
    let has = |a: u32, b: u32, t: u8| e.contains(&(a, b, t));
    assert!(has(2, 3, SAME_LANE) && !has(3, 2, SAME_LANE), "leader to follower: {e:?}");
    for (a, b) in [(0, 2), (2, 0), (1, 2), (2, 1), (0, 3), (3, 0), (1, 3), (3, 1)] {
        assert!(has(a, b, CROSSING), "{a} -> {b} crossing: {e:?}");
    }
    assert!(!has(0, 1, CROSSING) && !has(1, 0, CROSSING), "E->W and W->E never meet");
    assert_eq!(x.len(), 4);
    assert_eq!(x[0][NODE_FEATURES.iter().position(|&f| f == "turn_left").unwrap()], 1.0);
}

#[test]
fn an_hdv_of_unknown_route_is_linked_to_every_potential_conflict_until_it_turns() {
    let map = ulm_lehr();
    let (ne, nw) = (route(&map, "N_to_E"), route(&map, "N_to_W"));
    let mut hdv = veh(&map, 9, "N_to_E", -30.0, false);
    hdv.routes = (1 << ne) | (1 << nw);
    // E->W meets N->E (crossing) and N->W (merge); W->E meets only N->E.
    let others = |m: &MapTables| vec![veh(m, 0, "E_to_W", -40.0, true), veh(m, 1, "W_to_E", -40.0, true)];
    let (e, x) = edges(&map, [others(&map), vec![hdv.clone()]].concat());
    assert!(e.contains(&(2, 0, CROSSING)) && e.contains(&(2, 1, CROSSING)), "{e:?}");
    assert_eq!(x[2][NODE_FEATURES.iter().position(|&f| f == "route_known").unwrap()], 0.0);
    // Turned right onto N->W, past the W->E conflict's reach: the W->E edge is gone.
    let mut turned = hdv;
    (turned.route, turned.routes, turned.s) = (nw, 1 << nw, 5.0);
    let (e, _) = edges(&map, [others(&map), vec![turned]].concat());
    assert!(e.contains(&(2, 0, CROSSING)) && !e.iter().any(|&(a, b, _)| (a, b) == (2, 1) || (a, b) == (1, 2)), "{e:?}");
}

#[test]
fn only_cavs_take_commands_and_a_commanded_cav_obeys() {
    let map = ulm_lehr();
    let spawn =
        |id, r: &str, kind| VehicleSpawn { id, route: route(&map, r), s: -60.0, speed: 8.0, kind, t_spawn: 0.0 };
    let mut w = World::new(
        map.clone(),
        SimConfig { record: false, ..SimConfig::default() },
        vec![spawn(0, "N_to_E", VehicleKind::Cav), spawn(1, "E_to_N", VehicleKind::Hdv)],
    )
    .unwrap();
    w.step();
    assert!(w.command(1, Some(1.0)).unwrap_err().to_string().contains("HDV"));
    assert!(w.command(7, Some(1.0)).unwrap_err().to_string().contains("unknown vehicle 7"));
    w.command(0, Some(-3.0)).unwrap();
    for _ in 0..40 {
        w.step();
    }
    let v = w.vehicles.v[w.index_of(0).unwrap()];
    assert!(v < 3.5, "braking at 3 m/s^2 for 2 s from 8 m/s (with dead time): {v}");
}

#[test]
fn the_traffic_environment_steps_worlds_and_starts_them_over() {
    let map = ulm_lehr();
    let config = TrafficConfig { episode: 3.0, ..TrafficConfig::default() };
    let mut env = TrafficEnv::new(vec![map.clone()], 3, config, 5).unwrap();
    let mut views = env.observe();
    assert!(views.iter().all(|v| !v.ids.is_empty()), "every episode starts with traffic");
    let mut done = 0;
    for _ in 0..40 {
        let acts: Vec<Vec<f64>> = views.iter().map(|v| vec![1.0; v.ids.len()]).collect();
        views = env.step(&acts).unwrap();
        done += views.iter().filter(|v| v.done).count();
        for v in &views {
            assert!(v.reward.iter().all(|r| r.len() == v.reward_ids.len()));
            assert!(v.done || v.reward_ids == v.ids);
        }
    }
    assert_eq!(done, 3, "each world's 3 s episode ended once in 4 s");
    assert!(env.step(&[vec![0.0], vec![], vec![]]).unwrap_err().to_string().contains("actions for"));
    let mut bad: Vec<Vec<f64>> = views.iter().map(|v| vec![0.0; v.ids.len()]).collect();
    if let Some(last) = bad.iter_mut().rev().find(|a| !a.is_empty()) {
        last[0] = f64::NAN;
        let before = env.observe();
        assert!(env.step(&bad).unwrap_err().to_string().contains("not finite"));
        let after = env.observe();
        assert!(before.iter().zip(&after).all(|(a, b)| a.graph == b.graph), "no world moved");
    }
    assert!(TrafficEnv::new(vec![map], 1, TrafficConfig { action_period: 0.07, ..config }, 0).is_err());
}

#[test]
fn the_rl_planner_turns_a_rollout_into_maneuvers() {
    use cimkit_core::driver::DriverModel;
    use cimkit_core::edge::EmVehicle;
    use cimkit_core::rl::planner::RlPlanner;

    let map = ulm_lehr();
    let mut planner = RlPlanner::new(map.clone(), DriverModel::builtin());
    assert!(planner.step(&[0.0]).unwrap_err().to_string().contains("call begin first"));
    // nu_2 (W->E, minor) goes at 2 m/s^2 while nu_3 (N->E) brakes: nu_2 is through the merge first.
    let em: Vec<EmVehicle> = [("W_to_E", 1u32, -30.0), ("N_to_E", 2, -30.0), ("E_to_N", 7, -40.0)]
        .iter()
        .map(|&(r, id, s)| {
            let r = route(&map, r);
            let (x, y, heading) = map.tables[r].pose(s);
            EmVehicle { id, x, y, heading, speed: 8.0, length: 4.6, cav: id != 7, route: (id != 7).then_some(r) }
        })
        .collect();
    planner.begin(&em, 10.0).unwrap();
    let (g, cav) = planner.graph().unwrap();
    assert_eq!((g.x.len(), cav), (3, vec![true, true, false]));
    assert!(planner.step(&[1.0]).unwrap_err().to_string().contains("need 3 finite accelerations"));
    for k in 0..120 {
        planner.step(&[2.0, if k < 25 { -2.0 } else { 1.0 }, 0.0]).unwrap();
    }
    let ms = planner.finish().unwrap();
    let nu3 = ms.iter().find(|m| m.vehicle == 2).expect("nu_3 waits for nu_2");
    assert_eq!(nu3.preceding().collect::<Vec<_>>(), vec![1]);
    let nu2 = ms.iter().find(|m| m.vehicle == 1).unwrap();
    assert_eq!(nu2.following().collect::<Vec<_>>(), vec![2]);
    assert!(ms.iter().all(|m| m.vehicle != 7 && m.following().all(|f| f != 7)), "never over the HDV");
}

#[test]
fn the_rl_planner_lets_a_cav_that_can_no_longer_stop_go_first() {
    use cimkit_core::driver::DriverModel;
    use cimkit_core::edge::{EmVehicle, Maneuver};
    use cimkit_core::rl::planner::RlPlanner;
    use cimkit_core::scene::CLAIM_DECEL;

    let map = ulm_lehr();
    let (we, ne) = (route(&map, "W_to_E"), route(&map, "N_to_E"));
    let at = |r: usize, id: u32, s: f64, speed: f64| {
        let (x, y, heading) = map.tables[r].pose(s);
        EmVehicle { id, x, y, heading, speed, length: 4.6, cav: true, route: Some(r) }
    };
    let rollout = |planner: &mut RlPlanner, em: &[EmVehicle], t: f64, accel: [f64; 2]| -> Vec<Maneuver> {
        planner.begin(em, t).unwrap();
        for _ in 0..80 {
            planner.step(&accel).unwrap();
        }
        planner.finish().unwrap()
    };
    let preceding = |ms: &[Maneuver], id: u32| -> Vec<u32> {
        ms.iter().filter(|m| m.vehicle == id).flat_map(|m| m.preceding().collect::<Vec<_>>()).collect()
    };
    // First plan: nu_2 (W->E, minor) goes first, nu_3 (N->E) waits for it.
    let mut planner = RlPlanner::new(map.clone(), DriverModel::builtin());
    let first = rollout(&mut planner, &[at(we, 1, -30.0, 8.0), at(ne, 2, -30.0, 8.0)], 10.0, [2.0, -2.0]);
    assert_eq!(preceding(&first, 2), vec![1]);
    // Now nu_2 is 6 m before its stop at 7 m/s: it could stop braking at 6 m/s^2 (as the rollout's
    // policy does) but not as a CAV claims a zone; nu_3, listed first, 7 m before its stop at
    // 8 m/s, claims the zone too, and in a fresh rollout the first listed wins the claim.
    let pz = map.pair_zone(we, ne).unwrap();
    let stop = pz.ours[0] - 0.5;
    const { assert!(7.0 * 7.0 > 2.0 * CLAIM_DECEL * 6.0 && 7.0 * 7.0 < 2.0 * 6.0 * 6.0) };
    let now = [at(ne, 2, pz.theirs[0] - 0.5 - 7.0, 8.0), at(we, 1, stop - 6.0, 7.0)];
    let kept = rollout(&mut planner, &now, 12.0, [2.0, -6.0]);
    assert_eq!((preceding(&kept, 2), preceding(&kept, 1)), (vec![1], vec![]), "{kept:?}");
    // Without that earlier order the rollout's is encoded: nu_2 waits for nu_3.
    let fresh = rollout(&mut RlPlanner::new(map.clone(), DriverModel::builtin()), &now, 12.0, [2.0, -6.0]);
    assert_eq!(preceding(&fresh, 1), vec![2], "{fresh:?}");
    // With nu_3 12 m before its stop it still claims the zone in the rollout, and wins the claim,
    // but it can stop as a CAV does: nu_2 goes first, last plan or not.
    let later = [at(ne, 2, pz.theirs[0] - 0.5 - 12.0, 8.0), now[1]];
    let first = rollout(&mut RlPlanner::new(map.clone(), DriverModel::builtin()), &later, 12.0, [2.0, -6.0]);
    assert_eq!((preceding(&first, 2), preceding(&first, 1)), (vec![1], vec![]), "{first:?}");
}

#[test]
fn the_rl_planner_counts_how_often_the_shield_overrode_the_policy_and_why() {
    use cimkit_core::driver::DriverModel;
    use cimkit_core::edge::EmVehicle;
    use cimkit_core::rl::planner::RlPlanner;

    // Two CAVs queued on the minor road behind an HDV that stands at the stop line, the main road
    // busy: a policy pressing on at full throttle is capped for its leader and its yield.
    let map = ulm_lehr();
    let em: Vec<EmVehicle> =
        [("W_to_E", 7u32, -6.0, 0.0), ("W_to_E", 1, -20.0, 6.0), ("W_to_N", 2, -40.0, 8.0), ("N_to_E", 8, -30.0, 8.0)]
            .iter()
            .map(|&(r, id, s, speed)| {
                let r = route(&map, r);
                let (x, y, heading) = map.tables[r].pose(s);
                let cav = id < 7;
                EmVehicle { id, x, y, heading, speed, length: 4.6, cav, route: cav.then_some(r) }
            })
            .collect();
    let mut planner = RlPlanner::new(map.clone(), DriverModel::builtin());
    assert!(planner.overrides().is_err(), "no rollout yet");
    let run = |planner: &mut RlPlanner, accel: f64| {
        planner.begin(&em, 0.0).unwrap();
        for _ in 0..40 {
            planner.step(&[0.0, accel, accel, 0.0]).unwrap();
        }
        planner.overrides().unwrap()
    };
    let (pressing, braking) = (run(&mut planner, 3.0), run(&mut planner, -6.0));
    for o in [pressing, braking] {
        assert_eq!(o.actions, 80, "two CAVs, 40 steps");
        assert_eq!(o.overridden(), o.held + o.following + o.other);
        assert!(o.cut >= 0.0);
    }
    assert!(pressing.following > 0 && pressing.overridden() > 20, "{pressing:?}");
    assert!(pressing.cut > 10.0 * braking.cut.max(0.1), "{pressing:?} / {braking:?}");
    assert!(braking.overridden() < pressing.overridden(), "{braking:?}");
}

#[test]
fn the_shielded_teacher_drives_continuous_traffic_without_collisions() {
    // The teacher presses on towards the limit; only the shield's caps keep it from hitting
    // anyone: leaders, siblings turning off, vehicles in a zone, zones claimed by other CAVs, HDVs
    // with the right of way (and a gap taken before one given up when the CAV is held up after).
    let (mut cav_steps, mut hits, mut speed) = (0usize, 0usize, 0.0);
    for seed in [3, 11, 12, 13] {
        let mut env = TrafficEnv::new(vec![ulm_lehr()], 4, TrafficConfig::default(), seed).unwrap();
        env.observe();
        for _ in 0..600 {
            let views = env.step(&env.teacher_actions()).unwrap();
            for v in &views {
                for (k, &cav) in v.cav.iter().enumerate().filter(|_| !v.done) {
                    cav_steps += cav as usize;
                    hits += (v.reward[2][k] < 0.0) as usize;
                    speed += v.reward[0][k];
                }
            }
        }
    }
    let cav_seconds = cav_steps as f64 * 0.1;
    assert!(cav_seconds > 4000.0, "{cav_seconds}");
    assert_eq!(hits, 0, "{hits} collisions in {cav_seconds} CAV-s");
    assert!(speed / cav_seconds > 0.6, "mean v / v_max {}", speed / cav_seconds);
}
