//! A serialisable summary of a built map (what `cimkit map info --json` prints) and batched
//! route sampling, the Rust twins of the binding's map queries.

use serde::Serialize;

use crate::error::QueryError;
use crate::map::conflict::ConflictKind;
use crate::map::right_of_way::{PriorityRule, Turn};
use crate::map::spec::{LaneKind, Rank, VehicleFootprint};
use crate::map::Map;

#[derive(Debug, Clone, Serialize)]
pub struct ArmInfo {
    pub id: String,
    pub rank: Rank,
    pub name: Option<String>,
    /// Speed limit of the arm's approach lane [m/s].
    pub speed_limit: Option<f64>,
}

#[derive(Debug, Clone, Serialize)]
pub struct RouteInfo {
    pub id: String,
    pub from_arm: String,
    pub to_arm: String,
    pub turn: Turn,
    pub lanes: Vec<String>,
    /// Route arc length [m]: 0 at the intersection entry.
    pub s_min: f64,
    pub s_max: f64,
    pub entry_s: f64,
    pub exit_s: f64,
    pub stop_line_s: f64,
    /// (start s, end s, limit [m/s]) per lane along the route.
    pub speed_limits: Vec<(f64, f64, f64)>,
}

#[derive(Debug, Clone, Serialize)]
pub struct ZoneInfo {
    pub route: String,
    /// [start, end] in that route's arc length [m].
    pub s: [f64; 2],
}

#[derive(Debug, Clone, Serialize)]
pub struct ConflictInfo {
    pub routes: [String; 2],
    pub kind: ConflictKind,
    pub zones: [ZoneInfo; 2],
    pub priority: String,
    pub yielding: String,
    pub rule: PriorityRule,
}

#[derive(Debug, Clone, Serialize)]
pub struct LaneInfo {
    pub id: String,
    pub kind: LaneKind,
    pub arm: Option<String>,
    pub length: f64,
    pub speed_limit: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct MapInfo {
    pub name: String,
    pub description: Option<String>,
    pub conflict_footprint: VehicleFootprint,
    pub arms: Vec<ArmInfo>,
    pub lanes: Vec<LaneInfo>,
    pub routes: Vec<RouteInfo>,
    pub conflicts: Vec<ConflictInfo>,
    /// Route pairs leaving from one approach lane (leader and follower until they part).
    pub shared_approach: Vec<[String; 2]>,
}

impl MapInfo {
    pub fn of(map: &Map) -> Self {
        let rid = |r: usize| map.routes[r].id.clone();
        Self {
            name: map.name().to_string(),
            description: map.spec.description.clone(),
            conflict_footprint: map.footprint,
            arms: map
                .arms
                .iter()
                .enumerate()
                .map(|(i, a)| ArmInfo {
                    id: a.id.clone(),
                    rank: a.rank,
                    name: a.name.clone(),
                    speed_limit: map
                        .lanes
                        .iter()
                        .find(|l| l.arm == Some(i) && l.kind == LaneKind::Approach)
                        .map(|l| l.speed_limit),
                })
                .collect(),
            lanes: map
                .lanes
                .iter()
                .map(|l| LaneInfo {
                    id: l.id.clone(),
                    kind: l.kind,
                    arm: l.arm.map(|a| map.arms[a].id.clone()),
                    length: l.length(),
                    speed_limit: l.speed_limit,
                })
                .collect(),
            routes: map
                .routes
                .iter()
                .map(|r| RouteInfo {
                    id: r.id.clone(),
                    from_arm: map.arms[r.from_arm].id.clone(),
                    to_arm: map.arms[r.to_arm].id.clone(),
                    turn: r.turn,
                    lanes: r.lanes.iter().map(|&l| map.lanes[l].id.clone()).collect(),
                    s_min: r.s_min,
                    s_max: r.s_max,
                    entry_s: r.entry_s(),
                    exit_s: r.exit_s,
                    stop_line_s: r.stop_line_s,
                    speed_limits: r
                        .lanes
                        .iter()
                        .enumerate()
                        .map(|(k, &l)| {
                            (
                                r.lane_start[k],
                                r.lane_start.get(k + 1).copied().unwrap_or(r.s_max),
                                map.lanes[l].speed_limit,
                            )
                        })
                        .collect(),
                })
                .collect(),
            conflicts: map
                .conflicts
                .iter()
                .map(|c| ConflictInfo {
                    routes: [rid(c.route_a), rid(c.route_b)],
                    kind: c.kind,
                    zones: [
                        ZoneInfo { route: rid(c.route_a), s: c.zone_a },
                        ZoneInfo { route: rid(c.route_b), s: c.zone_b },
                    ],
                    priority: rid(c.other(c.yielding).expect("yielding is one of the pair")),
                    yielding: rid(c.yielding),
                    rule: c.rule,
                })
                .collect(),
            shared_approach: map.shared_approach.iter().map(|&(a, b)| [rid(a), rid(b)]).collect(),
        }
    }

    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("MapInfo serialises")
    }
}

/// Route attributes at many arc lengths, one array per field.
#[derive(Debug, Clone, Default)]
pub struct RouteSamples {
    pub s: Vec<f64>,
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub heading: Vec<f64>,
    pub curvature: Vec<f64>,
    pub speed_limit: Vec<f64>,
    pub width_left: Vec<f64>,
    pub width_right: Vec<f64>,
}

impl RouteSamples {
    pub fn at(map: &Map, route: usize, s: &[f64]) -> Self {
        let mut out = Self::default();
        for &si in s {
            let p = map.route_point(route, si);
            out.s.push(si);
            out.x.push(p.x);
            out.y.push(p.y);
            out.heading.push(p.heading);
            out.curvature.push(p.curvature);
            out.speed_limit.push(p.speed_limit);
            out.width_left.push(p.width_left);
            out.width_right.push(p.width_right);
        }
        out
    }

    /// Every `step` metres over the whole route, the last sample at its end.
    pub fn along(map: &Map, route: usize, step: f64) -> Self {
        let r = &map.routes[route];
        let n = (r.length() / step).floor() as usize;
        let mut s: Vec<f64> = (0..=n).map(|k| r.s_min + k as f64 * step).collect();
        if r.s_max - s[n] > 1e-9 {
            s.push(r.s_max);
        }
        Self::at(map, route, &s)
    }

    /// `along` for a route named by id; the step must be > 0 m.
    pub fn along_route(map: &Map, route: &str, step: f64) -> Result<Self, QueryError> {
        if !(step.is_finite() && step > 0.0) {
            return Err(QueryError::Invalid(format!("step must be > 0 m, got {step}")));
        }
        Ok(Self::along(map, map.route_index(route)?, step))
    }

    /// `at` for a route named by id; every arc length must be finite.
    pub fn at_route(map: &Map, route: &str, s: &[f64]) -> Result<Self, QueryError> {
        let r = map.route_index(route)?;
        if let Some(&bad) = s.iter().find(|v| !v.is_finite()) {
            return Err(QueryError::NonFinite { what: "arc length", value: bad });
        }
        Ok(Self::at(map, r, s))
    }
}
