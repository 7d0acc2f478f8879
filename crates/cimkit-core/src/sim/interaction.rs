//! What one vehicle must respect this step, from a snapshot of all: vehicles ahead on its path
//! (same lane, a sibling that has just turned off, a merging vehicle closer to the join) and stop
//! points from the right of way. Shared by HDVs and CAVs; they differ in what they see and how
//! they judge gaps.
//!
//! Right of way at a conflict zone where `i` must yield to `j`:
//! - `j` has left its zone: nothing to do.
//! - `j` is inside its zone: `i` waits.
//! - otherwise `i` may go if it clears its zone before `j` can arrive (with a safety time, and for
//!   humans a critical gap that shrinks with waiting), or if `j` will have cleared before `i`
//!   arrives. Otherwise `i` waits at its wait point: the stop line on a minor road, just before
//!   its first conflict zone on the main road.
//!
//! Everyone, also with priority, waits before a zone that a conflicting vehicle occupies, when it
//! can still stop. Routes of others are unknown until they leave their approach lane: until then
//! every route of that approach is assumed (the most conflicting one counts), except that a
//! vehicle queued behind one that a maneuver lets us go before cannot come first on its route,
//! and that two vehicles standing at the junction see each other's indicator.

use super::params::VehicleKind;
use super::state::Vehicles;
use crate::map::route::LanePosition;
use crate::map::MapTables;
use crate::rules::{
    can_stop, can_stop_braking, padding_hold, stands_in_padding, travel_time, turning_off_ahead, wait_point,
    HOLDING_SPEED, KEPT_GAP_MARGIN, ZONE_MARGIN,
};
// A bit set's members, lowest first (the scene's route sets are bit sets too).
use crate::scene::routes_of;

/// Vehicles further apart than this do not interact [m]: at urban speeds the IDM term of a
/// leader this far ahead is about 1 % of the acceleration, and no conflict is that close in time.
pub const INTERACTION_RANGE: f64 = 250.0;
/// A vehicle standing this close to its entry [m] shows its route by its indicator to one
/// standing at the junction too.
pub const INDICATOR_RANGE: f64 = 30.0;
/// Humans on the minor road see the junction only from this far before the entry [m].
pub const VIEW_DISTANCE: f64 = 2.0;

/// Something to keep behind: bumper gap [m] and its speed along our path [m/s].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Obstacle {
    pub gap: f64,
    pub v: f64,
    /// A stop point (v = 0), not a vehicle.
    pub stop: bool,
    /// For a stop point: how long it is predicted to hold [s] (infinity: until further notice).
    /// Humans treat every stop point as holding; CAVs plan with the prediction.
    pub release: f64,
}

impl Obstacle {
    pub fn vehicle(gap: f64, v: f64) -> Self {
        Self { gap, v, stop: false, release: f64::INFINITY }
    }
}

/// How one vehicle judges gaps.
#[derive(Debug, Clone, Copy)]
pub struct GapJudgement {
    /// Acceleration it assumes for itself while crossing [m/s^2].
    pub accel: f64,
    /// Time kept between clearing the zone and the other arriving [s].
    pub safety_time: f64,
    /// Time kept after a vehicle of `must_follow` has left the zone [s] (CAVs only).
    pub follow_time: f64,
    /// Human critical gap, already reduced by impatience [s] (0 for CAVs).
    pub critical_gap: f64,
    /// CAVs: the least time between its own arrival at the zone and j's for taking the gap,
    /// and below which an accepted gap is given up while it can still stop [s] (0: none).
    pub arrival_gap: f64,
    pub abort_gap: f64,
    /// Vehicles it must let go first / it goes before, by maneuver (CAVs only).
    pub must_follow: [Option<u32>; 2],
    pub goes_before: [Option<u32>; 2],
    /// CAVs: the hardest braking a CAV plans with [m/s^2]; one of `goes_before` that could stop
    /// before their zone only braking harder is not stopping for us.
    pub planned_braking: f64,
}

