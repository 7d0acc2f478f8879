//! Map queries that run every simulation step: route lookups by arc length and pose projection.
//!
//! cargo bench -p cimkit-core --bench map_queries

use criterion::{black_box, criterion_group, criterion_main, Criterion, Throughput};

use cimkit_core::map::builtin::ulm_lehr;

fn bench(c: &mut Criterion) {
    let map = ulm_lehr();
    let r = map.route_index("W_to_N").unwrap();
    let route = map.route(r).clone();
    // 1000 arc lengths spread over the whole route, and poses 0.4 m beside them.
    let s: Vec<f64> = (0..1000).map(|k| route.s_min + (route.length() * k as f64) / 1000.0).collect();
    let poses: Vec<(f64, f64, f64)> = s
        .iter()
        .map(|&si| {
            let p = map.route_point(r, si);
            (p.x - p.heading.sin() * 0.4, p.y + p.heading.cos() * 0.4, p.heading)
        })
        .collect();

    let mut g = c.benchmark_group("map");
    g.throughput(Throughput::Elements(s.len() as u64));
    g.bench_function("route_point (pose, heading, curvature, limit at s)", |b| {
        b.iter(|| s.iter().map(|&si| map.route_point(r, black_box(si)).curvature).sum::<f64>())
    });
    g.bench_function("project (nearest lane of a pose)", |b| {
        b.iter(|| poses.iter().map(|&(x, y, h)| map.project(black_box(x), y, Some(h)).unwrap().s).sum::<f64>())
    });
    g.bench_function("project_on_route", |b| {
        b.iter(|| poses.iter().map(|&(x, y, _)| map.project_on_route(r, black_box(x), y, None).unwrap().s).sum::<f64>())
    });
    g.finish();

    let mut g = c.benchmark_group("map build");
    let text = map.to_json();
    g.sample_size(10);
    g.bench_function("Ulm-Lehr from JSON (splines, conflict zones, index)", |b| {
        b.iter(|| cimkit_core::Map::from_json(black_box(&text)).unwrap())
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
