//! The map's build pipeline: a `MapSpec` validated, its lanes sampled into C1 routes, conflict
//! zones found, entries and exits placed, turns classified and the right of way assigned.

use std::collections::HashMap;

use super::conflict::{overlap_zones, Conflict, ConflictKind, Footprints, CONFLICT_SAMPLE_STEP};
use super::geometry::Vec2;
use super::index::SegmentIndex;
use super::lane::{Lane, LANE_SAMPLE_STEP};
use super::right_of_way::{classify_turn, priority, Approaching, Turn};
use super::route::Route;
use super::spec::{LaneKind, MapSpec, Rank, VehicleFootprint};
use super::spline::{bessel_tangents, sample_curve};
use super::{Arm, Map, CONNECTION_TOLERANCE};
use crate::error::MapError;

fn invalid(msg: String) -> MapError {
    MapError::Invalid(msg)
}

impl Map {
    pub fn from_json(text: &str) -> Result<Self, MapError> {
        Self::build(MapSpec::from_json(text)?)
    }

    /// Validates the spec and derives everything else from it.
    pub fn build(spec: MapSpec) -> Result<Self, MapError> {
        let arms = build_arms(&spec)?;
        let arm_by_id: HashMap<&str, usize> = arms.iter().enumerate().map(|(i, a)| (a.id.as_str(), i)).collect();
        let lane_by_id = validate_lanes(&spec, &arm_by_id)?;
        let route_lanes = validate_routes(&spec, &lane_by_id)?;
        let fp = spec.conflict_footprint;
        if !(fp.length.is_finite() && fp.width.is_finite() && fp.length > 0.0 && fp.width > 0.0) {
            return Err(invalid(format!(
                "conflict_footprint must have positive length and width, got {} x {}",
                fp.length, fp.width
            )));
        }
        let lanes = sample_lanes(&spec, &arm_by_id, &route_lanes);
        let mut routes: Vec<Route> =
            spec.routes.iter().zip(&route_lanes).map(|(r, ls)| raw_route(&r.id, ls, &lanes)).collect();
        let mut conflicts = find_conflicts(&routes, &lanes, fp);
        let shared_approach = shared_approach_pairs(&routes);
        place_entries_and_exits(&mut routes, &mut conflicts);
        classify_turns(&mut routes, &lanes, &arms);
        assign_right_of_way(&mut conflicts, &routes, &lanes, &arms);
        let mut conflicts_of = vec![Vec::new(); routes.len()];
        for (i, c) in conflicts.iter().enumerate() {
            conflicts_of[c.route_a].push(i);
            conflicts_of[c.route_b].push(i);
        }
        let index = SegmentIndex::build(&lanes);
        let route_by_id = routes.iter().enumerate().map(|(i, r)| (r.id.clone(), i)).collect();
        Ok(Self {
            spec,
            arms,
            lanes,
            routes,
            conflicts,
            shared_approach,
            footprint: fp,
            index,
            route_by_id,
            lane_by_id,
            conflicts_of,
        })
    }
}

fn build_arms(spec: &MapSpec) -> Result<Vec<Arm>, MapError> {
    let mut seen = HashMap::new();
    for a in &spec.arms {
        if seen.insert(a.id.as_str(), ()).is_some() {
            return Err(invalid(format!("arm '{}' is defined twice", a.id)));
        }
    }
    Ok(spec.arms.iter().map(|a| Arm { id: a.id.clone(), rank: a.rank, name: a.name.clone() }).collect())
}

