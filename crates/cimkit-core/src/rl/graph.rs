//! The scene graph of the RL planner (the paper's section III-D.2): vertices are vehicles,
//! directed edges of two types carry what one vehicle needs to know about another. Built from a
//! lane-based scene, so the simulator's world and the planner's internal rollout share it.
//!
//! - `same_lane`: from a vehicle to the one right behind it on its path (leader to follower);
//! - `crossing`: both ways between vehicles on paths that cross or merge, while neither has left
//!   the zone. For an HDV whose route is unknown (still on its approach) there is an edge for
//!   every route it may take that conflicts; once it has turned, only its route's remain.

use crate::error::{Error, QueryError};
use crate::map::right_of_way::Turn;
use crate::map::MapTables;
use crate::scene::{leader, Scene, SceneIndex, SceneState, View};

pub const NODE_FEATURES: [&str; 17] = [
    "speed",
    "accel",
    "d_entry",
    "d_exit",
    "v_max",
    "cav",
    "route_known",
    "turn_main",
    "turn_straight",
    "turn_left",
    "turn_right",
    "length",
    "d_wait",
    "obstacle_gap",
    "obstacle_speed",
    "held",
    "cap",
];
pub const EDGE_FEATURES: [&str; 9] = [
    "distance",
    "bearing_sin",
    "bearing_cos",
    "v_rel",
    "d_zone_target",
    "d_zone_source",
    "source_has_priority",
    "source_claimed",
    "target_claimed",
];
pub const SAME_LANE: u8 = 0;
pub const CROSSING: u8 = 1;

/// Feature scales: distances in 50 m, speeds in 10 m/s, accelerations in 3 m/s^2.
const D: f64 = 50.0;
const V: f64 = 10.0;
const A: f64 = 3.0;
/// What each of NODE_FEATURES is divided by (1: a flag), for learners that need the physical
/// value back (the critic reads the shield's cap in m/s^2).
pub const NODE_SCALES: [f64; NODE_FEATURES.len()] = [V, A, D, D, V, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 5.0, D, D, V, 1.0, A];

#[derive(Debug, Clone, Default, PartialEq)]
pub struct SceneGraph {
    pub x: Vec<[f32; NODE_FEATURES.len()]>,
    /// Edge k goes from vehicle src[k] to dst[k] (indices into the scene's vehicles).
    pub src: Vec<u32>,
    pub dst: Vec<u32>,
    pub edge_type: Vec<u8>,
    pub edge_attr: Vec<[f32; EDGE_FEATURES.len()]>,
}

impl SceneGraph {
    /// A graph from its arrays (as PyG holds them), refusing ragged or out-of-range parts:
    /// `x` n rows of NODE_FEATURES, edges from `src` to `dst` (vertex indices) of type
    /// `edge_type` (`SAME_LANE`, `CROSSING`) with a row of EDGE_FEATURES each.
    pub fn from_parts(
        x: Vec<[f32; NODE_FEATURES.len()]>,
        src: Vec<u32>,
        dst: Vec<u32>,
        edge_type: Vec<u8>,
        edge_attr: Vec<[f32; EDGE_FEATURES.len()]>,
    ) -> Result<Self, Error> {
        let (n, m) = (x.len(), src.len());
        if dst.len() != m || edge_type.len() != m || edge_attr.len() != m {
            return Err(QueryError::Invalid(format!(
                "scene graph: {m} sources, {} targets, {} types, {} edge rows",
                dst.len(),
                edge_type.len(),
                edge_attr.len()
            ))
            .into());
        }
        if let Some(k) = (0..m).find(|&k| src[k] as usize >= n || dst[k] as usize >= n) {
            return Err(
                QueryError::Invalid(format!("scene graph: edge {k} names a vertex beyond the {n} there are")).into()
            );
        }
        if let Some(k) = edge_type.iter().position(|&t| t != SAME_LANE && t != CROSSING) {
            return Err(QueryError::Invalid(format!("scene graph: edge {k} has unknown type {}", edge_type[k])).into());
        }
        if x.iter().flatten().chain(edge_attr.iter().flatten()).any(|v| !v.is_finite()) {
            return Err(QueryError::Invalid("scene graph: non-finite feature".into()).into());
        }
        Ok(Self { x, src, dst, edge_type, edge_attr })
    }
}

