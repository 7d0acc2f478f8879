//! The junction map: lanes, routes, conflict zones and right of way, built and validated from a
//! `MapSpec`, with the queries the simulator and the planners run every step, and the runtime
//! tables (`MapTables`) everything above the map precomputes from it once.

pub mod builder;
pub mod builtin;
pub mod conflict;
pub mod geometry;
pub mod index;
pub mod info;
pub mod lane;
pub mod profile;
pub mod right_of_way;
pub mod route;
pub mod spec;
pub mod spline;
pub mod tables;

mod build;

use std::collections::HashMap;

use crate::error::QueryError;
use build::footprints;
use conflict::overlap_zones;
use conflict::Conflict;
use geometry::Vec2;
use index::{LaneProjection, SegmentIndex};
use lane::Lane;
use route::{Route, RoutePoint};
use spec::{MapSpec, Rank, VehicleFootprint};

pub use tables::MapTables;

/// Lanes of one route must meet within this distance [m].
pub const CONNECTION_TOLERANCE: f64 = 0.05;
/// Projections further than this from every centerline fail [m].
pub const PROJECTION_RADIUS: f64 = 10.0;

#[derive(Debug, Clone)]
pub struct Arm {
    pub id: String,
    pub rank: Rank,
    pub name: Option<String>,
}

/// Where a world pose lands on one route.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RouteProjection {
    pub s: f64,
    pub offset: f64,
    pub distance: f64,
    pub heading_error: f64,
}

#[derive(Debug, Clone)]
pub struct Map {
    pub spec: MapSpec,
    pub arms: Vec<Arm>,
    pub lanes: Vec<Lane>,
    pub routes: Vec<Route>,
    pub conflicts: Vec<Conflict>,
    /// Pairs of routes (a < b) that leave from one approach lane: leader and follower until they part.
    pub shared_approach: Vec<(usize, usize)>,
    pub footprint: VehicleFootprint,
    index: SegmentIndex,
    route_by_id: HashMap<String, usize>,
    lane_by_id: HashMap<String, usize>,
    /// conflicts_of[r]: indices into `conflicts` that involve route r.
    conflicts_of: Vec<Vec<usize>>,
}

impl Map {
    pub fn to_json(&self) -> String {
        self.spec.to_json()
    }

    pub fn name(&self) -> &str {
        &self.spec.name
    }

    pub fn route_index(&self, id: &str) -> Result<usize, QueryError> {
        self.route_by_id.get(id).copied().ok_or_else(|| QueryError::UnknownRoute(id.to_string()))
    }

    pub fn lane_index(&self, id: &str) -> Result<usize, QueryError> {
        self.lane_by_id.get(id).copied().ok_or_else(|| QueryError::UnknownLane(id.to_string()))
    }

    pub fn route(&self, r: usize) -> &Route {
        &self.routes[r]
    }

    /// Conflicts involving route `r`.
    pub fn conflicts_of(&self, r: usize) -> impl Iterator<Item = &Conflict> {
        self.conflicts_of[r].iter().map(move |&i| &self.conflicts[i])
    }

    /// The conflict between two routes, if any.
    pub fn conflict_between(&self, a: usize, b: usize) -> Option<&Conflict> {
        self.conflicts_of(a).find(|c| c.other(a) == Some(b))
    }

    /// For two routes leaving from one approach lane: the arc length on route `a` up to which a
    /// vehicle on it, having turned off, can still touch a vehicle on `b` (at least where they part).
    pub fn divergence_clearance(&self, a: usize, b: usize) -> f64 {
        let (ra, rb) = (&self.routes[a], &self.routes[b]);
        let shared: Vec<usize> = ra.lanes.iter().copied().filter(|l| rb.lanes.contains(l)).collect();
        let part = ra.lane_start.get(1).copied().unwrap_or(ra.s_max);
        let fa = footprints(ra, &shared, &self.lanes, self.footprint);
        let fb = footprints(rb, &[], &self.lanes, self.footprint);
        overlap_zones(&fa, &fb).map_or(part, |(za, _)| za[1].max(part))
    }

    pub fn is_major(&self, r: usize) -> bool {
        self.arms[self.routes[r].from_arm].rank == Rank::Major
    }

    /// Map attributes of route `r` at arc length `s`: O(log lanes-per-route).
    pub fn route_point(&self, r: usize, s: f64) -> RoutePoint {
        self.routes[r].point_at(&self.lanes, s)
    }

