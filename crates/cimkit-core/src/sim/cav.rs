//! The CAV's longitudinal planner: IDM-sampling. Every replanning period it rolls out IDM with
//! several desired speeds (and, for a waypoint it must not reach early, a virtual stop released
//! at different times) over the horizon, drops candidates that break a waypoint window, and runs
//! the one that makes most progress with least jerk. A maneuver no candidate can meet is reported.

use super::interaction::Obstacle;
use super::maneuver::{Maneuver, Waypoint};
use super::params::{idm, CavParams};
use super::profile::RouteTable;
use super::vehicle_model::SingleTrack;

const SPEED_FACTORS: [f64; 6] = [1.0, 0.8, 0.6, 0.45, 0.3, 0.15];
const RELEASE_OFFSETS: [f64; 5] = [0.0, 0.5, 1.0, 1.5, 2.5];

#[derive(Debug, Clone, Default)]
pub struct Plan {
    pub t0: f64,
    pub dt: f64,
    /// Acceleration over each interval, and speed at its start.
    pub a: Vec<f64>,
    pub v: Vec<f64>,
}

impl Plan {
    /// Planned (acceleration, speed) at time t.
    pub fn at(&self, t: f64) -> (f64, f64) {
        if self.a.is_empty() {
            return (0.0, 0.0);
        }
        let f = ((t - self.t0) / self.dt).max(0.0);
        let k = (f as usize).min(self.a.len() - 1);
        (self.a[k], (self.v[k] + self.a[k] * (f - k as f64) * self.dt).max(0.0))
    }
}

#[derive(Debug, Clone)]
pub struct CavState {
    pub car: SingleTrack,
    pub plan: Plan,
    pub next_plan: f64,
    pub maneuver: Option<Maneuver>,
    profile: Vec<f64>,
}

/// One rollout: feasibility against the waypoints, and its cost.
struct Rollout {
    a: Vec<f64>,
    v: Vec<f64>,
    progress: f64,
    jerk2: f64,
    meets_waypoints: bool,
}

impl CavState {
    pub fn new(car: SingleTrack, table: &RouteTable, p: &CavParams) -> Self {
        Self {
            car,
            plan: Plan::default(),
            next_plan: 0.0,
            maneuver: None,
            profile: table.speed_profile(1.0, p.lateral_accel, p.decel),
        }
    }

    #[allow(clippy::too_many_arguments)]
    fn rollout(
        &self,
        table: &RouteTable,
        t: f64,
        s: f64,
        v: f64,
        a0: f64,
        obstacles: &[Obstacle],
        factor: f64,
        hold: Option<(f64, f64)>,
        waypoints: &[Waypoint],
        p: &CavParams,
    ) -> Rollout {
        let n = (p.horizon / p.plan_dt).round() as usize;
        let (mut x, mut v, mut a_prev) = (0.0, v, a0);
        let mut out = Rollout {
            a: Vec::with_capacity(n),
            v: Vec::with_capacity(n),
            progress: 0.0,
            jerk2: 0.0,
            meets_waypoints: true,
        };
        let mut reached: Vec<Option<f64>> = vec![None; waypoints.len()];
        for k in 0..n {
            let tk = k as f64 * p.plan_dt;
            let v0 = self.profile[table.index(s + x)] * factor;
            let mut a = idm(v, v0, f64::INFINITY, v, p.accel_max, p.decel, p.time_headway, p.min_gap);
            for o in obstacles {
                let gap = o.gap + o.v * tk - x + if o.stop { p.min_gap } else { 0.0 };
                a = a.min(idm(v, v0, gap, o.v, p.accel_max, p.decel, p.time_headway, p.min_gap));
            }
            if let Some((hold_s, release)) = hold {
                if t + tk < release {
                    a = a.min(idm(
                        v,
                        v0,
                        hold_s - s - x + p.min_gap,
                        0.0,
                        p.accel_max,
                        p.decel,
                        p.time_headway,
                        p.min_gap,
                    ));
                }
            }
            // Comfort bounds; harder braking only when IDM asks for it (safety first).
            let lo = if a < p.accel_min {
                a.max(-2.0 * p.accel_min.abs())
            } else {
                (a_prev - p.jerk_max * p.plan_dt).max(p.accel_min)
            };
            let a = a.min((a_prev + p.jerk_max * p.plan_dt).min(p.accel_max)).max(lo);
            out.jerk2 += ((a - a_prev) / p.plan_dt).powi(2);
            let dv = (a * p.plan_dt).max(-v);
            let x_next = x + (v + 0.5 * dv) * p.plan_dt;
            for (w, r) in waypoints.iter().zip(reached.iter_mut()) {
                if r.is_none() && s + x < w.s && s + x_next >= w.s {
                    let frac = (w.s - s - x) / (x_next - x).max(1e-9);
                    *r = Some(t + tk + frac * p.plan_dt);
                }
            }
            out.a.push(dv / p.plan_dt);
            out.v.push(v);
            x = x_next;
            v += dv;
            a_prev = a;
        }
        out.progress = x;
        let t_end = t + p.horizon;
        for (w, r) in waypoints.iter().zip(&reached) {
            let ok = match r {
                Some(tr) => *tr >= w.t_min - 0.2 && *tr <= w.t_max + 0.2,
                None => w.t_max > t_end || s + x >= w.s, // not due within the horizon
            };
            out.meets_waypoints &= ok || w.s <= s;
        }
        out
    }

    /// Replans if due. Returns false when a held maneuver could not be met (it is dropped).
    pub fn replan(&mut self, table: &RouteTable, t: f64, s: f64, obstacles: &[Obstacle], p: &CavParams) -> bool {
        if t + 1e-9 < self.next_plan {
            return true;
        }
        self.next_plan = t + p.replan_period;
        // Continue from the acceleration planned for now (the wheels lag it by the dead time).
        let (v, a0) = (self.car.v, self.plan.at(t).0);
        let waypoints: Vec<Waypoint> =
            self.maneuver.as_ref().map_or_else(Vec::new, |m| m.waypoints.iter().copied().filter(|w| w.s > s).collect());
        let mut best: Option<Rollout> = None;
        let consider = |r: Rollout, best: &mut Option<Rollout>| {
            let cost = |r: &Rollout| -r.progress + 0.02 * r.jerk2 + if r.meets_waypoints { 0.0 } else { 1e6 };
            if best.as_ref().is_none_or(|b| cost(&r) < cost(b)) {
                *best = Some(r);
            }
        };
        for &f in &SPEED_FACTORS {
            consider(self.rollout(table, t, s, v, a0, obstacles, f, None, &waypoints, p), &mut best);
        }
        if let Some(w) = waypoints.iter().find(|w| w.t_min > t) {
            for &off in &RELEASE_OFFSETS {
                consider(
                    self.rollout(table, t, s, v, a0, obstacles, 1.0, Some((w.s, w.t_min - off)), &waypoints, p),
                    &mut best,
                );
            }
        }
        let best = best.expect("at least one candidate");
        let met = best.meets_waypoints;
        self.plan = Plan { t0: t, dt: p.plan_dt, a: best.a, v: best.v };
        met || waypoints.is_empty()
    }
}
