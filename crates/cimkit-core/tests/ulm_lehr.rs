//! The built-in Ulm-Lehr junction against the paper's description (section IV-B) and, where present, reference
//! centerlines of the real junction.

use cimkit_core::map::builtin::ulm_lehr;
use cimkit_core::map::conflict::ConflictKind;
use cimkit_core::map::geometry::{point_segment, Vec2};
use cimkit_core::map::right_of_way::Turn;
use cimkit_core::Map;

fn conflict_table(map: &Map) -> Vec<(String, String, ConflictKind, String)> {
    let mut v: Vec<_> = map
        .conflicts
        .iter()
        .map(|c| {
            let (a, b) = (&map.routes[c.route_a].id, &map.routes[c.route_b].id);
            let (a, b) = if a < b { (a.clone(), b.clone()) } else { (b.clone(), a.clone()) };
            (a, b, c.kind, map.routes[c.yielding].id.clone())
        })
        .collect();
    v.sort_by(|x, y| (&x.0, &x.1).cmp(&(&y.0, &y.1)));
    v
}

#[test]
fn the_conflict_set_is_the_six_pairs_of_the_reference_with_their_types_and_yielding_side() {
    use ConflictKind::*;
    let expected = vec![
        ("E_to_N", "W_to_N", Merging, "W_to_N"),
        ("E_to_W", "N_to_E", Crossing, "E_to_W"),
        ("E_to_W", "N_to_W", Merging, "E_to_W"),
        ("E_to_W", "W_to_N", Crossing, "W_to_N"),
        ("N_to_E", "W_to_E", Merging, "W_to_E"),
        ("N_to_E", "W_to_N", Crossing, "W_to_N"),
    ];
    let got = conflict_table(&ulm_lehr());
    let got: Vec<(&str, &str, ConflictKind, &str)> =
        got.iter().map(|(a, b, k, y)| (a.as_str(), b.as_str(), *k, y.as_str())).collect();
    assert_eq!(got, expected);
}

#[test]
fn turns_and_speed_limits_are_those_of_the_paper() {
    let map = ulm_lehr();
    let turn = |id: &str| map.routes[map.route_index(id).unwrap()].turn;
    assert_eq!(turn("N_to_E"), Turn::FollowMainRoad);
    assert_eq!(turn("E_to_N"), Turn::FollowMainRoad);
    assert_eq!(turn("N_to_W"), Turn::Right);
    assert_eq!(turn("E_to_W"), Turn::Left);
    assert_eq!(turn("W_to_N"), Turn::Left);
    assert_eq!(turn("W_to_E"), Turn::Right);
    for (route, s, limit) in
        [("N_to_E", -50.0, 8.3333), ("E_to_N", -50.0, 11.1111), ("W_to_N", -50.0, 11.1111), ("N_to_W", 60.0, 11.1111)]
    {
        let r = map.route_index(route).unwrap();
        assert!((map.route_point(r, s).speed_limit - limit).abs() < 1e-3, "{route} at {s}");
    }
}

#[test]
fn routes_have_no_heading_step_at_lane_joints_and_no_curve_tighter_than_4_m() {
    let map = ulm_lehr();
    for (r, route) in map.routes.iter().enumerate() {
        for &joint in &route.lane_start[1..] {
            let (before, after) = (map.route_point(r, joint - 0.01), map.route_point(r, joint + 0.01));
            let step = cimkit_core::map::geometry::wrap_angle(after.heading - before.heading).abs();
            assert!(step < 0.005, "{}: heading steps by {step} rad at the lane joint s = {joint}", route.id);
        }
        let mut s = route.s_min;
        while s < route.s_max {
            let k = map.route_point(r, s).curvature;
            assert!(k.abs() < 0.25, "{}: curvature {k} 1/m at s = {s}", route.id);
            s += 0.1;
        }
    }
}

#[test]
fn conflict_zones_lie_between_the_intersection_entry_and_exit() {
    let map = ulm_lehr();
    for (r, route) in map.routes.iter().enumerate() {
        assert!(route.exit_s > 5.0 && route.exit_s < 60.0, "{} exit at {}", route.id, route.exit_s);
        assert_eq!(route.stop_line_s, route.entry_s());
        for c in map.conflicts_of(r) {
            let z = c.zone_on(r).unwrap();
            assert!(z[0] < z[1], "{}: empty zone {z:?}", route.id);
            assert!(z[0] >= route.entry_s() - 1e-9 && z[1] <= route.exit_s + 1e-9, "{}: zone {z:?}", route.id);
        }
    }
}

/// Reference centerlines, when the shared data folder sits beside the checkout.
fn reference() -> Option<Vec<(String, f64, Vec2)>> {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data/ulm-lehr/routes.csv");
    let text = std::fs::read_to_string(path).ok()?;
    Some(
        text.lines()
            .skip(1)
            .map(|l| {
                let f: Vec<&str> = l.split(',').collect();
                (f[0].to_string(), f[1].parse().unwrap(), Vec2::new(f[2].parse().unwrap(), f[3].parse().unwrap()))
            })
            .collect(),
    )
}

fn distance_to(p: Vec2, line: &[Vec2]) -> f64 {
    line.windows(2).map(|w| point_segment(p, w[0], w[1]).0).fold(f64::INFINITY, f64::min)
}

#[test]
fn the_map_reproduces_the_reference_centerlines_within_30_cm() {
    let Some(reference) = reference() else {
        eprintln!("../shared/data/ulm-lehr not found: skipping the comparison");
        return;
    };
    let map = ulm_lehr();
    for (r, route) in map.routes.iter().enumerate() {
        let ours: Vec<Vec2> = (0..=((route.length() / 0.25) as usize))
            .map(|k| {
                let p = map.route_point(r, route.s_min + k as f64 * 0.25);
                Vec2::new(p.x, p.y)
            })
            .collect();
        let theirs: Vec<(f64, Vec2)> =
            reference.iter().filter(|(id, _, _)| *id == route.id).map(|(_, s, p)| (*s, *p)).collect();
        let window: Vec<Vec2> = theirs.iter().filter(|(s, _)| (-200.0..=100.0).contains(s)).map(|(_, p)| *p).collect();
        let worst = window.iter().map(|p| distance_to(*p, &ours)).fold(0.0, f64::max);
        assert!(worst <= 0.3, "{}: reference point {worst:.3} m from our centerline", route.id);
        // And the other way: our centerline alongside that window stays on the reference.
        let full: Vec<Vec2> = theirs.iter().map(|(_, p)| *p).collect();
        let (first, last) = (window[0], *window.last().unwrap());
        let near = |q: Vec2, p: Vec2| q.dist(p) < 0.5;
        let i0 = ours.iter().position(|q| near(*q, first)).unwrap_or(0);
        let i1 = ours.iter().rposition(|q| near(*q, last)).unwrap_or(ours.len() - 1);
        let back = ours[i0..=i1].iter().map(|q| distance_to(*q, &full)).fold(0.0, f64::max);
        assert!(back <= 0.3, "{}: our centerline {back:.3} m from the reference", route.id);
        eprintln!("{}: {worst:.3} m / {back:.3} m", route.id);
    }
}
