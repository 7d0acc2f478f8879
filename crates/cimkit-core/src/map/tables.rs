//! What the simulator precomputes from a map once: route tables, a route-pair conflict matrix,
//! the routes a vehicle on an approach lane may still take, and where a yielding vehicle waits.

use crate::map::route::LanePosition;
use crate::map::spec::LaneKind;
use crate::map::Map;

use super::conflict::{ConflictKind, ZONE_PAD};
use super::profile::RouteTable;

#[derive(Debug, Clone)]
pub struct MapTables {
    pub map: Map,
    pub tables: Vec<RouteTable>,
    /// conflict[a][b]: index into map.conflicts.
    pub conflict: Vec<Vec<Option<usize>>>,
    /// Routes that start with the same approach lane as route r (r included).
    pub siblings: Vec<Vec<usize>>,
    /// diverge_clear[a][b]: see `Map::divergence_clearance` (only for siblings).
    pub diverge_clear: Vec<Vec<f64>>,
    /// Earliest conflict zone start on each route [m] (infinity without conflicts).
    pub first_zone: Vec<f64>,
    pub major: Vec<bool>,
    /// Where each route leaves the world [m]: well past the exit, before the end of the map.
    pub leave_s: Vec<f64>,
    /// The reference speed profile at each route table sample (limits and curves, 2 m/s^2
    /// lateral, curves braked for at 1.5 m/s^2) [m/s].
    pub ref_speed: Vec<Vec<f64>>,
    /// Time to reach each route table sample from the route start at the reference speed profile
    /// [s]: predicts how long others take to get somewhere.
    pub ref_time: Vec<Vec<f64>>,
    /// pair[a * routes + b]: the conflict of routes a and b as a vehicle on a sees it (the hot
    /// path of every driver's step looks it up for each other vehicle).
    pair: Vec<Option<PairZone>>,
    /// path_start[a * routes + b][slot]: where the lane in that slot of route b starts on route a
    /// (NaN: not one of a's lanes). Placing another vehicle on one's path is then one lookup,
    /// not a search of one's lanes.
    path_start: Vec<Box<[f64]>>,
}

/// The conflict of route a (ours) with route b (theirs), zones padded by `rules::ZONE_PAD`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairZone {
    /// Index into `map.conflicts`.
    pub conflict: usize,
    /// The padded zone on our route and on theirs [m].
    pub ours: [f64; 2],
    pub theirs: [f64; 2],
    pub merging: bool,
    /// Whether our route yields by the static right of way.
    pub we_yield: bool,
    /// Whether our route is the conflict's `route_a`.
    pub ours_is_a: bool,
}

/// Lateral acceleration and braking of the reference speed profile [m/s^2].
pub const REF_LATERAL_ACCEL: f64 = 2.0;
pub const REF_DECEL: f64 = 1.5;

/// Vehicles leave the world this far past the intersection exit [m].
pub const LEAVE_AFTER_EXIT: f64 = 45.0;

impl MapTables {
    pub fn new(map: Map) -> Self {
        let n = map.routes.len();
        let tables: Vec<RouteTable> = (0..n).map(|r| RouteTable::new(&map, r)).collect();
        let mut conflict = vec![vec![None; n]; n];
        for (k, c) in map.conflicts.iter().enumerate() {
            conflict[c.route_a][c.route_b] = Some(k);
            conflict[c.route_b][c.route_a] = Some(k);
        }
        let siblings: Vec<Vec<usize>> =
            (0..n).map(|r| (0..n).filter(|&o| map.routes[o].lanes[0] == map.routes[r].lanes[0]).collect()).collect();
        let mut diverge_clear = vec![vec![f64::NEG_INFINITY; n]; n];
        for a in 0..n {
            for &b in &siblings[a] {
                if a != b {
                    diverge_clear[a][b] = map.divergence_clearance(a, b);
                }
            }
        }
        let first_zone = (0..n)
            .map(|r| map.conflicts_of(r).map(|c| c.zone_on(r).unwrap()[0]).fold(f64::INFINITY, f64::min))
            .collect();
        let major = (0..n).map(|r| map.is_major(r)).collect();
        let leave_s = map.routes.iter().map(|r| (r.exit_s + LEAVE_AFTER_EXIT).min(r.s_max - 1.0)).collect();
        debug_assert!(map.routes.iter().all(|r| map.lanes[r.lanes[0]].kind == LaneKind::Approach));
        let ref_speed: Vec<Vec<f64>> =
            tables.iter().map(|t: &RouteTable| t.speed_profile(1.0, REF_LATERAL_ACCEL, REF_DECEL)).collect();
        let ref_time = ref_speed
            .iter()
            .map(|v| {
                let mut acc = vec![0.0; v.len()];
                for k in 1..v.len() {
                    acc[k] = acc[k - 1] + super::profile::PROFILE_STEP / (0.5 * (v[k] + v[k - 1])).max(0.1);
                }
                acc
            })
            .collect();
        let pad = |z: [f64; 2]| [z[0] - ZONE_PAD, z[1] + ZONE_PAD];
        let pair = (0..n * n)
            .map(|k| {
                let (a, b) = (k / n, k % n);
                conflict[a][b].map(|ci| {
                    let c = &map.conflicts[ci];
                    PairZone {
                        conflict: ci,
                        ours: pad(c.zone_on(a).unwrap()),
                        theirs: pad(c.zone_on(b).unwrap()),
                        merging: c.kind == ConflictKind::Merging,
                        we_yield: c.yielding == a,
                        ours_is_a: c.route_a == a,
                    }
                })
            })
            .collect();
        let path_start = (0..n * n)
            .map(|k| {
                let (a, b) = (&map.routes[k / n], &map.routes[k % n]);
                b.lanes.iter().map(|&l| a.arc_length_of(l, 0.0).unwrap_or(f64::NAN)).collect()
            })
            .collect();
        Self {
            map,
            tables,
            conflict,
            siblings,
            diverge_clear,
            first_zone,
            major,
            leave_s,
            ref_speed,
            ref_time,
            pair,
            path_start,
        }
    }

    /// The routes that conflict with route b, each with the conflict as a vehicle on it sees it.
    pub fn pair_zones_with(&self, b: usize) -> impl Iterator<Item = (usize, &PairZone)> + '_ {
        let n = self.tables.len();
        (0..n).filter_map(move |a| self.pair_zone(a, b).map(|pz| (a, pz)))
    }

    /// Where a vehicle at `at` on route b is on route a, if it is on one of a's lanes: the same
    /// as `map.route(a).arc_length_of(at.lane, at.lane_s)`.
    #[inline]
    pub fn on_route(&self, a: usize, b: usize, at: LanePosition) -> Option<f64> {
        let start = self.path_start[a * self.tables.len() + b][at.slot];
        (!start.is_nan()).then_some(start + at.lane_s)
    }

    /// The conflict of route a with route b as a vehicle on a sees it, if they conflict.
    #[inline]
    pub fn pair_zone(&self, a: usize, b: usize) -> Option<&PairZone> {
        self.pair[a * self.tables.len() + b].as_ref()
    }

    /// Predicted time for a vehicle at `s` on route `r` with speed `v` to reach `target` [s]: not
    /// faster than the reference profile, nor than its current speed (at least 0.5 m/s) allows.
    #[inline]
    pub fn time_to(&self, r: usize, s: f64, v: f64, target: f64) -> f64 {
        if target <= s {
            return 0.0;
        }
        let t = &self.tables[r];
        let by_profile = self.ref_time[r][t.index(target)] - self.ref_time[r][t.index(s)];
        by_profile.max((target - s) / v.max(0.5))
    }
}
