//! Conflict zones between routes of different approaches, computed from the geometry.
//!
//! The zone of route A against route B is the stretch of A's arc length on which a vehicle
//! (an oriented box of the map's conflict footprint, centred on the centerline) would overlap a
//! vehicle somewhere on B. Lanes both routes drive on are left out: from there on the two are
//! leader and follower, not in conflict, which is what bounds a merging zone.

use std::collections::HashMap;

use serde::Serialize;

use crate::map::geometry::{OrientedBox, Vec2};
use crate::map::right_of_way::PriorityRule;
use crate::map::spec::VehicleFootprint;

/// Sampling step for the overlap search [m]; zone limits are exact to this step.
pub const CONFLICT_SAMPLE_STEP: f64 = 0.2;

/// Conflict zones are widened by this much at both ends in every decision [m]: a margin for
/// path-tracking error and for vehicles other than the map's reference footprint.
pub const ZONE_PAD: f64 = 1.0;

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ConflictKind {
    /// The paths cross and separate again.
    Crossing,
    /// The paths join into one exit lane.
    Merging,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Conflict {
    /// Indices of the two routes (a < b).
    pub route_a: usize,
    pub route_b: usize,
    pub kind: ConflictKind,
    /// Zone on each route in route arc length [m], [start, end].
    pub zone_a: [f64; 2],
    pub zone_b: [f64; 2],
    /// The route that must yield (route_a or route_b).
    pub yielding: usize,
    pub rule: PriorityRule,
}

impl Conflict {
    pub fn other(&self, route: usize) -> Option<usize> {
        if route == self.route_a {
            Some(self.route_b)
        } else if route == self.route_b {
            Some(self.route_a)
        } else {
            None
        }
    }

    pub fn zone_on(&self, route: usize) -> Option<[f64; 2]> {
        if route == self.route_a {
            Some(self.zone_a)
        } else if route == self.route_b {
            Some(self.zone_b)
        } else {
            None
        }
    }
}

/// A route sampled for the overlap search: (arc length, footprint) outside the shared lanes.
pub struct Footprints {
    pub items: Vec<(f64, OrientedBox)>,
}

impl Footprints {
    pub fn new(poses: impl Iterator<Item = (f64, Vec2, f64)>, fp: VehicleFootprint) -> Self {
        Self { items: poses.map(|(s, c, h)| (s, OrientedBox::new(c, h, fp.length, fp.width))).collect() }
    }
}

/// Arc-length hulls of the overlapping stretch on each side, or None if the routes never overlap.
pub fn overlap_zones(a: &Footprints, b: &Footprints) -> Option<([f64; 2], [f64; 2])> {
    let reach = a.items.first().map_or(0.0, |(_, bx)| 2.0 * bx.radius());
    let cell = reach.max(1.0);
    let key = |p: Vec2| ((p.x / cell).floor() as i64, (p.y / cell).floor() as i64);
    let mut grid: HashMap<(i64, i64), Vec<usize>> = HashMap::new();
    for (j, (_, bx)) in b.items.iter().enumerate() {
        grid.entry(key(bx.center)).or_default().push(j);
    }
    let (mut za, mut zb) = ([f64::INFINITY, f64::NEG_INFINITY], [f64::INFINITY, f64::NEG_INFINITY]);
    for (sa, ba) in &a.items {
        let (cx, cy) = key(ba.center);
        for dx in -1..=1 {
            for dy in -1..=1 {
                let Some(js) = grid.get(&(cx + dx, cy + dy)) else {
                    continue;
                };
                for &j in js {
                    let (sb, bb) = &b.items[j];
                    if ba.overlaps(bb) {
                        za = [za[0].min(*sa), za[1].max(*sa)];
                        zb = [zb[0].min(*sb), zb[1].max(*sb)];
                    }
                }
            }
        }
    }
    (za[0] <= za[1]).then_some((za, zb))
}
