//! Scene prediction: the joint rollout of all vehicles with the driver model, once per list of
//! priority assignments (the paper: 15 s at 0.1 s), with what the planner needs to judge it.

use crate::driver::DriverModel;
use crate::map::MapTables;
use crate::scene::{
    first_violation, interact, Assignments, CavOrder, GapPolicy, PairOrder, Rules, Scene, SceneIndex, SceneState, View,
};

pub const HORIZON: f64 = 15.0;
pub const STEP: f64 = 0.1;

/// Positions and speeds at every step (row k: time k * dt after the scene's t; NaN once gone).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Trajectories {
    pub steps: usize,
    pub s: Vec<f64>,
    pub v: Vec<f64>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Prediction {
    /// Sum over vehicles of the integral of v / v_max over the horizon [s] (a vehicle that has
    /// left counts as driving at the limit).
    pub efficiency: f64,
    /// First zone violation or overlap the maneuver answers for (see `scene::first_violation`):
    /// (time after t [s], vehicle indices).
    pub violation: Option<(f64, usize, usize)>,
    /// Per assignment <a, b>: when a leaves their conflict zone and when b enters it (at a merge:
    /// reaches the join) [s after t] (infinity: not within the horizon).
    pub order: Vec<(f64, f64)>,
    /// Per vehicle: the last time it was held for an HDV [s after t] (-infinity: never).
    pub last_held_by_hdv: Vec<f64>,
    pub trajectories: Option<Trajectories>,
}

impl Prediction {
    /// Free of violations, and every assignment's order holds with `margin` seconds between the
    /// prioritized vehicle leaving and the other entering (the paper's planner: 0).
    pub fn is_valid(&self, margin: f64) -> bool {
        self.violation.is_none() && self.order.iter().all(|&(leave_a, enter_b)| leave_a + margin <= enter_b)
    }
}

/// Braking that would stop a vehicle closing in at `closing` m/s within `gap` m, less a margin.
pub const SAFETY_MARGIN: f64 = 1.0;
/// Below this required deceleration the driver model is left alone [m/s^2].
pub const SAFETY_ENGAGE: f64 = 2.0;

/// A kinematic floor under the learned acceleration: no predicted vehicle brakes less than it
/// takes to stop behind its leader or stop point. Humans do not drive into the car ahead; a
/// driver model that brakes late once would otherwise void a whole candidate.
fn safety_bound(a: f64, v: f64, lead: Option<crate::driver::Lead>, accel_min: f64) -> f64 {
    let Some(l) = lead else { return a };
    let closing = v - l.v;
    if closing <= 0.0 {
        return a;
    }
    let needed = closing * closing / (2.0 * (l.gap - SAFETY_MARGIN).max(0.1));
    if needed > SAFETY_ENGAGE {
        a.min(-needed).max(accel_min)
    } else {
        a
    }
}

/// The accelerations of one prediction, by step and vehicle, with the state they came from.
/// Candidates differ in a few vehicles; every other vehicle in the same state, with the same
/// leader, gets the same acceleration, so a later prediction of the scene takes it from here
/// instead of evaluating the network again (exact: the key is compared bit for bit).
#[derive(Debug, Clone, Default)]
pub struct Memo {
    rows: Vec<MemoRow>,
}

#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct MemoRow {
    key: [u64; 4],
    accel: f64,
}

impl MemoRow {
    fn key(s: f64, v: f64, lead: Option<crate::driver::Lead>) -> [u64; 4] {
        let (g, lv) = lead.map_or((f64::NAN, f64::NAN), |l| (l.gap, l.v));
        [s.to_bits(), v.to_bits(), g.to_bits(), lv.to_bits()]
    }
}

pub struct Predictor<'a> {
    pub map: &'a MapTables,
    pub model: &'a DriverModel,
    pub horizon: f64,
    pub dt: f64,
    /// The planner's safety margin [s]: see `Rules::pet_margin`.
    pub margin: f64,
}

impl<'a> Predictor<'a> {
    pub fn new(map: &'a MapTables, model: &'a DriverModel) -> Self {
        Self { map, model, horizon: HORIZON, dt: STEP, margin: 0.0 }
    }

    pub fn steps(&self) -> usize {
        (self.horizon / self.dt).round() as usize
    }

    /// Predicts the scene under `assignments`; with `record`, keeps the trajectories (else it
    /// stops at the first violation, which makes the candidate invalid anyway).
    pub fn predict(&self, scene: &Scene, assignments: &Assignments, record: bool) -> Prediction {
        self.predict_indexed(scene, &SceneIndex::new(self.map, scene), assignments, record, None)
    }

