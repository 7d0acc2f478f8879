//! Parametric junctions (T and four-way, any arm angles, bent arms): generates a `MapSpec`, so
//! generated layouts go through the same validation, conflict and right-of-way logic as files.

use serde::{Deserialize, Serialize};

use crate::error::MapError;
use crate::map::geometry::Vec2;
use crate::map::spec::{ArmSpec, LaneKind, LaneSpec, MapSpec, Rank, RouteSpec, VehicleFootprint, FORMAT, VERSION};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmParams {
    pub id: String,
    /// Direction from the junction centre out along the arm [deg], counter-clockwise from east.
    pub angle_deg: f64,
    pub rank: Rank,
    /// [m/s]
    pub speed_limit: f64,
    /// How far the arm turns after `bend_at` metres, over `bend_length` metres [deg], > 0 left.
    #[serde(default)]
    pub bend_deg: f64,
    #[serde(default = "default_bend_at")]
    pub bend_at: f64,
    #[serde(default = "default_bend_length")]
    pub bend_length: f64,
}

impl ArmParams {
    /// A straight arm.
    pub fn new(id: &str, angle_deg: f64, rank: Rank, speed_limit: f64) -> Self {
        Self {
            id: id.into(),
            angle_deg,
            rank,
            speed_limit,
            bend_deg: 0.0,
            bend_at: default_bend_at(),
            bend_length: default_bend_length(),
        }
    }
}

