//! Maintainer tool: derives the compact Ulm-Lehr map (a few control points per lane) from the
//! reference centerlines in `shared/data/ulm-lehr/routes.csv`, which are not part of cimkit.
//!
//! Lanes are cut where routes of one approach part and where routes to one exit join; shared
//! lanes follow the midline of their routes. Control points are added where the built map is
//! furthest from that midline until it is within `TOLERANCE` everywhere.
//!
//! cargo run --release -p cimkit-core --example fit_ulm_lehr -- ../shared/data/ulm-lehr/routes.csv crates/cimkit-core/maps/ulm-lehr.json

use std::collections::BTreeMap;

use cimkit_core::map::geometry::{point_segment, Vec2};
use cimkit_core::map::spec::{ArmSpec, Georeference, LaneKind, LaneSpec, MapSpec, Rank, RouteSpec, VehicleFootprint};
use cimkit_core::Map;

const TOLERANCE: f64 = 0.07;
const INITIAL_SPACING: f64 = 25.0;
/// [m]
const BLEND: f64 = 10.0;
/// Closer control points would trace the noise of the reference samples [samples, 0.5 m apart].
const MIN_GAP: usize = 8;

type Line = Vec<Vec2>;

fn dist_to(p: Vec2, line: &Line) -> (f64, Vec2) {
    let mut best = (f64::INFINITY, p);
    for w in line.windows(2) {
        let (d, t) = point_segment(p, w[0], w[1]);
        if d < best.0 {
            best = (d, w[0] + (w[1] - w[0]) * t);
        }
    }
    best
}

/// Index on `a` where it stops coinciding with `b` (a leaves b) or starts (a joins b).
fn split(a: &Line, b: &Line, leaving: bool) -> usize {
    let d: Vec<f64> = a.iter().map(|p| dist_to(*p, b).0).collect();
    if leaving {
        // One route may start further out than the other: look after they first coincide.
        let close = d.iter().position(|&x| x <= 0.25).expect("routes share an approach");
        let far = (close..d.len()).find(|&i| d[i] > 1.0).expect("routes part");
        (close..far).rev().find(|&i| d[i] <= 0.25).unwrap()
    } else {
        // Routes to one exit start on different arms: the first close point after that is the join.
        let far = d.iter().position(|&x| x > 1.0).expect("routes start apart");
        (far..d.len()).find(|&i| d[i] <= 0.25).expect("routes join")
    }
}

