//! The multi-agent training environment of the RL planner over the simulator's world: continuous
//! traffic (Poisson arrivals per approach at a demand drawn per episode, the first at t = 0; on
//! request a share of episodes starting with the paper's platoons), mixed traffic at a CAV
//! share drawn per episode, HDVs driven by the simulator's HDV model, several junction layouts.
//! One joint action: a longitudinal acceleration for every CAV, capped by the safety shield
//! (`rl::shield`) and commanded to the CAV's vehicle model (which still tracks its path with dead
//! time). Batched: many worlds per call.
//!
//! Reward per CAV and action step, by term (summed by the learner as it likes):
//! - `speed`: v / v_max * dt up to the limit, falling by 2 per unit of v / v_max above it;
//! - `smoothness`: -0.01 (da/dt)^2 * dt;
//! - `collision`: -COLLISION_PENALTY when a collision of the CAV starts;
//! - `stop`: -STOP_PENALTY * dt while it stands with no leader within STOP_FREE_GAP (a needless stop);
//! - `shield`: -SHIELD_PENALTY (a - cap)^2 * dt for the part of its action the shield cut.

use std::sync::Arc;

use crate::driver::ACCEL_RANGE;
use crate::error::{Error, QueryError};
use crate::map::MapTables;
use crate::rl::graph::{scene_graph, SceneGraph, ShieldView};
use crate::rl::shield;
use crate::scene::{leader, GapPolicy, Scene, SceneIndex, SceneState, SceneVehicle, CAV_SAFETY_TIME};
use crate::sim::rng::Rng;
use crate::sim::{EventKind, HumanDriver, SimConfig, VehicleKind, VehicleSpawn, World, DT};

pub const REWARD_TERMS: [&str; 5] = ["speed", "smoothness", "collision", "stop", "shield"];
pub const COLLISION_PENALTY: f64 = 10.0;
pub const STOP_PENALTY: f64 = 1.0;
pub const STOP_FREE_GAP: f64 = 10.0;
pub const SHIELD_PENALTY: f64 = 0.02;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrafficConfig {
    /// Arrivals per approach [vehicles/h], drawn uniformly per episode.
    pub demand: [f64; 2],
    /// Share of CAVs, drawn uniformly per episode.
    pub cav_share: [f64; 2],
    /// Episode length [s] and the time between actions [s] (a multiple of the 50 ms step).
    pub episode: f64,
    pub action_period: f64,
    /// How the human drivers decide at the junction.
    pub human_driver: HumanDriver,
    /// Share of episodes that start as the paper's scenarios do (`PLATOON`): a platoon on each
    /// approach, no gaps, the arrivals only after PLATOON_ARRIVALS. 0 (the default): none, and
    /// no draw for it, so the episodes are those of before.
    pub platoons: f64,
}

/// How a platoon episode starts (the paper's random scenarios, docs/evaluation.md).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlatoonStart {
    /// Vehicles per approach, 0 to this many; in all, 2 to `most`.
    pub per_approach: usize,
    pub most: usize,
    /// [m] before the entry: the first slot, then one every `spacing`.
    pub first: f64,
    pub spacing: f64,
    /// [m/s]
    pub speed: f64,
}

/// 0-4 vehicles per approach, 2-8 in all, the first 65 m before the entry and the next every
/// 15 m, at 8 m/s.
pub const PLATOON: PlatoonStart = PlatoonStart { per_approach: 4, most: 8, first: 65.0, spacing: 15.0, speed: 8.0 };
/// [s] when a platoon episode's arrivals begin.
pub const PLATOON_ARRIVALS: f64 = 15.0;
/// [m] past a route's start where a training vehicle spawns at the earliest: beyond the 3 m
/// within which the simulator refuses a spawn (`sim::state::SPAWN_MARGIN`), with 2 m to spare.
const ROUTE_START_ROOM: f64 = 5.0;

impl Default for TrafficConfig {
    fn default() -> Self {
        Self {
            demand: [200.0, 700.0],
            cav_share: [0.5, 1.0],
            episode: 60.0,
            action_period: 0.1,
            human_driver: HumanDriver::default(),
            platoons: 0.0,
        }
    }
}

