//! The optimization-based planner in its cycle (5 Hz in the paper): the environment model is
//! associated with the map, the previous cycle's assignments seed the search, the winner becomes
//! maneuvers, and CAVs whose constraints vanished get theirs withdrawn.

use std::collections::HashMap;
use std::sync::Arc;

use super::search::{best, best_change, candidates, conflicting_cav_pairs, held, judge_all, MAX_CANDIDATES};
use crate::driver::DriverModel;
use crate::edge::{associate, derive, EmVehicle, Issuer, Maneuver};
use crate::error::Error;
use crate::map::MapTables;
use crate::predict::{Predictor, HORIZON, STEP};
use crate::scene::Scene;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OptConfig {
    pub max_candidates: usize,
    pub horizon: f64,
    pub dt: f64,
    /// Safety margin [s]: time kept between a prioritized CAV leaving a conflict zone and the CAV
    /// it goes before entering it, in the prediction, the validity check and the maneuvers. The
    /// paper's planner assumes a PET of 0 s to be sufficiently safe (its future work: this).
    pub margin: f64,
    /// Candidates also with the closures of their changes (`search::closure`); false: one
    /// assignment per change, cimkit's search until 2026-12-18 (kept for the ablation).
    pub closure: bool,
    /// An experiment, not the paper's planner (`studies/opt_ceiling.py`): each cycle takes the
    /// most efficient valid candidate that changes the prediction, however much it costs, where
    /// one is valid, so that the simulator can judge a change the prediction turned down.
    pub always_change: bool,
}

/// The largest safety margin accepted [s].
pub const MAX_MARGIN: f64 = 10.0;

/// [s] between cycles: the paper's 5 Hz.
pub const PERIOD: f64 = 0.2;
/// [s] fixed planning latency a simulated cycle's maneuvers wait: above the cycle's measured
/// p99 (docs/benchmarks.md), so that lock-step runs stay deterministic.
pub const LATENCY: f64 = 0.05;

impl Default for OptConfig {
    fn default() -> Self {
        Self {
            max_candidates: MAX_CANDIDATES,
            horizon: HORIZON,
            dt: STEP,
            margin: 0.0,
            closure: true,
            always_change: false,
        }
    }
}

/// One candidate as the report gives it: assignments (ids), efficiency [s], why it was refused.
pub type Judgement = (Vec<(u32, u32)>, f64, Option<String>);

/// What one cycle did (for logs, tests and plots).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CycleReport {
    pub t: f64,
    pub vehicles: usize,
    /// Candidates built, and whether more were left out by the limit.
    pub candidates: usize,
    pub capped: bool,
    pub valid: usize,
    /// The chosen assignments as (prioritized id, yielding id), and their efficiency [s].
    pub chosen: Vec<(u32, u32)>,
    pub efficiency: f64,
    /// Every candidate (assignments as ids, the previous list first) with its efficiency and,
    /// if it was refused, why.
    pub judged: Vec<Judgement>,
}

pub struct OptPlanner {
    map: Arc<MapTables>,
    model: DriverModel,
    pub config: OptConfig,
    previous: Vec<(u32, u32)>,
    issuer: Issuer,
    pub last: CycleReport,
}

impl OptPlanner {
    pub fn new(map: Arc<MapTables>, model: DriverModel, config: OptConfig) -> Result<Self, Error> {
        if map.map.routes.len() > 64 {
            return Err(Error::Config(format!("{} routes: the planner handles up to 64", map.map.routes.len())));
        }
        if config.max_candidates == 0 || !(config.dt > 0.0 && config.horizon >= config.dt && config.horizon.is_finite())
        {
            return Err(Error::Config(format!(
                "planner: need max_candidates >= 1 and 0 < dt <= horizon, got {} candidates, dt {} s, horizon {} s",
                config.max_candidates, config.dt, config.horizon
            )));
        }
        if !(0.0..=MAX_MARGIN).contains(&config.margin) {
            return Err(Error::Config(format!(
                "planner: safety margin {} s is not within [0, {MAX_MARGIN}] s",
                config.margin
            )));
        }
        Ok(Self { map, model, config, previous: Vec::new(), issuer: Issuer::default(), last: CycleReport::default() })
    }

    /// The environment model placed on the map (see `associate`).
    pub fn scene_from(&self, em: &[EmVehicle], t: f64) -> Result<Scene, Error> {
        associate(&self.map, em, t)
    }

    /// One planning cycle at time `t`: the maneuvers to send (withdrawals have no waypoints).
    pub fn plan(&mut self, em: &[EmVehicle], t: f64) -> Result<Vec<Maneuver>, Error> {
        let scene = associate(&self.map, em, t)?;
        let index: HashMap<u32, usize> = scene.vehicles.iter().enumerate().map(|(i, v)| (v.id, i)).collect();
        let mut predictor = Predictor::new(&self.map, &self.model);
        (predictor.horizon, predictor.dt, predictor.margin) = (self.config.horizon, self.config.dt, self.config.margin);
        let pairs = conflicting_cav_pairs(&predictor, &scene);
        let previous: Vec<(usize, usize)> =
            self.previous.iter().filter_map(|(a, b)| Some((*index.get(a)?, *index.get(b)?))).collect();
        let kept = held(&self.map, &scene, &previous, &pairs);
        let closure = self.config.closure.then_some((&*self.map, &scene));
        let (cands, capped) = candidates(closure, &previous, &pairs, &kept, self.config.max_candidates);
        let judged = judge_all(&predictor, &scene, cands);
        let ids = |p: &[(usize, usize)]| -> Vec<(u32, u32)> {
            p.iter().map(|&(a, b)| (scene.vehicles[a].id, scene.vehicles[b].id)).collect()
        };
        let chosen = if self.config.always_change { best_change(&judged) } else { None }.or_else(|| best(&judged));
        self.last = CycleReport {
            t,
            vehicles: scene.vehicles.len(),
            candidates: judged.len(),
            capped,
            valid: judged.iter().filter(|j| j.invalid.is_none()).count(),
            // Nothing valid this cycle: the previous list stays, and so do the maneuvers sent
            // (withdrawing one under way is worse than a stale one); the next cycle tries again.
            chosen: chosen.map_or_else(|| self.previous.clone(), |j| ids(&j.assignments)),
            efficiency: chosen.map_or(f64::NAN, |j| j.efficiency),
            judged: judged.iter().map(|j| (ids(&j.assignments), j.efficiency, j.invalid.clone())).collect(),
        };
        let Some(chosen) = chosen else { return Ok(Vec::new()) };
        let constraints = derive(
            &self.map,
            &scene,
            &chosen.assignments,
            &chosen.prediction.as_ref().unwrap().order,
            predictor.horizon,
            self.config.margin,
        );
        self.previous = self.last.chosen.clone();
        Ok(self.issuer.issue(&scene, constraints))
    }
}
