//! The CAV's longitudinal planner: IDM-sampling. Every replanning period it rolls out IDM over
//! the horizon with several desired speeds; for a stop point predicted to release, with a phantom
//! leader that passes it at the release time (so it arrives rolling); for a waypoint it must not
//! reach early, with a phantom leader that passes the waypoint at different times and speeds
//! (so it meets its slot rolling, as the paper's CAVs "synchronize onto their assigned slot"),
//! and a virtual stop released at those times. Candidates that pass a hold
//! point before its release or miss a waypoint window lose to any that do not; among the rest,
//! most progress with least jerk wins. A maneuver no candidate can meet is reported.

use super::interaction::Obstacle;
use super::params::{idm, CavParams};
use super::vehicle_model::SingleTrack;
use crate::edge::{Maneuver, Waypoint};
use crate::map::profile::RouteTable;

const SPEED_FACTORS: [f64; 6] = [1.0, 0.8, 0.6, 0.45, 0.3, 0.15];
/// Speeds, as shares of the speed profile there, at which a phantom leader passes a hold point.
const PHANTOM_FACTORS: [f64; 3] = [1.0, 0.7, 0.45];
const RELEASE_OFFSETS: [f64; 5] = [0.0, 0.5, 1.0, 1.5, 2.5];
/// The release offsets at which a phantom leader passes a waypoint before its t_min [s].
const PHANTOM_OFFSETS: [f64; 3] = [0.0, 0.5, 1.0];
/// [m] Waypoints closer than this ahead of the one held for are held for together.
const SAME_POINT: f64 = 1.0;
/// Time over which the speed at the end of the horizon still counts as progress [s].
const TERMINAL_LOOKAHEAD: f64 = 3.0;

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
    /// An acceleration commanded from outside (a learning agent) instead of the own planner
    /// [m/s^2]; path tracking, dead time and the vehicle model still apply.
    pub command: Option<f64>,
    profile: Vec<f64>,
    /// Curvature for steering feedforward, averaged over +-FEEDFORWARD_WINDOW.
    pub kappa_ff: Vec<f64>,
}

/// Half-width of the curvature average used for steering feedforward [m].
pub const FEEDFORWARD_WINDOW: f64 = 1.5;

/// How a candidate treats the stop points and waypoints it knows of.
#[derive(Debug, Clone, Copy)]
struct Candidate {
    /// Share of the speed profile it wants to drive.
    factor: f64,
    /// Speed of phantom leaders at hold points that release within the horizon.
    phantom: Option<f64>,
    /// Until time t, keep behind a point at arc length s that stands (speed 0: a virtual stop)
    /// or passes s at t at that speed (a phantom leader): a waypoint's t_min, (s, t, speed).
    hold: Option<(f64, f64, f64)>,
}

struct Rollout {
    a: Vec<f64>,
    v: Vec<f64>,
    progress: f64,
    jerk2: f64,
    meets_waypoints: bool,
    passes_hold: bool,
}

impl Rollout {
    fn cost(&self) -> f64 {
        let penalty = if self.passes_hold { 1e7 } else { 0.0 } + if self.meets_waypoints { 0.0 } else { 1e6 };
        // Progress plus what the end speed is worth beyond the horizon: arriving rolling beats
        // running up to a stop point and waiting there.
        let v_end = self.v.last().copied().unwrap_or(0.0) + self.a.last().copied().unwrap_or(0.0) * 0.2;
        -(self.progress + TERMINAL_LOOKAHEAD * v_end.max(0.0)) + 0.02 * self.jerk2 + penalty
    }
}

struct Situation<'a> {
    table: &'a RouteTable,
    t: f64,
    s: f64,
    v: f64,
    a0: f64,
    obstacles: &'a [Obstacle],
    waypoints: &'a [Waypoint],
}

impl CavState {
    pub fn new(car: SingleTrack, table: &RouteTable, p: &CavParams) -> Self {
        Self {
            car,
            plan: Plan::default(),
            next_plan: 0.0,
            maneuver: None,
            command: None,
            profile: table.speed_profile(1.0, p.lateral_accel, p.decel),
            kappa_ff: table.smoothed_curvature(FEEDFORWARD_WINDOW),
        }
    }

