//! A traffic scene as the prediction sees it, and one step of its interactions: lane-based,
//! longitudinal (each vehicle keeps to its route's centerline). Shared by the scene prediction
//! (accelerations from MLP_acc) and the driver-model training environment (accelerations from
//! the policy being trained).
//!
//! Right of way between i and j at a conflict zone, each step:
//! - a priority assignment <j, i> makes i wait for j until j has left the zone; <i, j> lets i
//!   ignore j's static priority (j waits for i instead);
//! - otherwise the static rule: if i must yield, it decides whether it goes before j: an HDV by
//!   the gap model, a CAV towards an HDV as the simulator's CAVs do (it clears its zone a safety
//!   time before j can arrive); a CAV towards a CAV waits (their order is for the planner to
//!   assign). An HDV's "go" within `COMMIT_RANGE` of the zone is kept (who has decided does
//!   not hesitate); a CAV judges its gap again, with the simulator's smaller margins, while it
//!   can still stop; being too close to stop is kept by both. Waiting happens at the wait point
//!   (the stop line on a minor road);
//! - nobody enters a zone that a conflicting vehicle occupies, when it can still stop.
//!
//! A vehicle whose route is unknown (an HDV still on its approach) takes part in the conflicts of
//! every route it may still take: the most conflicting assumption.

use crate::driver::{acc_observation, gap_observation, AccObservation, GapObservation, Lead, Mlp};
use crate::map::conflict::ConflictKind;
use crate::map::route::LanePosition;
use crate::map::MapTables;
use crate::rules::{
    can_stop, padded, padding_hold, stands_in_padding, travel_time, turning_off_ahead, wait_point, HOLDING_SPEED,
    KEPT_GAP_MARGIN, ZONE_MARGIN,
};

/// The time a CAV keeps between clearing a zone and a prioritized vehicle arriving (the
/// simulator's `CavParams::safety_time`) [s].
pub const CAV_SAFETY_TIME: f64 = 1.0;
/// The least time between a CAV's arrival at a zone and a prioritized vehicle's for the CAV to
/// take the gap (the simulator's `CavParams::arrival_gap`) [s].
pub const CAV_ARRIVAL_GAP: f64 = 5.0;
/// Below this lead at the zone a CAV gives up a gap it took, while it can still stop (the
/// simulator's `CavParams::abort_gap`) [s].
pub const CAV_ABORT_GAP: f64 = 3.0;

/// A decision to go before a prioritized vehicle is kept once the vehicle is this close to its
/// zone [m] (the range gap decisions are learned in, `gap_data.DECISION_RANGE`).
pub const COMMIT_RANGE: f64 = 40.0;

/// Routes a vehicle may take, as a bit set over the map's routes.
pub type RouteSet = u64;

#[derive(Debug, Clone, PartialEq)]
pub struct SceneVehicle {
    pub id: u32,
    pub cav: bool,
    /// The route it drives in the prediction (its lanes, limits and curves).
    pub route: usize,
    /// Every route it may still take (the driven one included).
    pub routes: RouteSet,
    pub s: f64,
    pub v: f64,
    pub length: f64,
}

#[derive(Debug, Clone, Default, PartialEq)]
pub struct Scene {
    pub t: f64,
    pub vehicles: Vec<SceneVehicle>,
}

/// How a vehicle that must yield decides whether to go before the prioritized one.
#[derive(Debug, Clone, Copy)]
pub enum GapPolicy<'a> {
    /// MLP_gap: goes if its logit is positive.
    Model(&'a Mlp),
    /// Goes if it clears its zone `margin` seconds before j can arrive (the training teacher),
    /// and j arrives at least `arrival_gap` seconds after it (0: no such condition).
    Rule { margin: f64, arrival_gap: f64 },
}

