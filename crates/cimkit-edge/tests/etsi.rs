//! The standard's messages at a site: CAMs and CPMs made by the crate's encoder read back to the
//! centimetre in the site's frame, checked-in test vectors, a CPM of two sensors' objects, a
//! vehicle that sends only CAMs, a CAM joined with its vehicle's own status, and garbage (every
//! truncation, random bytes) refused and counted without a panic; MAPEM out and back in.

mod common;
use common::{hex, vectors};

use std::cell::RefCell;
use std::sync::{Arc, OnceLock};

use c_its_parser::standards::cdd_2_2_1::etsi_its_cdd as cdd;
use c_its_parser::standards::cpm_2_1_1::cpm_pdu_descriptions as pdu;
use c_its_parser::standards::cpm_2_1_1::cpm_perceived_object_container::PerceivedObjectContainer;
use c_its_parser::standards::cpm_2_1_1::cpm_sensor_information_container::{
    SensorInformation, SensorInformationContainer,
};
use cimkit_core::map::builtin::builtin_map;
use cimkit_core::map::{Map, MapTables};
use cimkit_edge::client::{status_message, RoadUser};
use cimkit_edge::convert::Clock;
use cimkit_edge::etsi::cam::{cam_message, read_cam, PASSENGER_CAR};
use cimkit_edge::etsi::cpm::{cpm_message, read_cpm};
use cimkit_edge::etsi::geo::SiteFrame;
use cimkit_edge::etsi::mapem::{default_frame, map_from_mapem, map_to_mapem};
use cimkit_edge::messages::TimestampMs;
use cimkit_edge::site::{Site, SitePlanner};
use proptest::prelude::*;

const SITE: u16 = 3;
const NOW: u64 = 1_798_000_000_000; // 2026-12-23, Unix ms
const CLOCK: Clock = Clock { epoch_ms: NOW };

fn ulm_lehr() -> Map {
    builtin_map("ulm-lehr").unwrap()
}

/// Ulm-Lehr's frame: its map's georeference (UTM zone 32, ETRS89).
fn frame() -> SiteFrame {
    let g = tables().map.spec.georeference.clone().unwrap();
    SiteFrame::from_epsg(g.epsg, g.origin_east, g.origin_north).unwrap()
}

fn tables() -> Arc<MapTables> {
    static TABLES: OnceLock<Arc<MapTables>> = OnceLock::new();
    TABLES.get_or_init(|| Arc::new(MapTables::new(ulm_lehr()))).clone()
}

fn site() -> Site {
    let map = tables();
    let mut site = Site::new(SITE, map.clone(), SitePlanner::opt(map), CLOCK);
    site.frame = Some(frame());
    site
}

fn car(id: u32, x: f64, y: f64, heading: f64, speed: f64) -> RoadUser {
    RoadUser { id, x, y, heading, speed, length: 4.6, width: 1.8 }
}

fn examples() -> Vec<(&'static str, Vec<u8>)> {
    let f = frame();
    let users = [car(7, -40.0, -12.5, 0.3, 7.9), car(8, 3.0, 60.0, -1.6, 5.0)];
    vec![
        ("cam", cam_message(&f, &car(21, 25.0, -15.0, 2.6, 6.25), PASSENGER_CAR, NOW).unwrap()),
        ("cpm", cpm_message(&f, 900, (0.0, 0.0), &users, Some(0.2), NOW).unwrap()),
        ("mapem_ulm_lehr", map_to_mapem(&ulm_lehr().spec, &f, 1).unwrap()),
    ]
}

/// Prints the test vectors (after a deliberate change of what cimkit writes):
/// `cargo test -p cimkit-edge --test etsi -- --ignored --nocapture print_vectors`.
#[test]
#[ignore]
fn print_vectors() {
    for (name, bytes) in examples() {
        println!("{name} {}", hex(&bytes));
    }
}

#[test]
fn cimkits_cam_cpm_and_mapem_match_the_checked_in_test_vectors() {
    let expected = vectors(include_str!("../asn1/etsi-test-vectors.txt"));
    assert_eq!(expected.len(), examples().len());
    for ((name, bytes), (vname, vhex)) in examples().into_iter().zip(expected) {
        assert_eq!(name, vname);
        assert_eq!(hex(&bytes), vhex, "{name}: what cimkit writes changed");
    }
}