/// Per-vehicle memory of accepted gaps, so a decision is not dropped for a hair.
#[derive(Debug, Clone, Default)]
pub struct YieldMemory {
    pub accepted: Vec<u32>,
    /// Whether the vehicle is held at a stop point this step (for impatience).
    pub waiting: bool,
    /// Whom it waits for this step (read by the others next step, `breaks_circle`).
    waits: Vec<Wait>,
    scratch: Vec<u32>,
    holds: Vec<(f64, f64)>,
    visit: Vec<u64>,
}

/// One vehicle another waits for: a leader, a vehicle in a zone they share, or one it yields to
/// (`yields`: the only kind of wait a driver may give up, see `breaks_circle`).
#[derive(Debug, Clone, Copy)]
struct Wait {
    id: u32,
    yields: bool,
}

/// Per-step view of where each vehicle is on its route's lanes, and a memo of the times each
/// vehicle needs to reach and to clear each conflict zone: they depend on the vehicle and the
/// zone alone, not on who asks, so every pair that meets at a zone shares them.
#[derive(Default)]
pub struct Placement {
    pub at: Vec<LanePosition>,
    /// [vehicle][conflict][side]: (as the prioritized one: clear by profile, arrive), (as the
    /// yielding one: clear, arrive), NaN until computed.
    memo: Vec<[f64; 4]>,
    conflicts: usize,
    relevant: Relevant,
    /// [vehicle]: whom it waited for last step.
    waits: Vec<Vec<Wait>>,
    /// [vehicle id]: its index this step (u32::MAX: none).
    index_of: Vec<u32>,
    /// Look at every vehicle, as before the relevance sets (tests compare the two).
    #[cfg(test)]
    pub(crate) everyone: bool,
}

/// Who can matter to whom this step, as bit sets over vehicle indices (`words` u64 per set): a
/// superset of the vehicles for which `perceive`'s pair body does anything, so the pair loop
/// visits only those, still in index order (obstacles come in the same order as over all).
#[derive(Default)]
struct Relevant {
    words: usize,
    /// [lane]: the vehicles on that lane (followed by whoever drives it).
    on_lane: Vec<u64>,
    /// [route]: vehicles on a sibling route that have left the shared approach lane.
    turned_off: Vec<u64>,
    /// [route]: vehicles on a route it yields to by the static rule, not through their zone.
    yielded_to: Vec<u64>,
    /// [route]: vehicles inside a zone they share with it (everyone waits for those).
    in_zone: Vec<u64>,
    /// [route]: vehicles on a conflicting route, not through their zone (a maneuver may make
    /// a CAV yield to any of them).
    conflicting: Vec<u64>,
}

impl Relevant {
    fn refresh(&mut self, map: &MapTables, veh: &Vehicles, at: &[LanePosition]) {
        let (n, routes) = (veh.len(), map.tables.len());
        self.words = n.div_ceil(64);
        let w = self.words;
        for set in [&mut self.turned_off, &mut self.yielded_to, &mut self.in_zone, &mut self.conflicting] {
            set.clear();
            set.resize(routes * w, 0);
        }
        self.on_lane.clear();
        self.on_lane.resize(map.map.lanes.len() * w, 0);
        for (j, at_j) in at.iter().enumerate().take(n) {
            let (bit, word) = (1u64 << (j % 64), j / 64);
            let (rj, sj) = (veh.route[j], veh.s[j]);
            self.on_lane[at_j.lane * w + word] |= bit;
            let candidates: &[usize] = if at_j.slot == 0 { &map.siblings[rj] } else { std::slice::from_ref(&rj) };
            if at_j.slot > 0 {
                for &r in map.siblings[rj].iter().filter(|&&r| r != rj) {
                    self.turned_off[r * w + word] |= bit;
                }
            }
            for &rc in candidates {
                for (r, pz) in map.pair_zones_with(rc) {
                    // pz is route r's view: `theirs` is the zone on rc.
                    if sj > pz.theirs[1] {
                        continue;
                    }
                    self.conflicting[r * w + word] |= bit;
                    if pz.we_yield {
                        self.yielded_to[r * w + word] |= bit;
                    }
                    if sj >= pz.theirs[0] {
                        self.in_zone[r * w + word] |= bit;
                    }
                }
            }
        }
    }