/// How two CAVs that meet without an assignment sort out their order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CavOrder {
    /// The static rule holds and the one that must yield waits: their order is the planner's to
    /// assign (the optimization-based planner's prediction).
    Assigned,
    /// The first to claim the zone goes, the other waits until it is through: a CAV claims it
    /// when it can no longer stop before the zone braking at `CLAIM_DECEL` after the CAVs'
    /// dead time (`DEAD_TIME`) or moves within `CLAIM_RANGE` of its stop point, and one held for
    /// a claim that can no longer stop at all takes it over while the claimer still can (the RL
    /// planner's safety shield, which leaves the order to the policy's speeds).
    Claimed,
}

/// [m/s^2] A CAV that could only stop before a zone braking harder than this has claimed it.
pub const CLAIM_DECEL: f64 = 3.0;
/// [m] A CAV that moves this close to its stop point before a zone has claimed the zone, however
/// slowly (the RL shield's cap keeps it `rl::shield::STOP_MARGIN` short of that point).
pub const CLAIM_RANGE: f64 = 2.0;
/// [s] Before a commanded acceleration reaches the wheels (the CAVs' `CavParams::dead_time`,
/// rounded up): the RL shield's claims and caps count it.
pub const DEAD_TIME: f64 = 0.2;

/// [m] How much room an obstacle `gap` ahead that moves at `v` leaves to stop behind it, both
/// braking at `CLAIM_DECEL` (the RL shield's cap keeps that braking in reserve): the smaller, the
/// lower the cap it sets.
#[inline]
pub fn stopping_room(gap: f64, v: f64) -> f64 {
    gap + v * v / (2.0 * CLAIM_DECEL)
}

/// Who has priority over whom: (prioritized, yielding), vehicle indices into the scene.
pub type Assignment = (usize, usize);
/// A list of priority assignments (the paper's P).
pub type Assignments = [Assignment];

/// A list of assignments in one order, so that lists with the same entries compare equal.
pub fn normalised(mut p: Vec<Assignment>) -> Vec<Assignment> {
    p.sort_unstable();
    p
}

/// How the vehicles of a scene decide who goes first.
#[derive(Debug, Clone, Copy)]
pub struct Rules<'a> {
    pub assignments: &'a Assignments,
    /// For HDVs that must yield.
    pub gap: GapPolicy<'a>,
    pub cav_order: CavOrder,
    /// How long after its prioritized CAV has left their zone an assigned CAV still waits [s]
    /// (the planner's safety margin; the paper's is 0). In the rollout the zone counts as held
    /// until the prioritized one is its current speed times the margin past the exit: later than
    /// the margin when it speeds up, the validity check takes care of the rest.
    pub pet_margin: f64,
}

/// The evolving state of a scene.
#[derive(Debug, Clone)]
pub struct SceneState {
    pub s: Vec<f64>,
    pub v: Vec<f64>,
    pub active: Vec<bool>,
    /// committed[i] bit j: i has decided to go before j (taken a gap, or claimed the zone).
    pub committed: Vec<u64>,
    at: Vec<LanePosition>,
}

/// What vehicle i has to respect this step.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct View {
    /// The nearest of leader and stop point ([m] bumper gap, [m/s]).
    pub lead: Option<Lead>,
    /// The vehicle it is held for (at a stop point), if any.
    pub held_by: Option<usize>,
}

pub const MAX_VEHICLES: usize = 64;

impl SceneState {
    pub fn new(map: &MapTables, scene: &Scene) -> Self {
        let n = scene.vehicles.len();
        let mut st = Self {
            s: scene.vehicles.iter().map(|v| v.s).collect(),
            v: scene.vehicles.iter().map(|v| v.v).collect(),
            active: vec![true; n],
            committed: vec![0; n],
            at: Vec::with_capacity(n),
        };
        st.locate(map, scene);
        st
    }

    /// Refreshes where each vehicle is on its lanes (after moving it).
    pub fn locate(&mut self, map: &MapTables, scene: &Scene) {
        self.at.clear();
        self.at.extend(scene.vehicles.iter().zip(&self.s).map(|(veh, &s)| map.map.route(veh.route).locate(s)));
    }

