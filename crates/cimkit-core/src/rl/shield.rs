//! The RL planner's safety shield: the policy's acceleration for a CAV is capped by what keeps it
//! able to stop, braking comfortably, behind its leader, before every stop point its interactions
//! give it and within the speed limits ahead. The stop points come from the prediction's
//! interaction rules (`predict::interact`) with one change between CAVs: whoever claims a
//! conflict zone first goes (`CavOrder::Claimed`), so the order in which CAVs cross is the
//! policy's, made by the speeds it chooses, while towards HDVs the static right of way holds
//! (a CAV never takes an HDV's priority). The same shield runs in the training environment and in
//! the planner's rollout; how much it had to cut is a reward term, so the policy learns to drive
//! without it.

use crate::driver::Lead;
use crate::map::MapTables;
use crate::rules::{turning_off_ahead, HARD_BRAKE};
use crate::scene::{
    interact, stopping_room, CavOrder, GapPolicy, Rules, Scene, SceneIndex, SceneState, View, CLAIM_DECEL, DEAD_TIME,
};

/// [m/s^2] The braking the cap keeps in reserve (the claims' too, and the order in which the
/// views' obstacles bind, `scene::stopping_room`).
pub const SHIELD_DECEL: f64 = CLAIM_DECEL;
/// [s] How fast the cap pulls the speed down to the safe one.
pub const SHIELD_TAU: f64 = 0.5;
/// [m] Left free before a stop point or the leader's rear.
pub const STOP_MARGIN: f64 = 2.0;
/// The reference speed profile as the shield enforces it.
pub const SPEED_TOLERANCE: f64 = 1.05;
pub const ACCEL_MAX: f64 = crate::driver::ACCEL_RANGE[1];
/// [m/s^2] The teacher's free-road acceleration (IDM's a).
const TEACHER_ACCEL: f64 = 1.5;

/// This step's views (`views`, updated claims in `st`) and every vehicle's cap (0 for inactive
/// ones); `gap` decides for the HDVs of a prediction.
pub fn caps(
    map: &MapTables,
    scene: &Scene,
    index: &SceneIndex,
    st: &mut SceneState,
    gap: GapPolicy<'_>,
    views: &mut Vec<View>,
    period: f64,
) -> Vec<f64> {
    interact(
        map,
        scene,
        index,
        st,
        Rules { assignments: &[], gap, cav_order: CavOrder::Claimed, pet_margin: 0.0 },
        views,
    );
    let vs = &scene.vehicles;
    (0..vs.len())
        .map(|i| {
            if !st.active[i] {
                return 0.0;
            }
            // A vehicle that turned off our approach still sticks into our path for a while
            // (as the simulator's drivers see it, `sim::interaction::perceive`): a leader too,
            // where it binds more than the view's obstacle.
            for j in 0..vs.len() {
                let (ri, rj, sj) = (vs[i].route, vs[j].route, st.s[j]);
                if st.active[j] && turning_off_ahead(map, ri, rj, st.s[i], sj, map.map.route(rj).lane_slot(sj)) {
                    let gap = sj - st.s[i] - 0.5 * (vs[i].length + vs[j].length);
                    if views[i].lead.is_none_or(|l| stopping_room(gap, st.v[j]) < stopping_room(l.gap, l.v)) {
                        views[i] = View { lead: Some(Lead { gap, v: st.v[j] }), held_by: None };
                    }
                }
            }
            cap(map, vs[i].route, st.s[i], st.v[i], views[i].lead, period)
        })
        .collect()
}

/// The highest acceleration for one action period of a vehicle at `s` with speed `v` on `route`,
/// with `lead` the most binding of leader and stop point.
pub fn cap(map: &MapTables, route: usize, s: f64, v: f64, lead: Option<Lead>, period: f64) -> f64 {
    let b = SHIELD_DECEL;
    // The reference profile keeps to the limits and slows for curves ahead in time.
    let mut v_safe = map.ref_speed[route][map.tables[route].index(s)] * SPEED_TOLERANCE;
    if let Some(l) = lead {
        // Stop behind it even if it brakes at b too (the room by which the views rank their
        // obstacles); what the next period and the dead time drive is gone.
        let room = stopping_room(l.gap - STOP_MARGIN - v * (period + DEAD_TIME), l.v);
        v_safe = v_safe.min((2.0 * b * room.max(0.0)).sqrt());
    }
    ((v_safe - v) / SHIELD_TAU).clamp(-HARD_BRAKE, ACCEL_MAX)
}

