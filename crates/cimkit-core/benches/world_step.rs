//! The bare world step: 8 vehicles on Ulm-Lehr (the paper's largest scenarios) and 100 on a
//! four-way junction with long arms, to show how the step scales; the HDVs are the default
//! (predictive) human drivers, and the 8 on Ulm-Lehr also the gap-accepting ones. Reports
//! vehicle-steps/s.
//!
//! cargo bench -p cimkit-core --bench world_step

use criterion::{criterion_group, criterion_main, BatchSize, Criterion, Throughput};

use cimkit_core::map::builder::JunctionParams;
use cimkit_core::map::builtin::ulm_lehr;
use cimkit_core::map::MapTables;
use cimkit_core::sim::{HumanDriver, SimConfig, VehicleKind, VehicleSpawn, World};
use cimkit_core::Map;

const STEPS: usize = 200; // 10 s: every vehicle is still on the map

/// `per_arm` vehicles on each approach, 65 m before the entry and then every `spacing` metres,
/// routes taken in turn.
fn spawns(map: &Map, per_arm: usize, spacing: f64, kind: VehicleKind) -> Vec<VehicleSpawn> {
    let mut out = Vec::new();
    let arms: Vec<usize> = (0..map.arms.len()).collect();
    for &arm in &arms {
        let routes: Vec<usize> = (0..map.routes.len()).filter(|&r| map.routes[r].from_arm == arm).collect();
        for k in 0..per_arm {
            out.push(VehicleSpawn {
                id: out.len() as u32,
                route: routes[k % routes.len()],
                s: -65.0 - spacing * k as f64,
                speed: 8.0,
                kind,
                t_spawn: 0.0,
            });
        }
    }
    out
}

fn bench_world(c: &mut Criterion, name: &str, map: Map, spawns: Vec<VehicleSpawn>) {
    bench_world_with(c, name, map, spawns, HumanDriver::default());
}

fn bench_world_with(c: &mut Criterion, name: &str, map: Map, spawns: Vec<VehicleSpawn>, human: HumanDriver) {
    let sim_map = MapTables::new(map);
    let config = SimConfig { record: false, human_driver: human, ..SimConfig::default() };
    let n = spawns.len();
    let mut g = c.benchmark_group("world step");
    g.throughput(Throughput::Elements((n * STEPS) as u64));
    g.sample_size(20);
    g.bench_function(format!("{name}: {n} vehicles x {STEPS} steps"), |b| {
        b.iter_batched(
            || World::new(sim_map.clone(), config.clone(), spawns.clone()).unwrap(),
            |mut w| {
                for _ in 0..STEPS {
                    w.step();
                }
                assert_eq!(w.vehicles.len(), n);
                w
            },
            BatchSize::LargeInput,
        )
    });
    g.finish();
}

fn bench(c: &mut Criterion) {
    let ulm = ulm_lehr();
    // 3 arms: 3 + 3 + 2 = 8 vehicles, like the paper's largest scenarios.
    let mut eight = spawns(&ulm, 3, 15.0, VehicleKind::Hdv);
    eight.truncate(8);
    bench_world(c, "Ulm-Lehr HDV", ulm.clone(), eight.clone());
    bench_world_with(c, "Ulm-Lehr HDV (gap-acceptance)", ulm.clone(), eight.clone(), HumanDriver::GapAcceptance);
    let cavs = eight.iter().map(|s| VehicleSpawn { kind: VehicleKind::Cav, ..s.clone() }).collect();
    bench_world(c, "Ulm-Lehr CAV", ulm.clone(), cavs);
    // 28 vehicles: the load of benchmarks/sumo_compare.py's SUMO figure.
    let mut many = spawns(&ulm, 10, 13.0, VehicleKind::Hdv);
    many.truncate(28);
    bench_world(c, "Ulm-Lehr HDV", ulm, many);
    let mut p = JunctionParams::four_way([0.0, 90.0, 180.0, 270.0], 13.9);
    p.arm_length = 800.0;
    let big = Map::build(p.build_spec().unwrap()).unwrap();
    bench_world(c, "four-way HDV", big.clone(), spawns(&big, 25, 25.0, VehicleKind::Hdv));
}

criterion_group!(benches, bench);
criterion_main!(benches);