    /// MLP_acc's observation of vehicle i now, with the lead it sees.
    pub fn observe(&self, map: &MapTables, scene: &Scene, i: usize, lead: Option<Lead>) -> AccObservation {
        let r = scene.vehicles[i].route;
        acc_observation(&map.tables[r], map.map.route(r).stop_line_s, self.s[i], self.v[i], lead)
    }

    /// Moves every active vehicle by one step of `dt` with accelerations `a`; vehicles past their
    /// route's end of the world become inactive.
    pub fn advance(&mut self, map: &MapTables, scene: &Scene, a: &[f64], dt: f64) {
        for (i, &ai) in a.iter().enumerate().take(self.s.len()) {
            if !self.active[i] {
                continue;
            }
            let v = self.v[i];
            let dv = (ai * dt).max(-v);
            self.s[i] += (v + 0.5 * dv) * dt;
            self.v[i] = v + dv;
            if self.s[i] > map.leave_s[scene.vehicles[i].route] {
                self.active[i] = false;
            }
        }
        self.locate(map, scene);
    }
}

/// The routes in a set, lowest first.
pub fn routes_of(set: RouteSet) -> impl Iterator<Item = usize> {
    let mut rest = set;
    std::iter::from_fn(move || {
        (rest != 0).then(|| {
            let r = rest.trailing_zeros() as usize;
            rest &= rest - 1;
            r
        })
    })
}

/// Where the (driven) routes of vehicles a and b conflict, and what an assignment <a, b> asks
/// there: a through its zone before b reaches its mark, the zone's start at a crossing and the
/// join at a merge (b may follow a into a merging zone).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairOrder {
    /// The zone on a's and on b's route [m].
    pub za: [f64; 2],
    pub zb: [f64; 2],
    pub merging: bool,
}

impl PairOrder {
    pub fn of(map: &MapTables, scene: &Scene, a: usize, b: usize) -> Option<Self> {
        let (ra, rb) = (scene.vehicles[a].route, scene.vehicles[b].route);
        map.conflict[ra][rb].map(|c| {
            let c = &map.map.conflicts[c];
            Self { za: c.zone_on(ra).unwrap(), zb: c.zone_on(rb).unwrap(), merging: c.kind == ConflictKind::Merging }
        })
    }

    /// Where a counts as through [m on a's route].
    pub fn a_through(&self) -> f64 {
        self.za[1]
    }

    /// Where b may not be before a is through [m on b's route].
    pub fn b_mark(&self) -> f64 {
        if self.merging {
            self.zb[1]
        } else {
            self.zb[0]
        }
    }
}

/// One conflict between the routes vehicles i and j may take, seen from i.
#[derive(Debug, Clone, Copy)]
pub struct PairConflict {
    pub kind: ConflictKind,
    /// The zone on i's and on j's route [m] (as the map has them; decisions pad them).
    pub zi: [f64; 2],
    pub zj: [f64; 2],
    /// The same, padded as the interaction rules use them (`rules::padded`).
    pub zi_padded: [f64; 2],
    pub zj_padded: [f64; 2],
    pub ri: usize,
    pub rj: usize,
    /// The static rule makes i yield.
    pub i_yields: bool,
}

impl PairConflict {
    /// Whether i at si and j at sj occupy the zone at once (at a merge: side by side in it).
    #[inline]
    pub fn clash(&self, si: f64, sj: f64, half: f64) -> bool {
        let (zi, zj) = (self.zi, self.zj);
        let inside = si >= zi[0] && si <= zi[1] && sj >= zj[0] && sj <= zj[1];
        match self.kind {
            ConflictKind::Crossing => inside,
            ConflictKind::Merging => inside && ((zi[1] - si) - (zj[1] - sj)).abs() < half,
        }
    }
}