    /// The vehicles that vehicle i on route `ri` must look at, into `out`: those on its lanes,
    /// siblings turned off, and unless it cannot see the junction yet, those of its conflicts
    /// that can hold it (all of them when a maneuver may make it yield to anyone).
    fn of(&self, map: &MapTables, ri: usize, occluded: bool, any_conflict: bool, out: &mut Vec<u64>) {
        let w = self.words;
        out.clear();
        out.extend_from_slice(&self.turned_off[ri * w..(ri + 1) * w]);
        for &lane in &map.map.route(ri).lanes {
            for (o, m) in out.iter_mut().zip(&self.on_lane[lane * w..(lane + 1) * w]) {
                *o |= m;
            }
        }
        if occluded {
            return;
        }
        let range = ri * w..(ri + 1) * w;
        if any_conflict {
            for (o, m) in out.iter_mut().zip(&self.conflicting[range]) {
                *o |= m;
            }
        } else {
            for ((o, y), z) in out.iter_mut().zip(&self.yielded_to[range.clone()]).zip(&self.in_zone[range]) {
                *o |= y | z;
            }
        }
    }
}

/// The set bits of `words`, lowest first.
fn members(words: &[u64]) -> impl Iterator<Item = usize> + '_ {
    words.iter().enumerate().flat_map(|(k, &word)| routes_of(word).map(move |b| k * 64 + b))
}

/// Which of the memo's times.
#[derive(Clone, Copy)]
enum Memo {
    OtherClears = 0,
    OtherArrives = 1,
    OwnClear = 2,
    OwnArrival = 3,
}

impl Placement {
    pub fn of(map: &MapTables, veh: &Vehicles) -> Self {
        let mut p = Self::default();
        p.refresh(map, veh);
        p
    }

    /// This step's placement, reusing the buffers of the last (the step allocates nothing).
    pub fn refresh(&mut self, map: &MapTables, veh: &Vehicles) {
        self.conflicts = map.map.conflicts.len();
        self.at.clear();
        self.at.extend((0..veh.len()).map(|i| map.map.route(veh.route[i]).locate(veh.s[i])));
        let cells = veh.len() * self.conflicts * 2;
        self.memo.clear();
        self.memo.resize(cells, [f64::NAN; 4]);
        self.relevant.refresh(map, veh, &self.at);
    }

    /// Last step's waits of every vehicle (`memory` by vehicle index), for `breaks_circle`.
    pub fn load_waits(&mut self, veh: &Vehicles, memory: &[YieldMemory]) {
        self.waits.resize_with(memory.len(), Vec::new);
        for (w, m) in self.waits.iter_mut().zip(memory) {
            w.clear();
            w.extend_from_slice(&m.waits);
        }
        self.index_of.clear();
        for (k, &id) in veh.id.iter().enumerate() {
            let id = id as usize;
            if id >= self.index_of.len() {
                self.index_of.resize(id + 1, u32::MAX);
            }
            self.index_of[id] = k as u32;
        }
    }

    /// Whether i, about to wait for the standing j, is the one to break a circle of waits that
    /// leads from j back to i, every vehicle on it standing: each held by the next (its leader,
    /// one inside their zone, one it yields to), none of them will move before i does (a W->N
    /// car inside its crossing zones yielding at its merge to an E->N car queued behind a left
    /// turner, which waits for an N->E car, which waits for the W->N car in its zone: the
    /// gridlock of demand-1200-1). Of the vehicles on the circle that wait by yielding, the one
    /// with the smallest id gives its yield up, so that exactly one goes, as drivers would settle
    /// it between them.
    fn breaks_circle(&self, ids: &[u32], vs: &[f64], i: usize, j: usize) -> bool {
        const DEPTH: usize = 8;
        let mut stack = vec![(j, ids[i], 1)];
        let mut seen = vec![j];
        while let Some((k, least, depth)) = stack.pop() {
            for w in self.waits.get(k).into_iter().flatten() {
                let least = if w.yields { least.min(ids[k]) } else { least };
                let next = self.index_of.get(w.id as usize).map_or(usize::MAX, |&x| x as usize);
                if next >= ids.len() {
                    continue; // left since
                }
                if next == i {
                    if least == ids[i] {
                        return true;
                    }
                    continue;
                }
                if vs[next] < HOLDING_SPEED && depth < DEPTH && !seen.contains(&next) {
                    seen.push(next);
                    stack.push((next, least, depth + 1));
                }
            }
        }
        false
    }