/// The demonstrations' driver: IDM's free-road acceleration towards the reference profile, within
/// the cap.
pub fn teacher(map: &MapTables, route: usize, s: f64, v: f64, cap: f64) -> f64 {
    let ratio = v / map.ref_speed[route][map.tables[route].index(s)].max(0.1);
    (TEACHER_ACCEL * (1.0 - ratio.powi(4))).min(cap)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::builtin::builtin_map;
    use crate::scene::{SceneVehicle, CLAIM_RANGE};

    /// One side of the meeting: distance to the zone [m], speed [m/s], CAV or not.
    type Side = (f64, f64, bool);

    /// nu (vehicle 1, a CAV on E->W, which yields to N->E here) near its crossing with N->E, and
    /// vehicle 0 on N->E (the main road); `taken` (i, j): i has claimed the zone or taken the gap
    /// before j. Returns (views, caps, commitments) after `steps` shield steps.
    fn meeting(other: Side, nu: (f64, f64), taken: &[(usize, usize)], steps: usize) -> (Vec<View>, Vec<f64>, Vec<u64>) {
        let map = MapTables::new(builtin_map("ulm-lehr").unwrap());
        let r = |id: &str| map.map.routes.iter().position(|x| x.id == id).unwrap();
        let (ew, ne) = (r("E_to_W"), r("N_to_E"));
        let c = &map.map.conflicts[map.conflict[ew][ne].unwrap()];
        let (z_ew, z_ne) = (c.zone_on(ew).unwrap()[0], c.zone_on(ne).unwrap()[0]);
        let veh = |id, route, s, v, cav| SceneVehicle { id, cav, route, routes: 1 << route, s, v, length: 4.6 };
        let scene = Scene {
            t: 0.0,
            vehicles: vec![veh(0, ne, z_ne - other.0, other.1, other.2), veh(1, ew, z_ew - nu.0, nu.1, true)],
        };
        let index = SceneIndex::new(&map, &scene);
        let mut st = SceneState::new(&map, &scene);
        for &(a, b) in taken {
            st.committed[a] |= 1 << b;
        }
        let (mut views, mut out) = (Vec::new(), Vec::new());
        let rule = GapPolicy::Rule { margin: 1.0, arrival_gap: 0.0 };
        for _ in 0..steps {
            out = caps(&map, &scene, &index, &mut st, rule, &mut views, 0.1);
        }
        (views, out, st.committed)
    }

    /// The other vehicle 15 m from the zone at 8 m/s; two shield steps.
    fn meet(nu_to_zone: f64, nu_speed: f64, other_is_cav: bool) -> (Vec<View>, Vec<f64>) {
        let (views, caps, _) = meeting((15.0, 8.0, other_is_cav), (nu_to_zone, nu_speed), &[], 2);
        (views, caps)
    }

    #[test]
    fn between_cavs_whoever_claims_the_zone_first_goes_even_against_the_right_of_way() {
        // nu is 6 m out at 8 m/s: it could stop only braking at 5.3 m/s^2, so it has claimed the
        // zone; the main-road CAV, 15 m out, must let it through.
        let (views, caps) = meet(6.0, 8.0, true);
        assert_eq!(views[0].held_by, Some(1));
        assert!(views[0].lead.unwrap().v == 0.0 && caps[0] < 1.0, "{views:?} {caps:?}");
        assert!(views[1].lead.is_none(), "{views:?}");
        // 30 m out at 5 m/s nu has claimed nothing and nobody is held: the speeds decide.
        let (views, _) = meet(30.0, 5.0, true);
        assert!(views.iter().all(|v| v.held_by.is_none()), "{views:?}");
    }

    #[test]
    fn a_cav_claims_the_zone_once_it_could_stop_only_braking_harder_after_the_dead_time_or_moves_off_at_it() {
        // How far out nu first claims (bisected) at two speeds: the claim distance grows by the
        // dead time's drive as well as the braking distance at CLAIM_DECEL (without the dead time
        // two CAVs creeping up to a zone could both pass their last stop point first).
        let claimed_from = |v: f64| {
            let (mut near, mut far) = (0.0, 30.0);
            for _ in 0..16 {
                let out = 0.5 * (near + far);
                if meeting((60.0, 8.0, true), (out, v), &[], 1).2[1] & 1 != 0 {
                    near = out;
                } else {
                    far = out;
                }
            }
            near
        };
        let (slow, fast) = (claimed_from(4.0), claimed_from(8.0));
        let expected = (8.0 - 4.0) * DEAD_TIME + (64.0 - 16.0) / (2.0 * CLAIM_DECEL);
        assert!((fast - slow - expected).abs() < 0.01, "{slow} {fast} {expected}");
        // Standing, it claims only past its stop point; moving off, within CLAIM_RANGE of it
        // (two CAVs released together there would otherwise both creep on).
        let (standing, moving_off) = (claimed_from(0.0), claimed_from(0.2));
        assert!((moving_off - standing - CLAIM_RANGE).abs() < 0.01, "{standing} {moving_off}");
    }

    #[test]
    fn a_stop_point_behind_a_leader_binds_the_cap_where_it_leaves_less_room() {
        // nu (1), 12 m before its crossing with N->E at 10 m/s, is held for the main-road CAV's
        // claim (0); its leader (2) drives 10 m ahead at 10 m/s. The leader is nearer, but the stop
        // point leaves less room to stop: the cap brakes for the stop point (the collisions of
        // docs/rl.md, where the leader turned off and the stop point was left too late).
        let map = MapTables::new(builtin_map("ulm-lehr").unwrap());
        let r = |id: &str| map.map.routes.iter().position(|x| x.id == id).unwrap();
        let (ew, ne) = (r("E_to_W"), r("N_to_E"));
        let c = &map.map.conflicts[map.conflict[ew][ne].unwrap()];
        let (z_ew, z_ne) = (c.zone_on(ew).unwrap()[0], c.zone_on(ne).unwrap()[0]);
        let veh = |id, route, s, v| SceneVehicle { id, cav: true, route, routes: 1 << route, s, v, length: 4.6 };
        let scene = Scene {
            t: 0.0,
            vehicles: vec![veh(0, ne, z_ne - 15.0, 8.0), veh(1, ew, z_ew - 12.0, 10.0), veh(2, ew, z_ew - 2.0, 10.0)],
        };
        let index = SceneIndex::new(&map, &scene);
        let mut st = SceneState::new(&map, &scene);
        st.committed[0] |= 1 << 1;
        let mut views = Vec::new();
        let rule = GapPolicy::Rule { margin: 1.0, arrival_gap: 0.0 };
        let out = caps(&map, &scene, &index, &mut st, rule, &mut views, 0.1);
        let stop = views[1].lead.unwrap();
        assert_eq!((views[1].held_by, stop.v), (Some(0), 0.0), "{views:?}");
        let behind_the_leader = cap(&map, ew, z_ew - 12.0, 10.0, Some(Lead { gap: 10.0 - 4.6, v: 10.0 }), 0.1);
        assert!(out[1] < behind_the_leader - 1.0, "{} against {behind_the_leader}", out[1]);
    }

    #[test]
    fn towards_an_hdv_the_right_of_way_holds() {
        // Where nobody was held between CAVs (above), the CAV stops for the HDV.
        let (views, caps) = meet(30.0, 5.0, false);
        assert_eq!(views[1].held_by, Some(0), "{views:?}");
        let stop = views[1].lead.unwrap();
        assert!(stop.v == 0.0 && stop.gap < 30.0, "{stop:?}");
        assert!(caps[1] > 0.0, "still far enough to brake comfortably later: {caps:?}");
    }

    #[test]
    fn a_cav_held_up_after_taking_a_gap_before_an_hdv_gives_it_up_while_it_can_stop() {
        // nu took the gap in front of the HDV on the main road, then stood 3 m before the zone
        // (held for someone else). With the HDV 15 m out at 8 m/s the gap has closed: it waits.
        // With the HDV 60 m out it still has the gap and keeps it.
        for (hdv_out, keeps) in [(15.0, false), (60.0, true)] {
            let (views, _, taken) = meeting((hdv_out, 8.0, false), (3.0, 0.0), &[(1, 0)], 1);
            assert_eq!(taken[1] & 1 != 0, keeps, "HDV {hdv_out} m out: {views:?}");
            assert_eq!(views[1].held_by, (!keeps).then_some(0), "HDV {hdv_out} m out: {views:?}");
        }
    }

    #[test]
    fn a_cav_that_can_no_longer_stop_for_a_claim_takes_the_zone_from_one_that_still_can() {
        // The main-road CAV claimed the zone; nu, 1 m out at 6 m/s, can no longer stop for it,
        // while the claimer, 15 m out at 8 m/s, still can: it waits for nu instead of both going.
        let (views, _, taken) = meeting((15.0, 8.0, true), (1.0, 6.0), &[(0, 1)], 2);
        assert_eq!((taken[0] & 2, taken[1] & 1), (0, 1), "{taken:?}");
        assert_eq!(views[0].held_by, Some(1), "{views:?}");
        // Where the claimer can no longer stop either, the claim stays its own.
        let (_, _, taken) = meeting((3.0, 8.0, true), (1.0, 6.0), &[(0, 1)], 1);
        assert_eq!(taken[0] & 2, 2, "{taken:?}");
    }

    #[test]
    fn the_cap_keeps_room_to_stop_behind_the_leader_and_to_the_speed_profile() {
        let map = MapTables::new(builtin_map("ulm-lehr").unwrap());
        let limit = map.ref_speed[0][map.tables[0].index(-100.0)];
        assert_eq!(cap(&map, 0, -100.0, 0.5 * limit, None, 0.1), ACCEL_MAX);
        assert!(cap(&map, 0, -100.0, 1.2 * limit, None, 0.1) < 0.0);
        let stopped = Some(Lead { gap: 10.0, v: 0.0 });
        assert!(cap(&map, 0, -100.0, 10.0, stopped, 0.1) <= -HARD_BRAKE + 1e-9, "needs more than it has");
        assert!(cap(&map, 0, -100.0, 0.0, Some(Lead { gap: 1.0, v: 0.0 }), 0.1) <= 0.0, "no creeping into it");
        assert!(cap(&map, 0, -100.0, 5.0, Some(Lead { gap: 30.0, v: 5.0 }), 0.1) > 0.0, "a moving leader far ahead");
    }
}