/// [m] Beyond this an obstacle counts as none.
const OBSTACLE_RANGE: f64 = 150.0;

/// What the safety shield found this step, per vehicle: the views (nearest of leader and stop
/// point) and the caps on the acceleration (`rl::shield::caps`).
#[derive(Debug, Clone, Copy)]
pub struct ShieldView<'a> {
    pub views: &'a [View],
    pub caps: &'a [f64],
}

/// The graph of a scene in state `st`; `accel` gives each vehicle's current acceleration.
pub fn scene_graph(
    map: &MapTables,
    scene: &Scene,
    index: &SceneIndex,
    st: &SceneState,
    accel: &[f64],
    shield: ShieldView<'_>,
) -> SceneGraph {
    let vs = &scene.vehicles;
    let n = vs.len();
    let mut g = SceneGraph::default();
    let pose: Vec<(f64, f64, f64)> = (0..n).map(|i| map.tables[vs[i].route].pose(st.s[i])).collect();
    for (i, v) in vs.iter().enumerate() {
        let route = map.map.route(v.route);
        let table = &map.tables[v.route];
        let known = v.routes.count_ones() == 1;
        let turn = |t: Turn| (known && route.turn == t) as u8 as f64;
        let flag = |b: bool| b as u8 as f64;
        let raw = [
            st.v[i],
            accel[i],
            -st.s[i],
            route.exit_s - st.s[i],
            table.speed_limit[table.index(st.s[i])],
            flag(v.cav),
            flag(known),
            turn(Turn::FollowMainRoad),
            turn(Turn::Straight),
            turn(Turn::Left),
            turn(Turn::Right),
            v.length,
            index.wait(i) - st.s[i],
            shield.views[i].lead.map_or(OBSTACLE_RANGE, |l| l.gap.min(OBSTACLE_RANGE)),
            shield.views[i].lead.map_or(st.v[i], |l| l.v),
            flag(shield.views[i].held_by.is_some()),
            shield.caps[i],
        ];
        g.x.push(std::array::from_fn(|k| (raw[k] / NODE_SCALES[k]) as f32));
    }
    let bearing = |i: usize, j: usize| {
        let ((xi, yi, hi), (xj, yj, _)) = (pose[i], pose[j]);
        let a = (yj - yi).atan2(xj - xi) - hi;
        ((xj - xi).hypot(yj - yi), a.sin(), a.cos())
    };
    let push = |g: &mut SceneGraph, src: usize, dst: usize, kind: u8, attr: [f64; EDGE_FEATURES.len()]| {
        g.src.push(src as u32);
        g.dst.push(dst as u32);
        g.edge_type.push(kind);
        g.edge_attr.push(attr.map(|a| a as f32));
    };
    // a has claimed its zone with b, or taken the gap in front of it.
    let claimed = |a: usize, b: usize| (st.committed[a] & (1u64 << b) != 0) as u8 as f64;
    for i in 0..n {
        if !st.active[i] {
            continue;
        }
        if let Some((j, gap)) = leader(map, scene, index, st, i) {
            let (_, sin, cos) = bearing(i, j);
            push(&mut g, j, i, SAME_LANE, [gap / D, sin, cos, (st.v[j] - st.v[i]) / V, 0.0, 0.0, 1.0, 0.0, 0.0]);
        }
        for j in 0..n {
            if j == i || !st.active[j] {
                continue;
            }
            // One crossing edge j -> i per pair: the conflict that comes first for i.
            let first = index
                .conflicts(i, j)
                .iter()
                .filter(|pc| st.s[i] <= pc.zi[1] && st.s[j] <= pc.zj[1])
                .min_by(|a, b| a.zi[0].total_cmp(&b.zi[0]));
            if let Some(pc) = first {
                let (d, sin, cos) = bearing(i, j);
                let priority = if pc.i_yields { 1.0 } else { -1.0 };
                let attr = [
                    d / D,
                    sin,
                    cos,
                    (st.v[j] - st.v[i]) / V,
                    (pc.zi[0] - st.s[i]) / D,
                    (pc.zj[0] - st.s[j]) / D,
                    priority,
                    claimed(j, i),
                    claimed(i, j),
                ];
                push(&mut g, j, i, CROSSING, attr);
            }
        }
    }
    g
}
