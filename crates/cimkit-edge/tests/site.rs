//! A site's service with the simulator's vehicles as its clients, every word between them
//! encoded: CAVs send their status (with their desired route), the perception reports the
//! HDVs, the service's maneuvers come back as bytes and are executed. On the pilot site the
//! planners let nu_1 and nu_2 cross before nu_3, as in process; garbage and strangers are
//! counted and dropped.

use std::sync::Arc;

use cimkit_core::edge::Maneuver;
use cimkit_core::map::builtin::builtin_map;
use cimkit_core::map::MapTables;
use cimkit_core::sim::rng::Rng;
use cimkit_core::sim::{SimConfig, VehicleKind, VehicleSpawn, World};
use cimkit_edge::codec::{decode, encode};
use cimkit_edge::convert::{self, Clock};
use cimkit_edge::messages::*;
use cimkit_edge::site::{Site, SitePlanner};

const SITE: u16 = 3;
const CLOCK: Clock = Clock { epoch_ms: 1_700_000_000_000 };

fn map() -> Arc<MapTables> {
    Arc::new(MapTables::new(builtin_map("ulm-lehr").unwrap()))
}

fn pilot_site(map: &MapTables, hdv_on_north: bool) -> World {
    let route = |id: &str| map.map.route_index(id).unwrap();
    let mut spawns: Vec<VehicleSpawn> = [("E_to_W", 0), ("W_to_E", 1), ("N_to_E", 2)]
        .iter()
        .map(|&(r, id)| VehicleSpawn {
            id,
            route: route(r),
            s: -65.0,
            speed: 8.0,
            kind: VehicleKind::Cav,
            t_spawn: 0.0,
        })
        .collect();
    if hdv_on_north {
        spawns.push(VehicleSpawn {
            id: 9,
            route: route("N_to_W"),
            s: -95.0,
            speed: 8.0,
            kind: VehicleKind::Hdv,
            t_spawn: 0.0,
        });
    }
    World::new(Arc::new(map.clone()), SimConfig::default(), spawns).unwrap()
}

fn message(now: TimestampMs, body: Body) -> Vec<u8> {
    encode(&EdgeMessage { version: ProtocolVersion(PROTOCOL_VERSION), site: SiteId(SITE), timestamp: now, body })
        .unwrap()
}

/// What the site hears from the world now: each CAV's status (its route ahead, every 10 m, as
/// its desired waypoints), and the perception's report of the HDVs.
fn tell(site: &mut Site, w: &World, map: &MapTables, now: TimestampMs) {
    let v = &w.vehicles;
    let mut objects = Vec::new();
    for i in 0..v.len() {
        let table = &map.tables[v.route[i]];
        if v.kind[i] == VehicleKind::Cav {
            let ahead = (1..=12)
                .map(|k| table.pose(v.s[i] + 10.0 * f64::from(k)))
                .map(|(x, y, _)| convert::position(x, y).unwrap());
            let status = VehicleStatus {
                station_id: StationId(v.id[i]),
                station_type: StationType::ConnectedAutomatedVehicle,
                position: convert::position(v.x[i], v.y[i]).unwrap(),
                heading: convert::heading(v.heading[i]).unwrap(),
                speed: convert::speed(v.v[i]).unwrap(),
                length: convert::dimension("length", v.length[i]).unwrap(),
                width: convert::dimension("width", v.width[i]).unwrap(),
                desired_route: ahead.collect(),
                response: None,
            };
            site.receive(&message(now, Body::VehicleStatus(status)), now);
        } else {
            let (vx, vy) = (v.v[i] * v.heading[i].cos(), v.v[i] * v.heading[i].sin());
            objects.push(PerceivedObject {
                object_id: StationId(v.id[i]),
                class: ObjectClass::Car,
                position: convert::position(v.x[i], v.y[i]).unwrap(),
                velocity_x: VelocityComponent((vx * 100.0).round() as i16),
                velocity_y: VelocityComponent((vy * 100.0).round() as i16),
                heading: convert::heading(v.heading[i]).unwrap(),
                length: convert::dimension("length", v.length[i]).unwrap(),
                width: convert::dimension("width", v.width[i]).unwrap(),
                covariance: None,
                measured: now,
            });
        }
    }
    site.receive(&message(now, Body::EnvironmentModel(EnvironmentModelInput { sender: StationId(900), objects })), now);
}

