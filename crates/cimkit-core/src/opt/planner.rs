//! The optimization-based planner in its cycle (5 Hz in the paper): the environment model is
//! associated with the map, the previous cycle's assignments seed the search, the winner becomes
//! maneuvers, and CAVs whose constraints vanished get theirs withdrawn.

use std::collections::HashMap;
use std::sync::Arc;

use super::maneuvers::derive;
use super::search::{best, candidates, conflicting_cav_pairs, judge_all, MAX_CANDIDATES};
use crate::driver::DriverModel;
use crate::predict::{Predictor, Scene, SceneVehicle, HORIZON, STEP};
use crate::sim::maneuver::Maneuver;
use crate::sim::SimMap;

/// An HDV is on a route's lane when it is this close to its centerline [m] and heading [rad].
pub const ASSOCIATION_DISTANCE: f64 = 1.5;
pub const ASSOCIATION_HEADING: f64 = 0.6;

/// One vehicle of the environment model (the paper's eq. 2): pose, speed, CAV flag, and the
/// route for CAVs (they share it; HDV routes are unknown).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EmVehicle {
    pub id: u32,
    pub x: f64,
    pub y: f64,
    pub heading: f64,
    pub speed: f64,
    pub length: f64,
    pub cav: bool,
    pub route: Option<usize>,
}

#[derive(Debug, thiserror::Error, PartialEq)]
#[error("environment model: {0}")]
pub struct PlanError(pub String);

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OptConfig {
    pub max_candidates: usize,
    pub horizon: f64,
    pub dt: f64,
}

impl Default for OptConfig {
    fn default() -> Self {
        Self { max_candidates: MAX_CANDIDATES, horizon: HORIZON, dt: STEP }
    }
}

/// One candidate as the report gives it: assignments (ids), efficiency [s], why it was refused.
pub type Judgement = (Vec<(u32, u32)>, f64, Option<String>);

/// What one cycle did (for logs, tests and plots).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CycleReport {
    pub t: f64,
    pub vehicles: usize,
    pub candidates: usize,
    pub valid: usize,
    /// The chosen assignments as (prioritized id, yielding id), and their efficiency [s].
    pub chosen: Vec<(u32, u32)>,
    pub efficiency: f64,
    /// Every candidate (assignments as ids, the previous list first) with its efficiency and,
    /// if it was refused, why.
    pub judged: Vec<Judgement>,
}

#[derive(Debug, Clone)]
struct Issued {
    maneuver_id: u32,
    update_id: u32,
    signature: (Vec<u32>, Vec<u32>),
}

pub struct OptPlanner {
    map: Arc<SimMap>,
    model: DriverModel,
    pub config: OptConfig,
    previous: Vec<(u32, u32)>,
    issuer: Issuer,
    pub last: CycleReport,
}

impl OptPlanner {
    pub fn new(map: Arc<SimMap>, model: DriverModel, config: OptConfig) -> Result<Self, PlanError> {
        if map.map.routes.len() > 64 {
            return Err(PlanError(format!("{} routes: the planner handles up to 64", map.map.routes.len())));
        }
        if config.max_candidates == 0 || !(config.dt > 0.0 && config.horizon >= config.dt) {
            return Err(PlanError(format!("invalid planner config {config:?}")));
        }
        Ok(Self { map, model, config, previous: Vec::new(), issuer: Issuer::default(), last: CycleReport::default() })
    }

    /// The environment model placed on the map (see `associate`).
    pub fn scene_from(&self, em: &[EmVehicle], t: f64) -> Result<Scene, PlanError> {
        associate(&self.map, em, t)
    }

    /// One planning cycle at time `t`: the maneuvers to send (withdrawals have no waypoints).
    pub fn plan(&mut self, em: &[EmVehicle], t: f64) -> Result<Vec<Maneuver>, PlanError> {
        let scene = associate(&self.map, em, t)?;
        let index: HashMap<u32, usize> = scene.vehicles.iter().enumerate().map(|(i, v)| (v.id, i)).collect();
        let mut predictor = Predictor::new(&self.map, &self.model);
        (predictor.horizon, predictor.dt) = (self.config.horizon, self.config.dt);
        let pairs = conflicting_cav_pairs(&predictor, &scene);
        let previous: Vec<(usize, usize)> =
            self.previous.iter().filter_map(|(a, b)| Some((*index.get(a)?, *index.get(b)?))).collect();
        let cands = candidates(&previous, &pairs, self.config.max_candidates);
        let judged = judge_all(&predictor, &scene, cands);
        let ids = |p: &[(usize, usize)]| -> Vec<(u32, u32)> {
            p.iter().map(|&(a, b)| (scene.vehicles[a].id, scene.vehicles[b].id)).collect()
        };
        let chosen = best(&judged);
        self.last = CycleReport {
            t,
            vehicles: scene.vehicles.len(),
            candidates: judged.len(),
            valid: judged.iter().filter(|j| j.invalid.is_none()).count(),
            // Nothing valid this cycle: the previous list stays, and so do the maneuvers sent
            // (withdrawing one under way is worse than a stale one); the next cycle tries again.
            chosen: chosen.map_or_else(|| self.previous.clone(), |j| ids(&j.assignments)),
            efficiency: chosen.map_or(f64::NAN, |j| j.efficiency),
            judged: judged.iter().map(|j| (ids(&j.assignments), j.efficiency, j.invalid.clone())).collect(),
        };
        let Some(chosen) = chosen else { return Ok(Vec::new()) };
        let constraints =
            derive(&self.map, &scene, &chosen.assignments, chosen.prediction.as_ref().unwrap(), predictor.horizon);
        self.previous = self.last.chosen.clone();
        Ok(self.issuer.issue(&scene, constraints))
    }
}

