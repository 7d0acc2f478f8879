//! The CAV's vehicle: a kinematic single-track model with actuator dead time and a friction
//! limit, and the path-tracking and speed controller that drives it.
//!
//! State (x, y, psi, v) at the centre of the box; inputs acceleration a and steering delta reach
//! the wheels after the dead time tau. With slip angle beta = atan(tan(delta) / 2):
//! x' = v cos(psi + beta), y' = v sin(psi + beta), psi' = v cos(beta) tan(delta) / l, v' = a,
//! where the lateral acceleration v^2 tan(delta) / l and the total acceleration stay within
//! mu g (the tyre friction circle), and the steering angle moves at a limited rate.

use super::params::{CavParams, DT, G};
use crate::map::profile::RouteTable;

#[derive(Debug, Clone)]
pub struct SingleTrack {
    pub x: f64,
    pub y: f64,
    pub heading: f64,
    pub v: f64,
    /// Acceleration and steering currently at the wheels.
    pub a: f64,
    pub steer: f64,
    /// Commands in flight: index k holds the command sent k steps ago.
    queue: Vec<(f64, f64)>,
}

impl SingleTrack {
    pub fn new(x: f64, y: f64, heading: f64, v: f64, p: &CavParams) -> Self {
        let n = (p.dead_time / DT).ceil() as usize + 1;
        Self { x, y, heading, v, a: 0.0, steer: 0.0, queue: vec![(0.0, 0.0); n] }
    }

    /// The command sent `dead_time` ago, interpolated between steps.
    fn delayed(&self, p: &CavParams) -> (f64, f64) {
        let f = p.dead_time / DT;
        let k = f.floor() as usize;
        let t = f - k as f64;
        let (a0, d0) = self.queue[k.min(self.queue.len() - 1)];
        let (a1, d1) = self.queue[(k + 1).min(self.queue.len() - 1)];
        (a0 + (a1 - a0) * t, d0 + (d1 - d0) * t)
    }

    pub fn step(&mut self, accel_cmd: f64, steer_cmd: f64, p: &CavParams) {
        self.queue.rotate_right(1);
        self.queue[0] = (accel_cmd, steer_cmd.clamp(-p.max_steer, p.max_steer));
        let (a, delta) = self.delayed(p);
        self.advance(a, delta, p);
    }

    /// Puts the car where another simulator has it; the commands in flight stay in flight.
    pub fn sync(&mut self, x: f64, y: f64, heading: f64, v: f64) {
        (self.x, self.y, self.heading, self.v) = (x, y, heading, v);
    }

    /// Where the car will be one dead time from now: the commands already sent, rolled forward
    /// (a Smith predictor), so the controller steers for the pose its new command will meet.
    pub fn predicted(&self, p: &CavParams) -> SingleTrack {
        let mut car = self.clone();
        let steps = (p.dead_time / DT).round() as usize;
        for _ in 0..steps {
            car.queue.rotate_right(1);
            car.queue[0] = car.queue[1];
            let (a, delta) = car.delayed(p);
            car.advance(a, delta, p);
        }
        car
    }

    fn advance(&mut self, a: f64, delta: f64, p: &CavParams) {
        let (mut a, mut delta) = (a, delta);
        let rate = p.max_steer_rate * DT;
        delta = delta.clamp(self.steer - rate, self.steer + rate);
        let grip = p.friction * G;
        // Friction circle: lateral first (keeps the car on its path), the rest for a.
        let lat_max = 0.95 * grip;
        let v2 = self.v * self.v;
        if v2 > 1e-6 {
            let max_tan = lat_max * p.wheel_base / v2;
            delta = delta.clamp(-max_tan.atan(), max_tan.atan());
        }
        let a_lat = v2 * delta.tan() / p.wheel_base;
        let a_long_max = (grip * grip - a_lat * a_lat).max(0.0).sqrt();
        a = a.clamp(-a_long_max, a_long_max);
        let beta = (0.5 * delta.tan()).atan();
        let v_mid = (self.v + 0.5 * a * DT).max(0.0);
        self.x += v_mid * (self.heading + beta).cos() * DT;
        self.y += v_mid * (self.heading + beta).sin() * DT;
        self.heading =
            crate::map::geometry::wrap_angle(self.heading + v_mid * beta.cos() * delta.tan() / p.wheel_base * DT);
        self.v = (self.v + a * DT).max(0.0);
        self.a = if self.v > 0.0 { a } else { 0.0 };
        self.steer = delta;
    }
}

/// Path tracking on the pose predicted one dead time ahead: curvature feedforward plus heading
/// and lateral feedback (Stanley-like), and a speed loop around the planned acceleration.
/// Returns (acceleration, steering) commands.
/// `kappa_ff` is the route's curvature for feedforward (smoothed, per route table sample).
pub fn control(
    car: &SingleTrack,
    s: f64,
    a_plan: f64,
    v_plan: f64,
    route: &RouteTable,
    kappa_ff: &[f64],
    p: &CavParams,
) -> (f64, f64) {
    let ahead = car.predicted(p);
    // Arc length of the predicted pose, by projection near where it will be.
    let mut s_ahead = s + car.v * p.dead_time;
    for _ in 0..2 {
        let (rx, ry, rh) = route.pose(s_ahead);
        s_ahead += (ahead.x - rx) * rh.cos() + (ahead.y - ry) * rh.sin();
    }
    let (rx, ry, rh) = route.pose(s_ahead);
    let kappa = kappa_ff[route.index(s_ahead)];
    // Lateral offset (> 0 left of the path) and heading error of the predicted pose.
    let e = -(ahead.x - rx) * rh.sin() + (ahead.y - ry) * rh.cos();
    let dpsi = crate::map::geometry::wrap_angle(rh - ahead.heading);
    let steer = (p.wheel_base * kappa).atan() + p.steer_heading_gain * dpsi
        - (p.steer_offset_gain * e / (ahead.v + 1.0)).atan();
    let accel = a_plan + 0.8 * (v_plan - car.v);
    (accel.clamp(p.accel_min * 2.5, p.accel_max), steer)
}