#[test]
fn a_cam_reads_back_to_the_centimetre_in_the_sites_utm_frame() {
    let f = frame();
    let sent = car(21, 25.0, -15.0, 2.6, 6.25);
    let got = read_cam(&cam_message(&f, &sent, PASSENGER_CAR, NOW).unwrap(), &f, NOW + 40).unwrap();
    assert_eq!((got.state.id, got.station_type, got.generated_ms), (21, PASSENGER_CAR, NOW));
    let got = got.state;
    // 1e-7 deg is 1.1 cm of latitude, 0.7 cm of longitude; a heading step is 0.1 deg.
    assert!((got.x - 25.0).abs() < 0.015 && (got.y + 15.0).abs() < 0.015, "{got:?}");
    assert!((got.heading - 2.6).abs() < 0.001 && (got.speed - 6.25).abs() < 0.006, "{got:?}");
    assert!((got.length - 4.6).abs() < 0.051 && (got.width - 1.8).abs() < 0.051, "{got:?}");
}

#[test]
fn a_cpm_reads_back_to_the_centimetre_with_its_confidence() {
    let f = frame();
    let users = [car(7, -40.0, -12.5, 0.3, 7.9), car(8, 3.0, 60.0, -1.6, 5.0)];
    let report = read_cpm(&cpm_message(&f, 900, (10.0, -5.0), &users, Some(0.2), NOW).unwrap(), &f).unwrap();
    assert_eq!(report.sender, 900);
    assert!(report.refused.is_empty());
    for (u, o) in users.iter().zip(&report.objects) {
        assert_eq!(o.object_id.0, u.id);
        assert_eq!(o.measured.0, NOW);
        let (x, y) = (f64::from(o.position.x.0) / 100.0, f64::from(o.position.y.0) / 100.0);
        assert!((x - u.x).abs() < 0.02 && (y - u.y).abs() < 0.02, "{u:?} {o:?}");
        let vx = f64::from(o.velocity_x.0) / 100.0;
        assert!((vx - u.speed * u.heading.cos()).abs() < 0.02, "{u:?} {o:?}");
        assert!((f64::from(o.heading.0) / 1e4 - u.heading).abs() < 0.002, "{u:?} {o:?}");
        // 0.2 m at 95 %: sigma 0.102 m, variance 0.0104 m^2 = 104 [0.0001 m^2].
        let c = o.covariance.unwrap();
        assert!((100..=110).contains(&c.xx) && (100..=110).contains(&c.yy), "{c:?}");
    }
}

/// A roadside unit's CPM of three cars seen by two sensors: the first by sensor 1, the second
/// by sensor 2, the third by both (fused, one object), with the sensors' container.
fn two_sensor_cpm() -> Vec<u8> {
    let f = frame();
    let users = [car(1, -60.0, -20.0, 0.3, 8.0), car(2, 40.0, -40.0, 2.5, 6.0), car(3, 0.0, 70.0, -1.6, 7.0)];
    let plain = read_cpm_raw(&cpm_message(&f, 901, (0.0, 0.0), &users, Some(0.3), NOW).unwrap());
    let mut cpm = plain;
    let mut objects = cpm.1;
    for (o, sensors) in objects.perceived_objects.0.iter_mut().zip([vec![1u8], vec![2], vec![1, 2]]) {
        o.sensor_id_list = Some(cdd::SequenceOfIdentifier1B(sensors.into_iter().map(cdd::Identifier1B).collect()));
    }
    let sensor = |id: u8| SensorInformation::new(cdd::Identifier1B(id), cdd::SensorType(3), None, None, false);
    let containers = &mut cpm.0.payload.cpm_containers.0 .0;
    containers.retain(|c| c.container_id.0 != 5);
    let data = |v: Vec<u8>| rasn_its::types::Any::new(v);
    containers.push(pdu::WrappedCpmContainer::new(
        pdu::CpmContainerId(3),
        data(rasn_its::uper::encode(&SensorInformationContainer(vec![sensor(1), sensor(2)])).unwrap()),
    ));
    containers
        .push(pdu::WrappedCpmContainer::new(pdu::CpmContainerId(5), data(rasn_its::uper::encode(&objects).unwrap())));
    rasn_its::uper::encode(&cpm.0).unwrap()
}