fn validate_lanes(spec: &MapSpec, arm_by_id: &HashMap<&str, usize>) -> Result<HashMap<String, usize>, MapError> {
    let mut by_id = HashMap::new();
    for (i, l) in spec.lanes.iter().enumerate() {
        if by_id.insert(l.id.clone(), i).is_some() {
            return Err(invalid(format!("lane '{}' is defined twice", l.id)));
        }
        match (&l.arm, l.kind) {
            (None, LaneKind::Approach | LaneKind::Exit) => {
                return Err(invalid(format!("lane '{}': an {:?} lane needs an arm", l.id, l.kind).to_lowercase()));
            }
            (Some(a), _) if !arm_by_id.contains_key(a.as_str()) => {
                return Err(invalid(format!("lane '{}': unknown arm '{}'", l.id, a)));
            }
            _ => {}
        }
        if !(l.speed_limit.is_finite() && l.speed_limit > 0.0) {
            return Err(invalid(format!("lane '{}': speed limit must be > 0 m/s, got {}", l.id, l.speed_limit)));
        }
        for (what, w) in [("width_left", l.width_left), ("width_right", l.width_right)] {
            if !(w.is_finite() && w >= 0.0) {
                return Err(invalid(format!("lane '{}': {what} must be >= 0 m, got {w}", l.id)));
            }
        }
        if l.points.len() < 2 {
            return Err(invalid(format!("lane '{}' needs at least 2 points, has {}", l.id, l.points.len())));
        }
        for (k, p) in l.points.iter().enumerate() {
            if !(p[0].is_finite() && p[1].is_finite()) {
                return Err(invalid(format!(
                    "lane '{}': point {k} has a non-finite coordinate ({}, {})",
                    l.id, p[0], p[1]
                )));
            }
        }
        let length: f64 =
            l.points.windows(2).map(|w| Vec2::new(w[0][0], w[0][1]).dist(Vec2::new(w[1][0], w[1][1]))).sum();
        if length < 1e-6 {
            return Err(invalid(format!("lane '{}' has zero length", l.id)));
        }
        if let Some(k) =
            l.points.windows(2).position(|w| Vec2::new(w[0][0], w[0][1]).dist(Vec2::new(w[1][0], w[1][1])) < 1e-6)
        {
            return Err(invalid(format!("lane '{}': points {k} and {} coincide", l.id, k + 1)));
        }
    }
    Ok(by_id)
}

fn validate_routes(spec: &MapSpec, lane_by_id: &HashMap<String, usize>) -> Result<Vec<Vec<usize>>, MapError> {
    if spec.routes.is_empty() {
        return Err(invalid("map has no routes".to_string()));
    }
    let mut seen = HashMap::new();
    let mut all = Vec::new();
    for r in &spec.routes {
        if seen.insert(r.id.as_str(), ()).is_some() {
            return Err(invalid(format!("route '{}' is defined twice", r.id)));
        }
        if r.lanes.is_empty() {
            return Err(invalid(format!("route '{}' has no lanes", r.id)));
        }
        let mut ls = Vec::new();
        for id in &r.lanes {
            let li = *lane_by_id.get(id).ok_or_else(|| invalid(format!("route '{}': unknown lane '{}'", r.id, id)))?;
            ls.push(li);
        }
        let (first, last) = (&spec.lanes[ls[0]], &spec.lanes[*ls.last().unwrap()]);
        if first.kind != LaneKind::Approach {
            return Err(invalid(format!("route '{}' must start on an approach lane, '{}' is not one", r.id, first.id)));
        }
        if last.kind != LaneKind::Exit {
            return Err(invalid(format!("route '{}' must end on an exit lane, '{}' is not one", r.id, last.id)));
        }
        for w in ls.windows(2) {
            let (a, b) = (&spec.lanes[w[0]], &spec.lanes[w[1]]);
            let end = a.points[a.points.len() - 1];
            let start = b.points[0];
            let gap = Vec2::new(end[0], end[1]).dist(Vec2::new(start[0], start[1]));
            if gap > CONNECTION_TOLERANCE {
                return Err(invalid(format!(
                    "route '{}' has a gap of {gap:.2} m between lane '{}' and lane '{}'",
                    r.id, a.id, b.id
                )));
            }
        }
        all.push(ls);
    }
    Ok(all)
}