fn midline(a: &[Vec2], b: &Line) -> Line {
    a.iter().map(|p| (*p + dist_to(*p, b).1) * 0.5).collect()
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let text = std::fs::read_to_string(&args[1]).expect("read routes.csv");
    let mut refs: BTreeMap<String, (Vec<f64>, Line, f64)> = BTreeMap::new();
    for line in text.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let e = refs.entry(f[0].to_string()).or_default();
        e.0.push(f[1].parse().unwrap());
        e.1.push(Vec2::new(f[2].parse().unwrap(), f[3].parse().unwrap()));
    }
    let arms = [("N", "north arm", 8.3333), ("E", "east arm", 11.1111), ("W", "west arm (minor road)", 11.1111)];
    let limit = |arm: &str| arms.iter().find(|a| a.0 == arm).unwrap().2;
    let routes = ["N_to_E", "N_to_W", "E_to_N", "E_to_W", "W_to_E", "W_to_N"];
    let line = |r: &str| refs[r].1.clone();
    // Cut points per route: (end of approach lane, start of exit lane) as indices into its samples.
    let mut cut: BTreeMap<&str, (usize, usize)> = BTreeMap::new();
    let partner_same_approach = |r: &str| routes.iter().copied().find(|o| *o != r && o[..1] == r[..1]).unwrap();
    let partner_same_exit =
        |r: &str| routes.iter().copied().find(|o| *o != r && o[o.len() - 1..] == r[r.len() - 1..]).unwrap();
    for r in routes {
        let a = split(&line(r), &line(partner_same_approach(r)), true);
        let e = split(&line(r), &line(partner_same_exit(r)), false);
        cut.insert(r, (a, e));
    }
    // Targets: shared lanes follow the midline of the two routes on them.
    let mut targets: Vec<(String, LaneKind, Option<String>, f64, Line)> = Vec::new();
    for arm in ["N", "E", "W"] {
        let (r1, r2) = {
            let v: Vec<&str> = routes.iter().copied().filter(|r| r.starts_with(arm)).collect();
            (v[0], v[1])
        };
        let first = line(r1).iter().position(|p| dist_to(*p, &line(r2)).0 <= 0.25).unwrap();
        let a = &line(r1)[first..=cut[r1].0];
        targets.push((format!("{arm}_in"), LaneKind::Approach, Some(arm.into()), limit(arm), midline(a, &line(r2))));
        let (x1, x2) = {
            let v: Vec<&str> = routes.iter().copied().filter(|r| r.ends_with(arm)).collect();
            (v[0], v[1])
        };
        // The exit lane runs as far as both routes do.
        let mut e: Line = line(x1)[cut[x1].1..].to_vec();
        let other = line(x2);
        while dist_to(*e.last().unwrap(), &other).1.dist(*other.last().unwrap()) < 1e-9 {
            e.pop();
        }
        targets.push((format!("{arm}_out"), LaneKind::Exit, Some(arm.into()), limit(arm), midline(&e, &other)));
    }
    for r in routes {
        let (from, to) = (&r[..1], &r[r.len() - 1..]);
        targets.push((format!("{from}{to}"), LaneKind::Junction, None, limit(from).min(limit(to)), Vec::new()));
    }
    // Junction lanes join the ends of their approach and exit lanes along the route's own line.
    let end_of = |t: &[(String, LaneKind, Option<String>, f64, Line)], id: &str, last: bool| {
        let l = &t.iter().find(|x| x.0 == id).unwrap().4;
        if last {
            *l.last().unwrap()
        } else {
            l[0]
        }
    };
    for r in routes {
        let (from, to) = (&r[..1], &r[r.len() - 1..]);
        let (a, e) = cut[r];
        // The shared lanes' midline ends beside the route's own line: fade that offset out
        // over BLEND metres so the junction lane has no lateral step.
        let raw = &line(r)[a..=e];
        let (d0, d1) = (
            end_of(&targets, &format!("{from}_in"), true) - raw[0],
            end_of(&targets, &format!("{to}_out"), false) - raw[raw.len() - 1],
        );
        let total = 0.5 * (raw.len() - 1) as f64;
        let l: Line = raw
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let d = 0.5 * i as f64;
                *p + d0 * (1.0 - d / BLEND).max(0.0) + d1 * (1.0 - (total - d) / BLEND).max(0.0)
            })
            .collect();
        targets.iter_mut().find(|x| x.0 == format!("{from}{to}")).unwrap().4 = l;
    }
    // Control points: the target's sample indices; start sparse, refine where the fit is worst.
    let mut chosen: Vec<Vec<usize>> = targets
        .iter()
        .map(|t| {
            let n = t.4.len();
            let len: f64 = t.4.windows(2).map(|w| w[0].dist(w[1])).sum();
            let k = ((len / INITIAL_SPACING).ceil() as usize).max(1);
            let mut v: Vec<usize> = (0..=k).map(|i| i * (n - 1) / k).collect();
            // Short end chords: the tangent shared at a lane joint comes from them.
            let near_end = 6.min((n - 1) / 3);
            v.extend([near_end, n - 1 - near_end]);
            v.sort();
            v.dedup();
            v
        })
        .collect();
    let spec_of = |chosen: &Vec<Vec<usize>>| {
        MapSpec {
        format: "cimkit-map".into(),
        version: 1,
        name: "ulm-lehr".into(),
        description: Some(
            "Unsignalized T-junction in Ulm-Lehr, Germany: bending main road (north and east arms), minor road from the west. \
             Fitted to the uulm-mrm/tpl lane centerlines (Apache-2.0) by crates/cimkit-core/examples/fit_ulm_lehr.rs."
                .into(),
        ),
        georeference: Some(Georeference { epsg: 25832, origin_east: 571652.0, origin_north: 5364808.0 }),
        conflict_footprint: VehicleFootprint::default(),
        arms: arms
            .iter()
            .map(|(id, name, _)| ArmSpec { id: (*id).into(), rank: if *id == "W" { Rank::Minor } else { Rank::Major }, name: Some((*name).into()) })
            .collect(),
        lanes: targets
            .iter()
            .zip(chosen)
            .map(|(t, c)| LaneSpec {
                id: t.0.clone(),
                kind: t.1,
                arm: t.2.clone(),
                speed_limit: t.3,
                width_left: 2.0,
                width_right: 2.0,
                points: c.iter().map(|&i| [(t.4[i].x * 1000.0).round() / 1000.0, (t.4[i].y * 1000.0).round() / 1000.0]).collect(),
            })
            .collect(),
        routes: routes
            .iter()
            .map(|r| {
                let (from, to) = (&r[..1], &r[r.len() - 1..]);
                RouteSpec { id: (*r).into(), lanes: vec![format!("{from}_in"), format!("{from}{to}"), format!("{to}_out")] }
            })
            .collect(),
    }
    };
    for round in 0.. {
        let map = Map::build(spec_of(&chosen)).expect("fitted map builds");
        let mut worst_all: f64 = 0.0;
        let mut changed = false;
        for (li, t) in targets.iter().enumerate() {
            let lane = &map.lanes[li];
            let s = lane.samples();
            let built: Line = (0..s.s.len()).map(|i| Vec2::new(s.x[i], s.y[i])).collect();
            let (mut worst, mut at) = (0.0, 0);
            for (i, p) in t.4.iter().enumerate() {
                let d = dist_to(*p, &built).0;
                if d > worst {
                    worst = d;
                    at = i;
                }
            }
            worst_all = worst_all.max(worst);
            if worst > TOLERANCE && chosen[li].iter().all(|&c| c.abs_diff(at) >= MIN_GAP) {
                chosen[li].push(at);
                chosen[li].sort();
                changed = true;
            }
        }
        eprintln!("round {round}: worst distance to the midline {worst_all:.3} m");
        if !changed {
            break;
        }
    }
    let spec = spec_of(&chosen);
    let points: usize = spec.lanes.iter().map(|l| l.points.len()).sum();
    eprintln!("{} lanes, {points} control points", spec.lanes.len());
    std::fs::write(&args[2], spec.to_json() + "\n").expect("write map");
}
