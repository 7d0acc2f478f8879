//! The closed-loop environment MLP_acc is trained in (the paper: PPO, all vehicles driven by the
//! policy, several junction layouts). Batched: many worlds of a fixed number of vehicle slots,
//! stepped in one call; a slot whose vehicle left or collided is refilled at the start of a
//! random route as soon as there is room. Interactions are the prediction's (`scene::interact`),
//! gap decisions by a given MLP_gap or the time-gap rule. Worlds start over every
//! EPISODE_LENGTH (their vehicles' episodes end there, without a terminal penalty).
//!
//! Reward per vehicle and step (all terms <= 0, so leaving sooner is never worse):
//! - speed: -|v - v_max| / v_max, driving near the speed limit;
//! - curve: -0.5 per m/s^2 of lateral acceleration above `LATERAL_COMFORT`;
//! - comfort: -0.002 (da/dt)^2, and -0.5 per m/s^2 of braking beyond COMFORT_DECEL;
//! - headway: up to -HEADWAY_WEIGHT when following a vehicle closer than MIN_GAP + TIME_GAP v,
//!   and -0.5 per m/s^2 that stopping behind a leader or at a stop point would need beyond
//!   COMFORT_DECEL (braking late);
//! - collision: -COLLISION_PENALTY once, and the vehicle's episode ends, when it runs into its
//!   leader or past a point it was held at (it entered a zone before a prioritized vehicle had
//!   left). The penalty outweighs what any remaining episode could cost, so ending early by a
//!   collision never pays.

use std::sync::Arc;

use crate::driver::{AccObservation, Mlp, ACCEL_RANGE, ACC_INPUTS};
use crate::error::{Error, QueryError};
use crate::map::MapTables;
use crate::scene::{interact, CavOrder, GapPolicy, Rules, Scene, SceneIndex, SceneState, SceneVehicle, View};
use crate::sim::params::idm;
use crate::sim::rng::Rng;

pub const LATERAL_COMFORT: f64 = 2.0;
/// Braking harder than this costs [m/s^2] (actions are clipped to `driver::ACCEL_RANGE`).
pub const COMFORT_DECEL: f64 = 3.0;
/// Following closer than MIN_GAP + TIME_GAP * v costs up to HEADWAY_WEIGHT per second.
pub const MIN_GAP: f64 = 2.0;
pub const TIME_GAP: f64 = 1.0;
pub const HEADWAY_WEIGHT: f64 = 1.0;
pub const COLLISION_PENALTY: f64 = 50.0;
/// Touching a leader, or overshooting a stop point by more than this, is a collision [m].
pub const COLLISION_TOLERANCE: f64 = 0.3;
/// New vehicles enter this far before the intersection entry [m], with this much free road.
pub const SPAWN_S: [f64; 2] = [-130.0, -70.0];
pub const SPAWN_ROOM: f64 = 30.0;
/// Each world starts over with new traffic after this long [s].
pub const EPISODE_LENGTH: f64 = 60.0;
const VEHICLE_LENGTH: [f64; 2] = [4.2, 5.2];

struct EnvWorld {
    map: usize,
    scene: Scene,
    st: SceneState,
    /// Rebuilt whenever a slot gets a new vehicle.
    index: SceneIndex,
    prev_a: Vec<f64>,
    views: Vec<View>,
}

/// Outputs of one step, one entry per slot (world-major).
#[derive(Debug, Clone, Default)]
pub struct EnvStep {
    pub obs: Vec<AccObservation>,
    /// Whether the slot holds a vehicle that acts on `obs`.
    pub mask: Vec<bool>,
    pub reward: Vec<f64>,
    /// The slot's vehicle ended with this step (left, or collided: see `collided`).
    pub done: Vec<bool>,
    pub collided: Vec<bool>,
    /// What an IDM driver would do on `obs` (a teacher for warm starts) [m/s^2].
    pub teacher: Vec<f64>,
}

pub struct DriverEnv {
    maps: Vec<Arc<MapTables>>,
    /// Per map and route: speed profile (limits and curves) and smoothed curvature.
    profiles: Vec<Vec<(Vec<f64>, Vec<f64>)>>,
    worlds: Vec<EnvWorld>,
    gap: Option<Mlp>,
    rng: Rng,
    pub dt: f64,
    pub slots: usize,
}