fn default_bend_at() -> f64 {
    40.0
}
fn default_bend_length() -> f64 {
    40.0
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JunctionParams {
    pub name: String,
    pub arms: Vec<ArmParams>,
    /// Lane width [m]; each direction has one lane.
    #[serde(default = "default_lane_width")]
    pub lane_width: f64,
    /// Distance from the centre at which approach lanes end and exit lanes start [m].
    #[serde(default = "default_junction_radius")]
    pub junction_radius: f64,
    /// Length of each arm beyond the junction radius [m].
    #[serde(default = "default_arm_length")]
    pub arm_length: f64,
}

fn default_lane_width() -> f64 {
    3.5
}
fn default_junction_radius() -> f64 {
    10.0
}
fn default_arm_length() -> f64 {
    150.0
}

impl JunctionParams {
    /// A T-junction: arms 0 and 1 form the main road, arm 2 is the minor road.
    fn with_arms(name: &str, arms: Vec<ArmParams>) -> Self {
        Self {
            name: name.into(),
            arms,
            lane_width: default_lane_width(),
            junction_radius: default_junction_radius(),
            arm_length: default_arm_length(),
        }
    }

    /// A T-junction: arms 0 and 1 form the main road, arm 2 is the minor road.
    pub fn t_junction(angles_deg: [f64; 3], speed_limits: [f64; 3]) -> Self {
        let rank = |i: usize| if i < 2 { Rank::Major } else { Rank::Minor };
        let arms = ["A", "B", "C"]
            .iter()
            .enumerate()
            .map(|(i, id)| ArmParams::new(id, angles_deg[i], rank(i), speed_limits[i]));
        Self::with_arms("t-junction", arms.collect())
    }

    /// A four-way junction: arms 0 and 2 (opposite) are the main road.
    pub fn four_way(angles_deg: [f64; 4], speed_limit: f64) -> Self {
        let rank = |i: usize| if i == 0 || i == 2 { Rank::Major } else { Rank::Minor };
        let arms = ["A", "B", "C", "D"]
            .iter()
            .enumerate()
            .map(|(i, id)| ArmParams::new(id, angles_deg[i], rank(i), speed_limit));
        Self::with_arms("four-way", arms.collect())
    }

    fn validate(&self) -> Result<(), MapError> {
        let bad = |m: String| Err(MapError::Invalid(m));
        if self.arms.len() < 3 || self.arms.len() > 6 {
            return bad(format!("a junction needs 3 to 6 arms, got {}", self.arms.len()));
        }
        for (what, v) in [
            ("lane_width", self.lane_width),
            ("junction_radius", self.junction_radius),
            ("arm_length", self.arm_length),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(format!("{what} must be > 0, got {v}"));
            }
        }
        if self.junction_radius < self.lane_width {
            return bad(format!(
                "junction_radius {} m is smaller than the lane width {} m",
                self.junction_radius, self.lane_width
            ));
        }
        for a in &self.arms {
            if !(a.speed_limit.is_finite() && a.speed_limit > 0.0) {
                return bad(format!("arm '{}': speed limit must be > 0 m/s, got {}", a.id, a.speed_limit));
            }
            if !(a.angle_deg.is_finite() && a.bend_deg.is_finite() && a.bend_deg.abs() < 120.0) {
                return bad(format!("arm '{}': angle and bend must be finite, bend below 120 deg", a.id));
            }
        }
        let mut angles: Vec<f64> = self.arms.iter().map(|a| a.angle_deg.rem_euclid(360.0)).collect();
        angles.sort_by(f64::total_cmp);
        let gaps = angles.windows(2).map(|w| w[1] - w[0]).chain([angles[0] + 360.0 - angles[angles.len() - 1]]);
        if gaps.fold(f64::INFINITY, f64::min) < 30.0 {
            return bad("arms must be at least 30 degrees apart".into());
        }
        Ok(())
    }

    pub fn build_spec(&self) -> Result<MapSpec, MapError> {
        self.validate()?;
        let half = 0.5 * self.lane_width;
        let mut lanes = Vec::new();
        let mut ends = Vec::new(); // (approach end, heading in, exit start, heading out) per arm
        for a in &self.arms {
            let axis = arm_axis(a, self.junction_radius, self.arm_length);
            // Right-hand traffic: inbound on the arm's left side seen from the centre.
            let offset = |k: usize, side: f64| {
                let (p, h) = axis[k];
                p + Vec2::from_angle(h).perp() * (side * half)
            };
            let inbound: Vec<[f64; 2]> = (0..axis.len()).rev().map(|k| offset(k, 1.0)).map(|p| [p.x, p.y]).collect();
            let outbound: Vec<[f64; 2]> = (0..axis.len()).map(|k| offset(k, -1.0)).map(|p| [p.x, p.y]).collect();
            let h0 = axis[0].1;
            ends.push((offset(0, 1.0), h0 + std::f64::consts::PI, offset(0, -1.0), h0));
            for (suffix, kind, pts) in [("in", LaneKind::Approach, inbound), ("out", LaneKind::Exit, outbound)] {
                lanes.push(LaneSpec {
                    id: format!("{}_{suffix}", a.id),
                    kind,
                    arm: Some(a.id.clone()),
                    speed_limit: a.speed_limit,
                    width_left: half,
                    width_right: half,
                    points: pts,
                });
            }
        }
        let mut routes = Vec::new();
        for (i, from) in self.arms.iter().enumerate() {
            for (j, to) in self.arms.iter().enumerate() {
                if i == j {
                    continue;
                }
                let id = format!("{}_to_{}", from.id, to.id);
                lanes.push(LaneSpec {
                    id: format!("{}{}", from.id, to.id),
                    kind: LaneKind::Junction,
                    arm: None,
                    speed_limit: from.speed_limit.min(to.speed_limit),
                    width_left: half,
                    width_right: half,
                    points: connector(ends[i].0, ends[i].1, ends[j].2, ends[j].3),
                });
                routes.push(RouteSpec {
                    id,
                    lanes: vec![format!("{}_in", from.id), format!("{}{}", from.id, to.id), format!("{}_out", to.id)],
                });
            }
        }
        Ok(MapSpec {
            format: FORMAT.into(),
            version: VERSION,
            name: self.name.clone(),
            description: Some(format!("Generated {}-arm junction", self.arms.len())),
            georeference: None,
            conflict_footprint: VehicleFootprint::default(),
            arms: self.arms.iter().map(|a| ArmSpec { id: a.id.clone(), rank: a.rank, name: None }).collect(),
            lanes,
            routes,
        })
    }
}

/// Points of the arm's axis from the junction radius outwards, with the axis heading there.
fn arm_axis(a: &ArmParams, r0: f64, length: f64) -> Vec<(Vec2, f64)> {
    const STEP: f64 = 10.0;
    let theta = a.angle_deg.to_radians();
    let bend = a.bend_deg.to_radians();
    let heading_at = |r: f64| theta + bend * ((r - a.bend_at) / a.bend_length.max(1e-6)).clamp(0.0, 1.0);
    let mut p = Vec2::from_angle(theta) * r0;
    let mut out = vec![(p, theta)];
    let mut r = r0;
    let fine: f64 = 0.5;
    while r < r0 + length - 1e-9 {
        let next = (r + STEP).min(r0 + length);
        while r < next - 1e-9 {
            let d = fine.min(next - r);
            p = p + Vec2::from_angle(heading_at(r + 0.5 * d)) * d;
            r += d;
        }
        out.push((p, heading_at(r)));
    }
    out
}

