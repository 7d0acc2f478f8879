//! Behaviour and vehicle constants, with units; per-driver values are drawn from them by seed.

use super::rng::Rng;
use crate::map::right_of_way::Turn;

/// Human-driven cars: a mid-size car [m].
pub const HDV_LENGTH: f64 = 4.8;
pub const HDV_WIDTH: f64 = 1.85;

/// Fixed simulation step [s].
pub const DT: f64 = 0.05;
/// Below this speed a vehicle counts as stopped [m/s] (also the evaluation's threshold).
pub const STOP_SPEED: f64 = 0.5;
/// Gravity [m/s^2].
pub const G: f64 = 9.81;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum VehicleKind {
    Hdv,
    Cav,
}

/// How the simulated human drivers decide at the junction (both follow their leader by the Human
/// Driver Model and crawl towards an occluded junction).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum HumanDriver {
    /// Critical gaps (HCM 7th ed.) shrinking with impatience, a 1 s safety time, and a stop at
    /// the stop point until it is free: cimkit's first model.
    GapAcceptance,
    /// The paper's kind (DeepSIL: "the most progressing, non-conflicting prediction is used"
    /// every 50 ms): no critical gap; each step it takes the most progressing of a few candidate
    /// motions (cross now, or roll through the stop point after the other has cleared, at one of
    /// three speeds) that keeps its own margin to what it predicts of the others, and stops
    /// only when none does. The default: it holds more of the paper's rows (docs/evaluation.md).
    #[default]
    Predictive,
}

impl HumanDriver {
    pub const NAMES: [&'static str; 2] = ["gap-acceptance", "predictive"];

    pub fn name(self) -> &'static str {
        match self {
            Self::GapAcceptance => Self::NAMES[0],
            Self::Predictive => Self::NAMES[1],
        }
    }

    /// The model of that name, or a configuration error listing the names.
    pub fn parse(name: &str) -> Result<Self, crate::error::Error> {
        match name {
            "gap-acceptance" => Ok(Self::GapAcceptance),
            "predictive" => Ok(Self::Predictive),
            _ => Err(crate::error::Error::Config(format!(
                "human_driver: unknown model '{name}' (one of {})",
                Self::NAMES.join(", ")
            ))),
        }
    }
}

/// The predictive driver's mean margin between its own and another's occupancy of a conflict
/// zone [s]: our assumption (the paper's drivers are learned from real data and state none), the
/// gap-acceptance driver's 1 s safety time, spread per driver with `MARGIN_CV`.
pub const HUMAN_MARGIN: f64 = 1.0;
pub const MARGIN_CV: f64 = 0.3;

/// Human driver: Intelligent Driver Model inside the Human Driver Model (Treiber et al. 2006),
/// plus how it decides at the junction (`HumanDriver`). Drawn per driver by `HdvParams::sample`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HdvParams {
    /// Desired speed as a share of the speed limit [-].
    pub speed_factor: f64,
    /// Desired time headway T [s].
    pub time_headway: f64,
    /// Minimum gap s0 [m].
    pub min_gap: f64,
    /// Maximum acceleration a [m/s^2].
    pub accel: f64,
    /// Comfortable deceleration b [m/s^2].
    pub decel: f64,
    /// Lateral acceleration accepted in curves [m/s^2].
    pub lateral_accel: f64,
    /// Reaction time T' [s].
    pub reaction_time: f64,
    /// Relative gap estimation error V_s [-] and its correlation time [s].
    pub gap_error: f64,
    pub error_correlation: f64,
    /// Critical headway t_c for the turn this driver makes, when it must yield [s].
    pub critical_gap: f64,
    /// How much the critical gap shrinks per second of waiting, and its floor [s/s], [s].
    pub impatience: f64,
    pub min_critical_gap: f64,
    /// Time kept between its own and another's occupancy of a zone [s]: 1 s for the
    /// gap-acceptance driver, drawn per predictive driver.
    pub margin: f64,
}

/// Critical headways [s] (HCM 7th ed. ch. 20, 2-lane major road, T-junction).
pub fn hcm_critical_gap(from_major: bool, turn: Turn) -> f64 {
    match (from_major, turn) {
        (true, _) => 4.1,
        (false, Turn::Right) => 6.2,
        (false, Turn::Left) => 6.4,
        (false, _) => 6.5,
    }
}