/// One world's view after a step (or a reset).
#[derive(Debug, Clone, Default)]
pub struct WorldView {
    pub graph: SceneGraph,
    pub ids: Vec<u32>,
    pub cav: Vec<bool>,
    /// Each vehicle's position on its centerline relative to the junction's centre (the mean of
    /// the routes' entry points) [m] and its heading [rad]: for observations without edges.
    pub pose: Vec<[f64; 3]>,
    /// reward[term][k]: the term for vehicle reward_ids[k] (0 for HDVs). The same vehicles as
    /// `ids`, except when the episode ended: then the rewards are the old episode's last and the
    /// graph is the new episode's first.
    pub reward: [Vec<f64>; REWARD_TERMS.len()],
    pub reward_ids: Vec<u32>,
    /// The episode ended with this step; the world starts over with new traffic.
    pub done: bool,
}

struct EnvWorld {
    world: World,
    map: usize,
    /// Each CAV's acceleration before the last step (for the smoothness term).
    accel: Vec<(u32, f64)>,
    episode: u64,
    /// (a, b): a has claimed a zone with b or taken the gap in front of it (kept across steps).
    claims: Vec<(u32, u32)>,
    /// Per vehicle of the last view: the shield's cap and the teacher's acceleration.
    caps: Vec<f64>,
    teacher: Vec<f64>,
}

/// What the last step did, for the rewards: collisions begun, and how much of each CAV's action
/// the shield cut.
struct StepOutcome<'a> {
    hit: &'a [u32],
    cut: &'a [(u32, f64)],
}

pub struct TrafficEnv {
    maps: Vec<Arc<MapTables>>,
    /// Each map's junction centre, which the views' poses are relative to (`junction_centre`).
    centres: Vec<(f64, f64)>,
    worlds: Vec<EnvWorld>,
    pub config: TrafficConfig,
    rng: Rng,
}

impl TrafficEnv {
    pub fn new(maps: Vec<Arc<MapTables>>, worlds: usize, config: TrafficConfig, seed: u64) -> Result<Self, Error> {
        if maps.is_empty() || worlds == 0 {
            return Err(Error::Config("need at least one map and one world".into()));
        }
        let steps = config.action_period / DT;
        if !(config.episode > 0.0 && steps >= 1.0 && (steps - steps.round()).abs() < 1e-9) {
            return Err(Error::Config(format!(
                "invalid traffic config {config:?}: the action period must be a multiple of {DT} s"
            )));
        }
        if !(config.demand[0] >= 0.0
            && config.demand[0] <= config.demand[1]
            && config.cav_share[0] >= 0.0
            && config.cav_share[1] <= 1.0
            && (0.0..=1.0).contains(&config.platoons))
        {
            return Err(Error::Config(format!("invalid traffic config {config:?}")));
        }
        let centres = maps.iter().map(|m| junction_centre(m)).collect();
        let mut env = Self { maps, centres, worlds: Vec::new(), config, rng: Rng::new(seed) };
        for w in 0..worlds {
            let map = w % env.maps.len();
            let world = env.episode(map, w as u64);
            let mut ew = EnvWorld {
                world,
                map,
                accel: Vec::new(),
                episode: w as u64,
                claims: Vec::new(),
                caps: Vec::new(),
                teacher: Vec::new(),
            };
            look(&env.maps[map], env.centres[map], &mut ew, &env.config, None);
            env.worlds.push(ew);
        }
        Ok(env)
    }

