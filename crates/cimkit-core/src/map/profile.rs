//! Per-route tables for the simulator: map attributes every 0.5 m in route coordinates, and the
//! highest speed a driver may have at each point given speed limits and curves ahead.

use crate::map::info::RouteSamples;
use crate::map::Map;

pub const PROFILE_STEP: f64 = 0.5;
/// Half-width of the window over which curvature is averaged for speed choice [m].
pub const CURVATURE_WINDOW: f64 = 3.0;

#[derive(Debug, Clone)]
pub struct RouteTable {
    pub s_min: f64,
    pub s_max: f64,
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub heading: Vec<f64>,
    pub curvature: Vec<f64>,
    pub speed_limit: Vec<f64>,
}

impl RouteTable {
    pub fn new(map: &Map, r: usize) -> Self {
        let route = map.route(r);
        // Uniform samples from the start, the last at or just past the end (indexing stays a division).
        let n = (route.length() / PROFILE_STEP).ceil() as usize + 1;
        let s: Vec<f64> = (0..n).map(|k| route.s_min + k as f64 * PROFILE_STEP).collect();
        let p = RouteSamples::at(map, r, &s);
        Self {
            s_min: route.s_min,
            s_max: route.s_max,
            x: p.x,
            y: p.y,
            heading: p.heading,
            curvature: p.curvature,
            speed_limit: p.speed_limit,
        }
    }

    #[inline]
    pub fn index(&self, s: f64) -> usize {
        // Nearest sample: truncating x + 0.5 rounds non-negative x, without a libm call.
        ((((s - self.s_min) / PROFILE_STEP) + 0.5).max(0.0) as usize).min(self.x.len() - 1)
    }

    /// Pose on the centerline [m, m, rad], interpolated; straight beyond the ends.
    #[inline]
    pub fn pose(&self, s: f64) -> (f64, f64, f64) {
        let f = (s - self.s_min) / PROFILE_STEP;
        let n = self.x.len();
        if f <= 0.0 || f >= (n - 1) as f64 {
            let i = if f <= 0.0 { 0 } else { n - 1 };
            let d = s - (self.s_min + i as f64 * PROFILE_STEP);
            let h = self.heading[i];
            return (self.x[i] + h.cos() * d, self.y[i] + h.sin() * d, h);
        }
        let i = f as usize;
        let t = f - i as f64;
        let dh = crate::map::geometry::wrap_angle(self.heading[i + 1] - self.heading[i]);
        (
            self.x[i] + (self.x[i + 1] - self.x[i]) * t,
            self.y[i] + (self.y[i + 1] - self.y[i]) * t,
            crate::map::geometry::wrap_angle(self.heading[i] + dh * t),
        )
    }

    /// Highest speed at each sample for a driver with `speed_factor`, `lateral_accel` and braking
    /// `decel`: min(limit, curve speed) propagated backwards so curves are entered slowly enough.
    pub fn speed_profile(&self, speed_factor: f64, lateral_accel: f64, decel: f64) -> Vec<f64> {
        let n = self.x.len();
        let kappa = self.smoothed_curvature(CURVATURE_WINDOW);
        let mut v: Vec<f64> = (0..n)
            .map(|k| {
                let curve = (lateral_accel / kappa[k].abs().max(1e-6)).sqrt();
                (self.speed_limit[k] * speed_factor).min(curve)
            })
            .collect();
        for k in (0..n - 1).rev() {
            v[k] = v[k].min((v[k + 1] * v[k + 1] + 2.0 * decel * PROFILE_STEP).sqrt());
        }
        v
    }

    /// Curvature averaged over +-`window` metres: what speed choice and steering feedforward
    /// respond to, robust against short wiggles of surveyed centerlines.
    pub fn smoothed_curvature(&self, window: f64) -> Vec<f64> {
        let n = self.curvature.len();
        let w = (window / PROFILE_STEP).round() as usize;
        let mut prefix = vec![0.0; n + 1];
        for k in 0..n {
            prefix[k + 1] = prefix[k] + self.curvature[k];
        }
        (0..n)
            .map(|k| {
                let (lo, hi) = (k.saturating_sub(w), (k + w + 1).min(n));
                (prefix[hi] - prefix[lo]) / (hi - lo) as f64
            })
            .collect()
    }
}
