//! Debug aid: prints what one vehicle perceives over a run.
use cimkit_core::sim::interaction::{perceive, GapJudgement, Placement, YieldMemory};
use cimkit_core::sim::*;
fn main() {
    let map = cimkit_core::builtin::ulm_lehr();
    let r = |id: &str| map.route_index(id).unwrap();
    let spawns = vec![
        VehicleSpawn { id: 0, route: r("N_to_E"), s: -65.0, speed: 8.0, kind: VehicleKind::Cav, t_spawn: 0.0 },
        VehicleSpawn { id: 1, route: r("E_to_W"), s: -65.0, speed: 8.0, kind: VehicleKind::Cav, t_spawn: 0.0 },
    ];
    let mut w = World::new(SimMap::new(map), SimConfig::default(), spawns).unwrap();
    for _ in 0..300 {
        w.step();
        if w.steps % 10 == 0 && w.vehicles.len() == 2 {
            let place = Placement::of(&w.map, &w.vehicles);
            let judge = GapJudgement {
                accel: 1.5,
                safety_time: 1.0,
                critical_gap: 0.0,
                must_follow: [None; 2],
                goes_before: [None; 2],
            };
            let mut out = Vec::new();
            perceive(&w.map, &w.vehicles, &place, 1, &judge, &mut YieldMemory::default(), &mut out);
            println!(
                "t={:.1} s0={:.1} v0={:.1} s1={:.1} v1={:.1} {:?}",
                w.t,
                w.vehicles.s[0],
                w.vehicles.v[0],
                w.vehicles.s[1],
                w.vehicles.v[1],
                out.iter().map(|o| (o.gap as f32, o.release as f32)).collect::<Vec<_>>()
            );
        }
    }
}