impl DriverEnv {
    pub fn new(
        maps: Vec<Arc<MapTables>>,
        worlds: usize,
        slots: usize,
        gap: Option<Mlp>,
        seed: u64,
    ) -> Result<Self, Error> {
        if maps.is_empty() || worlds == 0 || slots == 0 || slots > crate::scene::MAX_VEHICLES {
            return Err(Error::Config(format!(
                "need maps, worlds > 0 and 1..=64 slots (got {worlds} worlds of {slots})"
            )));
        }
        if maps.iter().any(|m| m.map.routes.len() > 64) {
            return Err(Error::Config("maps with more than 64 routes are not supported".into()));
        }
        let profiles = maps
            .iter()
            .map(|m| {
                m.tables
                    .iter()
                    .map(|t| (t.speed_profile(1.0, LATERAL_COMFORT, 1.5), t.smoothed_curvature(3.0)))
                    .collect()
            })
            .collect();
        let mut env = Self { maps, profiles, worlds: Vec::new(), gap, rng: Rng::new(seed), dt: 0.1, slots };
        for w in 0..worlds {
            let map = w % env.maps.len();
            let scene = Scene { t: 0.0, vehicles: Vec::new() };
            let st = SceneState::new(&env.maps[map], &scene);
            env.worlds.push(EnvWorld {
                map,
                scene,
                st,
                index: SceneIndex::default(),
                prev_a: vec![0.0; slots],
                views: Vec::new(),
            });
            env.fill(w, true);
        }
        env.observe(); // every step needs the views of the state it starts from
        Ok(env)
    }

    /// Puts a new vehicle into every empty slot of world `w` that has room (anywhere on the
    /// approach at the start, at the far end later).
    fn fill(&mut self, w: usize, initial: bool) {
        let (slots, rng) = (self.slots, &mut self.rng);
        let world = &mut self.worlds[w];
        let map = &self.maps[world.map];
        if world.scene.vehicles.is_empty() {
            // Placeholders, inactive until filled.
            let v = SceneVehicle {
                id: 0,
                cav: false,
                route: 0,
                routes: 1,
                s: map.map.routes[0].s_min,
                v: 0.0,
                length: 4.5,
            };
            world.scene.vehicles = vec![v; slots];
            world.st = SceneState::new(map, &world.scene);
            world.st.active.iter_mut().for_each(|a| *a = false);
        }
        let mut refilled = initial;
        for k in 0..slots {
            if world.st.active[k] {
                continue;
            }
            let r = (rng.next_u64() % map.map.routes.len() as u64) as usize;
            let route = map.map.route(r);
            let lo = if initial { -150.0 } else { SPAWN_S[0] };
            let s = rng.range(lo.max(route.s_min + 5.0), if initial { -10.0 } else { SPAWN_S[1] });
            let length = rng.range(VEHICLE_LENGTH[0], VEHICLE_LENGTH[1]);
            let crowded = (0..slots).any(|j| {
                world.st.active[j] && {
                    let at = map.map.route(world.scene.vehicles[j].route).locate(world.st.s[j]);
                    route.arc_length_of(at.lane, at.lane_s).is_some_and(|sj| (sj - s).abs() < SPAWN_ROOM)
                }
            });
            if crowded {
                continue;
            }
            let limit = map.tables[r].speed_limit[map.tables[r].index(s)];
            let v = limit * rng.range(0.4, 1.0);
            world.scene.vehicles[k] =
                SceneVehicle { id: k as u32, cav: false, route: r, routes: 1u64 << r, s, v, length };
            world.st.s[k] = s;
            world.st.v[k] = v;
            world.st.active[k] = true;
            world.st.committed[k] = 0;
            for c in world.st.committed.iter_mut() {
                *c &= !(1u64 << k);
            }
            world.prev_a[k] = 0.0;
            refilled = true;
        }
        world.st.locate(map, &world.scene);
        if refilled {
            world.index = SceneIndex::new(map, &world.scene);
        }
    }

    /// Observations of the current state (and which slots act on them).
    pub fn observe(&mut self) -> EnvStep {
        let mut out = EnvStep::default();
        for w in 0..self.worlds.len() {
            let world = &mut self.worlds[w];
            let map = &self.maps[world.map];
            let gap = match &self.gap {
                Some(m) => GapPolicy::Model(m),
                None => GapPolicy::Rule { margin: 1.5, arrival_gap: 0.0 },
            };
            let rules = Rules { assignments: &[], gap, cav_order: CavOrder::Assigned, pet_margin: 0.0 };
            interact(map, &world.scene, &world.index, &mut world.st, rules, &mut world.views);
            for k in 0..self.slots {
                let on = world.st.active[k];
                let veh = &world.scene.vehicles[k];
                let (s, v) = (world.st.s[k], world.st.v[k]);
                let lead = world.views[k].lead;
                let obs = world.st.observe(map, &world.scene, k, lead);
                let (profile, _) = &self.profiles[world.map][veh.route];
                let v0 = profile[map.tables[veh.route].index(s)];
                let teacher = idm(
                    v,
                    v0,
                    lead.map_or(f64::INFINITY, |l| l.gap + 2.0),
                    lead.map_or(v, |l| l.v),
                    1.5,
                    2.0,
                    1.2,
                    2.0,
                );
                out.obs.push(if on { obs } else { [0.0; ACC_INPUTS.len()] });
                out.mask.push(on);
                out.teacher.push(if on { teacher.clamp(ACCEL_RANGE[0], ACCEL_RANGE[1]) } else { 0.0 });
            }
        }
        out
    }