/// Whether j, ahead of i on i's path at `sj_on_i`, overlaps it (`half`: half their lengths).
#[inline]
fn overlaps(si: f64, sj_on_i: f64, half: f64) -> bool {
    sj_on_i >= si && sj_on_i - si < half - 0.05
}

/// The first of a step's `clashes` (see `interact_noting_clashes`: pairs of active vehicles
/// that occupy one conflict zone at once, collision-free being defined on zones, or overlap on a
/// shared lane) that a maneuver answers for: two CAVs, or a CAV of `involved` (a bit set of
/// vehicles with assignments) and anyone. What humans do among themselves, or with a CAV that
/// keeps to the rules, no maneuver changes.
pub fn first_answered(scene: &Scene, clashes: &[(usize, usize)], involved: u64) -> Option<(usize, usize)> {
    let vs = &scene.vehicles;
    let answers = |k: usize| vs[k].cav && involved & (1u64 << k) != 0;
    clashes.iter().copied().find(|&(i, j)| (vs[i].cav && vs[j].cav) || answers(i) || answers(j))
}

/// What does not change while a scene is rolled out: which pairs of vehicles can meet where.
/// Built once per scene and shared by every candidate's prediction.
#[derive(Debug, Clone, Default)]
pub struct SceneIndex {
    n: usize,
    /// pairs[i * n + j]: conflicts of i with j.
    pairs: Vec<Vec<PairConflict>>,
    /// shares[i * n + j]: j's route has a lane of i's (j can be i's leader or follower).
    shares: Vec<bool>,
    /// neighbours[i]: the vehicles that share a lane or a conflict with i; no one else can
    /// affect it.
    neighbours: Vec<Vec<usize>>,
    wait: Vec<f64>,
}

impl SceneIndex {
    pub fn new(map: &MapTables, scene: &Scene) -> Self {
        let vs = &scene.vehicles;
        let n = vs.len();
        let mut out = Self {
            n,
            pairs: vec![Vec::new(); n * n],
            shares: vec![false; n * n],
            neighbours: vec![Vec::new(); n],
            wait: Vec::new(),
        };
        out.wait = vs.iter().map(|v| wait_point(map, v.route, v.length)).collect();
        for i in 0..n {
            for j in 0..n {
                if i == j {
                    continue;
                }
                let lanes_i = &map.map.route(vs[i].route).lanes;
                out.shares[i * n + j] =
                    routes_of(vs[j].routes).any(|r| map.map.route(r).lanes.iter().any(|l| lanes_i.contains(l)));
                for ri in routes_of(vs[i].routes) {
                    for rj in routes_of(vs[j].routes) {
                        if let Some(ci) = map.conflict[ri][rj] {
                            let c = &map.map.conflicts[ci];
                            let (zi, zj) = (c.zone_on(ri).unwrap(), c.zone_on(rj).unwrap());
                            out.pairs[i * n + j].push(PairConflict {
                                kind: c.kind,
                                zi,
                                zj,
                                zi_padded: padded(zi),
                                zj_padded: padded(zj),
                                ri,
                                rj,
                                i_yields: c.yielding == ri,
                            });
                        }
                    }
                }
                if out.shares[i * n + j] || !out.pairs[i * n + j].is_empty() {
                    out.neighbours[i].push(j);
                }
            }
        }
        out
    }

    #[inline]
    pub fn shares(&self, i: usize, j: usize) -> bool {
        self.shares[i * self.n + j]
    }

    #[inline]
    /// Where vehicle i waits when it must yield (`rules::wait_point`).
    pub fn wait(&self, i: usize) -> f64 {
        self.wait[i]
    }

    /// The vehicles that share a lane or a conflict with i.
    pub fn neighbours(&self, i: usize) -> &[usize] {
        &self.neighbours[i]
    }

    pub fn conflicts(&self, i: usize, j: usize) -> &[PairConflict] {
        &self.pairs[i * self.n + j]
    }
}

