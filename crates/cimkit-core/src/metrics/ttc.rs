//! Two-dimensional time-to-collision between oriented boxes moving at constant velocity
//! (Jiao et al. 2023). Under translation, two convex polygons first touch with a vertex of one on
//! an edge of the other: cast a ray from every corner of one box along the relative velocity,
//! intersect it with the other's edges, do the same the other way round, and divide the shortest
//! hit distance by the relative speed. Rays through a corner are kept by accepting edge
//! parameters in [-EPS, 1 + EPS] (the reference implementation loses them to round-off).

use crate::error::{Error, QueryError};
use crate::map::geometry::Vec2;

/// TTC of boxes that already overlap (as the reference tool reports it) [s].
pub const OVERLAPPING: f64 = -1.0;
const EPS: f64 = 1e-9;

/// A moving box: centre [m], velocity [m/s], heading direction (unit vector), size [m].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MovingBox {
    pub center: Vec2,
    pub velocity: Vec2,
    pub heading: Vec2,
    pub length: f64,
    pub width: f64,
}

impl MovingBox {
    fn corners(&self) -> [Vec2; 4] {
        let f = self.heading.normalized() * (0.5 * self.length);
        let l = self.heading.normalized().perp() * (0.5 * self.width);
        let c = self.center;
        [c + f + l, c - f + l, c - f - l, c + f - l]
    }
}

/// Smallest t >= 0 with p + t d on segment a-b, if any.
fn ray_segment(p: Vec2, d: Vec2, a: Vec2, b: Vec2) -> Option<f64> {
    let e = b - a;
    let denom = d.cross(e);
    let ap = a - p;
    if denom.abs() < 1e-12 {
        return None; // parallel: a touch along a shared line is found from the end corners
    }
    let t = ap.cross(e) / denom;
    let u = ap.cross(d) / denom;
    (t >= -EPS && (-EPS..=1.0 + EPS).contains(&u)).then_some(t.max(0.0))
}

fn overlap(a: &[Vec2; 4], b: &[Vec2; 4]) -> bool {
    let axes = [a[0] - a[1], a[1] - a[2], b[0] - b[1], b[1] - b[2]];
    axes.iter().all(|&axis| {
        let proj = |c: &[Vec2; 4]| {
            c.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| (lo.min(p.dot(axis)), hi.max(p.dot(axis))))
        };
        let ((alo, ahi), (blo, bhi)) = (proj(a), proj(b));
        ahi > blo + EPS && bhi > alo + EPS
    })
}

/// TTC [s]: infinity if they never meet, `OVERLAPPING` if they already do.
pub fn ttc_2d(i: &MovingBox, j: &MovingBox) -> f64 {
    let (ci, cj) = (i.corners(), j.corners());
    if overlap(&ci, &cj) {
        return OVERLAPPING;
    }
    let rel = i.velocity - j.velocity; // i moving, j still
    if rel.norm() < 1e-12 {
        return f64::INFINITY;
    }
    let mut best = f64::INFINITY;
    for (from, to, d) in [(&ci, &cj, rel), (&cj, &ci, -rel)] {
        for &p in from.iter() {
            for k in 0..4 {
                if let Some(t) = ray_segment(p, d, to[k], to[(k + 1) % 4]) {
                    best = best.min(t);
                }
            }
        }
    }
    best
}

/// Boxes of many pairs, one slice per column (Jiao et al.'s tool takes the same columns).
#[derive(Debug, Clone, Copy)]
pub struct BoxColumns<'a> {
    pub x: &'a [f64],
    pub y: &'a [f64],
    pub vx: &'a [f64],
    pub vy: &'a [f64],
    /// Heading as a unit vector.
    pub hx: &'a [f64],
    pub hy: &'a [f64],
    pub length: &'a [f64],
    pub width: &'a [f64],
}

