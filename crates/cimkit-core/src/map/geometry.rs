//! Planar geometry shared by the map and the simulator: vectors, angles, oriented boxes.

/// A point or vector in the local east/north frame [m].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Vec2 {
    pub x: f64,
    pub y: f64,
}

impl Vec2 {
    pub const fn new(x: f64, y: f64) -> Self {
        Self { x, y }
    }
    pub fn from_angle(angle: f64) -> Self {
        Self::new(angle.cos(), angle.sin())
    }
    pub fn dot(self, o: Self) -> f64 {
        self.x * o.x + self.y * o.y
    }
    /// z-component of the 3-D cross product: > 0 when `o` is counter-clockwise of `self`.
    pub fn cross(self, o: Self) -> f64 {
        self.x * o.y - self.y * o.x
    }
    pub fn norm(self) -> f64 {
        self.x.hypot(self.y)
    }
    pub fn dist(self, o: Self) -> f64 {
        (self - o).norm()
    }
    pub fn angle(self) -> f64 {
        self.y.atan2(self.x)
    }
    pub fn normalized(self) -> Self {
        let n = self.norm();
        if n > 0.0 {
            self * (1.0 / n)
        } else {
            self
        }
    }
    /// Rotated by +90 degrees (the left normal of a direction).
    pub fn perp(self) -> Self {
        Self::new(-self.y, self.x)
    }
    pub fn is_finite(self) -> bool {
        self.x.is_finite() && self.y.is_finite()
    }
}

impl std::ops::Add for Vec2 {
    type Output = Self;
    fn add(self, o: Self) -> Self {
        Self::new(self.x + o.x, self.y + o.y)
    }
}
impl std::ops::Sub for Vec2 {
    type Output = Self;
    fn sub(self, o: Self) -> Self {
        Self::new(self.x - o.x, self.y - o.y)
    }
}
impl std::ops::Mul<f64> for Vec2 {
    type Output = Self;
    fn mul(self, k: f64) -> Self {
        Self::new(self.x * k, self.y * k)
    }
}
impl std::ops::Neg for Vec2 {
    type Output = Self;
    fn neg(self) -> Self {
        Self::new(-self.x, -self.y)
    }
}

/// Wraps an angle into (-pi, pi] [rad].
pub fn wrap_angle(a: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let mut r = a % two_pi;
    if r <= -std::f64::consts::PI {
        r += two_pi;
    } else if r > std::f64::consts::PI {
        r -= two_pi;
    }
    r
}

/// Linear interpolation of two angles along the shorter arc [rad].
pub fn lerp_angle(a: f64, b: f64, t: f64) -> f64 {
    wrap_angle(a + wrap_angle(b - a) * t)
}

/// Distance from `p` to the segment `a`-`b`, and the segment parameter in [0, 1] of the foot point.
pub fn point_segment(p: Vec2, a: Vec2, b: Vec2) -> (f64, f64) {
    let d = b - a;
    let len2 = d.dot(d);
    let t = if len2 > 0.0 { ((p - a).dot(d) / len2).clamp(0.0, 1.0) } else { 0.0 };
    ((a + d * t).dist(p), t)
}

/// A vehicle footprint: a rectangle centred at `center`, its long axis along `heading`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrientedBox {
    pub center: Vec2,
    /// [rad]
    pub heading: f64,
    /// [m], along the heading
    pub length: f64,
    /// [m]
    pub width: f64,
}

impl OrientedBox {
    pub fn new(center: Vec2, heading: f64, length: f64, width: f64) -> Self {
        Self { center, heading, length, width }
    }

    /// Corners counter-clockwise, starting front-left.
    pub fn corners(&self) -> [Vec2; 4] {
        let f = Vec2::from_angle(self.heading) * (0.5 * self.length);
        let l = Vec2::from_angle(self.heading).perp() * (0.5 * self.width);
        let c = self.center;
        [c + f + l, c - f + l, c - f - l, c + f - l]
    }

    /// Radius of the circumscribed circle [m].
    pub fn radius(&self) -> f64 {
        0.5 * self.length.hypot(self.width)
    }