/// A cubic Bezier from `p` (heading `hp`) to `q` (heading `hq`), as control points for the
/// lane spline. The first and last chords are short so the tangent at the joints is the lanes'.
fn connector(p: Vec2, hp: f64, q: Vec2, hq: f64) -> Vec<[f64; 2]> {
    let k = 0.4 * p.dist(q);
    let (c1, c2) = (p + Vec2::from_angle(hp) * k, q - Vec2::from_angle(hq) * k);
    [0.0, 0.03, 0.25, 0.5, 0.75, 0.97, 1.0]
        .iter()
        .map(|&t: &f64| {
            let u = 1.0 - t;
            let b = p * (u * u * u) + c1 * (3.0 * u * u * t) + c2 * (3.0 * u * t * t) + q * (t * t * t);
            [b.x, b.y]
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::conflict::ConflictKind;
    use crate::map::right_of_way::Turn;
    use crate::Map;

    fn conflicts(map: &Map) -> Vec<(String, String, ConflictKind, String)> {
        let mut v: Vec<_> = map
            .conflicts
            .iter()
            .map(|c| {
                (
                    map.routes[c.route_a].id.clone(),
                    map.routes[c.route_b].id.clone(),
                    c.kind,
                    map.routes[c.yielding].id.clone(),
                )
            })
            .collect();
        v.sort();
        v
    }

    #[test]
    fn a_right_angled_t_has_the_six_conflicts_of_a_t_junction() {
        // Main road west-east (A east, B west), minor road from the south (C).
        let map = Map::build(JunctionParams::t_junction([0.0, 180.0, 270.0], [13.9, 13.9, 8.3]).build_spec().unwrap())
            .unwrap();
        assert_eq!(map.conflicts.len(), 6, "{:?}", conflicts(&map));
        let turn = |id: &str| map.routes[map.route_index(id).unwrap()].turn;
        assert_eq!(turn("A_to_B"), Turn::FollowMainRoad);
        assert_eq!(turn("C_to_A"), Turn::Right);
        assert_eq!(turn("C_to_B"), Turn::Left);
        // Driving west from A, the minor arm C (south) is on the left.
        assert_eq!(turn("A_to_C"), Turn::Left);
        for c in &map.conflicts {
            let yielder = &map.routes[c.yielding];
            let other = &map.routes[c.other(c.yielding).unwrap()];
            if !map.is_major(c.yielding) {
                continue;
            }
            // Between main-road routes, only the left turn off the main road yields.
            assert_eq!(
                (yielder.turn, other.turn == Turn::Left),
                (Turn::Left, false),
                "{} yields to {}",
                yielder.id,
                other.id
            );
        }
        assert!(conflicts(&map)
            .iter()
            .all(|(a, b, _, y)| !(a.starts_with('C') || b.starts_with('C')) || y.starts_with('C')));
    }

    #[test]
    fn a_four_way_crossing_has_straight_crossings_and_right_before_left_on_equal_minor_arms() {
        let map = Map::build(JunctionParams::four_way([0.0, 90.0, 180.0, 270.0], 13.9).build_spec().unwrap()).unwrap();
        let c = map.conflict_between(map.route_index("B_to_D").unwrap(), map.route_index("A_to_C").unwrap()).unwrap();
        assert_eq!(c.kind, ConflictKind::Crossing);
        assert_eq!(map.routes[c.yielding].id, "B_to_D", "the minor road yields");
        // Opposite right turns never meet.
        assert!(map.conflict_between(map.route_index("A_to_D").unwrap(), map.route_index("C_to_B").unwrap()).is_none());
        assert!(map.routes.iter().all(|r| r.exit_s > 0.0));
    }

    #[test]
    fn bent_arms_and_skewed_angles_still_build_and_are_smooth() {
        let mut p = JunctionParams::t_junction([95.0, -25.0, 190.0], [8.33, 11.11, 11.11]);
        p.arms[0].bend_deg = 30.0;
        p.arms[1].bend_deg = -45.0;
        let map = Map::build(p.build_spec().unwrap()).unwrap();
        assert_eq!(map.conflicts.len(), 6);
        for (r, route) in map.routes.iter().enumerate() {
            let mut s = route.s_min;
            while s < route.s_max {
                assert!(map.route_point(r, s).curvature.abs() < 0.3, "{} at {s}", route.id);
                s += 0.5;
            }
        }
    }

    #[test]
    fn arms_closer_than_30_degrees_are_refused_with_a_reason() {
        let err = JunctionParams::t_junction([0.0, 20.0, 180.0], [10.0; 3]).build_spec().unwrap_err();
        assert!(err.to_string().contains("30 degrees"), "{err}");
    }
}
