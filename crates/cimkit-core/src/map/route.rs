//! A route: a sequence of lanes driven end to end, in route coordinates (s = 0 at the
//! intersection entry, negative before it).

use serde::Serialize;

use crate::map::lane::{CenterlinePoint, Lane};
use crate::map::right_of_way::Turn;

#[derive(Debug, Clone)]
pub struct Route {
    pub id: String,
    pub from_arm: usize,
    pub to_arm: usize,
    pub lanes: Vec<usize>,
    /// Route arc length at which each lane starts [m].
    pub lane_start: Vec<f64>,
    /// Arc length range covered by the route [m].
    pub s_min: f64,
    pub s_max: f64,
    /// Where the route leaves the junction area [m] (the entry is 0 by construction).
    pub exit_s: f64,
    /// Where a vehicle that must yield stops with its front [m]; the intersection entry.
    pub stop_line_s: f64,
    pub turn: Turn,
}

/// Where an arc length of a route lies on its lanes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LanePosition {
    /// Index into the route's lanes, the lane itself, and the arc length along that lane [m].
    pub slot: usize,
    pub lane: usize,
    pub lane_s: f64,
}

/// Map attributes at one arc length of a route.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RoutePoint {
    pub x: f64,
    pub y: f64,
    pub heading: f64,
    pub curvature: f64,
    pub speed_limit: f64,
    pub width_left: f64,
    pub width_right: f64,
}

impl Route {
    pub fn entry_s(&self) -> f64 {
        0.0
    }

    pub fn length(&self) -> f64 {
        self.s_max - self.s_min
    }

    /// Index into `self.lanes` of the lane holding arc length `s` (clamped to the route).
    /// Routes have a handful of lanes, so a binary search over their starts is O(log k).
    pub fn lane_slot(&self, s: f64) -> usize {
        self.lane_start.partition_point(|&start| start <= s).saturating_sub(1)
    }

    /// Which lane arc length `s` lies on, and where along it.
    pub fn locate(&self, s: f64) -> LanePosition {
        let slot = self.lane_slot(s);
        LanePosition { slot, lane: self.lanes[slot], lane_s: s - self.lane_start[slot] }
    }

    /// This route's arc length of the point `lane_s` along `lane`, if the route drives on it: how
    /// a vehicle on another route that shares the lane is placed in this route's coordinates.
    pub fn arc_length_of(&self, lane: usize, lane_s: f64) -> Option<f64> {
        self.lanes.iter().position(|&l| l == lane).map(|k| self.lane_start[k] + lane_s)
    }

    pub fn point_at(&self, lanes: &[Lane], s: f64) -> RoutePoint {
        let slot = self.lane_slot(s);
        let lane = &lanes[self.lanes[slot]];
        let CenterlinePoint { position, heading, curvature } = lane.point_at(s - self.lane_start[slot]);
        RoutePoint {
            x: position.x,
            y: position.y,
            heading,
            curvature,
            speed_limit: lane.speed_limit,
            width_left: lane.width_left,
            width_right: lane.width_right,
        }
    }
}