    /// Whether the two rectangles share interior points (separating axis theorem).
    pub fn overlaps(&self, other: &OrientedBox) -> bool {
        // Circumscribed circles apart: no overlap. Squared, without hypot (the step's hot path
        // tests every pair); the slack keeps this pre-check on the safe side of rounding.
        let d = self.center - other.center;
        let reach = 0.5
            * ((self.length * self.length + self.width * self.width).sqrt()
                + (other.length * other.length + other.width * other.width).sqrt())
            + 1e-9;
        if d.x * d.x + d.y * d.y > reach * reach {
            return false;
        }
        let a = self.corners();
        let b = other.corners();
        let axes = [
            Vec2::from_angle(self.heading),
            Vec2::from_angle(self.heading).perp(),
            Vec2::from_angle(other.heading),
            Vec2::from_angle(other.heading).perp(),
        ];
        axes.iter().all(|&axis| {
            let (amin, amax) = project(&a, axis);
            let (bmin, bmax) = project(&b, axis);
            amax > bmin && bmax > amin
        })
    }
}

fn project(corners: &[Vec2; 4], axis: Vec2) -> (f64, f64) {
    corners.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), c| {
        let p = c.dot(axis);
        (lo.min(p), hi.max(p))
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn boxes_side_by_side_touching_do_not_overlap_but_closer_ones_do() {
        let a = OrientedBox::new(Vec2::new(0.0, 0.0), 0.0, 4.0, 2.0);
        let b = OrientedBox::new(Vec2::new(0.0, 2.0), 0.0, 4.0, 2.0);
        assert!(!a.overlaps(&b));
        let c = OrientedBox::new(Vec2::new(0.0, 1.9), 0.0, 4.0, 2.0);
        assert!(a.overlaps(&c));
    }

    #[test]
    fn a_rotated_box_reaching_into_the_corner_overlaps() {
        let a = OrientedBox::new(Vec2::new(0.0, 0.0), 0.0, 4.0, 2.0);
        let b = OrientedBox::new(Vec2::new(2.9, 1.9), std::f64::consts::FRAC_PI_4, 2.0, 2.0);
        // b's lowest corner lies at (2.9, 1.9 - sqrt 2) = (2.9, 0.49), outside a (x > 2).
        assert!(!a.overlaps(&b));
        let c = OrientedBox::new(Vec2::new(2.5, 1.7), std::f64::consts::FRAC_PI_4, 2.0, 2.0);
        // c's lowest corner (2.5, 0.29) is outside too, but its left corner (1.09, 1.7) is
        // outside as well; the edge between them cuts the corner (2, 1) of a.
        assert!(a.overlaps(&c));
    }

    proptest! {
        #[test]
        fn wrap_angle_stays_in_range_and_keeps_the_direction(a in -100.0f64..100.0) {
            let w = wrap_angle(a);
            prop_assert!(w > -std::f64::consts::PI - 1e-12 && w <= std::f64::consts::PI + 1e-12);
            prop_assert!((w.cos() - a.cos()).abs() < 1e-9 && (w.sin() - a.sin()).abs() < 1e-9);
        }

        #[test]
        fn overlap_is_symmetric_and_agrees_with_a_sampled_reference(
            x in -6.0f64..6.0, y in -6.0f64..6.0, h1 in -3.2f64..3.2, h2 in -3.2f64..3.2,
        ) {
            let a = OrientedBox::new(Vec2::new(0.0, 0.0), h1, 4.5, 1.8);
            let b = OrientedBox::new(Vec2::new(x, y), h2, 4.5, 1.8);
            prop_assert_eq!(a.overlaps(&b), b.overlaps(&a));
            // Slow, obvious reference: does a grid point of b lie strictly inside a?
            let inside = |bx: &OrientedBox, p: Vec2| {
                let d = p - bx.center;
                let f = Vec2::from_angle(bx.heading);
                d.dot(f).abs() < 0.5 * bx.length && d.dot(f.perp()).abs() < 0.5 * bx.width
            };
            let mut sampled = false;
            let (f, l) = (Vec2::from_angle(h2), Vec2::from_angle(h2).perp());
            for i in 0..=30 {
                for j in 0..=12 {
                    let p = b.center + f * (4.5 * (i as f64 / 30.0 - 0.5)) + l * (1.8 * (j as f64 / 12.0 - 0.5));
                    if inside(&a, p) { sampled = true; }
                }
            }
            // The sampled test can miss slivers, never invent overlap.
            if sampled { prop_assert!(a.overlaps(&b)); }
        }
    }
}