/// The nearest vehicle ahead of i on its path, and the bumper gap to it [m].
pub fn leader(map: &MapTables, scene: &Scene, index: &SceneIndex, st: &SceneState, i: usize) -> Option<(usize, f64)> {
    let (vs, si) = (&scene.vehicles, st.s[i]);
    index.neighbours[i]
        .iter()
        .filter(|&&j| st.active[j] && index.shares(i, j))
        .filter_map(|&j| {
            on_path(map, scene, st, i, j)
                .filter(|&sj| sj > si)
                .map(|sj| (j, sj - si - 0.5 * (vs[i].length + vs[j].length)))
        })
        .min_by(|a, b| a.1.total_cmp(&b.1))
}

/// Where j is on i's path, if it is on one of i's lanes now.
#[inline]
fn on_path(map: &MapTables, scene: &Scene, st: &SceneState, i: usize, j: usize) -> Option<f64> {
    map.on_route(scene.vehicles[i].route, scene.vehicles[j].route, st.at[j])
}

/// Computes every vehicle's view for this step (into `out`), updating gap commitments.
pub fn interact(
    map: &MapTables,
    scene: &Scene,
    index: &SceneIndex,
    st: &mut SceneState,
    rules: Rules<'_>,
    out: &mut Vec<View>,
) {
    interact_noting_clashes(map, scene, index, st, rules, out, None);
}

