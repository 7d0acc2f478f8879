//! The RL planner's built-in simulator and maneuver derivation (the paper's section III-E): the
//! environment model starts a lane-based rollout, the policy (`rl::policy`, or any other through
//! `begin` / `step` / `finish`) gives the CAVs' accelerations step by step, within the safety
//! shield's caps as in training (`rl::shield`),
//! while the HDVs drive by the driver model, and where the rolled-out
//! trajectories cross the conflict zones becomes the maneuver: for two CAVs that meet, the one
//! predicted through first is prioritized (orders against the static right of way first, where
//! a CAV's waypoints cannot hold them all). A CAV gets the entry waypoint only if it has a
//! preceding vehicle, and the exit waypoint as in the paper (`edge::derive`). Pairs
//! with an HDV are never encoded (no CAV is given priority over an HDV), assignments that
//! break a dependency rule are left out; a CAV that can no longer stop before a zone goes through
//! it first.

use std::collections::HashMap;
use std::sync::Arc;

use super::graph::{scene_graph, SceneGraph, ShieldView};
use super::policy::Policy;
use super::shield;
use crate::driver::DriverModel;
use crate::edge::dependency::{check_structure, pair_zones};
use crate::edge::{associate, derive, EmVehicle, Issuer, Maneuver};
use crate::error::Error;
use crate::map::MapTables;
use crate::rules::committed_to_zone;
use crate::scene::{GapPolicy, PairOrder, Scene, SceneIndex, SceneState, View, CLAIM_DECEL};

pub const STEP: f64 = 0.1;
/// [s] between planning runs (the paper's 2 s).
pub const PERIOD: f64 = 2.0;
/// [s] fixed planning latency: chosen above the PyTorch rollout's time and kept now that a run
/// takes milliseconds in the core, so that results stay comparable (docs/rl.md).
pub const LATENCY: f64 = 0.3;
/// [s] of rollout per planning run: the scene prediction's horizon.
pub const HORIZON: f64 = crate::predict::HORIZON;

struct Run {
    scene: Scene,
    index: SceneIndex,
    st: SceneState,
    accel: Vec<f64>,
    /// This step's views and caps (the shield's).
    views: Vec<View>,
    caps: Vec<f64>,
    /// s of every vehicle at every step so far (NaN once gone).
    s: Vec<Vec<f64>>,
    overrides: Overrides,
    /// The orders that stand before the rollout (`RlPlanner::kept`), as scene indices.
    kept: Vec<(usize, usize)>,
}

/// How often the safety shield overrode the policy in one planning run, and why: of the CAVs'
/// actions (one per CAV and step), those the shield's cap lowered, by what the cap came from.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Overrides {
    pub actions: usize,
    /// Capped while held for another vehicle at a zone (one it yields to, or one that claimed
    /// the zone first).
    pub held: usize,
    /// Capped to keep behind a leader or a stop point, not held for anyone.
    pub following: usize,
    /// Capped with neither (the shield's own limits, e.g. a zone it can no longer clear).
    pub other: usize,
    /// Sum of what the caps cut off [m/s^2].
    pub cut: f64,
}

impl Overrides {
    pub fn overridden(&self) -> usize {
        self.held + self.following + self.other
    }

    /// Counts one CAV action `wanted` [m/s^2] against the shield's cap and the view it came from.
    fn count(&mut self, wanted: f64, cap: f64, view: &View) {
        self.actions += 1;
        if wanted <= cap + 1e-9 {
            return;
        }
        self.cut += wanted - cap;
        match (view.held_by, view.lead) {
            (Some(_), _) => self.held += 1,
            (None, Some(_)) => self.following += 1,
            (None, None) => self.other += 1,
        }
    }
}

/// What one planning run did besides its maneuvers.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RunReport {
    /// Rollout steps of 0.1 s taken.
    pub steps: usize,
    pub overrides: Overrides,
}

pub struct RlPlanner {
    map: Arc<MapTables>,
    model: DriverModel,
    issuer: Issuer,
    run: Option<Run>,
    /// The last plan's assignments as (prioritized id, yielding id).
    previous: Vec<(u32, u32)>,
}

impl RlPlanner {
    pub fn new(map: Arc<MapTables>, model: DriverModel) -> Self {
        Self { map, model, issuer: Issuer::default(), run: None, previous: Vec::new() }
    }