/// Two roadside sensors that see every vehicle, CAVs too, each numbering them its own way,
/// with noise (0.3 m, 0.2 m/s) and a latency of its own (the sighting is that old).
fn tell_two_sensors(site: &mut Site, w: &World, now: TimestampMs, rng: &mut Rng) {
    let v = &w.vehicles;
    for (sender, numbering, latency) in [(901u32, 100u32, 0.04), (902, 500, 0.09)] {
        let objects = (0..v.len())
            .map(|i| {
                let (vx, vy) = (v.v[i] * v.heading[i].cos(), v.v[i] * v.heading[i].sin());
                let (x, y) = (v.x[i] - vx * latency + 0.3 * rng.normal(), v.y[i] - vy * latency + 0.3 * rng.normal());
                let (vx, vy) = (vx + 0.2 * rng.normal(), vy + 0.2 * rng.normal());
                PerceivedObject {
                    object_id: StationId(numbering + 7 * v.id[i]),
                    class: ObjectClass::Car,
                    position: convert::position(x, y).unwrap(),
                    velocity_x: VelocityComponent((vx * 100.0).round() as i16),
                    velocity_y: VelocityComponent((vy * 100.0).round() as i16),
                    heading: convert::heading(vy.atan2(vx)).unwrap(),
                    length: convert::dimension("length", v.length[i]).unwrap(),
                    width: convert::dimension("width", v.width[i]).unwrap(),
                    covariance: None,
                    measured: TimestampMs(now.0 - (latency * 1e3) as u64),
                }
            })
            .collect();
        let body = Body::EnvironmentModel(EnvironmentModelInput { sender: StationId(sender), objects });
        site.receive(&message(now, body), now);
    }
}

/// Runs the world with the site planning every `period` seconds; returns when each vehicle
/// entered its first conflict zone, by id. With `sensors`, two roadside sensors report every
/// vehicle besides (`tell_two_sensors`), and each cycle's environment model must hold each
/// vehicle once.
fn run(
    map: &Arc<MapTables>,
    mut w: World,
    mut site: Site,
    period: f64,
    sensors: bool,
) -> (Vec<(u32, f64)>, Site, Vec<Maneuver>) {
    let mut entered: Vec<(u32, f64)> = Vec::new();
    let mut sent = Vec::new();
    let mut t_next = 0.0;
    let mut rng = Rng::new(7);
    while w.run_until(t_next) == cimkit_core::sim::Outcome::Running {
        let now = CLOCK.stamp("t", w.t).unwrap();
        tell(&mut site, &w, map, now);
        if sensors {
            tell_two_sensors(&mut site, &w, now, &mut rng);
            // Of this cycle's words (the sensors' are up to 90 ms old): each vehicle once, under
            // its own id (the HDV under the id its first reporter gave it), a CAV by its status
            // (no longer a CAV only past its route's end: its desired route then matches none).
            let em = site.environment_model_within(now, 0.1);
            let mut ids: Vec<u32> = em.iter().map(|v| v.id).collect();
            ids.sort_unstable();
            let mut world = w.vehicles.id.clone();
            world.sort_unstable();
            assert_eq!(ids, world, "t = {}", w.t);
            assert!(em.iter().all(|v| !v.cav || w.vehicles.kind[w.index_of(v.id).unwrap()] == VehicleKind::Cav));
        }
        let mut maneuvers = Vec::new();
        for (station, bytes) in site.plan(now) {
            let Body::Maneuver(m) = decode(&bytes).unwrap().body else { panic!("the site sends maneuvers") };
            assert_eq!(station, m.target_station.0);
            let k = w.index_of(m.target_station.0).expect("to a vehicle in the world");
            maneuvers.push(convert::maneuver_from_message(map, w.vehicles.route[k], &m, CLOCK).unwrap());
        }
        sent.extend(maneuvers.iter().cloned());
        w.submit_maneuvers(maneuvers, 0.05);
        for i in 0..w.vehicles.len() {
            let id = w.vehicles.id[i];
            if w.vehicles.s[i] >= map.first_zone[w.vehicles.route[i]] && !entered.iter().any(|e| e.0 == id) {
                entered.push((id, w.t));
            }
        }
        t_next += period;
    }
    assert!(w.events.iter().all(|e| !matches!(
        e.kind,
        cimkit_core::sim::EventKind::Collision { .. } | cimkit_core::sim::EventKind::ManeuverRejected { .. }
    )));
    (entered, site, sent)
}