/// Samples every lane; lanes that meet in some route share one tangent at their joint node, so
/// every route is C1 (no heading jumps) across lane boundaries.
fn sample_lanes(spec: &MapSpec, arm_by_id: &HashMap<&str, usize>, route_lanes: &[Vec<usize>]) -> Vec<Lane> {
    let n = spec.lanes.len();
    let pts: Vec<Vec<Vec2>> =
        spec.lanes.iter().map(|l| l.points.iter().map(|p| Vec2::new(p[0], p[1])).collect()).collect();
    // Union-find over lane ends: handle 2i = start of lane i, 2i + 1 = its end.
    let mut parent: Vec<usize> = (0..2 * n).collect();
    fn find(p: &mut [usize], mut x: usize) -> usize {
        while p[x] != x {
            p[x] = p[p[x]];
            x = p[x];
        }
        x
    }
    for ls in route_lanes {
        for w in ls.windows(2) {
            let (a, b) = (find(&mut parent, 2 * w[0] + 1), find(&mut parent, 2 * w[1]));
            parent[a] = b;
        }
    }
    let mut node_dir: HashMap<usize, Vec2> = HashMap::new();
    for (i, p) in pts.iter().enumerate() {
        let k = p.len();
        let start_dir = (p[1] - p[0]).normalized();
        let end_dir = (p[k - 1] - p[k - 2]).normalized();
        for (handle, dir) in [(2 * i, start_dir), (2 * i + 1, end_dir)] {
            let root = find(&mut parent, handle);
            *node_dir.entry(root).or_default() = *node_dir.get(&root).unwrap_or(&Vec2::default()) + dir;
        }
    }
    let mut lanes = Vec::with_capacity(n);
    for (i, l) in spec.lanes.iter().enumerate() {
        let start = node_dir[&find(&mut parent, 2 * i)];
        let end = node_dir[&find(&mut parent, 2 * i + 1)];
        let tangents =
            bessel_tangents(&pts[i], (start.norm() > 1e-9).then_some(start), (end.norm() > 1e-9).then_some(end));
        lanes.push(Lane {
            id: l.id.clone(),
            kind: l.kind,
            arm: l.arm.as_ref().map(|a| arm_by_id[a.as_str()]),
            speed_limit: l.speed_limit,
            width_left: l.width_left,
            width_right: l.width_right,
            line: sample_curve(&pts[i], &tangents, LANE_SAMPLE_STEP),
        });
    }
    lanes
}

/// A route with s = 0 at its start; `place_entries_and_exits` moves the origin to the entry.
fn raw_route(id: &str, ls: &[usize], lanes: &[Lane]) -> Route {
    let mut lane_start = Vec::with_capacity(ls.len());
    let mut acc = 0.0;
    for &l in ls {
        lane_start.push(acc);
        acc += lanes[l].length();
    }
    Route {
        id: id.to_string(),
        from_arm: lanes[ls[0]].arm.expect("validated: approach lanes have an arm"),
        to_arm: lanes[*ls.last().unwrap()].arm.expect("validated: exit lanes have an arm"),
        lanes: ls.to_vec(),
        lane_start,
        s_min: 0.0,
        s_max: acc,
        exit_s: 0.0,
        stop_line_s: 0.0,
        turn: Turn::Straight,
    }
}

fn shares_lane(a: &Route, b: &Route) -> bool {
    a.lanes.iter().any(|l| b.lanes.contains(l))
}

pub(super) fn footprints(route: &Route, skip: &[usize], lanes: &[Lane], fp: VehicleFootprint) -> Footprints {
    let n = (route.length() / CONFLICT_SAMPLE_STEP) as usize;
    Footprints::new(
        (0..=n)
            .map(|k| route.s_min + k as f64 * CONFLICT_SAMPLE_STEP)
            .filter(|&s| !skip.contains(&route.lanes[route.lane_slot(s)]))
            .map(|s| {
                let p = route.point_at(lanes, s);
                (s, Vec2::new(p.x, p.y), p.heading)
            }),
        fp,
    )
}

fn find_conflicts(routes: &[Route], lanes: &[Lane], fp: VehicleFootprint) -> Vec<Conflict> {
    let mut out = Vec::new();
    for a in 0..routes.len() {
        for b in a + 1..routes.len() {
            let (ra, rb) = (&routes[a], &routes[b]);
            if ra.lanes[0] == rb.lanes[0] {
                continue; // same approach lane: leader and follower, not a conflict
            }
            let shared: Vec<usize> = ra.lanes.iter().copied().filter(|l| rb.lanes.contains(l)).collect();
            let Some((zone_a, zone_b)) =
                overlap_zones(&footprints(ra, &shared, lanes, fp), &footprints(rb, &shared, lanes, fp))
            else {
                continue;
            };
            let kind = if shares_lane(ra, rb) { ConflictKind::Merging } else { ConflictKind::Crossing };
            out.push(Conflict {
                route_a: a,
                route_b: b,
                kind,
                zone_a,
                zone_b,
                yielding: b,
                rule: crate::map::right_of_way::PriorityRule::RightBeforeLeft,
            });
        }
    }
    out
}