    /// A new episode's world: arrivals drawn for its whole length.
    fn episode(&mut self, map: usize, episode: u64) -> World {
        let m = &self.maps[map];
        let c = self.config;
        let demand = self.rng.range(c.demand[0], c.demand[1]);
        let share = self.rng.range(c.cav_share[0], c.cav_share[1]);
        let platoon = c.platoons > 0.0 && self.rng.uniform() < c.platoons;
        let mut spawns = Vec::new();
        let mut approaches: Vec<usize> = m.map.routes.iter().map(|r| r.lanes[0]).collect();
        approaches.sort_unstable();
        approaches.dedup();
        let routes_of = |lane: usize| -> Vec<usize> {
            (0..m.map.routes.len()).filter(|&r| m.map.routes[r].lanes[0] == lane).collect()
        };
        if platoon {
            let PlatoonStart { per_approach, most, first, spacing, speed } = PLATOON;
            let counts = loop {
                let counts: Vec<usize> =
                    approaches.iter().map(|_| (self.rng.next_u64() % (per_approach as u64 + 1)) as usize).collect();
                if (2..=most).contains(&counts.iter().sum()) {
                    break counts;
                }
            };
            for (&lane, &count) in approaches.iter().zip(&counts) {
                let routes = routes_of(lane);
                for slot in 0..count {
                    let r = routes[(self.rng.next_u64() % routes.len() as u64) as usize];
                    let kind = if self.rng.uniform() < share { VehicleKind::Cav } else { VehicleKind::Hdv };
                    let s = -(first + slot as f64 * spacing);
                    if s >= m.map.routes[r].s_min + ROUTE_START_ROOM {
                        spawns.push(VehicleSpawn { id: spawns.len() as u32, route: r, s, speed, kind, t_spawn: 0.0 });
                    }
                }
            }
        }
        for lane in approaches {
            let routes = routes_of(lane);
            // The first arrival at t = 0, so that no episode starts (and ends) empty.
            let mut t = if platoon { PLATOON_ARRIVALS } else { 0.0 };
            while t < c.episode {
                let r = routes[(self.rng.next_u64() % routes.len() as u64) as usize];
                let kind = if self.rng.uniform() < share { VehicleKind::Cav } else { VehicleKind::Hdv };
                let s = (m.map.routes[r].s_min + ROUTE_START_ROOM).max(-120.0);
                spawns.push(VehicleSpawn { id: spawns.len() as u32, route: r, s, speed: 8.0, kind, t_spawn: t });
                t += -(1.0 - self.rng.uniform()).ln() * 3600.0 / demand.max(1.0);
            }
        }
        let config = SimConfig {
            seed: episode,
            t_max: c.episode + 1.0,
            record: false,
            human_driver: c.human_driver,
            ..SimConfig::default()
        };
        World::new(m.clone(), config, spawns).expect("spawns are on the map")
    }

    pub fn worlds(&self) -> usize {
        self.worlds.len()
    }

    /// The current views, without stepping (rewards zero).
    pub fn observe(&mut self) -> Vec<WorldView> {
        let (maps, centres, config) = (&self.maps, &self.centres, &self.config);
        self.worlds.iter_mut().map(|w| look(&maps[w.map], centres[w.map], w, config, None)).collect()
    }

    /// One action period with every CAV driving by its own planner (the simulator's CAV: IDM
    /// sampling under the right-of-way rules), as the non-cooperative baseline: rewards as for
    /// commanded CAVs, with no shield term (nothing is cut).
    pub fn step_own_planners(&mut self) -> Result<Vec<WorldView>, Error> {
        self.advance(&vec![None; self.worlds.len()])
    }

    /// Applies `actions[w]` (one acceleration per vehicle of world w's last view, HDVs ignored)
    /// for one action period.
    pub fn step(&mut self, actions: &[Vec<f64>]) -> Result<Vec<WorldView>, Error> {
        if actions.len() != self.worlds.len() {
            return Err(QueryError::Invalid(format!(
                "{} action lists for {} worlds",
                actions.len(),
                self.worlds.len()
            ))
            .into());
        }
        // Every world's actions are checked before any world moves: a bad list leaves all as they were.
        for (w, acts) in actions.iter().enumerate() {
            let n = self.worlds[w].world.vehicles.len();
            if acts.len() != n {
                return Err(QueryError::Invalid(format!("world {w}: {} actions for {n} vehicles", acts.len())).into());
            }
            if let Some(k) = acts.iter().position(|a| !a.is_finite()) {
                return Err(QueryError::Invalid(format!("world {w}: action {k} is not finite")).into());
            }
        }
        let commanded: Vec<Option<&[f64]>> = actions.iter().map(|a| Some(a.as_slice())).collect();
        self.advance(&commanded)
    }

