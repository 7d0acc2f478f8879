//! Smooth lane centerlines from a few control points: C1 cubic Hermite curves, resampled by arc length.
//!
//! Between control points P_i and P_{i+1} (chord h_i) the curve is
//! `H(u) = h00(u) P_i + h10(u) h_i m_i + h01(u) P_{i+1} + h11(u) h_i m_{i+1}`, u in [0, 1],
//! with unit tangents m_i. Interior tangents are Bessel tangents (chord-weighted secants), so the
//! curve passes through every control point without overshoot on uneven spacing. End tangents can
//! be imposed, which is how lanes meeting at a node share one tangent and routes stay C1.

use crate::map::geometry::Vec2;

/// Unit tangents at each control point; `start`/`end` override the two end tangents.
pub fn bessel_tangents(points: &[Vec2], start: Option<Vec2>, end: Option<Vec2>) -> Vec<Vec2> {
    let n = points.len();
    let mut t = vec![Vec2::default(); n];
    for i in 0..n {
        t[i] = if i == 0 {
            points[1] - points[0]
        } else if i == n - 1 {
            points[n - 1] - points[n - 2]
        } else {
            let (a, b) = (points[i] - points[i - 1], points[i + 1] - points[i]);
            let (ha, hb) = (a.norm(), b.norm());
            // Secant directions weighted by the opposite chord (Bessel's choice).
            a.normalized() * (hb / (ha + hb)) + b.normalized() * (ha / (ha + hb))
        }
        .normalized();
    }
    if let Some(s) = start {
        t[0] = s.normalized();
    }
    if let Some(e) = end {
        t[n - 1] = e.normalized();
    }
    t
}

/// Position, first and second derivative of one Hermite segment at parameter u.
fn hermite(p0: Vec2, p1: Vec2, m0: Vec2, m1: Vec2, u: f64) -> (Vec2, Vec2, Vec2) {
    let h = p0.dist(p1);
    let (m0, m1) = (m0 * h, m1 * h);
    let (u2, u3) = (u * u, u * u * u);
    let pos =
        p0 * (2.0 * u3 - 3.0 * u2 + 1.0) + m0 * (u3 - 2.0 * u2 + u) + p1 * (-2.0 * u3 + 3.0 * u2) + m1 * (u3 - u2);
    let d1 = p0 * (6.0 * u2 - 6.0 * u)
        + m0 * (3.0 * u2 - 4.0 * u + 1.0)
        + p1 * (-6.0 * u2 + 6.0 * u)
        + m1 * (3.0 * u2 - 2.0 * u);
    let d2 = p0 * (12.0 * u - 6.0) + m0 * (6.0 * u - 4.0) + p1 * (-12.0 * u + 6.0) + m1 * (6.0 * u - 2.0);
    (pos, d1, d2)
}

/// A centerline resampled at (nearly) uniform arc length: the last step may be shorter.
#[derive(Debug, Clone, Default)]
pub struct Sampled {
    pub s: Vec<f64>,
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub heading: Vec<f64>,
    pub curvature: Vec<f64>,
}

/// Samples the Hermite curve through `points` (at least 2, no duplicates) every `ds` metres.
pub fn sample_curve(points: &[Vec2], tangents: &[Vec2], ds: f64) -> Sampled {
    const SUB: usize = 64;
    // Dense table of (arc length, segment, u) to invert arc length.
    let mut table: Vec<(f64, usize, f64)> = vec![(0.0, 0, 0.0)];
    let mut acc = 0.0;
    for i in 0..points.len() - 1 {
        let mut prev = points[i];
        for k in 1..=SUB {
            let u = k as f64 / SUB as f64;
            let (p, _, _) = hermite(points[i], points[i + 1], tangents[i], tangents[i + 1], u);
            acc += p.dist(prev);
            prev = p;
            table.push((acc, i, u));
        }
    }
    let length = acc;
    let n = (length / ds).floor() as usize + 1;
    let mut out = Sampled::default();
    let mut j = 0;
    let push = |target: f64, out: &mut Sampled, j: &mut usize| {
        while *j + 1 < table.len() - 1 && table[*j + 1].0 < target {
            *j += 1;
        }
        let (s0, seg0, u0) = table[*j];
        let (s1, seg1, u1) = table[*j + 1];
        let u0 = if seg0 == seg1 { u0 } else { 0.0 };
        let w = if s1 > s0 { ((target - s0) / (s1 - s0)).clamp(0.0, 1.0) } else { 0.0 };
        let u = u0 + (u1 - u0) * w;
        let (p, d1, d2) = hermite(points[seg1], points[seg1 + 1], tangents[seg1], tangents[seg1 + 1], u);
        let speed = d1.norm();
        out.s.push(target);
        out.x.push(p.x);
        out.y.push(p.y);
        out.heading.push(d1.angle());
        out.curvature.push(if speed > 0.0 { d1.cross(d2) / speed.powi(3) } else { 0.0 });
    };
    for k in 0..n {
        push(k as f64 * ds, &mut out, &mut j);
    }
    if length - (n - 1) as f64 * ds > 1e-9 {
        push(length, &mut out, &mut j);
    }
    // Pin the ends to the control points exactly, so lanes meeting at a node coincide there.
    let last = out.s.len() - 1;
    out.x[0] = points[0].x;
    out.y[0] = points[0].y;
    out.x[last] = points[points.len() - 1].x;
    out.y[last] = points[points.len() - 1].y;
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_quarter_circle_through_five_points_has_radius_ten_curvature() {
        let r = 10.0;
        let pts: Vec<Vec2> = (0..=8)
            .map(|k| {
                let a = std::f64::consts::FRAC_PI_2 * k as f64 / 8.0;
                Vec2::new(r * a.cos(), r * a.sin())
            })
            .collect();
        let tan = bessel_tangents(&pts, Some(Vec2::new(0.0, 1.0)), Some(Vec2::new(-1.0, 0.0)));
        let c = sample_curve(&pts, &tan, 0.25);
        let len = *c.s.last().unwrap();
        assert!((len - r * std::f64::consts::FRAC_PI_2).abs() < 0.01, "length {len}");
        for i in 0..c.s.len() {
            let rad = c.x[i].hypot(c.y[i]);
            assert!((rad - r).abs() < 0.01, "off the circle by {}", rad - r);
            assert!((c.curvature[i] - 0.1).abs() < 0.01, "curvature {}", c.curvature[i]);
        }
    }

    #[test]
    fn a_straight_line_is_sampled_uniformly_with_zero_curvature() {
        let pts = [Vec2::new(0.0, 0.0), Vec2::new(10.0, 0.0), Vec2::new(20.3, 0.0)];
        let tan = bessel_tangents(&pts, None, None);
        let c = sample_curve(&pts, &tan, 0.5);
        assert_eq!(c.s.len(), 42);
        assert!((c.s[41] - 20.3).abs() < 1e-9);
        assert!(c.curvature.iter().all(|k| k.abs() < 1e-9));
        assert!((c.x[10] - 5.0).abs() < 1e-9);
    }
}