    /// Nearest lane to a world pose; `heading` (if given) breaks ties between opposing lanes.
    pub fn project(&self, x: f64, y: f64, heading: Option<f64>) -> Result<LaneProjection, QueryError> {
        check_finite("x", x)?;
        check_finite("y", y)?;
        if let Some(h) = heading {
            check_finite("heading", h)?;
        }
        self.index
            .project(&self.lanes, Vec2::new(x, y), heading, PROJECTION_RADIUS, |_| true)
            .ok_or(QueryError::OffMap { x, y, radius: PROJECTION_RADIUS })
    }

    /// Projection of a world pose onto one route, in route arc length.
    pub fn project_on_route(
        &self,
        r: usize,
        x: f64,
        y: f64,
        heading: Option<f64>,
    ) -> Result<RouteProjection, QueryError> {
        check_finite("x", x)?;
        check_finite("y", y)?;
        let route = &self.routes[r];
        let p = self
            .index
            .project(&self.lanes, Vec2::new(x, y), heading, PROJECTION_RADIUS, |l| route.lanes.contains(&l))
            .ok_or(QueryError::OffMap { x, y, radius: PROJECTION_RADIUS })?;
        Ok(RouteProjection {
            s: route.arc_length_of(p.lane, p.s).expect("filtered to the route's lanes"),
            offset: p.offset,
            distance: p.distance,
            heading_error: p.heading_error,
        })
    }
}

fn check_finite(what: &'static str, value: f64) -> Result<(), QueryError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(QueryError::NonFinite { what, value })
    }
}
#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::builtin::BUILTIN_MAPS;

    fn spec() -> MapSpec {
        MapSpec::from_json(BUILTIN_MAPS[0].1).unwrap()
    }

    fn error_of(edit: impl FnOnce(&mut MapSpec)) -> String {
        let mut s = spec();
        edit(&mut s);
        Map::build(s).unwrap_err().to_string()
    }

    #[test]
    fn every_broken_spec_names_its_problem() {
        assert!(error_of(|s| s.lanes[2].points[1][0] = f64::NAN).contains("point 1 has a non-finite coordinate"));
        assert!(error_of(|s| s.lanes[0].speed_limit = -1.0).contains("speed limit must be > 0"));
        assert!(error_of(|s| s.lanes[0].width_left = f64::INFINITY).contains("width_left"));
        assert!(error_of(|s| s.lanes[0].points.truncate(1)).contains("at least 2 points"));
        assert!(error_of(|s| s.routes[1].lanes[0] = "X".into()).contains("unknown lane 'X'"));
        assert!(error_of(|s| s.routes[1].lanes.reverse()).contains("must start on an approach lane"));
        assert!(error_of(|s| s.lanes[0].arm = Some("Q".into())).contains("unknown arm 'Q'"));
        assert!(error_of(|s| s.routes.clear()).contains("no routes"));
        assert!(error_of(|s| s.arms.push(s.arms[0].clone())).contains("defined twice"));
        assert!(error_of(|s| s.conflict_footprint.width = 0.0).contains("conflict_footprint"));
    }

    #[test]
    fn queries_refuse_non_finite_input_and_unknown_ids() {
        let map = Map::build(spec()).unwrap();
        assert_eq!(map.route_index("nope"), Err(QueryError::UnknownRoute("nope".into())));
        assert!(matches!(map.project(f64::NAN, 0.0, None), Err(QueryError::NonFinite { what: "x", .. })));
        assert!(matches!(
            map.project(0.0, 0.0, Some(f64::INFINITY)),
            Err(QueryError::NonFinite { what: "heading", .. })
        ));
        assert!(matches!(map.project(1e5, 0.0, None), Err(QueryError::OffMap { .. })));
    }

    #[test]
    fn projection_agrees_with_a_brute_force_search_over_all_samples() {
        let map = Map::build(spec()).unwrap();
        let mut checked = 0;
        for gx in -30..30 {
            for gy in -30..30 {
                let (x, y) = (gx as f64 * 1.3 + 0.17, gy as f64 * 1.3 - 0.11);
                let Ok(p) = map.project(x, y, None) else {
                    continue;
                };
                let brute = map
                    .lanes
                    .iter()
                    .flat_map(|l| {
                        let s = l.samples();
                        (0..s.s.len() - 1).map(move |i| {
                            crate::map::geometry::point_segment(
                                Vec2::new(x, y),
                                Vec2::new(s.x[i], s.y[i]),
                                Vec2::new(s.x[i + 1], s.y[i + 1]),
                            )
                            .0
                        })
                    })
                    .fold(f64::INFINITY, f64::min);
                assert!((p.distance - brute).abs() < 1e-9, "({x}, {y}): grid {} vs brute {brute}", p.distance);
                checked += 1;
            }
        }
        assert!(checked > 1000);
    }
}