    /// One action period of every world: its CAVs commanded (`Some`, checked) or driving by their
    /// own planners (`None`).
    fn advance(&mut self, actions: &[Option<&[f64]>]) -> Result<Vec<WorldView>, Error> {
        let substeps = (self.config.action_period / DT).round() as usize;
        let mut out = Vec::with_capacity(self.worlds.len());
        for (w, acts) in actions.iter().enumerate() {
            let ids = self.worlds[w].world.vehicles.id.clone();
            let ew = &mut self.worlds[w];
            let (mut before, mut cut) = (Vec::new(), Vec::new());
            for (k, &id) in ids.iter().enumerate() {
                if ew.world.vehicles.kind[k] == VehicleKind::Cav {
                    before.push((id, ew.world.vehicles.a[k]));
                    let Some(acts) = acts else {
                        ew.world.command(id, None)?;
                        continue;
                    };
                    let commanded = acts[k].clamp(ACCEL_RANGE[0], ACCEL_RANGE[1]);
                    let applied = commanded.min(ew.caps[k]);
                    ew.world.command(id, Some(applied))?;
                    cut.push((id, commanded - applied));
                }
            }
            let events_before = ew.world.events.len();
            for _ in 0..substeps {
                ew.world.step();
            }
            let hit: Vec<u32> = ew.world.events[events_before..]
                .iter()
                .filter_map(|e| match e.kind {
                    EventKind::Collision { other } => Some([e.vehicle, other]),
                    _ => None,
                })
                .flatten()
                .collect();
            let done = ew.world.t >= self.config.episode - 1e-9 || ew.world.outcome != crate::sim::Outcome::Running;
            ew.accel = before;
            let map = self.worlds[w].map;
            let outcome = Some(StepOutcome { hit: &hit, cut: &cut });
            let mut view = look(&self.maps[map], self.centres[map], &mut self.worlds[w], &self.config, outcome);
            if done {
                let episode = self.worlds[w].episode + self.worlds.len() as u64;
                let world = self.episode(map, episode);
                let ew = &mut self.worlds[w];
                (ew.world, ew.episode, ew.claims) = (world, episode, Vec::new());
                let first = look(&self.maps[map], self.centres[map], ew, &self.config, None);
                (view.graph, view.ids, view.cav, view.pose, view.done) =
                    (first.graph, first.ids, first.cav, first.pose, true);
            }
            out.push(view);
        }
        Ok(out)
    }

    /// The demonstrations' actions for every world's last view: the teacher (IDM's free-road
    /// acceleration towards the limit) within the shield's caps; 0 for HDVs.
    pub fn teacher_actions(&self) -> Vec<Vec<f64>> {
        self.worlds.iter().map(|w| w.teacher.clone()).collect()
    }
}

/// The mean of the routes' entry points: the origin of the views' poses.
fn junction_centre(map: &MapTables) -> (f64, f64) {
    let n = map.tables.len().max(1) as f64;
    let (x, y) = map.tables.iter().map(|t| t.pose(0.0)).fold((0.0, 0.0), |(x, y), e| (x + e.0, y + e.1));
    (x / n, y / n)
}