    fn rollout(&self, sit: &Situation<'_>, c: Candidate, p: &CavParams) -> Rollout {
        let n = (p.horizon / p.plan_dt).round() as usize;
        let (s, t) = (sit.s, sit.t);
        let (mut x, mut v, mut a_prev) = (0.0, sit.v, sit.a0);
        let mut out = Rollout {
            a: Vec::with_capacity(n),
            v: Vec::with_capacity(n),
            progress: 0.0,
            jerk2: 0.0,
            meets_waypoints: true,
            passes_hold: false,
        };
        let mut reached: Vec<Option<f64>> = vec![None; sit.waypoints.len()];
        let idm_to =
            |v: f64, v0: f64, gap: f64, vl: f64| idm(v, v0, gap, vl, p.accel_max, p.decel, p.time_headway, p.min_gap);
        for k in 0..n {
            let tk = k as f64 * p.plan_dt;
            let v0 = self.profile[sit.table.index(s + x)] * c.factor;
            let mut a = idm_to(v, v0, f64::INFINITY, v);
            for o in sit.obstacles {
                if o.stop && tk >= o.release {
                    continue; // predicted to be free by then
                }
                a = a.min(match c.phantom {
                    Some(vp) if o.stop && o.release.is_finite() => {
                        idm_to(v, v0, o.gap - vp * (o.release - tk) - x + p.min_gap, vp)
                    }
                    _ => idm_to(v, v0, o.gap + o.v * tk - x + if o.stop { p.min_gap } else { 0.0 }, o.v),
                });
            }
            if let Some((hold_s, release, vp)) = c.hold {
                if t + tk < release {
                    a = a.min(idm_to(v, v0, hold_s - vp * (release - t - tk) - s - x + p.min_gap, vp));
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
            for (w, r) in sit.waypoints.iter().zip(reached.iter_mut()) {
                if r.is_none() && s + x < w.s && s + x_next >= w.s {
                    *r = Some(t + tk + (w.s - s - x) / (x_next - x).max(1e-9) * p.plan_dt);
                }
            }
            if sit.obstacles.iter().any(|o| o.stop && tk < o.release && x_next > o.gap + 0.3) {
                out.passes_hold = true;
            }
            out.a.push(dv / p.plan_dt);
            out.v.push(v);
            x = x_next;
            v += dv;
            a_prev = a;
        }
        out.progress = x;
        let t_end = t + p.horizon;
        for (w, r) in sit.waypoints.iter().zip(&reached) {
            let ok = match r {
                Some(tr) => *tr >= w.t_min - 0.2 && *tr <= w.t_max + 0.2,
                None => w.t_max > t_end, // not due within the horizon
            };
            out.meets_waypoints &= ok;
        }
        out
    }

    /// Replans if due. Returns false when a held maneuver could not be met (it is dropped).
    pub fn replan(&mut self, table: &RouteTable, t: f64, s: f64, obstacles: &[Obstacle], p: &CavParams) -> bool {
        if t + 1e-9 < self.next_plan {
            return true;
        }
        self.next_plan = t + p.replan_period;
        let waypoints: Vec<Waypoint> =
            self.maneuver.as_ref().map_or_else(Vec::new, |m| m.waypoints.iter().copied().filter(|w| w.s > s).collect());
        // Continue from the acceleration planned for now (the wheels lag it by the dead time).
        let sit = Situation { table, t, s, v: self.car.v, a0: self.plan.at(t).0, obstacles, waypoints: &waypoints };
        let mut candidates: Vec<Candidate> =
            SPEED_FACTORS.iter().map(|&factor| Candidate { factor, phantom: None, hold: None }).collect();
        if let Some(o) = obstacles.iter().find(|o| o.stop && o.release.is_finite() && o.release < p.horizon + 4.0) {
            let v_pass = self.profile[table.index(s + o.gap)];
            candidates.extend(PHANTOM_FACTORS.iter().map(|&f| Candidate {
                factor: 1.0,
                phantom: Some(f * v_pass),
                hold: None,
            }));
        }
        if let Some(w) = waypoints.iter().find(|w| w.t_min > t) {
            // Waypoints at the same point (one per zone, a preceding vehicle each) release at
            // the latest of their times: held to the first's, the CAV passed the point before
            // the second's and dropped the maneuver (rand-116, docs/simulation.md).
            let release = waypoints.iter().filter(|x| x.s - w.s < SAME_POINT).fold(w.t_min, |r, x| r.max(x.t_min));
            let hold =
                |off: f64, vp: f64| Candidate { factor: 1.0, phantom: None, hold: Some((w.s, release - off, vp)) };
            candidates.extend(RELEASE_OFFSETS.iter().map(|&off| hold(off, 0.0)));
            let v_slot = self.profile[table.index(w.s)];
            for off in PHANTOM_OFFSETS {
                candidates.extend(PHANTOM_FACTORS.iter().map(|&f| hold(off, f * v_slot)));
            }
        }
        let best = candidates
            .into_iter()
            .map(|c| self.rollout(&sit, c, p))
            .min_by(|a, b| a.cost().total_cmp(&b.cost()))
            .expect("at least one candidate");
        let met = best.meets_waypoints;
        self.plan = Plan { t0: t, dt: p.plan_dt, a: best.a, v: best.v };
        met || waypoints.is_empty()
    }
}
