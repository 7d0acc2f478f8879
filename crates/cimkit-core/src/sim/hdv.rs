//! The human driver: IDM acceleration from a delayed, extrapolated and noisy stimulus (the Human
//! Driver Model), speed adapted to curves, a slow approach on the minor road until it can see.
//!
//! a(t) = IDM(v(t - T'), v0, s~, v_l(t - T')) with the delayed gap extrapolated over the reaction
//! time, s~ = (s(t - T') + T' (v_l - v)(t - T')) exp(V_s w(t)), w an Ornstein-Uhlenbeck process
//! with correlation time tau. Emergencies (braking beyond b needed now) and stop points of its
//! own decisions (yielding, the crawl towards an occluded junction) are answered at once.
//!
//! The gap-acceptance driver stops at a stop point until it is free. The predictive driver
//! (`HumanDriver::Predictive`) plans with the predicted release instead: of a few candidate
//! motions (IDM behind a phantom that passes the stop point at the release, at three speeds) it
//! takes the most progressing one that passes no stop point before its release, re-judged every
//! step, and stops only when none does.

use super::interaction::{Obstacle, VIEW_DISTANCE};
use super::params::{idm, HdvParams, HumanDriver, DT};
use super::rng::Rng;
use crate::map::profile::RouteTable;

/// Speed at which an occluded minor-road driver reaches the point where it can see [m/s].
pub const CRAWL_SPEED: f64 = 2.5;
/// How quickly it brings its speed down to the crawl profile [s].
const CRAWL_RESPONSE: f64 = 0.5;
/// The predictive driver's candidate speeds at a stop point, as shares of its speed there.
const PASSING_FACTORS: [f64; 3] = [1.0, 0.7, 0.45];
/// Its candidates' step and how far past the last release they look [s].
const ROLLOUT_DT: f64 = 0.2;
const ROLLOUT_AFTER: f64 = 0.4;
/// The longest release it plans to roll through; beyond it, it stops as it would anyway [s].
const ROLLOUT_HORIZON: f64 = 8.0;

#[derive(Debug, Clone)]
pub struct HdvState {
    pub params: HdvParams,
    profile: Vec<f64>,
    /// Stimulus of the last steps: (gap, leader speed, own speed, desired speed), a ring buffer
    /// whose capacity is the reaction time in steps plus one; `next` is the slot written next.
    history: Vec<(f64, f64, f64, f64)>,
    history_len: usize,
    next: usize,
    error: f64,
    /// The estimation error's decay per step and the weight of its innovation (constants of the
    /// Ornstein-Uhlenbeck process, computed once).
    decay: f64,
    innovation: f64,
    rng: Rng,
    /// Time spent held at a stop point [s] (impatience).
    pub waited: f64,
    /// Plans with the predicted releases of stop points (`HumanDriver::Predictive`).
    pub predictive: bool,
}

impl HdvState {
    pub fn new(params: HdvParams, table: &RouteTable, rng: Rng, human: HumanDriver) -> Self {
        let delay_steps = (params.reaction_time / DT).round().max(0.0) as usize;
        let decay = (-DT / params.error_correlation).exp();
        Self {
            decay,
            innovation: (1.0 - decay * decay).sqrt(),
            profile: table.speed_profile(params.speed_factor, params.lateral_accel, params.decel),
            params,
            history: Vec::with_capacity(delay_steps + 1),
            history_len: delay_steps + 1,
            next: 0,
            error: 0.0,
            rng,
            waited: 0.0,
            predictive: human == HumanDriver::Predictive,
        }
    }

    /// Current critical gap, shrinking with the time spent waiting.
    pub fn critical_gap(&self) -> f64 {
        (self.params.critical_gap - self.params.impatience * self.waited).max(self.params.min_critical_gap)
    }

    fn desired_speed(&self, table: &RouteTable, s: f64, length: f64, occluded: bool) -> f64 {
        let v0 = self.profile[table.index(s)];
        if occluded {
            v0.min(Self::crawl_cap(s, length, self.params.decel))
        } else {
            v0
        }
    }

    /// Highest speed at `s` from which the view point is reached at crawl speed [m/s].
    fn crawl_cap(s: f64, length: f64, decel: f64) -> f64 {
        let d = (-VIEW_DISTANCE - (s + 0.5 * length)).max(0.0);
        (CRAWL_SPEED * CRAWL_SPEED + 2.0 * decel * d).sqrt()
    }