fn read_cpm_raw(bytes: &[u8]) -> (pdu::CollectivePerceptionMessage, PerceivedObjectContainer) {
    let cpm: pdu::CollectivePerceptionMessage = rasn_its::uper::decode(bytes).unwrap();
    let c = cpm.payload.cpm_containers.0 .0.iter().find(|c| c.container_id.0 == 5).unwrap();
    let objects = rasn_its::uper::decode(c.container_data.as_bytes()).unwrap();
    (cpm, objects)
}

#[test]
fn a_cpm_of_two_sensors_gives_each_of_its_objects_once_as_a_human_driven_vehicle() {
    let mut site = site();
    site.receive_etsi(&two_sensor_cpm(), TimestampMs(NOW));
    let em = site.environment_model(TimestampMs(NOW));
    assert_eq!(em.iter().map(|v| v.id).collect::<Vec<_>>(), [1, 2, 3], "{em:?}");
    assert!(em.iter().all(|v| !v.cav && v.route.is_none()));
    assert!((em[0].x + 60.0).abs() < 0.02 && (em[0].y + 20.0).abs() < 0.02, "{:?}", em[0]);
    assert!(site.stats.dropped.is_empty(), "{:?}", site.stats.dropped);
}

#[test]
fn a_vehicle_heard_only_by_cams_is_a_connected_hdv_and_a_cam_joins_its_cavs_status() {
    let mut site = site();
    let f = frame();
    // Station 30 sends CAMs only; station 31 its cimkit status (automated, its route) and, later, a CAM.
    site.receive_etsi(
        &cam_message(&f, &car(30, -80.0, -24.0, 0.3, 8.0), PASSENGER_CAR, NOW).unwrap(),
        TimestampMs(NOW),
    );
    let m = site.environment_model(TimestampMs(NOW));
    assert_eq!(m.len(), 1);
    assert!(m[0].id == 30 && !m[0].cav && m[0].route.is_none(), "{m:?}");
    let map = ulm_lehr();
    let r = map.route_index("E_to_W").unwrap();
    let at = |s: f64| {
        let p = map.route_point(r, s);
        (p.x, p.y, p.heading)
    };
    let (x, y, h) = at(-50.0);
    let route: Vec<(f64, f64)> = (1..12).map(|k| at(-50.0 + 10.0 * f64::from(k))).map(|(x, y, _)| (x, y)).collect();
    let status = status_message(SITE, NOW - 100, &car(31, x, y, h, 8.0), true, &route, None).unwrap();
    site.receive(&status, TimestampMs(NOW));
    let (x2, y2, h2) = at(-49.2);
    site.receive(&cam_message(&f, &car(31, x2, y2, h2, 8.1), PASSENGER_CAR, NOW).unwrap(), TimestampMs(NOW));
    let m = site.environment_model(TimestampMs(NOW));
    let v = m.iter().find(|v| v.id == 31).unwrap();
    assert!(v.cav && v.route == Some(r), "{v:?}");
    assert!((v.x - x2).abs() < 0.02 && (v.y - y2).abs() < 0.02 && (v.speed - 8.1).abs() < 0.01, "{v:?}");
    assert!(site.stats.dropped.is_empty(), "{:?}", site.stats.dropped);
}

#[test]
fn a_malformed_cpm_and_every_truncation_are_counted_by_reason_and_nothing_known_is_lost() {
    let mut site = site();
    let good = two_sensor_cpm();
    site.receive_etsi(&good, TimestampMs(NOW));
    for n in 0..good.len() {
        site.receive_etsi(&good[..n], TimestampMs(NOW));
        assert!(read_cpm(&good[..n], &frame()).is_err(), "a CPM cut at byte {n} was read");
    }
    let mut flipped = good.clone();
    flipped[7] ^= 0xff;
    site.receive_etsi(&flipped, TimestampMs(NOW));
    let dropped: u64 = site.stats.dropped.values().sum();
    assert!(dropped >= good.len() as u64, "{:?}", site.stats.dropped);
    assert!(site.stats.dropped.keys().all(|r| r.starts_with("etsi_") || *r == "empty"), "{:?}", site.stats.dropped);
    assert_eq!(site.environment_model(TimestampMs(NOW)).len(), 3, "what was known before is kept");
}

