//! A built lane: its centerline resampled at uniform arc length, so lookups by arc length are O(1).

use crate::map::geometry::{lerp_angle, Vec2};
use crate::map::spec::LaneKind;
use crate::map::spline::Sampled;

/// Spacing of the stored centerline samples [m].
pub const LANE_SAMPLE_STEP: f64 = 0.25;

#[derive(Debug, Clone)]
pub struct Lane {
    pub id: String,
    pub kind: LaneKind,
    pub arm: Option<usize>,
    /// [m/s]
    pub speed_limit: f64,
    /// [m]
    pub width_left: f64,
    pub width_right: f64,
    pub(crate) line: Sampled,
}

/// Where an arc length lands on a centerline.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CenterlinePoint {
    /// [m]
    pub position: Vec2,
    /// [rad]
    pub heading: f64,
    /// [1/m], > 0 turning left
    pub curvature: f64,
}

impl Lane {
    pub fn length(&self) -> f64 {
        *self.line.s.last().expect("a lane has at least two samples")
    }

    pub fn start(&self) -> Vec2 {
        Vec2::new(self.line.x[0], self.line.y[0])
    }

    pub fn end(&self) -> Vec2 {
        let n = self.line.s.len() - 1;
        Vec2::new(self.line.x[n], self.line.y[n])
    }

    pub fn samples(&self) -> &Sampled {
        &self.line
    }

    /// The centerline at arc length `s` [m]; beyond the ends it continues straight along the end
    /// tangent (zero curvature), so vehicles that overshoot a lane still get a pose.
    pub fn point_at(&self, s: f64) -> CenterlinePoint {
        let l = &self.line;
        let n = l.s.len();
        let len = l.s[n - 1];
        if s <= 0.0 || s >= len {
            let i = if s <= 0.0 { 0 } else { n - 1 };
            let d = if s <= 0.0 { s } else { s - len };
            let h = l.heading[i];
            return CenterlinePoint {
                position: Vec2::new(l.x[i], l.y[i]) + Vec2::from_angle(h) * d,
                heading: h,
                curvature: 0.0,
            };
        }
        // Uniform spacing except for the last, shorter step: the index is a division.
        let i = ((s / LANE_SAMPLE_STEP) as usize).min(n - 2);
        let t = (s - l.s[i]) / (l.s[i + 1] - l.s[i]);
        CenterlinePoint {
            position: Vec2::new(l.x[i] + (l.x[i + 1] - l.x[i]) * t, l.y[i] + (l.y[i + 1] - l.y[i]) * t),
            heading: lerp_angle(l.heading[i], l.heading[i + 1], t),
            curvature: l.curvature[i] + (l.curvature[i + 1] - l.curvature[i]) * t,
        }
    }
}