/// World w's view now: the scene graph and, after a step, the rewards. Updates the shield's
/// claims, caps and the teacher's actions for the next step.
fn look(
    map: &MapTables,
    centre: (f64, f64),
    w: &mut EnvWorld,
    config: &TrafficConfig,
    outcome: Option<StepOutcome<'_>>,
) -> WorldView {
    let (scene, accel) = scene_of(map, &w.world);
    let index = SceneIndex::new(map, &scene);
    let mut st = SceneState::new(map, &scene);
    let at = |id: u32| scene.vehicles.iter().position(|v| v.id == id);
    for &(a, b) in &w.claims {
        if let (Some(i), Some(j)) = (at(a), at(b)) {
            st.committed[i] |= 1u64 << j;
        }
    }
    let mut views = Vec::new();
    let gap = GapPolicy::Rule { margin: CAV_SAFETY_TIME, arrival_gap: 0.0 };
    let caps = shield::caps(map, &scene, &index, &mut st, gap, &mut views, config.action_period);
    let n = scene.vehicles.len();
    w.claims = (0..n)
        .flat_map(|i| (0..n).filter(move |&j| j != i).map(move |j| (i, j)))
        .filter(|&(i, j)| st.committed[i] & (1u64 << j) != 0)
        .map(|(i, j)| (scene.vehicles[i].id, scene.vehicles[j].id))
        .collect();
    w.teacher = (0..n)
        .map(|i| {
            let v = &scene.vehicles[i];
            if v.cav {
                shield::teacher(map, v.route, st.s[i], st.v[i], caps[i])
            } else {
                0.0
            }
        })
        .collect();
    let graph = scene_graph(map, &scene, &index, &st, &accel, ShieldView { views: &views, caps: &caps });
    w.caps = caps;
    let mut reward: [Vec<f64>; REWARD_TERMS.len()] = std::array::from_fn(|_| vec![0.0; n]);
    if let Some(o) = outcome {
        let dt = config.action_period;
        for (k, v) in scene.vehicles.iter().enumerate() {
            if !v.cav {
                continue;
            }
            let table = &map.tables[v.route];
            let ratio = st.v[k] / table.speed_limit[table.index(st.s[k])];
            // Towards the limit, not beyond: above it the term falls twice as fast.
            reward[0][k] = if ratio <= 1.0 { ratio } else { 1.0 - 2.0 * (ratio - 1.0) } * dt;
            let a_before = w.accel.iter().find(|(id, _)| *id == v.id).map_or(accel[k], |x| x.1);
            let jerk = (accel[k] - a_before) / dt;
            reward[1][k] = -0.01 * jerk * jerk * dt;
            reward[2][k] = if o.hit.contains(&v.id) { -COLLISION_PENALTY } else { 0.0 };
            let free = leader(map, &scene, &index, &st, k).is_none_or(|(_, gap)| gap > STOP_FREE_GAP);
            reward[3][k] = if st.v[k] < 0.5 && free { -STOP_PENALTY * dt } else { 0.0 };
            let cut = o.cut.iter().find(|(id, _)| *id == v.id).map_or(0.0, |x| x.1);
            reward[4][k] = -SHIELD_PENALTY * cut * cut * dt;
        }
    }
    let ids: Vec<u32> = scene.vehicles.iter().map(|v| v.id).collect();
    let pose = scene
        .vehicles
        .iter()
        .zip(&st.s)
        .map(|(v, &s)| {
            let (x, y, h) = map.tables[v.route].pose(s);
            [x - centre.0, y - centre.1, h]
        })
        .collect();
    WorldView {
        graph,
        reward_ids: ids.clone(),
        ids,
        pose,
        cav: scene.vehicles.iter().map(|v| v.cav).collect(),
        reward,
        done: false,
    }
}

/// The lane-based scene of a world, as an edge server would see it: CAVs on their routes, HDVs on
/// every route of their approach until they have turned off it. Also each vehicle's acceleration.
pub fn scene_of(map: &MapTables, world: &World) -> (Scene, Vec<f64>) {
    let v = &world.vehicles;
    let vehicles = (0..v.len())
        .map(|i| {
            let (r, cav) = (v.route[i], v.kind[i] == VehicleKind::Cav);
            let on_approach = map.map.route(r).lane_slot(v.s[i]) == 0;
            let routes = if cav || !on_approach {
                1u64 << r
            } else {
                map.siblings[r].iter().fold(0u64, |m, &o| m | (1u64 << o))
            };
            SceneVehicle { id: v.id[i], cav, route: r, routes, s: v.s[i], v: v.v[i], length: v.length[i] }
        })
        .collect();
    (Scene { t: world.t, vehicles }, v.a.clone())
}
