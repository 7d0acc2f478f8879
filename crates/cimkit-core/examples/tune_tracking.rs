//! Maintainer tool: worst lateral error of a lone CAV on every Ulm-Lehr route, over a grid of
//! path-tracking gains. cargo run --release -p cimkit-core --example tune_tracking
use cimkit_core::map::MapTables;
use cimkit_core::sim::*;

fn main() {
    let map = cimkit_core::map::builtin::ulm_lehr();
    for kh in [0.5, 1.0, 1.5] {
        for ke in [1.2, 4.0, 8.0, 14.0] {
            let mut worst: f64 = 0.0;
            for r in 0..map.routes.len() {
                let cav = CavParams { steer_heading_gain: kh, steer_offset_gain: ke, ..CavParams::default() };
                let cfg = SimConfig { cav, ..SimConfig::default() };
                let spawn =
                    VehicleSpawn { id: 0, route: r, s: -65.0, speed: 8.0, kind: VehicleKind::Cav, t_spawn: 0.0 };
                let mut w = World::new(MapTables::new(map.clone()), cfg, vec![spawn]).unwrap();
                w.run();
                for k in 0..w.record.t.len() {
                    worst = worst.max(map.project_on_route(r, w.record.x[k], w.record.y[k], None).unwrap().distance);
                }
            }
            println!("heading gain {kh}, offset gain {ke}: worst lateral error {worst:.3} m");
        }
    }
}