#[test]
fn without_a_frame_etsi_messages_are_dropped_as_such() {
    let mut site = site();
    site.frame = None;
    site.receive_etsi(&two_sensor_cpm(), TimestampMs(NOW));
    assert_eq!(site.stats.dropped.get("no_site_frame"), Some(&1));
}

thread_local! {
    static SITE_UNDER_FIRE: RefCell<Site> = RefCell::new(site());
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2_000))]

    #[test]
    fn random_bytes_never_panic(mut bytes in proptest::collection::vec(any::<u8>(), 0..600), kind in 0u8..4) {
        // Past the header check into each decoder: CAM, CPM, MAPEM, or a GeoNetworking packet's.
        if bytes.len() >= 2 {
            (bytes[0], bytes[1]) = [(2, 2), (2, 14), (2, 5), (0x11, bytes[1])][kind as usize];
        }
        let _ = cimkit_edge::etsi::without_gn_btp(&bytes);
        let f = frame();
        let _ = read_cam(&bytes, &f, NOW);
        let _ = read_cpm(&bytes, &f);
        let _ = map_from_mapem(&bytes, &f);
        SITE_UNDER_FIRE.with(|s| s.borrow_mut().receive(&bytes, TimestampMs(NOW)));
    }
}

/// The largest distance [m] of `a`'s lane centerline (every 0.5 m) from `b`'s lane of the same
/// id, `b` shifted by `shift`.
fn lane_distance(a: &Map, b: &Map, lane: &str, shift: (f64, f64)) -> f64 {
    let (la, lb) = (&a.lanes[a.lane_index(lane).unwrap()], &b.lanes[b.lane_index(lane).unwrap()]);
    let along = |l: &cimkit_core::map::lane::Lane| -> Vec<(f64, f64)> {
        let n = (l.length() / 0.5).ceil() as usize;
        (0..=n).map(|k| l.point_at(l.length() * k as f64 / n as f64).position).map(|p| (p.x, p.y)).collect()
    };
    let theirs: Vec<(f64, f64)> = along(lb).into_iter().map(|(x, y)| (x + shift.0, y + shift.1)).collect();
    along(la)
        .iter()
        .map(|p| theirs.iter().map(|q| (p.0 - q.0).hypot(p.1 - q.1)).fold(f64::INFINITY, f64::min))
        .fold(0.0, f64::max)
}

fn round_trip(map: &Map, frame: &SiteFrame, out: &SiteFrame) -> Map {
    let bytes = map_to_mapem(&map.spec, frame, 7).unwrap();
    Map::build(map_from_mapem(&bytes, out).unwrap()).unwrap()
}

fn assert_same_junction(a: &Map, b: &Map, shift: (f64, f64)) {
    assert_eq!(a.routes.len(), b.routes.len());
    for l in &a.spec.lanes {
        let d = lane_distance(a, b, &l.id, shift);
        assert!(d < 0.3, "lane {}: {d:.3} m apart", l.id);
    }
    let conflicts = |m: &Map| {
        let mut c: Vec<(String, String, String)> = m
            .conflicts
            .iter()
            .map(|c| {
                let (a, b) = (&m.routes[c.route_a].id, &m.routes[c.route_b].id);
                (a.min(b).clone(), a.max(b).clone(), format!("{:?} {}", c.kind, m.routes[c.yielding].id))
            })
            .collect();
        c.sort();
        c
    };
    assert_eq!(conflicts(a), conflicts(b));
    let priority = |m: &Map| m.spec.arms.iter().map(|a| (a.id.clone(), a.rank)).collect::<Vec<_>>();
    assert_eq!(priority(a), priority(b));
}