fn shared_approach_pairs(routes: &[Route]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    for a in 0..routes.len() {
        for b in a + 1..routes.len() {
            if routes[a].lanes[0] == routes[b].lanes[0] {
                out.push((a, b));
            }
        }
    }
    out
}

/// The junction of a route spans its junction lanes and every conflict zone on it. All routes of
/// one approach lane share the entry (their stop line), so it lies on the shared lane.
fn place_entries_and_exits(routes: &mut [Route], conflicts: &mut [Conflict]) {
    let mut entry_of_lane: HashMap<usize, f64> = HashMap::new();
    let mut exit_raw = vec![0.0; routes.len()];
    for (r, route) in routes.iter().enumerate() {
        let junction_start = route.lane_start.get(1).copied().unwrap_or(route.s_max);
        let last = route.lanes.len() - 1;
        let junction_end = if route.lanes.len() > 1 { route.lane_start[last] } else { route.s_max };
        let zones = conflicts.iter().filter_map(|c| c.zone_on(r));
        let (mut start, mut end) = (junction_start, junction_end);
        for z in zones {
            start = start.min(z[0]);
            end = end.max(z[1]);
        }
        let e = entry_of_lane.entry(route.lanes[0]).or_insert(start);
        *e = e.min(start);
        exit_raw[r] = end;
    }
    let shift: Vec<f64> = routes.iter().map(|r| entry_of_lane[&r.lanes[0]]).collect();
    for (r, route) in routes.iter_mut().enumerate() {
        let d = shift[r];
        route.lane_start.iter_mut().for_each(|s| *s -= d);
        route.s_min -= d;
        route.s_max -= d;
        route.exit_s = exit_raw[r] - d;
        route.stop_line_s = 0.0;
    }
    for c in conflicts.iter_mut() {
        let (da, db) = (shift[c.route_a], shift[c.route_b]);
        c.zone_a = [c.zone_a[0] - da, c.zone_a[1] - da];
        c.zone_b = [c.zone_b[0] - db, c.zone_b[1] - db];
    }
}

fn entry_exit_headings(route: &Route, lanes: &[Lane]) -> (f64, f64) {
    let first = &lanes[route.lanes[0]];
    let last_start = *route.lane_start.last().unwrap();
    (first.point_at(first.length()).heading, route.point_at(lanes, last_start).heading)
}

fn classify_turns(routes: &mut [Route], lanes: &[Lane], arms: &[Arm]) {
    let major = |a: usize| arms[a].rank == Rank::Major;
    let headings: Vec<(f64, f64)> = routes.iter().map(|r| entry_exit_headings(r, lanes)).collect();
    let turns: Vec<Turn> = routes
        .iter()
        .enumerate()
        .map(|(i, r)| {
            let main_exit = routes
                .iter()
                .enumerate()
                .find(|(_, o)| o.lanes[0] == r.lanes[0] && major(o.from_arm) && major(o.to_arm))
                .map(|(j, _)| headings[j].1);
            classify_turn(major(r.from_arm), major(r.to_arm), headings[i].0, headings[i].1, main_exit)
        })
        .collect();
    for (r, t) in routes.iter_mut().zip(turns) {
        r.turn = t;
    }
}

fn assign_right_of_way(conflicts: &mut [Conflict], routes: &[Route], lanes: &[Lane], arms: &[Arm]) {
    let approaching = |r: usize| {
        let route = &routes[r];
        let p = route.point_at(lanes, 0.0);
        Approaching {
            major: arms[route.from_arm].rank == Rank::Major,
            turn: route.turn,
            entry: Vec2::new(p.x, p.y),
            entry_heading: p.heading,
        }
    };
    for c in conflicts.iter_mut() {
        let (a_first, rule) = priority(&approaching(c.route_a), &approaching(c.route_b));
        c.yielding = if a_first { c.route_b } else { c.route_a };
        c.rule = rule;
    }
}
