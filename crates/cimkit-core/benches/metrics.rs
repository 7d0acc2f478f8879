//! Criticality metrics: two-dimensional TTC over a million box pairs, and TTC, DRAC and PET of
//! a whole 8-vehicle run. cargo bench -p cimkit-core --bench metrics

use criterion::{black_box, criterion_group, criterion_main, Criterion, Throughput};

use cimkit_core::map::builtin::ulm_lehr;
use cimkit_core::map::geometry::Vec2;
use cimkit_core::map::MapTables;
use cimkit_core::metrics::ttc::{ttc_2d, MovingBox};
use cimkit_core::metrics::{criticality, Trajectories, Window};
use cimkit_core::sim::rng::Rng;
use cimkit_core::sim::{SimConfig, VehicleKind, VehicleSpawn, World};

fn random_box(r: &mut Rng) -> MovingBox {
    let h = r.range(-std::f64::consts::PI, std::f64::consts::PI);
    let heading = Vec2::from_angle(h);
    MovingBox {
        center: Vec2::new(r.range(-30.0, 30.0), r.range(-30.0, 30.0)),
        velocity: heading * r.range(0.0, 14.0),
        heading,
        length: 4.8,
        width: 1.85,
    }
}

fn bench(c: &mut Criterion) {
    let mut r = Rng::new(7);
    let pairs: Vec<(MovingBox, MovingBox)> = (0..1_000_000).map(|_| (random_box(&mut r), random_box(&mut r))).collect();
    let mut g = c.benchmark_group("metrics");
    g.throughput(Throughput::Elements(pairs.len() as u64));
    g.sample_size(10);
    g.bench_function("ttc_2d, 1M random box pairs", |b| {
        b.iter(|| pairs.iter().map(|(a, b)| black_box(ttc_2d(a, b))).filter(|t| t.is_finite()).count())
    });
    g.finish();

    let map = ulm_lehr();
    let routes = ["N_to_E", "N_to_W", "N_to_E", "E_to_W", "E_to_N", "E_to_W", "W_to_N", "W_to_E"];
    let spawns = routes
        .iter()
        .enumerate()
        .map(|(k, id)| VehicleSpawn {
            id: k as u32,
            route: map.route_index(id).unwrap(),
            s: -65.0 - 15.0 * (k % 3) as f64,
            speed: 8.0,
            kind: VehicleKind::Hdv,
            t_spawn: 0.0,
        })
        .collect();
    let mut w = World::new(MapTables::new(map.clone()), SimConfig::default(), spawns).unwrap();
    w.run();
    let rec = &w.record;
    let route: Vec<u32> = rec.route.clone();
    let tr = Trajectories {
        t: &rec.t,
        id: &rec.id,
        route: &route,
        s: &rec.s,
        speed: &rec.speed,
        x: &rec.x,
        y: &rec.y,
        heading: &rec.heading,
        length: &rec.length,
        width: &rec.width,
    };
    let mut g = c.benchmark_group("metrics");
    g.throughput(Throughput::Elements(rec.t.len() as u64));
    g.bench_function(format!("criticality of an 8-vehicle run ({} vehicle-steps)", rec.t.len()), |b| {
        b.iter(|| criticality(&map, black_box(&tr), Window::Segments))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