    /// Acceleration [m/s^2] for this step.
    pub fn accel(
        &mut self,
        table: &RouteTable,
        s: f64,
        v: f64,
        length: f64,
        occluded: bool,
        obstacles: &[Obstacle],
    ) -> f64 {
        let p = self.params;
        let v0 = self.desired_speed(table, s, length, occluded);
        let idm_of =
            |gap: f64, vl: f64, v: f64, v0: f64| idm(v, v0, gap, vl, p.accel, p.decel, p.time_headway, p.min_gap);
        // The most restrictive obstacle now.
        let (mut gap, mut vl, mut a_now) = (f64::INFINITY, v, idm_of(f64::INFINITY, v, v, v0));
        for o in obstacles {
            let a = idm_of(o.gap + if o.stop { p.min_gap } else { 0.0 }, o.v, v, v0);
            if a < a_now {
                (gap, vl, a_now) = (o.gap + if o.stop { p.min_gap } else { 0.0 }, o.v, a);
            }
        }
        // Ring buffer of the last delay + 1 stimuli; the oldest is the one acted on.
        let len = self.history_len;
        if self.history.len() < len {
            self.history.push((gap, vl, v, v0));
        } else {
            self.history[self.next] = (gap, vl, v, v0);
            self.next = (self.next + 1) % len;
        }
        let oldest = if self.history.len() < len { 0 } else { self.next };
        let (g_old, vl_old, v_old, v0_old) = self.history[oldest];
        // Ornstein-Uhlenbeck estimation error on the gap.
        self.error = self.error * self.decay + self.innovation * self.rng.normal();
        let delayed = if g_old.is_finite() {
            let g = (g_old + p.reaction_time * (vl_old - v_old)).max(0.1) * (p.gap_error * self.error).exp();
            idm_of(g, vl_old, v_old, v0_old)
        } else {
            idm_of(f64::INFINITY, vl_old, v_old, v0_old)
        };
        // Stop points are the driver's own decisions, acted on at once; so are emergencies.
        let rolling = if self.predictive { self.rolling_through(table, s, v, obstacles) } else { None };
        let a_stop = rolling.unwrap_or_else(|| {
            obstacles
                .iter()
                .filter(|o| o.stop)
                .map(|o| idm_of(o.gap + p.min_gap, 0.0, v, v0))
                .fold(f64::INFINITY, f64::min)
        });
        // So is the crawl towards an occluded junction.
        // Tracks the cap one response time ahead, so it does not lag behind it.
        let a_crawl = if occluded {
            (Self::crawl_cap(s + v * CRAWL_RESPONSE, length, p.decel) - v) / CRAWL_RESPONSE
        } else {
            f64::INFINITY
        };
        let a = if a_now < -p.decel { delayed.min(a_now) } else { delayed }.min(a_stop).min(a_crawl);
        a.clamp(-9.0, p.accel)
    }

    /// The predictive driver's choice at stop points predicted to release: the first
    /// acceleration of the most progressing candidate that passes none before its release, or
    /// None (no stop point with a release in reach, or no candidate keeps them: it stops).
    fn rolling_through(&self, table: &RouteTable, s: f64, v: f64, obstacles: &[Obstacle]) -> Option<f64> {
        let p = self.params;
        let last_release = obstacles.iter().filter(|o| o.stop).map(|o| o.release).fold(0.0, f64::max);
        if !obstacles.iter().any(|o| o.stop) || last_release > ROLLOUT_HORIZON {
            return None;
        }
        let first_stop = obstacles.iter().filter(|o| o.stop).map(|o| o.gap).fold(f64::INFINITY, f64::min);
        let v_pass = self.profile[table.index(s + first_stop.max(0.0))];
        let steps = ((last_release + ROLLOUT_AFTER) / ROLLOUT_DT).ceil() as usize;
        let idm_of =
            |gap: f64, vl: f64, v: f64, v0: f64| idm(v, v0, gap, vl, p.accel, p.decel, p.time_headway, p.min_gap);
        let mut best: Option<(f64, f64)> = None; // (progress, first acceleration)
        for factor in PASSING_FACTORS {
            let vp = factor * v_pass;
            let (mut x, mut vk, mut first, mut keeps) = (0.0, v, None, true);
            for k in 0..steps {
                let tk = k as f64 * ROLLOUT_DT;
                let v0 = self.profile[table.index(s + x)];
                let mut a = idm_of(f64::INFINITY, vk, vk, v0);
                for o in obstacles {
                    a = a.min(match (o.stop, tk < o.release) {
                        (true, false) => continue, // predicted free by then
                        // A phantom that passes the stop point at its release.
                        (true, true) => idm_of(o.gap - vp * (o.release - tk) - x + p.min_gap, vp, vk, v0),
                        (false, _) => idm_of(o.gap + o.v * tk - x, o.v, vk, v0),
                    });
                }
                let a = a.clamp(-9.0, p.accel);
                let dv = (a * ROLLOUT_DT).max(-vk);
                let x_next = x + (vk + 0.5 * dv) * ROLLOUT_DT;
                if obstacles.iter().any(|o| o.stop && tk < o.release && x_next > o.gap + 0.3) {
                    keeps = false;
                    break;
                }
                first.get_or_insert(dv / ROLLOUT_DT);
                (x, vk) = (x_next, vk + dv);
            }
            if keeps && best.is_none_or(|(progress, _)| x > progress) {
                best = Some((x, first.unwrap_or(0.0)));
            }
        }
        best.map(|(_, a)| a)
    }
}