/// Places the environment model's vehicles on the map: CAVs on their route, HDVs on every
/// route whose lane they are on (all routes of their approach until they turn). Vehicles on
/// no lane, or past where their route leaves the junction area, take no part.
pub fn associate(map: &SimMap, em: &[EmVehicle], t: f64) -> Result<Scene, PlanError> {
    let n_routes = map.map.routes.len();
    let mut vehicles = Vec::new();
    for v in em {
        let bad = |what: &str| PlanError(format!("vehicle {}: {what}", v.id));
        if ![v.x, v.y, v.heading, v.speed, v.length].iter().all(|x| x.is_finite()) {
            return Err(bad("non-finite pose, speed or length"));
        }
        if v.speed < 0.0 || v.length <= 0.0 {
            return Err(bad("negative speed or non-positive length"));
        }
        if vehicles.iter().any(|o: &SceneVehicle| o.id == v.id) {
            return Err(bad("appears twice"));
        }
        let on = |r: usize| {
            map.map
                .project_on_route(r, v.x, v.y, Some(v.heading))
                .ok()
                .filter(|p| p.distance < ASSOCIATION_DISTANCE && p.heading_error.abs() < ASSOCIATION_HEADING)
                .map(|p| p.s)
        };
        let (route, routes, s) = match (v.cav, v.route) {
            (true, Some(r)) if r < n_routes => match on(r) {
                Some(s) => (r, 1u64 << r, s),
                None => return Err(bad(&format!("not on its route {}", map.map.routes[r].id))),
            },
            (true, Some(r)) => return Err(bad(&format!("unknown route index {r}"))),
            (true, None) => return Err(bad("a CAV without a route")),
            (false, _) => {
                let found: Vec<(usize, f64)> = (0..n_routes).filter_map(|r| on(r).map(|s| (r, s))).collect();
                let Some(&(_, s)) = found.first() else { continue };
                let conflicts = |r: usize| map.conflict[r].iter().flatten().count();
                let route = found.iter().map(|f| f.0).max_by_key(|&r| conflicts(r)).unwrap();
                (route, found.iter().fold(0u64, |m, f| m | (1u64 << f.0)), s)
            }
        };
        if s > map.leave_s[route] {
            continue;
        }
        vehicles.push(SceneVehicle { id: v.id, cav: v.cav, route, routes, s, v: v.speed, length: v.length });
    }
    // The bit sets of the prediction hold 64 vehicles: the ones nearest the junction.
    if vehicles.len() > crate::predict::scene::MAX_VEHICLES {
        vehicles.sort_by(|a, b| a.s.abs().total_cmp(&b.s.abs()));
        vehicles.truncate(crate::predict::scene::MAX_VEHICLES);
    }
    Ok(Scene { t, vehicles })
}

/// The maneuver ids a planner has handed out, so that revisions and withdrawals follow them.
#[derive(Debug, Clone)]
pub struct Issuer {
    issued: HashMap<u32, Issued>,
    next: u32,
}

impl Default for Issuer {
    fn default() -> Self {
        Self { issued: HashMap::new(), next: 1 }
    }
}

impl Issuer {
    /// Maneuver ids: a CAV keeps its maneuver id while it waits for and goes before the same
    /// vehicles (each revision gets the next update id); new partners make a new maneuver.
    pub fn issue(&mut self, scene: &Scene, constraints: Vec<super::maneuvers::Constraints>) -> Vec<Maneuver> {
        let mut out = Vec::new();
        let constrained: Vec<u32> = constraints.iter().map(|c| c.vehicle).collect();
        // Withdraw what no longer holds, from CAVs still in the scene.
        let present: Vec<u32> = scene.vehicles.iter().map(|v| v.id).collect();
        self.issued.retain(|vehicle, m| {
            if constrained.contains(vehicle) {
                return true;
            }
            if present.contains(vehicle) {
                out.push(Maneuver {
                    vehicle: *vehicle,
                    maneuver_id: m.maneuver_id,
                    update_id: m.update_id + 1,
                    waypoints: Vec::new(),
                });
            }
            false
        });
        for c in constraints {
            let signature = (c.preceding.clone(), c.following.clone());
            let entry = match self.issued.get(&c.vehicle) {
                Some(m) if m.signature == signature => {
                    Issued { maneuver_id: m.maneuver_id, update_id: m.update_id + 1, signature }
                }
                _ => {
                    self.next += 1;
                    Issued { maneuver_id: self.next - 1, update_id: 0, signature }
                }
            };
            out.push(Maneuver {
                vehicle: c.vehicle,
                maneuver_id: entry.maneuver_id,
                update_id: entry.update_id,
                waypoints: c.waypoints,
            });
            self.issued.insert(c.vehicle, entry);
        }
        out.sort_by_key(|m| m.vehicle);
        out
    }
}
