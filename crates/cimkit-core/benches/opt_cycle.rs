//! The optimization-based planner's cost: one planning cycle with 8 vehicles and 100 candidate
//! lists of priority assignments (each a 15 s prediction at 0.1 s), one prediction alone, and
//! the planner's whole cycle (association, search, maneuvers) on the same environment model.
//! Numbers go to docs/benchmarks.md: `cargo bench -p cimkit-core --bench opt_cycle`.

use std::hint::black_box;
use std::sync::Arc;
use std::time::{Duration, Instant};

use criterion::{criterion_group, criterion_main, Criterion};

use cimkit_core::driver::DriverModel;
use cimkit_core::edge::EmVehicle;
use cimkit_core::map::builtin::builtin_map;
use cimkit_core::map::MapTables;
use cimkit_core::opt::search::{candidates, conflicting_cav_pairs, judge_all, MAX_CANDIDATES};
use cimkit_core::opt::{OptConfig, OptPlanner};
use cimkit_core::predict::Predictor;
use cimkit_core::scene::{normalised, Scene, SceneIndex, SceneVehicle};

/// Eight CAVs on all six routes, 50 to 100 m before the junction.
fn scene(map: &MapTables) -> Scene {
    let at = [
        ("N_to_E", -60.0),
        ("N_to_W", -85.0),
        ("E_to_W", -55.0),
        ("E_to_N", -80.0),
        ("W_to_E", -50.0),
        ("W_to_N", -72.0),
        ("N_to_E", -100.0),
        ("E_to_N", -100.0),
    ];
    let vehicles = at
        .iter()
        .enumerate()
        .map(|(k, (route, s))| {
            let r = map.map.routes.iter().position(|x| x.id == *route).unwrap();
            SceneVehicle { id: k as u32, cav: true, route: r, routes: 1 << r, s: *s, v: 8.0, length: 4.6 }
        })
        .collect();
    Scene { t: 0.0, vehicles }
}

/// The cycle's candidates (single changes and their closures), topped up to 100 with two
/// changes at once.
fn hundred(map: &MapTables, scene: &Scene, pairs: &[(usize, usize)]) -> Vec<Vec<(usize, usize)>> {
    let (mut out, _) = candidates(Some((map, scene)), &[], pairs, &[], MAX_CANDIDATES);
    'fill: for (k, &p) in pairs.iter().enumerate() {
        for &q in &pairs[k + 1..] {
            for c in [vec![p, q], vec![(p.1, p.0), q], vec![p, (q.1, q.0)], vec![(p.1, p.0), (q.1, q.0)]] {
                if out.len() == MAX_CANDIDATES {
                    break 'fill;
                }
                out.push(c);
            }
        }
    }
    out
}

fn percentiles(c: &mut Criterion, name: &str, mut f: impl FnMut()) {
    // criterion reports means; the issue asks for p50 and p99, so time 400 runs directly too.
    let mut t: Vec<Duration> = (0..400)
        .map(|_| {
            let s = Instant::now();
            f();
            s.elapsed()
        })
        .collect();
    t.sort();
    println!("{name}: p50 {:.3} ms, p99 {:.3} ms", t[200].as_secs_f64() * 1e3, t[396].as_secs_f64() * 1e3);
    c.bench_function(name, |b| b.iter(&mut f));
}

fn bench(c: &mut Criterion) {
    let map = Arc::new(MapTables::new(builtin_map("ulm-lehr").unwrap()));
    let model = DriverModel::builtin();
    let scene = scene(&map);
    let predictor = Predictor::new(&map, &model);
    let pairs = conflicting_cav_pairs(&predictor, &scene);
    let cands = hundred(&map, &scene, &pairs);
    assert_eq!(cands.len(), MAX_CANDIDATES, "{} conflicting pairs", pairs.len());
    let steps = predictor.steps() * scene.vehicles.len();
    let index = SceneIndex::new(&map, &scene);
    let mut rollouts: Vec<Vec<(usize, usize)>> =
        cands.iter().map(|p| normalised(predictor.acting(&scene, &index, p))).collect();
    rollouts.sort();
    rollouts.dedup();
    println!(
        "{} vehicles, {} conflicting pairs, {} candidates ({} rollouts: the rest only confirm the static order), \
         {steps} vehicle-steps each",
        scene.vehicles.len(),
        pairs.len(),
        cands.len(),
        rollouts.len()
    );
    percentiles(c, "predict one candidate (8 vehicles, 15 s)", || {
        black_box(predictor.predict(&scene, &cands[1], false));
    });
    percentiles(c, "judge 100 candidates (8 vehicles, 15 s)", || {
        black_box(judge_all(&predictor, &scene, cands.clone()));
    });
    let em: Vec<EmVehicle> = scene
        .vehicles
        .iter()
        .map(|v| {
            let (x, y, heading) = map.tables[v.route].pose(v.s);
            EmVehicle { id: v.id, x, y, heading, speed: v.v, length: v.length, cav: true, route: Some(v.route) }
        })
        .collect();
    let mut planner = OptPlanner::new(map.clone(), model.clone(), OptConfig::default()).unwrap();
    percentiles(c, "planner cycle (8 CAVs, from the environment model)", || {
        black_box(planner.plan(&em, 0.0).unwrap());
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20).measurement_time(Duration::from_secs(3));
    targets = bench
}
criterion_main!(benches);