fn entry(entered: &[(u32, f64)], id: u32) -> f64 {
    entered.iter().find(|e| e.0 == id).map_or(f64::INFINITY, |e| e.1)
}

#[test]
fn over_the_wire_the_planners_let_nu1_and_nu2_cross_before_nu3_and_nc_does_not() {
    let map = map();
    for (name, planner, period) in
        [("opt", SitePlanner::opt(map.clone()), 0.2), ("rl", SitePlanner::rl(map.clone()), 2.0)]
    {
        let site = Site::new(SITE, map.clone(), planner, CLOCK);
        let (entered, site, _) = run(&map, pilot_site(&map, false), site, period, false);
        assert!(
            entry(&entered, 0) < entry(&entered, 2) && entry(&entered, 1) < entry(&entered, 2),
            "{name}: {entered:?}"
        );
        assert!(site.stats.cycles > 0 && site.stats.messages_out > 0, "{name}: {:?}", site.stats);
        assert!(site.stats.dropped.is_empty(), "{name}: {:?}", site.stats.dropped);
        // Each plan must be out before the next cycle starts (a debug build is slow; the
        // benchmarks measure the release figures).
        let p99 = site.stats.planning_quantile(0.99).unwrap();
        assert!(p99 < period, "{name}: p99 {p99} s, cycle {period} s");
    }
    // Without a planner, nu_3 (the main road) goes first.
    let mut w = pilot_site(&map, false);
    w.run();
    let first_zone_t = |id: u32| {
        let r = &w.record;
        (0..r.t.len())
            .find(|&k| r.id[k] == id && r.s[k] >= map.first_zone[r.route[k] as usize])
            .map(|k| r.t[k])
            .unwrap()
    };
    assert!(first_zone_t(2) < first_zone_t(1), "NC: the main road first");
}

#[test]
fn a_perceived_hdv_takes_part_and_is_never_given_way_over() {
    let map = map();
    let site = Site::new(SITE, map.clone(), SitePlanner::opt(map.clone()), CLOCK);
    let (_, site, sent) = run(&map, pilot_site(&map, true), site, 0.2, false);
    assert!(site.stats.messages_out > 0 && !sent.is_empty());
    assert!(
        sent.iter().all(|m| m.vehicle != 9 && m.following().all(|f| f != 9)),
        "no CAV goes before the HDV by maneuver"
    );
}

#[test]
fn two_noisy_sensors_and_the_cavs_own_word_give_one_road_user_each() {
    // The pilot site with an HDV on the minor road; both sensors see all four vehicles.
    let map = map();
    let site = Site::new(SITE, map.clone(), SitePlanner::opt(map.clone()), CLOCK);
    let (entered, site, sent) = run(&map, pilot_site(&map, true), site, 0.2, true);
    assert!(entry(&entered, 0) < entry(&entered, 2) && entry(&entered, 1) < entry(&entered, 2), "{entered:?}");
    assert!(sent.iter().all(|m| m.vehicle != 9 && m.following().all(|f| f != 9)));
    assert!(site.stats.dropped.is_empty(), "{:?}", site.stats.dropped);
}

#[test]
fn garbage_strangers_and_stale_words_are_counted_and_dropped() {
    let map = map();
    let mut site = Site::new(SITE, map.clone(), SitePlanner::opt(map.clone()), CLOCK);
    let now = TimestampMs(CLOCK.epoch_ms + 10_000);
    for k in 0..10_000u32 {
        let junk: Vec<u8> = (0..(k % 97)).map(|b| (b * 31 + k) as u8).collect();
        site.receive(&junk, now);
    }
    let status = cav_status(5);
    site.receive(&message(now, Body::VehicleStatus(status.clone())), now);
    let older = TimestampMs(now.0 - 500);
    site.receive(&message(older, Body::VehicleStatus(status.clone())), now);
    let stranger = encode(&EdgeMessage {
        version: ProtocolVersion(PROTOCOL_VERSION),
        site: SiteId(SITE + 1),
        timestamp: now,
        body: Body::VehicleStatus(status),
    })
    .unwrap();
    site.receive(&stranger, now);
    let dropped: u64 = site.stats.dropped.values().sum();
    assert_eq!(site.stats.messages_in, 10_003);
    assert_eq!(dropped, 10_002, "{:?}", site.stats.dropped);
    assert_eq!((site.stats.dropped["stale"], site.stats.dropped["other_site"]), (1, 1));
    // The one good status is in the environment model; the site still plans.
    assert_eq!(site.environment_model(now).len(), 1);
    site.plan(now);
    assert_eq!(site.stats.cycles, 1);
    // Not heard of for longer than stale_after: left out.
    assert!(site.environment_model(TimestampMs(now.0 + 2_000)).is_empty());
}

