//! Criticality metrics over a run's trajectories: two-dimensional TTC, DRAC and PET (the paper's
//! section V-B). Per scenario the most critical value over all vehicles and steps is reported
//! (lowest TTC and PET, highest DRAC), with the thresholds of the paper, on the paper's
//! evaluation segments ("the following evaluations refer to trajectory segments that begin 60 m
//! in front of the intersection entry ... and end 15 m behind", section V) or over the whole run.

pub mod ttc;

use crate::error::{Error, QueryError};
use crate::map::geometry::Vec2;
use crate::map::route::LanePosition;
use crate::map::Map;
use ttc::{ttc_2d, MovingBox, OVERLAPPING};

/// Deceleration the others are assumed to brake with (DRAC) [m/s^2], and the critical levels.
pub const DRAC_BRAKE: f64 = 3.4;
pub const TTC_CRITICAL: f64 = 1.5;
pub const DRAC_CRITICAL: f64 = 3.4;
pub const PET_CRITICAL: f64 = 1.0;
/// Pairs further apart are not examined for TTC [m] (no contact within any relevant time).
pub const TTC_RANGE: f64 = 60.0;
/// A vehicle's evaluation segment starts this far before its route's intersection entry [m] ...
pub const SEGMENT_BEFORE: f64 = 60.0;
/// ... and ends this far after the intersection exit [m].
pub const SEGMENT_AFTER: f64 = 15.0;

/// Which part of the trajectories the criticality metrics look at.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Window {
    /// Each vehicle on its evaluation segment only: the trajectories clipped to it, as the
    /// paper's (a pair counts at a step where both are on their segments).
    Segments,
    /// Every step of the run (the spawn and the run-out included).
    Run,
}

/// Whether arc length `s` of `route` lies on the route's evaluation segment.
pub fn on_segment(map: &Map, route: usize, s: f64) -> bool {
    let r = map.route(route);
    (-SEGMENT_BEFORE..=r.exit_s + SEGMENT_AFTER).contains(&s)
}

/// One run's trajectories, one slice per field, rows grouped by time step in time order.
pub struct Trajectories<'a> {
    pub t: &'a [f64],
    pub id: &'a [u32],
    pub route: &'a [u32],
    pub s: &'a [f64],
    pub speed: &'a [f64],
    pub x: &'a [f64],
    pub y: &'a [f64],
    pub heading: &'a [f64],
    /// Each row's vehicle box [m].
    pub length: &'a [f64],
    pub width: &'a [f64],
}

