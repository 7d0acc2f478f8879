//! The vehicle client against a real service over zenoh on loopback: a site (the optimization
//! planner, every 200 ms on the wall clock) behind a zenoh session, the pilot site's three CAVs
//! as three clients. nu_3 gets the maneuver that lets nu_1 and nu_2 go first; garbage on its key
//! is counted; when the service goes silent, it falls back to the priority rules.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use cimkit_core::map::builtin::builtin_map;
use cimkit_core::map::MapTables;
use cimkit_edge::client::RoadUser;
use cimkit_edge::convert::Clock;
use cimkit_edge::messages::{Answer, TimestampMs};
use cimkit_edge::site::{Site, SitePlanner};
use cimkit_vehicle::{key, ClientConfig, VehicleClient, VehicleError};
use zenoh::Wait;

const SITE: u16 = 1;

fn wall_ms() -> u64 {
    SystemTime::now().duration_since(UNIX_EPOCH).unwrap().as_millis() as u64
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

/// A site's service on `endpoint`: statuses in, maneuvers out every 200 ms, until `stop`.
fn serve(endpoint: &str, map: Arc<MapTables>, stop: Arc<AtomicBool>) -> (zenoh::Session, thread::JoinHandle<()>) {
    let mut c = zenoh::Config::default();
    c.insert_json5("mode", "\"peer\"").unwrap();
    c.insert_json5("scouting/multicast/enabled", "false").unwrap();
    c.insert_json5("listen/endpoints", &format!("[\"{endpoint}\"]")).unwrap();
    let session = zenoh::open(c).wait().unwrap();
    let site = Arc::new(Mutex::new(Site::new(SITE, map.clone(), SitePlanner::opt(map), Clock { epoch_ms: wall_ms() })));
    let inbox = site.clone();
    session
        .declare_subscriber(format!("cimkit/site/{SITE}/status/*"))
        .callback(move |s| inbox.lock().unwrap().receive(&s.payload().to_bytes(), TimestampMs(wall_ms())))
        .background()
        .wait()
        .unwrap();
    let out = session.clone();
    let planning = thread::spawn(move || {
        while !stop.load(Ordering::Relaxed) {
            let maneuvers = site.lock().unwrap().plan(TimestampMs(wall_ms()));
            for (station, m) in maneuvers {
                out.put(key(SITE, "maneuver", station), m).wait().unwrap();
            }
            thread::sleep(Duration::from_millis(200));
        }
    });
    (session, planning)
}

#[test]
fn the_pilot_sites_cavs_as_clients_get_their_maneuvers_and_fall_back_when_the_service_is_silent() {
    let map = Arc::new(MapTables::new(builtin_map("ulm-lehr").unwrap()));
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let stop = Arc::new(AtomicBool::new(false));
    let (service, planning) = serve(&endpoint, map.clone(), stop.clone());
    // nu_1 E->W, nu_2 W->E, nu_3 N->E, 65 m before the junction at 8 m/s.
    let cavs = [(0u32, "E_to_W"), (1, "W_to_E"), (2, "N_to_E")];
    let config = ClientConfig { silence_timeout_ms: 500, tls: None };
    let clients: Vec<VehicleClient> =
        cavs.iter().map(|&(id, _)| VehicleClient::connect(&endpoint, SITE, id, config.clone()).unwrap()).collect();
    let publish_all = || {
        let now = wall_ms();
        for (client, &(id, route)) in clients.iter().zip(&cavs) {
            let table = &map.tables[map.map.route_index(route).unwrap()];
            let (x, y, heading) = table.pose(-65.0);
            let ahead: Vec<(f64, f64)> =
                (1..13).map(|k| table.pose(-65.0 + 10.0 * f64::from(k))).map(|p| (p.0, p.1)).collect();
            let me = RoadUser { id, x, y, heading, speed: 8.0, length: 5.1, width: 1.89 };
            client.publish(now, &me, &ahead).unwrap();
        }
    };
    // The search adds one assignment a cycle: wait until nu_3's maneuver names both.
    let deadline = Instant::now() + Duration::from_secs(20);
    let mut got = None;
    while Instant::now() < deadline {
        publish_all();
        thread::sleep(Duration::from_millis(100));
        got = clients[2].maneuver(wall_ms());
        let preceding: Vec<u32> = got.iter().flat_map(|m| m.waypoints.iter().filter_map(|w| w.4)).collect::<Vec<_>>();
        if preceding.contains(&0) && preceding.contains(&1) {
            break;
        }
    }
    let m = got.expect("nu_3 got a maneuver");
    let preceding: Vec<u32> = m.waypoints.iter().filter_map(|w| w.4).collect();
    assert!(preceding.contains(&0) && preceding.contains(&1), "nu_3 lets nu_1 and nu_2 go first: {m:?}");
    assert!(m.participants.contains(&2) && m.waypoints.iter().all(|w| w.2 <= w.3));
    clients[2].answer(&m, Answer::Accept);
    publish_all();

    // Garbage on nu_3's key is counted and changes nothing.
    for k in 0..50u8 {
        service.put(key(SITE, "maneuver", 2), vec![k; usize::from(k % 7) + 1]).wait().unwrap();
    }
    thread::sleep(Duration::from_millis(300));
    assert!(clients[2].dropped() >= 40, "dropped {}", clients[2].dropped());
    assert!(clients[2].maneuver(wall_ms()).is_some());

    // The service goes silent: after the timeout, back to the priority rules.
    stop.store(true, Ordering::Relaxed);
    planning.join().unwrap();
    thread::sleep(Duration::from_millis(800));
    assert!(clients[2].maneuver(wall_ms()).is_none(), "silent service: priority rules");
    service.close().wait().unwrap();
}

#[test]
fn a_client_refuses_to_speak_for_another_station_and_tls_without_files() {
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let c = VehicleClient::connect(&endpoint, SITE, 4, ClientConfig::default()).unwrap();
    let other = RoadUser { id: 5, x: 0.0, y: 0.0, heading: 0.0, speed: 1.0, length: 5.1, width: 1.89 };
    let e = c.publish(1, &other, &[]).unwrap_err();
    assert_eq!(e.to_string(), "station 4 cannot speak for station 5");
    let nan = RoadUser { id: 4, speed: f64::NAN, ..other };
    assert!(matches!(c.publish(1, &nan, &[]), Err(VehicleError::Message(_))));
    let tls = VehicleClient::connect("tls/127.0.0.1:7448", SITE, 4, ClientConfig::default());
    assert!(matches!(tls, Err(VehicleError::Config(m)) if m.contains("a tls/ endpoint needs them")));
}