    /// `predict` with the scene's index built once for many candidates, and a memo of the
    /// accelerations of an earlier prediction of the same scene (filled if empty).
    pub fn predict_indexed(
        &self,
        scene: &Scene,
        index: &SceneIndex,
        assignments: &Assignments,
        record: bool,
        mut memo: Option<&mut Memo>,
    ) -> Prediction {
        let (map, n, steps, dt) = (self.map, scene.vehicles.len(), self.steps(), self.dt);
        let mut st = SceneState::new(map, scene);
        let marks: Vec<Option<(f64, f64)>> = assignments
            .iter()
            .map(|&(a, b)| PairOrder::of(map, scene, a, b).map(|o| (o.a_through(), o.b_mark())))
            .collect();
        let involved = assignments.iter().fold(0u64, |m, &(a, b)| m | (1u64 << a) | (1u64 << b));
        let mut order: Vec<(f64, f64)> = vec![(f64::INFINITY, f64::INFINITY); assignments.len()];
        let mut out = Prediction {
            efficiency: 0.0,
            violation: None,
            order: Vec::new(),
            last_held_by_hdv: vec![f64::NEG_INFINITY; n],
            trajectories: None,
        };
        let mut traj = record.then(|| Trajectories { steps, s: Vec::with_capacity((steps + 1) * n), v: Vec::new() });
        let mut views: Vec<View> = Vec::with_capacity(n);
        let mut accel = vec![0.0; n];
        let gap = GapPolicy::Model(&self.model.gap);
        let filling = memo.as_ref().is_some_and(|m| m.rows.is_empty());
        for k in 0..=steps {
            let t = k as f64 * dt;
            for (q, (&(a, b), mark)) in assignments.iter().zip(&marks).enumerate() {
                if let Some((mark_a, mark_b)) = *mark {
                    if order[q].0.is_infinite() && (!st.active[a] || st.s[a] > mark_a) {
                        order[q].0 = t;
                    }
                    if order[q].1.is_infinite() && (!st.active[b] || st.s[b] >= mark_b) {
                        order[q].1 = t;
                    }
                }
            }
            if let Some(tr) = traj.as_mut() {
                for i in 0..n {
                    let on = st.active[i];
                    tr.s.push(if on { st.s[i] } else { f64::NAN });
                    tr.v.push(if on { st.v[i] } else { f64::NAN });
                }
            }
            if out.violation.is_none() {
                if let Some((i, j)) = first_violation(map, scene, index, &st, involved) {
                    out.violation = Some((t, i, j));
                    if !record {
                        break;
                    }
                }
            }
            if k == steps {
                break;
            }
            interact(
                map,
                scene,
                index,
                &mut st,
                Rules { assignments, gap, cav_order: CavOrder::Assigned, pet_margin: self.margin },
                &mut views,
            );
            for i in 0..n {
                if !st.active[i] {
                    out.efficiency += dt;
                    continue;
                }
                let veh = &scene.vehicles[i];
                let table = &map.tables[veh.route];
                let key = MemoRow::key(st.s[i], st.v[i], views[i].lead);
                let known = match memo.as_deref() {
                    Some(m) if !filling => m.rows.get(k * n + i).filter(|r| r.key == key).map(|r| r.accel),
                    _ => None,
                };
                accel[i] = known.unwrap_or_else(|| {
                    let obs = st.observe(map, scene, i, views[i].lead);
                    safety_bound(self.model.accel(&obs), st.v[i], views[i].lead, self.model.accel_min)
                });
                if filling {
                    let m = memo.as_deref_mut().unwrap();
                    m.rows.resize(k * n + i, MemoRow::default());
                    m.rows.push(MemoRow { key, accel: accel[i] });
                }
                out.efficiency += st.v[i] / table.speed_limit[table.index(st.s[i])] * dt;
                if views[i].held_by.is_some_and(|j| !scene.vehicles[j].cav) {
                    out.last_held_by_hdv[i] = t;
                }
            }
            st.advance(map, scene, &accel, dt);
        }
        out.order = order;
        out.trajectories = traj;
        out
    }

    /// One prediction per candidate list of assignments.
    pub fn predict_many(&self, scene: &Scene, candidates: &[Vec<(usize, usize)>]) -> Vec<Prediction> {
        let index = SceneIndex::new(self.map, scene);
        let mut memo = Memo::default();
        candidates.iter().map(|p| self.predict_indexed(scene, &index, p, false, Some(&mut memo))).collect()
    }
}