fn cav_status(id: u32) -> VehicleStatus {
    VehicleStatus {
        station_id: StationId(id),
        station_type: StationType::ConnectedAutomatedVehicle,
        position: at(-6_500, 0),
        heading: Heading(0),
        speed: Speed(800),
        length: Dimension(480),
        width: Dimension(185),
        desired_route: vec![],
        response: None,
    }
}

#[test]
fn a_word_stamped_an_hour_ahead_is_refused_and_locks_no_one_out() {
    let map = map();
    let mut site = Site::new(SITE, map.clone(), SitePlanner::opt(map.clone()), CLOCK);
    let now = TimestampMs(CLOCK.epoch_ms + 10_000);
    site.receive(&message(now, Body::VehicleStatus(cav_status(5))), now);
    let hour_ahead = TimestampMs(now.0 + 3_600_000);
    site.receive(&message(hour_ahead, Body::VehicleStatus(cav_status(5))), now);
    assert_eq!(site.stats.dropped.get("future"), Some(&1), "{:?}", site.stats.dropped);
    assert_eq!(site.latest(), now, "a refused word does not move the site's clock");
    // The station's next correct statuses are used.
    for k in 1..=5 {
        let t = TimestampMs(now.0 + 100 * k);
        site.receive(&message(t, Body::VehicleStatus(cav_status(5))), t);
        assert_eq!(site.latest(), t);
    }
    assert_eq!(site.stats.dropped.get("stale"), None, "{:?}", site.stats.dropped);
    // Perceived objects from the future are refused alike; one within the tolerance is taken.
    let soon = TimestampMs(now.0 + 1_500);
    let object = |t: TimestampMs| PerceivedObject {
        object_id: StationId(77),
        class: ObjectClass::Car,
        position: at(-6_500, 350),
        velocity_x: VelocityComponent(0),
        velocity_y: VelocityComponent(0),
        heading: Heading(0),
        length: Dimension(480),
        width: Dimension(185),
        covariance: None,
        measured: t,
    };
    let objects =
        |t| Body::EnvironmentModel(EnvironmentModelInput { sender: StationId(900), objects: vec![object(t)] });
    site.receive(&message(soon, objects(hour_ahead)), soon);
    assert_eq!(site.stats.dropped.get("future"), Some(&2));
    site.receive(&message(soon, objects(TimestampMs(soon.0 + 500))), soon);
    assert_eq!(site.known(), 2);
}

#[test]
fn road_users_gone_longer_than_the_retention_are_forgotten() {
    let map = map();
    let mut site = Site::new(SITE, map.clone(), SitePlanner::opt(map.clone()), CLOCK);
    site.stale_after = 0.05; // one CAV in each environment model: the planning stays trivial
    let start = CLOCK.epoch_ms + 10_000;
    // One new CAV every 100 ms for 60 s: 600 road users passed, at most retention / 0.1 s held.
    for k in 0..600u32 {
        let t = TimestampMs(start + 100 * u64::from(k));
        site.receive(&message(t, Body::VehicleStatus(cav_status(k))), t);
        site.plan(t);
        assert!(site.known() <= 101, "held {} after {k}", site.known());
    }
    assert_eq!(site.stats.forgotten, 600 - 101);
    assert!(site.stats.planning_seconds.len() <= cimkit_edge::site::PLANNING_WINDOW);
}

fn at(x: i32, y: i32) -> Position {
    Position { x: Coordinate(x), y: Coordinate(y) }
}

#[test]
fn on_its_own_key_a_station_speaks_only_for_itself() {
    let map = map();
    let mut site = Site::new(SITE, map.clone(), SitePlanner::opt(map.clone()), CLOCK);
    let now = TimestampMs(CLOCK.epoch_ms + 10_000);
    let status = message(now, Body::VehicleStatus(cav_status(5)));
    site.receive_from(&status, now, 6); // station 6 claiming to be 5
    assert_eq!(site.stats.dropped.get("wrong_station"), Some(&1), "{:?}", site.stats.dropped);
    assert_eq!(site.known(), 0);
    site.receive_from(&status, now, 5);
    assert_eq!(site.known(), 1, "{:?}", site.stats.dropped);
}