impl HdvParams {
    /// Urban IDM values with a 10-15 % spread, critical gaps log-normal with CV 0.15 (our choices
    /// within the literature's ranges: Treiber's IDM, HCM 7th ed. ch. 20, HBS 2015). A predictive
    /// driver draws its margin last (log-normal around `margin_mean`), so that the
    /// gap-acceptance drivers' draws stay those they always were.
    pub fn sample(rng: &mut Rng, from_major: bool, turn: Turn, human: HumanDriver, margin_mean: f64) -> Self {
        let tc = rng.lognormal_mean_cv(hcm_critical_gap(from_major, turn), 0.15);
        let mut p = Self {
            speed_factor: rng.range(0.92, 1.05),
            time_headway: rng.spread(1.3, 0.15),
            min_gap: rng.spread(2.0, 0.15),
            accel: rng.spread(1.4, 0.15),
            decel: rng.spread(1.8, 0.1),
            lateral_accel: rng.spread(1.8, 0.15),
            reaction_time: rng.spread(0.6, 0.2),
            gap_error: 0.1,
            error_correlation: 20.0,
            critical_gap: tc,
            impatience: 0.05,
            min_critical_gap: 0.6 * tc,
            margin: 1.0,
        };
        if human == HumanDriver::Predictive {
            p.margin = rng.lognormal_mean_cv(margin_mean, MARGIN_CV);
        }
        p
    }
}

/// Connected automated vehicle: the research vehicle of uulm-mrm/tpl's scenario data and the defaults of
/// a public IDM sampling planner, replanning at 10 Hz.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CavParams {
    pub length: f64,
    pub width: f64,
    pub wheel_base: f64,
    /// [rad], and the steering actuator's rate limit [rad/s] (road wheels; our choice)
    pub max_steer: f64,
    pub max_steer_rate: f64,
    /// Actuator dead time of acceleration and steering [s].
    pub dead_time: f64,
    /// Tyre-road friction coefficient [-].
    pub friction: f64,
    /// Planner: horizon and step [s], replanning period [s].
    pub horizon: f64,
    pub plan_dt: f64,
    pub replan_period: f64,
    /// Acceleration bounds [m/s^2] and jerk bound [m/s^3].
    pub accel_min: f64,
    pub accel_max: f64,
    pub jerk_max: f64,
    /// IDM inside the planner: time headway [s], minimum distance [m], comfortable braking [m/s^2].
    pub time_headway: f64,
    pub min_gap: f64,
    pub decel: f64,
    pub lateral_accel: f64,
    /// Time gap kept to a priority vehicle when crossing ahead of it [s].
    pub safety_time: f64,
    /// Gap acceptance, as the public AV stack uulm-mrm/tpl decides it: it goes before a
    /// prioritized vehicle only if that one would arrive at their zone at least `arrival_gap`
    /// after it (and the zone is clear by `safety_time` before), and gives an accepted gap up
    /// while it can still stop once that lead falls below `abort_gap` [s]. 0 takes any gap the
    /// safety time allows. The paper's scenarios have "no gaps, so the non-cooperative crossing
    /// order is unambiguous": main-road vehicles 15 m apart leave none of 5 s
    /// (docs/evaluation.md measures both).
    pub arrival_gap: f64,
    pub abort_gap: f64,
    /// Time kept after a vehicle that its maneuver says to let go first has left their zone
    /// [s]. The default 0 follows the planner's plan alone (the paper's opt "assumes a PET of
    /// 0 s to be sufficiently safe"; its safety margin is the planner's, `--opt-margin`); 1 s
    /// keeps the CAV's own `safety_time` on top, measured in docs/evaluation.md.
    pub follow_time: f64,
    /// Acceleration it counts on for itself when judging whether it clears a zone in time [m/s^2].
    pub crossing_accel: f64,
    /// Path tracking: feedback on heading error [-] and on lateral offset [1/s] (Stanley gain).
    pub steer_heading_gain: f64,
    pub steer_offset_gain: f64,
}

impl Default for CavParams {
    fn default() -> Self {
        Self {
            length: 5.1,
            width: 1.89,
            wheel_base: 3.165,
            max_steer: 0.715,
            max_steer_rate: 0.6,
            dead_time: 0.18,
            friction: 0.8,
            horizon: 8.0,
            plan_dt: 0.2,
            replan_period: 0.1,
            accel_min: -3.0,
            accel_max: 2.0,
            jerk_max: 1.5,
            time_headway: 1.0,
            min_gap: 1.5,
            decel: 1.5,
            lateral_accel: 2.0,
            safety_time: 1.0,
            arrival_gap: 5.0,
            abort_gap: 3.0,
            follow_time: 0.0,
            crossing_accel: 1.5,
            steer_heading_gain: 1.0,
            steer_offset_gain: 8.0,
        }
    }
}

/// IDM acceleration [m/s^2] for speed `v`, desired speed `v0`, and an obstacle at `gap` moving
/// at `v_lead` (gap = infinity for free road).
#[allow(clippy::too_many_arguments)]
pub fn idm(v: f64, v0: f64, gap: f64, v_lead: f64, a: f64, b: f64, t_headway: f64, s0: f64) -> f64 {
    let v0 = v0.max(0.1);
    let free = 1.0 - (v / v0).powi(4);
    if !gap.is_finite() {
        return a * free;
    }
    let s_star = s0 + (v * t_headway + v * (v - v_lead) / (2.0 * (a * b).sqrt())).max(0.0);
    a * (free - (s_star / gap.max(0.05)).powi(2))
}