impl BoxColumns<'_> {
    fn columns(&self) -> [(&'static str, &[f64]); 8] {
        [
            ("x", self.x),
            ("y", self.y),
            ("vx", self.vx),
            ("vy", self.vy),
            ("hx", self.hx),
            ("hy", self.hy),
            ("length", self.length),
            ("width", self.width),
        ]
    }

    fn at(&self, k: usize) -> MovingBox {
        MovingBox {
            center: Vec2::new(self.x[k], self.y[k]),
            velocity: Vec2::new(self.vx[k], self.vy[k]),
            heading: Vec2::new(self.hx[k], self.hy[k]),
            length: self.length[k],
            width: self.width[k],
        }
    }
}

/// `ttc_2d` of every pair (i[k], j[k]); columns of one length and finite, or an error naming
/// the column (suffixed `_i` or `_j`).
pub fn ttc_2d_pairs(i: &BoxColumns<'_>, j: &BoxColumns<'_>) -> Result<Vec<f64>, Error> {
    let n = i.x.len();
    for (side, cols) in [("i", i.columns()), ("j", j.columns())] {
        for (name, col) in cols {
            if col.len() != n {
                return Err(QueryError::Invalid(format!(
                    "ttc_2d: column {name}_{side} has {} rows, x_i has {n}",
                    col.len()
                ))
                .into());
            }
            if col.iter().any(|v| !v.is_finite()) {
                return Err(QueryError::Invalid(format!("ttc_2d: column {name}_{side} has non-finite values")).into());
            }
        }
    }
    Ok((0..n).map(|k| ttc_2d(&i.at(k), &j.at(k))).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn car(x: f64, y: f64, vx: f64, vy: f64, hx: f64, hy: f64) -> MovingBox {
        MovingBox {
            center: Vec2::new(x, y),
            velocity: Vec2::new(vx, vy),
            heading: Vec2::new(hx, hy),
            length: 4.0,
            width: 2.0,
        }
    }

    #[test]
    fn head_on_equal_width_centred_is_exact_despite_the_corner_rays() {
        // Fronts 10 m apart (centres 14 m), closing at 10 m/s: 1.0 s (the reference gives 1.225).
        let a = car(0.0, 0.0, 5.0, 0.0, 1.0, 0.0);
        let b = car(14.0, 0.0, -5.0, 0.0, -1.0, 0.0);
        assert!((ttc_2d(&a, &b) - 1.0).abs() < 1e-9);
        assert!((ttc_2d(&b, &a) - 1.0).abs() < 1e-9);
    }

    #[test]
    fn rear_end_is_gap_over_closing_speed() {
        let a = car(0.0, 0.0, 10.0, 0.0, 1.0, 0.0);
        let b = car(20.0, 0.0, 6.0, 0.0, 1.0, 0.0);
        assert!((ttc_2d(&a, &b) - 16.0 / 4.0).abs() < 1e-9);
    }

    #[test]
    fn right_angle_crossing_hits_when_the_first_touches_the_side_of_the_second() {
        // a drives east towards the crossing at (20, 0); b drives north and is there already.
        let a = car(0.0, 0.0, 10.0, 0.0, 1.0, 0.0);
        let b = car(20.0, 0.0, 0.0, 1.0, 0.0, 1.0);
        // a's front (x = 2) meets b's side (x = 19): 17 m at relative speed (10, -1); at t = 1.7
        // the boxes' y ranges still overlap (b moved 1.7 m), so the front hits the side.
        assert!((ttc_2d(&a, &b) - 1.7).abs() < 1e-9);
    }

    #[test]
    fn parallel_and_diverging_never_meet_and_overlap_is_flagged() {
        let a = car(0.0, 0.0, 10.0, 0.0, 1.0, 0.0);
        assert_eq!(ttc_2d(&a, &car(0.0, 3.0, 10.0, 0.0, 1.0, 0.0)), f64::INFINITY);
        assert_eq!(ttc_2d(&a, &car(0.0, 3.0, 10.0, 2.0, 1.0, 0.0)), f64::INFINITY);
        assert_eq!(ttc_2d(&a, &car(10.0, 0.0, 12.0, 0.0, 1.0, 0.0)), f64::INFINITY);
        assert_eq!(ttc_2d(&a, &car(1.0, 1.0, 0.0, 0.0, 0.0, 1.0)), OVERLAPPING);
    }
}
