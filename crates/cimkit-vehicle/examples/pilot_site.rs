//! The pilot site's three CAVs as Rust vehicle clients of a running service (e.g. `cimkit serve`
//! with a real-time site): each publishes its status 65 m before the junction at 10 Hz and prints
//! every new maneuver it holds as one JSON line, for `--seconds` seconds.
//!
//!     cargo run -p cimkit-vehicle --example pilot_site -- tcp/127.0.0.1:7447 [site] [seconds]
//!     cargo run -p cimkit-vehicle --example pilot_site -- tls/127.0.0.1:7447 1 10 ca.pem cav.pem cav.key

use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use cimkit_core::map::builtin::builtin_map;
use cimkit_core::map::MapTables;
use cimkit_edge::client::RoadUser;
use cimkit_edge::messages::Answer;
use cimkit_vehicle::{ClientConfig, TlsFiles, VehicleClient};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let endpoint = args.get(1).ok_or("usage: pilot_site ENDPOINT [SITE] [SECONDS]")?;
    let site: u16 = args.get(2).map_or(Ok(1), |s| s.parse())?;
    let seconds: f64 = args.get(3).map_or(Ok(10.0), |s| s.parse())?;
    let tls = match &args[4.min(args.len())..] {
        [ca, cert, key, ..] => Some(TlsFiles { ca: ca.clone(), cert: cert.clone(), key: key.clone() }),
        _ => None,
    };
    let config = ClientConfig { tls, ..ClientConfig::default() };
    let map = MapTables::new(builtin_map("ulm-lehr")?);
    let cavs = [(0u32, "E_to_W"), (1, "W_to_E"), (2, "N_to_E")];
    let clients = cavs
        .iter()
        .map(|&(id, _)| VehicleClient::connect(endpoint, site, id, config.clone()))
        .collect::<Result<Vec<_>, _>>()?;
    let mut held = vec![None; cavs.len()];
    let until = Instant::now() + Duration::from_secs_f64(seconds);
    while Instant::now() < until {
        let now = SystemTime::now().duration_since(UNIX_EPOCH)?.as_millis() as u64;
        for (k, (client, &(id, route))) in clients.iter().zip(&cavs).enumerate() {
            let table = &map.tables[map.map.route_index(route)?];
            let (x, y, heading) = table.pose(-65.0);
            let ahead: Vec<(f64, f64)> =
                (1..13).map(|i| table.pose(-65.0 + 10.0 * f64::from(i))).map(|p| (p.0, p.1)).collect();
            client.publish(now, &RoadUser { id, x, y, heading, speed: 8.0, length: 5.1, width: 1.89 }, &ahead)?;
            if let Some(m) = client.maneuver(now) {
                if held[k] != Some((m.maneuver_id, m.update_id)) {
                    held[k] = Some((m.maneuver_id, m.update_id));
                    client.answer(&m, Answer::Accept);
                    let preceding: Vec<String> =
                        m.waypoints.iter().filter_map(|w| w.4).map(|p| p.to_string()).collect();
                    println!(
                        "{{\"station\": {id}, \"maneuver\": {}, \"update\": {}, \"preceding\": [{}]}}",
                        m.maneuver_id,
                        m.update_id,
                        preceding.join(", ")
                    );
                }
            }
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    Ok(())
}