    /// Starts a rollout from the environment model at time t.
    pub fn begin(&mut self, em: &[EmVehicle], t: f64) -> Result<(), Error> {
        let scene = associate(&self.map, em, t)?;
        let index = SceneIndex::new(&self.map, &scene);
        let mut st = SceneState::new(&self.map, &scene);
        let kept = self.kept(&scene);
        // The rollout starts from the claims those stand for.
        for &(a, b) in &kept {
            st.committed[a] |= 1u64 << b;
        }
        let n = scene.vehicles.len();
        let s = vec![st.s.clone()];
        let mut views = Vec::new();
        let caps =
            shield::caps(&self.map, &scene, &index, &mut st, GapPolicy::Model(&self.model.gap), &mut views, STEP);
        let overrides = Overrides::default();
        self.run = Some(Run { scene, index, st, accel: vec![0.0; n], views, caps, s, overrides, kept });
        Ok(())
    }

    /// The orders that stand before the rollout: a CAV that can no longer stop before a zone
    /// braking as a CAV claims one (`scene::CLAIM_DECEL`, the simulated CAVs' own bound) goes
    /// through it before one that still can, and between two that cannot, the last plan's order
    /// stays (as the opt planner's `held`). The rollout's policy brakes up to the driver model's
    /// 6 m/s^2 and its claims go by index where two CAVs are both too close to stop: it ordered
    /// such a CAV after another, which the CAV could not meet; it went on by the rules and met
    /// the other in the zone (docs/rl.md, demand-900-0).
    fn kept(&self, scene: &Scene) -> Vec<(usize, usize)> {
        let vs = &scene.vehicles;
        let index: HashMap<u32, usize> = vs.iter().enumerate().map(|(i, v)| (v.id, i)).collect();
        let previous: Vec<(usize, usize)> =
            self.previous.iter().filter_map(|(a, b)| Some((*index.get(a)?, *index.get(b)?))).collect();
        let mut out = Vec::new();
        for i in (0..vs.len()).filter(|&i| vs[i].cav) {
            for j in (i + 1..vs.len()).filter(|&j| vs[j].cav) {
                let Some((zi, zj)) = pair_zones(&self.map, scene, i, j) else { continue };
                if vs[i].s > zi[1] || vs[j].s > zj[1] {
                    continue; // one is through
                }
                let committed = |k: usize, z: [f64; 2]| committed_to_zone(vs[k].s, vs[k].v, z, CLAIM_DECEL);
                match (committed(i, zi), committed(j, zj)) {
                    (true, false) => out.push((i, j)),
                    (false, true) => out.push((j, i)),
                    (true, true) => out.extend(previous.iter().copied().filter(|&p| p == (i, j) || p == (j, i))),
                    (false, false) => {}
                }
            }
        }
        out
    }

    fn run(&self) -> Result<&Run, Error> {
        self.run.as_ref().ok_or(Error::Plan("no rollout: call begin first".into()))
    }

    /// The scene graph now, and which of its vertices are CAVs (the policy's to drive).
    pub fn graph(&self) -> Result<(SceneGraph, Vec<bool>), Error> {
        let r = self.run()?;
        let g =
            scene_graph(&self.map, &r.scene, &r.index, &r.st, &r.accel, ShieldView { views: &r.views, caps: &r.caps });
        Ok((g, r.scene.vehicles.iter().zip(&r.st.active).map(|(v, &on)| v.cav && on).collect()))
    }

    /// Whether every pair of CAVs that can meet is through its conflict: rolling on would add
    /// nothing to the maneuvers.
    pub fn settled(&self) -> Result<bool, Error> {
        let r = self.run()?;
        let (vs, st) = (&r.scene.vehicles, &r.st);
        let open = |i: usize, j: usize| {
            vs[i].cav
                && vs[j].cav
                && st.active[i]
                && st.active[j]
                && r.index.conflicts(i, j).iter().any(|pc| st.s[i] <= pc.zi_padded[1] && st.s[j] <= pc.zj_padded[1])
        };
        Ok(!(0..vs.len()).any(|i| (i + 1..vs.len()).any(|j| open(i, j))))
    }

    /// One step of 0.1 s: `cav_accel` for every vehicle (entries of HDVs are ignored; they drive
    /// by the driver model).
    pub fn step(&mut self, cav_accel: &[f64]) -> Result<(), Error> {
        let (map, model) = (&self.map, &self.model);
        let r = self.run.as_mut().ok_or(Error::Plan("no rollout: call begin first".into()))?;
        let n = r.scene.vehicles.len();
        if cav_accel.len() != n || cav_accel.iter().any(|a| !a.is_finite()) {
            return Err(Error::Plan(format!("need {n} finite accelerations, got {}", cav_accel.len())));
        }
        for (i, &commanded) in cav_accel.iter().enumerate() {
            let v = &r.scene.vehicles[i];
            r.accel[i] = if v.cav {
                let wanted = commanded.clamp(model.accel_min, model.accel_max);
                if r.st.active[i] {
                    r.overrides.count(wanted, r.caps[i], &r.views[i]);
                }
                wanted.min(r.caps[i])
            } else {
                model.accel(&r.st.observe(map, &r.scene, i, r.views[i].lead))
            };
        }
        r.st.advance(map, &r.scene, &r.accel, STEP);
        r.s.push((0..n).map(|i| if r.st.active[i] { r.st.s[i] } else { f64::NAN }).collect());
        r.caps = shield::caps(map, &r.scene, &r.index, &mut r.st, GapPolicy::Model(&model.gap), &mut r.views, STEP);
        Ok(())
    }

