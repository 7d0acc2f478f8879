//! Scene prediction: the joint rollout of all vehicles with the driver model, once per list of
//! priority assignments (the paper: 15 s at 0.1 s), with what the planner needs to judge it.

use crate::driver::DriverModel;
use crate::map::MapTables;
use crate::rules::HOLDING_SPEED;
use crate::scene::{
    first_answered, interact_noting_clashes, normalised, Assignment, Assignments, CavOrder, GapPolicy, PairOrder,
    Rules, Scene, SceneIndex, SceneState, View,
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
    /// First zone violation or overlap the maneuver answers for (see `scene::first_answered`):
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
    /// prioritized vehicle leaving and the other entering (the paper's planner: 0), the
    /// prioritized one through within the horizon: an order neither vehicle realises is not kept
    /// (one that held a CAV inside the junction for a CAV queued behind the cars waiting for it
    /// slid its window 15 s on every cycle, demand-1500-3).
    pub fn is_valid(&self, margin: f64) -> bool {
        self.violation.is_none()
            && self.order.iter().all(|&(leave_a, enter_b)| leave_a.is_finite() && leave_a + margin <= enter_b)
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
    if l.gap <= SAFETY_MARGIN && l.v < HOLDING_SPEED {
        // Within the margin of a standing leader or stop point (or crept past it): it stands.
        // The learned model creeps on at a stand (about 0.5 m/s^2 whatever the gap): past its
        // stop point a creeping vehicle goes, and behind a standing leader it closed the bumper
        // gap, an overlap that voided a candidate where the maneuver answered for it.
        return a.min(-v / STEP).max(accel_min);
    }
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
        memo: Option<&mut Memo>,
    ) -> Prediction {
        let acting = self.acting(scene, index, assignments);
        self.rollout(scene, index, &acting, &[assignments], record, memo).pop().expect("one prediction")
    }

    /// The assignments of `p` that change how the scene rolls out. While the margin is 0, one that
    /// confirms the static order between two CAVs changes nothing: the CAV that must yield waits
    /// for the other CAV anyway (`scene::interact` leaves no gap between CAVs to be taken), so
    /// candidates that differ only in such assignments share one rollout; what differs between
    /// them (the assigned order to check, which CAVs answer for HDVs) is judged on it.
    pub fn acting(&self, scene: &Scene, index: &SceneIndex, p: &Assignments) -> Vec<Assignment> {
        if self.margin != 0.0 {
            return p.to_vec(); // the margin holds an assigned CAV longer than the static rule does
        }
        let confirms = |&(a, b): &Assignment| {
            scene.vehicles[a].cav
                && scene.vehicles[b].cav
                && !p.contains(&(b, a))
                && index.conflicts(b, a).iter().all(|pc| pc.i_yields)
                && index.conflicts(a, b).iter().all(|pc| !pc.i_yields)
        };
        p.iter().copied().filter(|q| !confirms(q)).collect()
    }

    /// One rollout under `acting`, judged for each candidate of `candidates` whose acting
    /// assignments they are: the same prediction each would get from a rollout of its own.
    fn rollout(
        &self,
        scene: &Scene,
        index: &SceneIndex,
        acting: &Assignments,
        candidates: &[&Assignments],
        record: bool,
        mut memo: Option<&mut Memo>,
    ) -> Vec<Prediction> {
        let (map, n, steps, dt) = (self.map, scene.vehicles.len(), self.steps(), self.dt);
        let mut st = SceneState::new(map, scene);
        let exposed = exposed_cavs(scene, index);
        let mut watches: Vec<Watch> = candidates.iter().map(|p| Watch::new(map, scene, p, exposed)).collect();
        let mut efficiency = 0.0;
        let mut last_held_by_hdv = vec![f64::NEG_INFINITY; n];
        let mut traj = record.then(|| Trajectories { steps, s: Vec::with_capacity((steps + 1) * n), v: Vec::new() });
        let mut views: Vec<View> = Vec::with_capacity(n);
        let mut accel = vec![0.0; n];
        let mut clashes: Vec<(usize, usize)> = Vec::new();
        let gap = GapPolicy::Model(&self.model.gap);
        let filling = memo.as_ref().is_some_and(|m| m.rows.is_empty());
        for k in 0..=steps {
            let t = k as f64 * dt;
            for w in watches.iter_mut().filter(|w| record || w.violation.is_none()) {
                w.mark_order(&st, t);
            }
            if let Some(tr) = traj.as_mut() {
                for i in 0..n {
                    let on = st.active[i];
                    tr.s.push(if on { st.s[i] } else { f64::NAN });
                    tr.v.push(if on { st.v[i] } else { f64::NAN });
                }
            }
            interact_noting_clashes(
                map,
                scene,
                index,
                &mut st,
                Rules { assignments: acting, gap, cav_order: CavOrder::Assigned, pet_margin: self.margin },
                &mut views,
                Some(&mut clashes),
            );
            for w in watches.iter_mut().filter(|w| w.violation.is_none()) {
                if let Some((i, j)) = first_answered(scene, &clashes, w.answers) {
                    w.violation = Some((t, i, j));
                    (w.efficiency, w.last_held_by_hdv) = (efficiency, last_held_by_hdv.clone());
                }
            }
            if k == steps || (!record && watches.iter().all(|w| w.violation.is_some())) {
                break;
            }
            for i in 0..n {
                if !st.active[i] {
                    efficiency += dt;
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
                efficiency += st.v[i] / table.speed_limit[table.index(st.s[i])] * dt;
                if views[i].held_by.is_some_and(|j| !scene.vehicles[j].cav) {
                    last_held_by_hdv[i] = t;
                }
            }
            st.advance(map, scene, &accel, dt);
        }
        watches
            .into_iter()
            .map(|w| {
                // A candidate stops at its first violation unless its trajectories are recorded.
                let stopped = w.violation.is_some() && !record;
                Prediction {
                    efficiency: if stopped { w.efficiency } else { efficiency },
                    violation: w.violation,
                    order: w.order,
                    last_held_by_hdv: if stopped { w.last_held_by_hdv } else { last_held_by_hdv.clone() },
                    trajectories: traj.clone(),
                }
            })
            .collect()
    }

    /// One prediction per candidate list of assignments; candidates with the same acting
    /// assignments share one rollout.
    pub fn predict_many(&self, scene: &Scene, candidates: &[Vec<(usize, usize)>]) -> Vec<Prediction> {
        let index = SceneIndex::new(self.map, scene);
        let mut groups: Vec<(Vec<Assignment>, Vec<usize>)> = Vec::new();
        for (c, p) in candidates.iter().enumerate() {
            let acting = normalised(self.acting(scene, &index, p));
            match groups.iter_mut().find(|g| g.0 == acting) {
                Some(g) => g.1.push(c),
                None => groups.push((acting, vec![c])),
            }
        }
        let mut memo = Memo::default();
        let mut out: Vec<Option<Prediction>> = vec![None; candidates.len()];
        for (acting, members) in groups {
            let judged: Vec<&Assignments> = members.iter().map(|&c| candidates[c].as_slice()).collect();
            for (c, p) in members.into_iter().zip(self.rollout(scene, &index, &acting, &judged, false, Some(&mut memo)))
            {
                out[c] = Some(p);
            }
        }
        out.into_iter().map(|p| p.expect("every candidate is in one group")).collect()
    }
}

/// CAVs that meet an HDV in the scene: only for them does it matter whether a candidate's
/// assignments involve them (`first_answered` holds a CAV answerable for an HDV only then).
fn exposed_cavs(scene: &Scene, index: &SceneIndex) -> u64 {
    let vs = &scene.vehicles;
    let mut out = 0u64;
    for i in 0..vs.len() {
        for &j in index.neighbours(i) {
            if vs[i].cav != vs[j].cav {
                out |= 1u64 << if vs[i].cav { i } else { j };
            }
        }
    }
    out
}

/// One candidate judged on a rollout: when its assigned pairs pass their marks, and where it
/// met its first violation (with the efficiency and HDV holds up to then).
struct Watch {
    pairs: Vec<Assignment>,
    marks: Vec<Option<(f64, f64)>>,
    order: Vec<(f64, f64)>,
    /// Its CAVs with assignments that meet an HDV (see `exposed_cavs`).
    answers: u64,
    violation: Option<(f64, usize, usize)>,
    efficiency: f64,
    last_held_by_hdv: Vec<f64>,
}

impl Watch {
    fn new(map: &MapTables, scene: &Scene, p: &Assignments, exposed: u64) -> Self {
        let involved = p.iter().fold(0u64, |m, &(a, b)| m | (1u64 << a) | (1u64 << b));
        Self {
            pairs: p.to_vec(),
            marks: p
                .iter()
                .map(|&(a, b)| PairOrder::of(map, scene, a, b).map(|o| (o.a_through(), o.b_mark())))
                .collect(),
            order: vec![(f64::INFINITY, f64::INFINITY); p.len()],
            answers: involved & exposed,
            violation: None,
            efficiency: 0.0,
            last_held_by_hdv: Vec::new(),
        }
    }

    fn mark_order(&mut self, st: &SceneState, t: f64) {
        for ((&(a, b), mark), order) in self.pairs.iter().zip(&self.marks).zip(&mut self.order) {
            if let Some((mark_a, mark_b)) = *mark {
                if order.0.is_infinite() && (!st.active[a] || st.s[a] > mark_a) {
                    order.0 = t;
                }
                if order.1.is_infinite() && (!st.active[b] || st.s[b] >= mark_b) {
                    order.1 = t;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::builtin::builtin_map;
    use crate::scene::SceneVehicle;

    /// Every CAV pair's candidates (each order, and both), in a scene with HDVs among the CAVs.
    #[test]
    fn shared_rollouts_predict_what_each_candidate_predicts_alone() {
        let map = MapTables::new(builtin_map("ulm-lehr").unwrap());
        // The class-weighted MLP_gap lets humans go boldly, so that some candidates clash.
        let model = DriverModel::class_weighted();
        let at = [
            ("N_to_E", -40.0, true),
            ("E_to_W", -35.0, true),
            ("W_to_E", -30.0, false),
            ("W_to_N", -52.0, true),
            ("E_to_N", -60.0, true),
            ("N_to_W", -40.0, false),
        ];
        let vehicles = at
            .iter()
            .enumerate()
            .map(|(k, &(route, s, cav))| {
                let r = map.map.routes.iter().position(|x| x.id == route).unwrap();
                // The HDVs slow (3 m/s), so that some candidates clash with them.
                let v = if cav { 8.0 } else { 3.0 };
                SceneVehicle { id: k as u32, cav, route: r, routes: 1 << r, s, v, length: 4.6 }
            })
            .collect();
        let scene = Scene { t: 0.0, vehicles };
        let cavs = [0, 1, 3, 4];
        let mut cands: Vec<Vec<Assignment>> = vec![vec![]];
        for (k, &a) in cavs.iter().enumerate() {
            for &b in &cavs[k + 1..] {
                cands.extend([vec![(a, b)], vec![(b, a)], vec![(a, b), (b, a)]]);
            }
        }
        cands.push(vec![(0, 1), (3, 4)]);
        cands.push(vec![(1, 0), (4, 3), (0, 3)]);
        let index = SceneIndex::new(&map, &scene);
        for margin in [0.0, 0.5] {
            let predictor = Predictor { margin, ..Predictor::new(&map, &model) };
            let shared = predictor.predict_many(&scene, &cands);
            let rollouts: Vec<_> = cands.iter().map(|p| normalised(predictor.acting(&scene, &index, p))).collect();
            let distinct = rollouts.iter().enumerate().filter(|(k, r)| !rollouts[..*k].contains(r)).count();
            if margin == 0.0 {
                assert!(distinct < cands.len(), "candidates that confirm the static order share rollouts");
            } else {
                assert_eq!(distinct, cands.len(), "with a margin every assignment acts");
            }
            for (p, got) in cands.iter().zip(&shared) {
                let alone = predictor.rollout(&scene, &index, p, &[p], false, None).pop().unwrap();
                assert_eq!(got, &alone, "{p:?}, margin {margin}");
            }
            let clashing = shared.iter().filter(|p| p.violation.is_some()).count();
            assert!(0 < clashing && clashing < shared.len(), "{clashing} of {} clash", shared.len());
        }
    }
}