/// `interact`, and with `clashes`, every pair (i, j) of active vehicles that occupy one conflict
/// zone at once or overlap on a shared lane, by i and then i's neighbours: the prediction checks
/// the state it computes the views of in the same pass (`first_answered` picks from them).
pub fn interact_noting_clashes(
    map: &MapTables,
    scene: &Scene,
    index: &SceneIndex,
    st: &mut SceneState,
    rules: Rules<'_>,
    out: &mut Vec<View>,
    mut clashes: Option<&mut Vec<(usize, usize)>>,
) {
    if let Some(c) = clashes.as_deref_mut() {
        c.clear();
    }
    let Rules { assignments, gap, cav_order, pet_margin } = rules;
    out.clear();
    out.resize(scene.vehicles.len(), View::default());
    for (i, out_i) in out.iter_mut().enumerate() {
        if !st.active[i] {
            continue;
        }
        let vi_ = &scene.vehicles[i];
        let (si, vi) = (st.s[i], st.v[i]);
        let stoppable = |stop_s: f64| can_stop(si, vi, stop_s);
        let wait = index.wait[i];
        let mut view = View::default();
        // The prediction's drivers heed the nearest obstacle; the RL shield's cap the most binding
        // one, so that a leader moving ahead does not hide a stop point behind it.
        let binding = |gap: f64, v: f64| if cav_order == CavOrder::Claimed { stopping_room(gap, v) } else { gap };
        let mut keep = |gap: f64, v: f64, by: Option<usize>| {
            if view.lead.is_none_or(|l| binding(gap, v) < binding(l.gap, l.v)) {
                view = View { lead: Some(Lead { gap, v }), held_by: by };
            }
        };
        for &j in &index.neighbours[i] {
            if !st.active[j] {
                continue;
            }
            let vj_ = &scene.vehicles[j];
            let half = 0.5 * (vi_.length + vj_.length);
            let sj = st.s[j];
            if index.shares(i, j) {
                if let Some(sj_on_i) = on_path(map, scene, st, i, j) {
                    if sj_on_i > si {
                        keep(sj_on_i - si - half, st.v[j], None);
                    }
                    if let Some(c) = clashes.as_deref_mut().filter(|_| overlaps(si, sj_on_i, half)) {
                        c.push((i, j));
                    }
                    continue; // on our path: a leader or behind us, never a conflict
                }
                // A sibling that turned off our approach still sticks into our path until it has
                // cleared the diverge, as the simulator's drivers see it (`sim::interaction`).
                if turning_off_ahead(map, vi_.route, vj_.route, si, sj, st.at[j].slot) {
                    keep(sj - si - half, st.v[j], None);
                }
            }
            let held_after = if assignments.contains(&(j, i)) { st.v[j] * pet_margin } else { 0.0 };
            for pc in index.conflicts(i, j) {
                if let Some(c) = clashes.as_deref_mut().filter(|_| j > i && pc.clash(si, sj, half)) {
                    c.push((i, j));
                }
                let (zi, zj) = (pc.zi_padded, pc.zj_padded);
                if si > zi[1] || sj > zj[1] + held_after {
                    continue; // one of us is through
                }
                let static_yield = pc.i_yields && !assignments.contains(&(i, j));
                // Between CAVs the order is the planner's to assign: without an assignment, the
                // prediction does not count on a CAV taking a gap in front of another.
                let forced = assignments.contains(&(j, i)) || (static_yield && vi_.cav && vj_.cav);
                let by_claim = cav_order == CavOrder::Claimed && vi_.cav && vj_.cav;
                // The simulator's rules (`sim::interaction`): one standing in the padding that must
                // let us go first is not inside, and one creeping there waits for the one it lets
                // go first. The RL shield still takes the first as inside (a driver who has taken
                // its gap goes: two collisions in its test otherwise), and CAVs' claims settle who
                // goes between CAVs.
                let i_yields = forced || static_yield;
                let shield = cav_order == CavOrder::Claimed;
                let j_inside = sj >= zj[0] && (i_yields || shield || !stands_in_padding(sj, st.v[j], zj[0]));
                if pc.kind == ConflictKind::Merging && j_inside && zj[1] - sj < zi[1] - si {
                    keep((zi[1] - si) - (zj[1] - sj) - half, st.v[j], None);
                    continue;
                }
                let in_padding = padding_hold(si, vi, zi[0]).filter(|_| !by_claim);
                if j_inside {
                    if si < zi[0] && stoppable(zi[0] - ZONE_MARGIN) {
                        keep(zi[0] - ZONE_MARGIN - si, 0.0, Some(j));
                    } else if let Some(hold) = in_padding.filter(|_| i_yields) {
                        keep(hold - si, 0.0, Some(j));
                    }
                    continue;
                }
                if by_claim {
                    if st.committed[i] & (1u64 << j) != 0 {
                        continue; // ours
                    }
                    if st.committed[j] & (1u64 << i) == 0 {
                        let d = zi[0] - ZONE_MARGIN - si;
                        // The dead time counts, and one that starts to move from just before its
                        // stop point claims at once: else two CAVs released there together (the
                        // shield holds them STOP_MARGIN short) both creep past the point where
                        // either could still stop for the other's claim.
                        let starts_at_the_zone = d < CLAIM_RANGE && vi >= HOLDING_SPEED;
                        if d <= 0.0 || starts_at_the_zone || vi * DEAD_TIME + vi * vi / (2.0 * CLAIM_DECEL) > d {
                            st.committed[i] |= 1u64 << j;
                        }
                        continue; // unclaimed: free to go on
                    }
                    // j claimed it first: wait for j (below).
                } else if !i_yields {
                    continue;
                }
                let stop_at = [wait, zi[0] - ZONE_MARGIN]
                    .into_iter()
                    .find(|&x| stoppable(x))
                    .unwrap_or(in_padding.unwrap_or(zi[0] - ZONE_MARGIN));
                if !stoppable(stop_at) {
                    if by_claim && can_stop(sj, st.v[j], zj[0] - ZONE_MARGIN) {
                        // Held for j's claim, i can no longer stop: j, which still can, waits
                        // for i instead (else both go).
                        st.committed[j] &= !(1u64 << i);
                        st.committed[i] |= 1u64 << j;
                    }
                    continue; // committed: too close to stop
                }
                if !(forced || by_claim) {
                    let taken = st.committed[i] & (1u64 << j) != 0;
                    // A CAV judges a gap it took again while it can still stop, as the
                    // simulator's CAVs do (one held up after taking it must not go on a gap
                    // that closed meanwhile); a human who has decided does not hesitate.
                    let policy = match (vi_.cav, taken) {
                        (false, true) => continue,
                        (false, false) => gap,
                        (true, false) => GapPolicy::Rule { margin: CAV_SAFETY_TIME, arrival_gap: CAV_ARRIVAL_GAP },
                        (true, true) => GapPolicy::Rule { margin: KEPT_GAP_MARGIN, arrival_gap: CAV_ABORT_GAP },
                    };
                    let goes = match policy {
                        GapPolicy::Model(mlp) => {
                            let d_stop_j = map.map.route(pc.rj).stop_line_s - sj;
                            let o: GapObservation = gap_observation(zi[1] - si, vi, st.v[j], d_stop_j);
                            mlp.forward(&o) > 0.0
                        }
                        GapPolicy::Rule { margin, arrival_gap } => {
                            let table = &map.tables[pc.ri];
                            let limit = table.speed_limit[table.index(zi[1])];
                            let t_clear_i = travel_time(zi[1] - si, vi, 1.5, limit);
                            let t_arrive_j = map.time_to(pc.rj, sj, st.v[j], zj[0]);
                            t_clear_i + margin <= t_arrive_j
                                && (arrival_gap <= 0.0
                                    || st.v[j] < HOLDING_SPEED
                                    || t_arrive_j - travel_time(zi[0] - si, vi, 1.5, limit) >= arrival_gap)
                        }
                    };
                    if goes {
                        // Far out, a gap is only judged, not yet taken: judged again next step.
                        if zi[0] - si < COMMIT_RANGE {
                            st.committed[i] |= 1u64 << j;
                        }
                        continue;
                    }
                    st.committed[i] &= !(1u64 << j);
                }
                keep(stop_at - si, 0.0, Some(j));
            }
        }
        *out_i = view;
    }
    if cav_order == CavOrder::Claimed {
        break_circles_of_claims(scene, index, st, out);
    }
}