    /// How often the shield has overridden the policy in the rollout so far.
    pub fn overrides(&self) -> Result<Overrides, Error> {
        Ok(self.run()?.overrides)
    }

    /// One whole planning run: a rollout of at most `horizon` [s] from the environment model at
    /// time `t` in which `policy` drives the CAVs, ended early once every CAV pair that can meet
    /// is through its conflict; the maneuvers it implies, the rollout steps it took and how often
    /// the shield overrode the policy.
    pub fn plan(
        &mut self,
        policy: &Policy,
        em: &[EmVehicle],
        t: f64,
        horizon: f64,
    ) -> Result<(Vec<Maneuver>, RunReport), Error> {
        if !(horizon.is_finite() && horizon >= 0.0) {
            return Err(Error::Config(format!("rollout horizon must be >= 0 s, got {horizon}")));
        }
        self.begin(em, t)?;
        let steps = (horizon / STEP).round() as usize;
        let mut done = 0;
        while done < steps && !self.settled()? {
            let (g, _) = self.graph()?;
            let accel: Vec<f64> = policy.accelerations(&g).into_iter().map(f64::from).collect();
            self.step(&accel)?;
            done += 1;
        }
        let overrides = self.overrides()?;
        Ok((self.finish()?, RunReport { steps: done, overrides }))
    }

    /// The maneuvers the rollout so far implies (ids follow earlier cycles').
    pub fn finish(&mut self) -> Result<Vec<Maneuver>, Error> {
        let r = self.run.take().ok_or(Error::Plan("no rollout: call begin first".into()))?;
        let (map, vs) = (&*self.map, &r.scene.vehicles);
        let horizon = (r.s.len() - 1) as f64 * STEP;
        // First step at which vehicle k is past arc length x (infinity: not within the rollout).
        let when = |k: usize, x: f64| {
            r.s.iter().position(|row| row[k].is_nan() || row[k] > x).map_or(f64::INFINITY, |p| p as f64 * STEP)
        };
        let kept = &r.kept;
        // Every pair the rollout orders: a through within the rollout before b gets there (b not
        // there yet at the start), unless it reverses a kept one; and the kept ones.
        let mut ordered = Vec::new();
        for a in 0..vs.len() {
            for b in 0..vs.len() {
                if a == b || !(vs[a].cav && vs[b].cav) || kept.contains(&(b, a)) {
                    continue;
                }
                let Some(o) = PairOrder::of(map, &r.scene, a, b) else { continue };
                let mark_b = o.b_mark();
                let (leave_a, reach_b) = (when(a, o.a_through()), when(b, mark_b));
                let is_kept = kept.contains(&(a, b));
                if is_kept || (vs[b].s < mark_b && leave_a.is_finite() && leave_a <= reach_b) {
                    let rule_agrees = !map.pair_zone(vs[a].route, vs[b].route).is_some_and(|z| z.we_yield);
                    ordered.push(((!is_kept, rule_agrees), (a, b), (leave_a, reach_b)));
                }
            }
        }
        // The kept ones first, then the orders against the static rule: a waypoint holds one
        // preceding and one following vehicle, so a CAV has room for two of each, and a pair
        // left out falls back to the rule; spent on pairs the rule orders the same way anyway, a
        // reversed one was dropped and the simulated CAVs waited for each other in a circle
        // (docs/studies.md). Among those, the soonest realised first: they are what the CAVs act
        // on before the next plan, and one left out for a later one left the CAVs in a circle too.
        ordered.sort_by(|x, y| x.0.cmp(&y.0).then(x.2 .0.total_cmp(&y.2 .0)));
        let mut p: Vec<(usize, usize)> = Vec::new();
        let mut order: Vec<(f64, f64)> = Vec::new();
        for (_, pair, times) in ordered {
            p.push(pair);
            if check_structure(map, &r.scene, &p).is_ok() {
                order.push(times);
            } else {
                p.pop();
            }
        }
        self.previous = p.iter().map(|&(a, b)| (vs[a].id, vs[b].id)).collect();
        let constraints = derive(map, &r.scene, &p, &order, horizon, 0.0);
        Ok(self.issuer.issue(&r.scene, constraints))
    }
}