#[test]
fn ulm_lehr_round_trips_through_a_mapem() {
    let map = ulm_lehr();
    let f = frame();
    let back = round_trip(&map, &f, &default_frame(&map_to_mapem(&map.spec, &f, 7).unwrap()).unwrap());
    // Both maps in UTM zone 32 (ETRS89 and WGS84 read alike): compare after the origins' shift.
    let (a, b) = (map.spec.georeference.clone().unwrap(), back.spec.georeference.clone().unwrap());
    assert_same_junction(&map, &back, (b.origin_east - a.origin_east, b.origin_north - a.origin_north));
}

#[test]
fn a_generated_four_way_junction_round_trips_through_a_mapem() {
    let spec =
        cimkit_core::map::builder::JunctionParams::four_way([0.0, 90.0, 180.0, 270.0], 13.89).build_spec().unwrap();
    let map = Map::build(spec).unwrap();
    let f = SiteFrame::tangent(52.52, 13.405, 0.0).unwrap();
    let back = round_trip(&map, &f, &f);
    assert_same_junction(&map, &back, (0.0, 0.0));
}

/// A CAM as a radio hands it on: GeoNetworking basic and common headers, a single-hop broadcast's
/// extended header (source position vector, media-dependent data) and BTP-B to port 2001
/// (EN 302 636-4-1, EN 302 636-5-1), written out byte by byte.
fn in_a_geonetworking_packet(cam: &[u8]) -> Vec<u8> {
    let payload = (cam.len() + 4) as u16; // BTP-B header and the CAM
    let mut p = vec![0x11, 0x00, 0x50, 0x01]; // basic: version 1, next common; lifetime; hop limit
    p.extend([0x20, 0x50, 0x02, 0x00]); // common: next BTP-B; TSB single hop; traffic class; flags
    p.extend(payload.to_be_bytes());
    p.extend([0x01, 0x00]); // maximum hop limit, reserved
    p.extend([0x14, 0x00, 0x00, 0x60, 0xe0, 0x69, 0x57, 0x8d]); // GN address
    p.extend(542_947_520u32.to_be_bytes()); // timestamp
    p.extend(484_100_000i32.to_be_bytes()); // latitude [1e-7 deg]
    p.extend(99_500_000i32.to_be_bytes()); // longitude
    p.extend([0x02, 0xa8, 0x08, 0x4a]); // accuracy flag + speed, heading
    p.extend([0x7f, 0x00, 0xb8, 0x00]); // media-dependent data
    p.extend([0x07, 0xd1, 0x00, 0x00]); // BTP-B: destination port 2001 (CAM), port info
    p.extend_from_slice(cam);
    p
}

#[test]
fn a_cam_inside_its_geonetworking_and_btp_headers_is_read_as_the_bare_one() {
    let f = frame();
    let cam = cam_message(&f, &car(51, -70.0, -22.0, 0.3, 8.0), PASSENGER_CAR, NOW).unwrap();
    let packet = in_a_geonetworking_packet(&cam);
    assert_eq!(cimkit_edge::etsi::without_gn_btp(&packet).unwrap(), cam.as_slice());
    let mut site = site();
    site.receive_etsi(&packet, TimestampMs(NOW));
    assert!(site.stats.dropped.is_empty(), "{:?}", site.stats.dropped);
    assert_eq!(site.environment_model(TimestampMs(NOW)).iter().map(|v| v.id).collect::<Vec<_>>(), [51]);
    site.receive_etsi(&packet[..20], TimestampMs(NOW)); // cut inside its headers
    assert_eq!(site.stats.dropped.get("etsi_malformed"), Some(&1), "{:?}", site.stats.dropped);
}

#[test]
fn a_packet_on_a_stations_own_key_is_read_through_its_headers_and_checked_for_the_station() {
    let f = frame();
    let packet =
        in_a_geonetworking_packet(&cam_message(&f, &car(52, -70.0, -22.0, 0.3, 8.0), PASSENGER_CAR, NOW).unwrap());
    let mut site = site();
    site.receive_from(&packet, TimestampMs(NOW), 53);
    assert_eq!(site.stats.dropped.get("wrong_station"), Some(&1), "{:?}", site.stats.dropped);
    site.receive_from(&packet, TimestampMs(NOW), 52);
    assert_eq!(site.environment_model(TimestampMs(NOW)).len(), 1, "{:?}", site.stats.dropped);
}