    /// The memoised time `what` of vehicle k at conflict ci on route r (one of its two).
    #[inline]
    fn time(&mut self, k: usize, ci: usize, side_a: bool, what: Memo, compute: impl FnOnce() -> f64) -> f64 {
        let cell = &mut self.memo[(k * self.conflicts + ci) * 2 + usize::from(side_a)][what as usize];
        if cell.is_nan() {
            *cell = compute();
        }
        *cell
    }
}

/// Collects the obstacles of vehicle `i` into `out`, updating its gap memory.
pub fn perceive(
    map: &MapTables,
    veh: &Vehicles,
    place: &mut Placement,
    i: usize,
    judge: &GapJudgement,
    memory: &mut YieldMemory,
    out: &mut Vec<Obstacle>,
) {
    out.clear();
    let ri = veh.route[i];
    let (si, vi, li) = (veh.s[i], veh.v[i], veh.length[i]);
    let occluded = veh.kind[i] == VehicleKind::Hdv && !map.major[ri] && si + 0.5 * li < -VIEW_DISTANCE;
    // (stop point [m], predicted release [s]); reused buffers keep the step free of allocation.
    let mut holds = std::mem::take(&mut memory.holds);
    holds.clear();
    let mut still_accepted = std::mem::take(&mut memory.scratch);
    still_accepted.clear();
    let mut waits = std::mem::take(&mut memory.waits);
    waits.clear();
    // (gap, id) of the nearest vehicle it follows: the one it waits for, if it waits behind one.
    let mut nearest: Option<(f64, u32)> = None;
    let mut follow = |gap: f64, id: u32| {
        if nearest.is_none_or(|(g, _)| gap < g) {
            nearest = Some((gap, id));
        }
    };
    let stoppable = |stop_s: f64| can_stop(si, vi, stop_s);
    let wait_point = wait_point(map, ri, li);
    // Slices of one length, so that the pair loop below runs without bounds checks.
    let n = veh.len();
    let (xs, ys) = (&veh.x[..n], &veh.y[..n]);
    let at = std::mem::take(&mut place.at);
    let (routes, lengths, ss, vs, accels, ids) =
        (&veh.route[..n], &veh.length[..n], &veh.s[..n], &veh.v[..n], &veh.a[..n], &veh.id[..n]);
    let (xi, yi) = (xs[i], ys[i]);
    // Indices of the vehicles a maneuver lets us go before, looked up once rather than per pair.
    let goes_before = judge.goes_before.map(|id| id.and_then(|id| ids.iter().position(|&k| k == id)));
    let mut visit = std::mem::take(&mut memory.visit);
    let any_conflict = judge.must_follow.iter().any(Option::is_some);
    place.relevant.of(map, ri, occluded, any_conflict, &mut visit);
    #[cfg(test)]
    if place.everyone {
        visit
            .iter_mut()
            .enumerate()
            .for_each(|(k, w)| *w = if n - 64 * k >= 64 { u64::MAX } else { (1 << (n - 64 * k)) - 1 });
    }
    for j in members(&visit) {
        let (dx, dy) = (xs[j] - xi, ys[j] - yi);
        if j == i || dx * dx + dy * dy > INTERACTION_RANGE * INTERACTION_RANGE {
            continue;
        }
        let rj = routes[j];
        let half = 0.5 * (li + lengths[j]);
        // Following on shared lanes: j's lane is one of ours, ahead of us.
        if let Some(sj) = map.on_route(ri, rj, at[j]) {
            if sj > si {
                out.push(Obstacle::vehicle(sj - si - half, vs[j]));
                follow(sj - si - half, ids[j]);
            }
            continue; // on our path: a leader or behind us, never a conflict
        }
        // A sibling that turned off our path but may still stick into it.
        if turning_off_ahead(map, ri, rj, si, ss[j], at[j].slot) {
            out.push(Obstacle::vehicle(ss[j] - si - half, vs[j]));
            follow(ss[j] - si - half, ids[j]);
            continue;
        }
        if occluded {
            continue;
        }
        // Conflicts, with every route j may still take; when both stand, j near its entry, its
        // indicator tells its route (else two opposing left turns would each wait for ever for
        // the other to go straight on).
        let indicated = vi < HOLDING_SPEED && vs[j] < HOLDING_SPEED && ss[j] > -INDICATOR_RANGE;
        let candidates: &[usize] =
            if at[j].slot == 0 && !indicated { &map.siblings[rj] } else { std::slice::from_ref(&routes[j]) };
        for &rc in candidates {
            let Some(pz) = map.pair_zone(ri, rc) else { continue };
            let (ci, zi, zj) = (pz.conflict, pz.ours, pz.theirs);
            let sj = ss[j];
            if si > zi[1] || sj > zj[1] {
                continue; // one of us is through
            }
            let id_j = ids[j];
            let follows_j = judge.must_follow.contains(&Some(id_j));
            let i_yields = if follows_j {
                true
            } else if judge.goes_before.contains(&Some(id_j)) {
                // Our maneuver lets us go first, but not before one that is not stopping for us
                // (its maneuver late or dropped, or it never had one): one that can no longer
                // stop, or could only braking harder than a CAV plans while it brakes less than
                // half that. We yield to it as to any other.
                let stop = zj[0] - ZONE_MARGIN;
                let not_braking = accels[j] > -0.5 * judge.planned_braking;
                sj < zj[0]
                    && (!can_stop(sj, vs[j], stop)
                        || (not_braking && !can_stop_braking(sj, vs[j], stop, judge.planned_braking)))
            } else {
                pz.we_yield
            };
            // One standing in the padding that must let us go first is not inside (it waits for us).
            let j_inside = sj >= zj[0] && (i_yields || !stands_in_padding(sj, vs[j], zj[0]));
            if pz.merging && j_inside && zj[1] - sj < zi[1] - si {
                // j joins first: follow it by distance to the join.
                out.push(Obstacle::vehicle((zi[1] - si) - (zj[1] - sj) - half, vs[j]));
                follow((zi[1] - si) - (zj[1] - sj) - half, id_j);
                continue;
            }
            // How long after j has left i still keeps off the zone.
            let after = if follows_j { judge.follow_time } else { judge.safety_time };
            let (side_j, side_i) = (!pz.ours_is_a, pz.ours_is_a);
            // When j will have left its zone: asked only where it matters (most pairs never get
            // that far), and memoised like the other times.
            let t_clear_j = |place: &mut Placement| {
                place.time(j, ci, side_j, Memo::OtherClears, || map.time_to(rc, sj, vs[j], zj[1]))
            };
            // Past the hold point, it holds where it is (the stop point is never behind it).
            let in_padding = padding_hold(si, vi, zi[0]).map(|hold| hold.max(si));
            if j_inside {
                if si < zi[0] && stoppable(zi[0] - ZONE_MARGIN) {
                    holds.push((zi[0] - ZONE_MARGIN, t_clear_j(place) + after));
                    waits.push(Wait { id: id_j, yields: false });
                } else if let Some(hold) = in_padding.filter(|_| i_yields) {
                    holds.push((hold, t_clear_j(place) + after));
                    waits.push(Wait { id: id_j, yields: false });
                }
                continue;
            }
            if !i_yields {
                continue;
            }
            // One lane, no overtaking: a vehicle queued behind one that lets us go first
            // cannot reach that vehicle's zone before it, so on that route it waits for us too;
            // so does one behind a sibling that lets us go, still on the path of the route j may
            // take or sticking into it, where the sibling's own zone with us begins before it
            // is clear of that path (waiting for us, it cannot get out of j's way).
            let queued = |k: &Option<usize>| {
                k.is_some_and(|k| {
                    let rk = routes[k];
                    let waits_in_the_way = || {
                        turning_off_ahead(map, rc, rk, sj, ss[k], at[k].slot)
                            && map.pair_zone(rk, ri).is_some_and(|z| z.ours[0] <= map.diverge_clear[rk][rc])
                    };
                    map.on_route(rc, rk, at[k]).is_some_and(|sk| sk > sj && sk < zj[0]) || waits_in_the_way()
                })
            };
            if !follows_j && goes_before.iter().any(queued) {
                continue;
            }
            // It waits at its wait point while it can still stop there; just past it, before the
            // padded zone; crept into the padding, before the geometric zone (a car standing 1 m
            // into the padding took itself as committed and went); else it is committed.
            let fallback = in_padding.unwrap_or(zi[0] - ZONE_MARGIN);
            let stop_at = [wait_point, zi[0] - ZONE_MARGIN].into_iter().find(|&x| stoppable(x)).unwrap_or(fallback);
            let was_accepted = memory.accepted.contains(&id_j);
            if !stoppable(stop_at) && was_accepted {
                still_accepted.push(id_j);
                continue;
            }
            let t_arrive_j = place.time(j, ci, side_j, Memo::OtherArrives, || {
                let (aj, vj) = (accels[j].max(0.0) + 0.5, vs[j]);
                let limit_j = map.tables[rc].speed_limit[map.tables[rc].index(sj)];
                travel_time(zj[0] - sj, vj, aj.min(1.5), limit_j)
            });
            let limit_i = map.tables[ri].speed_limit[map.tables[ri].index(zi[1])];
            let t_clear_i =
                place.time(i, ci, side_i, Memo::OwnClear, || travel_time(zi[1] - si, vi, judge.accel, limit_i));
            let margin = if was_accepted { KEPT_GAP_MARGIN } else { judge.safety_time };
            // j gone before we can get there (we speed up as we would).
            let t_arrive_i =
                place.time(i, ci, side_i, Memo::OwnArrival, || travel_time(zi[0] - si, vi, judge.accel, limit_i));
            let gap_ok = if judge.arrival_gap > 0.0 {
                // A CAV: j's lead at the zone. A standing j offers no gap to measure (it may be
                // held itself, by a car waiting for us): the clearing check decides alone.
                vs[j] < HOLDING_SPEED
                    || t_arrive_j - t_arrive_i >= if was_accepted { judge.abort_gap } else { judge.arrival_gap }
            } else {
                was_accepted || t_arrive_j >= judge.critical_gap
            };
            let ahead_ok = t_arrive_j >= t_clear_i + margin && gap_ok;
            let t_clear_j = t_clear_j(place);
            let behind_ok = t_clear_j + after <= t_arrive_i;
            if ahead_ok {
                still_accepted.push(id_j);
            } else if !behind_ok && stoppable(stop_at) {
                if vs[j] < HOLDING_SPEED && place.breaks_circle(ids, vs, i, j) {
                    still_accepted.push(id_j); // taken as a gap: it goes, and keeps going
                } else {
                    holds.push((stop_at, t_clear_j + after));
                    waits.push(Wait { id: id_j, yields: true });
                }
            }
        }
    }
    place.at = at;
    memory.visit = visit;
    waits.extend(nearest.map(|(_, id)| Wait { id, yields: false }));
    // A CAV's maneuver holds it at its waypoints for the vehicles it must follow (its own
    // planner keeps the windows, which no yield of ours can give up: demand-1500-3, opt, stood in
    // a circle through such a wait).
    waits.extend(judge.must_follow.iter().flatten().map(|&id| Wait { id, yields: false }));
    memory.waits = waits;
    memory.scratch = std::mem::replace(&mut memory.accepted, still_accepted);
    memory.waiting = !holds.is_empty();
    // One stop point per place, holding as long as its longest reason.
    holds.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut k = 0;
    while k < holds.len() {
        let (at, mut release) = holds[k];
        while k + 1 < holds.len() && holds[k + 1].0 <= at + 1e-6 {
            k += 1;
            release = release.max(holds[k].1);
        }
        out.push(Obstacle { gap: at - si, v: 0.0, stop: true, release });
        k += 1;
    }
    memory.holds = holds;
}
