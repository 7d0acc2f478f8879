//! Uniform grid over lane centerline segments: projecting a pose costs O(1) on average.

use crate::map::geometry::{point_segment, wrap_angle, Vec2};
use crate::map::lane::Lane;

const CELL: f64 = 2.0;

/// Where a pose lands on a lane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LaneProjection {
    pub lane: usize,
    /// Arc length along the lane [m].
    pub s: f64,
    /// Signed lateral offset, > 0 left of the centerline [m].
    pub offset: f64,
    /// Unsigned distance to the centerline [m].
    pub distance: f64,
    /// Pose heading minus lane heading, wrapped [rad] (0 when no heading was given).
    pub heading_error: f64,
}

/// A dense grid over the map's bounding box; each cell lists (lane, segment) pairs touching it.
#[derive(Debug, Clone, Default)]
pub struct SegmentIndex {
    origin: Vec2,
    nx: i64,
    ny: i64,
    cells: Vec<Vec<(u32, u32)>>,
}

impl SegmentIndex {
    fn cell_of(&self, p: Vec2) -> (i64, i64) {
        (((p.x - self.origin.x) / CELL).floor() as i64, ((p.y - self.origin.y) / CELL).floor() as i64)
    }

    fn cell(&self, c: (i64, i64)) -> Option<&Vec<(u32, u32)>> {
        (c.0 >= 0 && c.1 >= 0 && c.0 < self.nx && c.1 < self.ny).then(|| &self.cells[(c.1 * self.nx + c.0) as usize])
    }
}

impl SegmentIndex {
    pub fn build(lanes: &[Lane]) -> Self {
        let (mut lo, mut hi) =
            (Vec2::new(f64::INFINITY, f64::INFINITY), Vec2::new(f64::NEG_INFINITY, f64::NEG_INFINITY));
        for l in lanes {
            let s = l.samples();
            for i in 0..s.s.len() {
                lo = Vec2::new(lo.x.min(s.x[i]), lo.y.min(s.y[i]));
                hi = Vec2::new(hi.x.max(s.x[i]), hi.y.max(s.y[i]));
            }
        }
        let mut index = Self {
            origin: lo,
            nx: ((hi.x - lo.x) / CELL).floor() as i64 + 1,
            ny: ((hi.y - lo.y) / CELL).floor() as i64 + 1,
            cells: Vec::new(),
        };
        index.cells = vec![Vec::new(); (index.nx * index.ny) as usize];
        for (li, lane) in lanes.iter().enumerate() {
            let l = lane.samples();
            for i in 0..l.s.len() - 1 {
                let (a, b) = (Vec2::new(l.x[i], l.y[i]), Vec2::new(l.x[i + 1], l.y[i + 1]));
                let c0 = index.cell_of(Vec2::new(a.x.min(b.x), a.y.min(b.y)));
                let c1 = index.cell_of(Vec2::new(a.x.max(b.x), a.y.max(b.y)));
                for cx in c0.0..=c1.0 {
                    for cy in c0.1..=c1.1 {
                        let k = (cy * index.nx + cx) as usize;
                        index.cells[k].push((li as u32, i as u32));
                    }
                }
            }
        }
        index
    }

    /// Nearest centerline point to `p` within `max_radius`, among lanes accepted by `keep`.
    /// With a heading, lanes pointing more than 90 degrees away lose to any lane that does not.
    pub fn project(
        &self,
        lanes: &[Lane],
        p: Vec2,
        heading: Option<f64>,
        max_radius: f64,
        keep: impl Fn(usize) -> bool,
    ) -> Option<LaneProjection> {
        let center = self.cell_of(p);
        let max_ring = (max_radius / CELL).ceil() as i64 + 1;
        let mut best: Option<(bool, LaneProjection)> = None;
        for ring in 0..=max_ring {
            // Once a hit exists, a ring further out cannot hold anything closer.
            if let Some((_, b)) = &best {
                if (ring - 1) as f64 * CELL > b.distance {
                    break;
                }
            }
            for cx in center.0 - ring..=center.0 + ring {
                for cy in center.1 - ring..=center.1 + ring {
                    if (cx - center.0).abs() != ring && (cy - center.1).abs() != ring {
                        continue;
                    }
                    let Some(segs) = self.cell((cx, cy)) else {
                        continue;
                    };
                    for &(li, si) in segs {
                        let (li, si) = (li as usize, si as usize);
                        if !keep(li) {
                            continue;
                        }
                        let cand = project_on_segment(&lanes[li], li, si, p, heading);
                        if cand.distance > max_radius {
                            continue;
                        }
                        let aligned = cand.heading_error.abs() <= std::f64::consts::FRAC_PI_2;
                        let better = match &best {
                            None => true,
                            Some((b_aligned, b)) => {
                                (aligned && !b_aligned) || (aligned == *b_aligned && cand.distance < b.distance)
                            }
                        };
                        if better {
                            best = Some((aligned, cand));
                        }
                    }
                }
            }
        }
        best.map(|(_, b)| b)
    }
}

fn project_on_segment(lane: &Lane, li: usize, si: usize, p: Vec2, heading: Option<f64>) -> LaneProjection {
    let l = lane.samples();
    let (a, b) = (Vec2::new(l.x[si], l.y[si]), Vec2::new(l.x[si + 1], l.y[si + 1]));
    let (distance, t) = point_segment(p, a, b);
    let s = l.s[si] + (l.s[si + 1] - l.s[si]) * t;
    let side = (b - a).cross(p - a);
    let lane_heading = (b - a).angle();
    LaneProjection {
        lane: li,
        s,
        offset: if side >= 0.0 { distance } else { -distance },
        distance,
        heading_error: heading.map_or(0.0, |h| wrap_angle(h - lane_heading)),
    }
}