    /// Applies one acceleration per slot, then refills empty slots; returns the rewards of this
    /// step and the observations for the next.
    pub fn step(&mut self, actions: &[f64]) -> Result<EnvStep, Error> {
        let n = self.worlds.len() * self.slots;
        if actions.len() != n {
            return Err(QueryError::Invalid(format!("{} actions for {n} slots", actions.len())).into());
        }
        if let Some(k) = actions.iter().position(|a| !a.is_finite()) {
            return Err(QueryError::Invalid(format!("action {k} is not finite")).into());
        }
        let dt = self.dt;
        let mut reward = vec![0.0; n];
        let (mut done, mut collided) = (vec![false; n], vec![false; n]);
        for w in 0..self.worlds.len() {
            let world = &mut self.worlds[w];
            let map = &self.maps[world.map];
            let base = w * self.slots;
            let a: Vec<f64> =
                actions[base..base + self.slots].iter().map(|a| a.clamp(ACCEL_RANGE[0], ACCEL_RANGE[1])).collect();
            let before: Vec<(bool, f64)> = (0..self.slots).map(|k| (world.st.active[k], world.st.s[k])).collect();
            // (gap, how far the lead moves this step, whether it is a stop point) per slot.
            let leads: Vec<Option<(f64, f64, bool)>> =
                world.views.iter().map(|v| v.lead.map(|l| (l.gap, l.v * dt, v.held_by.is_some()))).collect();
            world.st.advance(map, &world.scene, &a, dt);
            for k in 0..self.slots {
                let (was_on, s0) = before[k];
                if !was_on {
                    continue;
                }
                let veh = &world.scene.vehicles[k];
                let table = &map.tables[veh.route];
                let (s, v) = (world.st.s[k], world.st.v[k]);
                let i = table.index(s);
                let v_max = table.speed_limit[i];
                let kappa = self.profiles[world.map][veh.route].1[i].abs();
                let jerk = (a[k] - world.prev_a[k]) / dt;
                let mut r = -(v - v_max).abs() / v_max
                    - 0.5 * (v * v * kappa - LATERAL_COMFORT).max(0.0)
                    - 0.002 * jerk * jerk
                    - 0.5 * (-a[k] - COMFORT_DECEL).max(0.0);
                // The leader (or stop point) moved on by `moved` while we moved s - s0. (A leader
                // that cut in closer than that was not this vehicle's doing.)
                let hit = leads[k].is_some_and(|(gap, moved, stop)| {
                    let tolerance = if stop { COLLISION_TOLERANCE } else { 0.0 };
                    gap >= 0.0 && gap + moved - (s - s0) < -tolerance
                });
                if let Some((gap, _, false)) = leads[k] {
                    r -= HEADWAY_WEIGHT * (1.0 - gap / (MIN_GAP + TIME_GAP * v)).max(0.0);
                }
                // Closing in so late that stopping needs more than comfortable braking.
                if let Some(l) = world.views[k].lead {
                    let closing = (v - l.v).max(0.0);
                    r -= 0.5 * (closing * closing / (2.0 * l.gap.max(0.5)) - COMFORT_DECEL).max(0.0);
                }
                r *= dt;
                if hit && world.st.active[k] {
                    r -= COLLISION_PENALTY;
                    world.st.active[k] = false;
                    collided[base + k] = true;
                }
                reward[base + k] = r;
                done[base + k] = !world.st.active[k];
                world.prev_a[k] = a[k];
            }
            world.scene.t += dt;
        }
        for w in 0..self.worlds.len() {
            // A world starts over now and then: traffic that locked itself up (everyone waiting
            // for someone) would otherwise stay locked and teach nothing.
            let restart = self.worlds[w].scene.t >= EPISODE_LENGTH - 1e-9;
            if restart {
                let world = &mut self.worlds[w];
                world.scene.t = 0.0;
                for k in 0..self.slots {
                    done[w * self.slots + k] |= world.st.active[k];
                    world.st.active[k] = false;
                }
            }
            self.fill(w, restart);
        }
        let mut out = self.observe();
        out.reward = reward;
        out.done = done;
        out.collided = collided;
        Ok(out)
    }
}