impl Trajectories<'_> {
    /// Checks that the columns are of one length, finite, with routes the map has and boxes of
    /// positive size: what the metrics rely on.
    pub fn validate(&self, map: &Map) -> Result<(), Error> {
        let n = self.t.len();
        let lengths = [
            ("id", self.id.len()),
            ("route", self.route.len()),
            ("s", self.s.len()),
            ("speed", self.speed.len()),
            ("x", self.x.len()),
            ("y", self.y.len()),
            ("heading", self.heading.len()),
            ("length", self.length.len()),
            ("width", self.width.len()),
        ];
        if let Some((name, len)) = lengths.iter().find(|(_, len)| *len != n) {
            return Err(QueryError::Invalid(format!("record column '{name}' has {len} rows, 't' has {n}")).into());
        }
        let floats = [
            ("t", self.t),
            ("s", self.s),
            ("speed", self.speed),
            ("x", self.x),
            ("y", self.y),
            ("heading", self.heading),
            ("length", self.length),
            ("width", self.width),
        ];
        for (name, col) in floats {
            if let Some(k) = col.iter().position(|v| !v.is_finite()) {
                return Err(QueryError::Invalid(format!("record column '{name}' row {k}: {}", col[k])).into());
            }
        }
        if let Some(k) = self.length.iter().zip(self.width).position(|(l, w)| *l <= 0.0 || *w <= 0.0) {
            return Err(QueryError::Invalid(format!("record row {k}: vehicle box must have positive size")).into());
        }
        let routes = map.routes.len();
        if let Some(k) = self.route.iter().position(|&r| r as usize >= routes) {
            return Err(QueryError::Invalid(format!(
                "record row {k} names route index {} (map {} has {routes} routes)",
                self.route[k],
                map.name()
            ))
            .into());
        }
        Ok(())
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct Criticality {
    /// Lowest TTC over encountering pairs and steps [s] (0 when boxes overlapped; infinity: never
    /// on a collision course).
    pub ttc_min: f64,
    /// Highest DRAC over vehicles and steps [m/s^2].
    pub drac_max: f64,
    /// Lowest PET over conflicting pairs [s] (infinity: no pair used a shared zone).
    pub pet_min: f64,
    /// Every PET measured: (vehicle first through, vehicle second, PET [s]).
    pub pets: Vec<(u32, u32, f64)>,
}

/// Where one vehicle is along its route at a step.
#[derive(Debug, Clone, Copy)]
struct OnRoute {
    route: usize,
    s: f64,
    at: LanePosition,
    v: f64,
    length: f64,
}

/// Deceleration `i` needs to avoid `j` if `j` brakes at DRAC_BRAKE to a stop and stays there.
fn drac_pair(map: &Map, i: OnRoute, j: OnRoute) -> f64 {
    if i.v <= 0.0 {
        return 0.0;
    }
    // j ahead on our lanes: stop behind where it stops.
    if let Some(sj_here) = map.route(i.route).arc_length_of(j.at.lane, j.at.lane_s) {
        let gap = sj_here - i.s - 0.5 * (i.length + j.length);
        return if sj_here > i.s && gap > 0.0 {
            i.v * i.v / (2.0 * (gap + j.v * j.v / (2.0 * DRAC_BRAKE)))
        } else {
            0.0
        };
    }
    // A conflict zone: j's braking path reaches into its zone, so we must stop before ours.
    let Some(c) = map.conflict_between(i.route, j.route) else { return 0.0 };
    let (zi, zj) = (c.zone_on(i.route).unwrap(), c.zone_on(j.route).unwrap());
    let j_stop = j.s + j.v * j.v / (2.0 * DRAC_BRAKE);
    if i.s < zi[0] && j.s <= zj[1] && j_stop >= zj[0] {
        i.v * i.v / (2.0 * (zi[0] - i.s))
    } else {
        0.0
    }
}

/// Time at which `s` (sampled at `t`) first reaches `target`, linearly interpolated.
fn crossing_time(t: &[f64], s: &[f64], target: f64) -> Option<f64> {
    let k = s.iter().position(|&v| v >= target)?;
    if k == 0 {
        return Some(t[0]);
    }
    let f = (target - s[k - 1]) / (s[k] - s[k - 1]).max(1e-12);
    Some(t[k - 1] + f * (t[k] - t[k - 1]))
}

/// TTC, DRAC and PET of one run (`Trajectories::validate`d first) over `window`.
pub fn criticality(map: &Map, tr: &Trajectories<'_>, window: Window) -> Result<Criticality, Error> {
    tr.validate(map)?;
    let n = tr.t.len();
    let counts: Vec<bool> = match window {
        Window::Run => vec![true; n],
        Window::Segments => (0..n).map(|k| on_segment(map, tr.route[k] as usize, tr.s[k])).collect(),
    };
    let (mut ttc_min, mut drac_max) = (f64::INFINITY, 0.0f64);
    // TTC only between vehicles in an encounter (as SUMO's SSM device does): one drives on a
    // lane of the other's route (following, diverging), or their routes share a conflict zone
    // neither has passed. Constant-velocity rays of a car in a curve would otherwise "hit" cars
    // on lanes it never enters.
    let encounter = |a: &OnRoute, b: &OnRoute| {
        let (route_a, route_b) = (map.route(a.route), map.route(b.route));
        if route_a.lanes.contains(&b.at.lane) || route_b.lanes.contains(&a.at.lane) {
            return true;
        }
        map.conflict_between(a.route, b.route)
            .is_some_and(|c| a.s <= c.zone_on(a.route).unwrap()[1] && b.s <= c.zone_on(b.route).unwrap()[1])
    };
    let mut start = 0;
    while start < n {
        let mut end = start;
        while end < n && tr.t[end] == tr.t[start] {
            end += 1;
        }
        // The row's box moving at its speed along its heading, and its place on its route.
        let moving = |k: usize| {
            let h = Vec2::from_angle(tr.heading[k]);
            let (length, width) = (tr.length[k], tr.width[k]);
            MovingBox { center: Vec2::new(tr.x[k], tr.y[k]), velocity: h * tr.speed[k], heading: h, length, width }
        };
        // Each row located on its lanes once per step, not once per pair.
        let rows: Vec<OnRoute> = (start..end)
            .map(|k| {
                let route = tr.route[k] as usize;
                let at = map.route(route).locate(tr.s[k]);
                OnRoute { route, s: tr.s[k], at, v: tr.speed[k], length: tr.length[k] }
            })
            .collect();
        for a in (start..end).filter(|&a| counts[a]) {
            for b in (start..end).filter(|&b| counts[b]) {
                if a == b {
                    continue;
                }
                let (ra, rb) = (&rows[a - start], &rows[b - start]);
                drac_max = drac_max.max(drac_pair(map, *ra, *rb));
                if b < a || (tr.x[a] - tr.x[b]).hypot(tr.y[a] - tr.y[b]) > TTC_RANGE || !encounter(ra, rb) {
                    continue;
                }
                let (box_a, box_b) = (moving(a), moving(b));
                let t = ttc_2d(&box_a, &box_b);
                ttc_min = ttc_min.min(if t == OVERLAPPING { 0.0 } else { t });
            }
        }
        start = end;
    }
    let pets = pets_of(map, tr, &counts);
    let pet_min = pets.iter().map(|p| p.2).fold(f64::INFINITY, f64::min);
    Ok(Criticality { ttc_min, drac_max, pet_min, pets })
}

/// PET per pair of vehicles on conflicting routes: from the first leaving the shared zone to the
/// second entering it (0 if both were inside at once).
pub fn post_encroachment_times(map: &Map, tr: &Trajectories<'_>) -> Vec<(u32, u32, f64)> {
    pets_of(map, tr, &vec![true; tr.t.len()])
}

/// `post_encroachment_times` on the rows that `counts`.
fn pets_of(map: &Map, tr: &Trajectories<'_>, counts: &[bool]) -> Vec<(u32, u32, f64)> {
    let mut ids: Vec<u32> = (0..tr.t.len()).filter(|&k| counts[k]).map(|k| tr.id[k]).collect();
    ids.sort_unstable();
    ids.dedup();
    let track = |id: u32| {
        let rows: Vec<usize> = (0..tr.t.len()).filter(|&k| counts[k] && tr.id[k] == id).collect();
        (
            tr.route[rows[0]] as usize,
            rows.iter().map(|&k| tr.t[k]).collect::<Vec<_>>(),
            rows.iter().map(|&k| tr.s[k]).collect::<Vec<_>>(),
        )
    };
    let tracks: Vec<_> = ids.iter().map(|&id| track(id)).collect();
    let mut out = Vec::new();
    for a in 0..ids.len() {
        for b in a + 1..ids.len() {
            let ((ra, ta, sa), (rb, tb, sb)) = (&tracks[a], &tracks[b]);
            let Some(c) = map.conflict_between(*ra, *rb) else { continue };
            let (za, zb) = (c.zone_on(*ra).unwrap(), c.zone_on(*rb).unwrap());
            let (Some(a_in), Some(a_out), Some(b_in), Some(b_out)) = (
                crossing_time(ta, sa, za[0]),
                crossing_time(ta, sa, za[1]),
                crossing_time(tb, sb, zb[0]),
                crossing_time(tb, sb, zb[1]),
            ) else {
                continue;
            };
            let (first, second, pet) = if a_out <= b_in {
                (ids[a], ids[b], b_in - a_out)
            } else if b_out <= a_in {
                (ids[b], ids[a], a_in - b_out)
            } else {
                let (f, s) = if a_in <= b_in { (ids[a], ids[b]) } else { (ids[b], ids[a]) };
                (f, s, 0.0)
            };
            out.push((first, second, pet));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::builtin::ulm_lehr;

    #[derive(Default)]
    struct Owned {
        t: Vec<f64>,
        id: Vec<u32>,
        route: Vec<u32>,
        s: Vec<f64>,
        speed: Vec<f64>,
        x: Vec<f64>,
        y: Vec<f64>,
        heading: Vec<f64>,
        length: Vec<f64>,
        width: Vec<f64>,
    }

    /// Vehicles driving at constant speed along their routes, sampled every 50 ms.
    fn run(map: &Map, cars: &[(u32, &str, f64, f64)], steps: usize) -> Criticality {
        run_on(map, cars, steps, Window::Run)
    }

    fn run_on(map: &Map, cars: &[(u32, &str, f64, f64)], steps: usize, window: Window) -> Criticality {
        let cav = crate::sim::CavParams::default();
        let mut o = Owned::default();
        for k in 0..steps {
            let t = k as f64 * 0.05;
            for &(id, route, s0, v) in cars {
                let r = map.route_index(route).unwrap();
                let s = s0 + v * t;
                let p = map.route_point(r, s);
                o.t.push(t);
                o.id.push(id);
                o.route.push(r as u32);
                o.s.push(s);
                o.speed.push(v);
                o.x.push(p.x);
                o.y.push(p.y);
                o.heading.push(p.heading);
                o.length.push(cav.length);
                o.width.push(cav.width);
            }
        }
        let tr = Trajectories {
            t: &o.t,
            id: &o.id,
            route: &o.route,
            s: &o.s,
            speed: &o.speed,
            x: &o.x,
            y: &o.y,
            heading: &o.heading,
            length: &o.length,
            width: &o.width,
        };
        criticality(map, &tr, window).unwrap()
    }

    #[test]
    fn pet_of_a_known_crossing_is_the_gap_between_leaving_and_entering() {
        let map = ulm_lehr();
        let c = map
            .conflict_between(map.route_index("N_to_E").unwrap(), map.route_index("W_to_N").unwrap())
            .unwrap()
            .clone();
        let zone = |r: &str| c.zone_on(map.route_index(r).unwrap()).unwrap();
        // N_to_E at 10 m/s leaves its zone at t_out; W_to_N at 5 m/s enters 2 s later.
        let (zn, zw) = (zone("N_to_E"), zone("W_to_N"));
        let s_n0 = -30.0;
        let t_out = (zn[1] - s_n0) / 10.0;
        let s_w0 = zw[0] - 5.0 * (t_out + 2.0);
        let crit = run(&map, &[(0, "N_to_E", s_n0, 10.0), (1, "W_to_N", s_w0, 5.0)], 400);
        assert_eq!(crit.pets.len(), 1);
        let (first, second, pet) = crit.pets[0];
        assert_eq!((first, second), (0, 1));
        assert!((pet - 2.0).abs() < 1e-6, "PET {pet}");
    }

    #[test]
    fn drac_behind_a_slower_leader_is_the_stop_and_stay_form() {
        let map = ulm_lehr();
        // Follower at 10 m/s, leader at 5 m/s, 20 m bumper gap (centres 25.1 m apart, both 5.1 m).
        let crit = run(&map, &[(0, "W_to_E", -150.0, 10.0), (1, "W_to_E", -150.0 + 25.1, 5.0)], 1);
        let expected = 100.0 / (2.0 * (20.0 + 25.0 / 6.8));
        assert!((crit.drac_max - expected).abs() < 1e-9, "{} vs {expected}", crit.drac_max);
        // Rear-end TTC: 20 m at 5 m/s closing (the west arm bends gently, hence the tolerance).
        assert!((crit.ttc_min - 4.0).abs() < 0.05, "{}", crit.ttc_min);
    }

    #[test]
    fn drac_at_a_crossing_is_zero_when_the_other_stops_short_of_its_zone() {
        let map = ulm_lehr();
        // W_to_N 60 m out at 5 m/s stops within 3.7 m: no meeting; N_to_E needs no braking.
        let crit = run(&map, &[(0, "N_to_E", -20.0, 8.0), (1, "W_to_N", -60.0, 5.0)], 1);
        assert_eq!(crit.drac_max, 0.0);
        // Now W_to_N at 10 m/s only 10 m before its zone: it would stop inside it.
        let zw = map
            .conflict_between(map.route_index("N_to_E").unwrap(), map.route_index("W_to_N").unwrap())
            .unwrap()
            .zone_on(map.route_index("W_to_N").unwrap())
            .unwrap();
        let zn = map
            .conflict_between(map.route_index("N_to_E").unwrap(), map.route_index("W_to_N").unwrap())
            .unwrap()
            .zone_on(map.route_index("N_to_E").unwrap())
            .unwrap();
        let crit = run(&map, &[(0, "N_to_E", zn[0] - 20.0, 8.0), (1, "W_to_N", zw[0] - 10.0, 10.0)], 1);
        assert!((crit.drac_max - 64.0 / 40.0).abs() < 1e-9, "{}", crit.drac_max);
    }

    #[test]
    fn on_the_segments_only_what_happens_on_them_counts() {
        let map = ulm_lehr();
        // The follower 20 m behind a slower leader, 150 m out: the start, not the junction.
        let far = [(0, "W_to_E", -150.0, 10.0), (1, "W_to_E", -150.0 + 25.1, 5.0)];
        assert!(run(&map, &far, 1).drac_max > 0.0);
        let c = run_on(&map, &far, 1, Window::Segments);
        assert_eq!((c.drac_max, c.ttc_min), (0.0, f64::INFINITY));
        // The same pair 45 m out: on the segment, the same figures as over the run.
        let near = [(0, "W_to_E", -20.0 - 25.1, 10.0), (1, "W_to_E", -20.0, 5.0)];
        assert!(!on_segment(&map, 0, -60.1) && on_segment(&map, 0, -60.0));
        assert_eq!(run_on(&map, &near, 1, Window::Segments), run(&map, &near, 1));
        // The follower still before its segment: the pair does not count.
        let apart = [(0, "W_to_E", -61.0 - 25.1, 10.0), (1, "W_to_E", -61.0 + 5.0, 5.0)];
        assert_eq!(run_on(&map, &apart, 1, Window::Segments).drac_max, 0.0);
    }
}