/// Standing CAVs each held for the next one's claim, the last for the first's, would stand for
/// good (a circle of claims). The one with the smallest id among those whose claimer has not
/// reached their zone takes the claim over from it: it goes, the others stay held (the
/// simulator's drivers break their circles of waits by the smallest id too).
fn break_circles_of_claims(scene: &Scene, index: &SceneIndex, st: &mut SceneState, views: &[View]) {
    // held[i]: the CAV whose claim i stands for, where that one stands too.
    let held: Vec<Option<usize>> = (0..views.len())
        .map(|i| {
            let j = views[i].held_by?;
            let cavs = scene.vehicles[i].cav && scene.vehicles[j].cav;
            let claimed = st.committed[j] & (1u64 << i) != 0;
            (cavs && claimed && st.v[i] < HOLDING_SPEED && st.v[j] < HOLDING_SPEED).then_some(j)
        })
        .collect();
    for first in (0..held.len()).filter(|&i| held[i].is_some()) {
        let mut circle = vec![first];
        while let Some(next) = held[*circle.last().unwrap()] {
            if circle.contains(&next) {
                break; // back at `first`, or in a circle `first` only leads into
            }
            circle.push(next);
        }
        let closed = circle.len() > 1 && held[*circle.last().unwrap()] == Some(first);
        if !closed || circle.iter().any(|&i| i < first) {
            continue; // no circle through `first`, or one found already from its smallest index
        }
        let outside = |i: usize, j: usize| index.conflicts(i, j).iter().all(|pc| st.s[j] < pc.zj_padded[0]);
        let taker = circle
            .iter()
            .filter_map(|&i| held[i].filter(|&j| outside(i, j)).map(|j| (scene.vehicles[i].id, i, j)))
            .min();
        if let Some((_, i, j)) = taker {
            st.committed[j] &= !(1u64 << i);
            st.committed[i] |= 1u64 << j;
        }
    }
}
