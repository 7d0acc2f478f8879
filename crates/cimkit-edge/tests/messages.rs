//! The message module on the wire: every body round-trips, the encoding matches the checked-in
//! test vector byte for byte, and whatever arrives (garbage, truncated, oversized, another
//! version, trailing bytes) is refused with its reason, never a panic.

mod common;
use common::{hex, vectors};

use cimkit_core::edge::{Maneuver, Waypoint as CoreWaypoint};
use cimkit_core::map::builtin::builtin_map;
use cimkit_core::map::MapTables;
use cimkit_edge::codec::{decode, encode, MessageError, MAX_MESSAGE_BYTES};
use cimkit_edge::convert::{self, Clock, ConvertError};
use cimkit_edge::messages::*;
use proptest::prelude::*;

fn at(x: i32, y: i32) -> Position {
    Position { x: Coordinate(x), y: Coordinate(y) }
}

fn wrap(body: Body) -> EdgeMessage {
    EdgeMessage {
        version: ProtocolVersion(PROTOCOL_VERSION),
        site: SiteId(7),
        timestamp: TimestampMs(1_700_000_000_123),
        body,
    }
}

fn environment_model() -> EdgeMessage {
    let car = PerceivedObject {
        object_id: StationId(41),
        class: ObjectClass::Car,
        position: at(-6_512, 1_250),
        velocity_x: VelocityComponent(812),
        velocity_y: VelocityComponent(-33),
        heading: Heading(-406),
        length: Dimension(480),
        width: Dimension(185),
        covariance: Some(PositionCovariance { xx: 400, xy: -12, yy: 250 }),
        measured: TimestampMs(1_700_000_000_100),
    };
    let walker = PerceivedObject {
        object_id: StationId(42),
        class: ObjectClass::Pedestrian,
        covariance: None,
        length: Dimension(50),
        width: Dimension(50),
        ..car.clone()
    };
    wrap(Body::EnvironmentModel(EnvironmentModelInput { sender: StationId(9000), objects: vec![car, walker] }))
}

fn vehicle_status() -> EdgeMessage {
    wrap(Body::VehicleStatus(VehicleStatus {
        station_id: StationId(2),
        station_type: StationType::ConnectedAutomatedVehicle,
        position: at(1_000, -2_000),
        heading: Heading(31_416),
        speed: Speed(800),
        length: Dimension(510),
        width: Dimension(189),
        desired_route: vec![at(0, 0), at(2_500, 100), at(6_000, 300)],
        response: Some(ManeuverResponse {
            maneuver_id: ManeuverId(5),
            update_id: ManeuverId(3),
            answer: Answer::Accept,
        }),
    }))
}

fn maneuver() -> EdgeMessage {
    wrap(Body::Maneuver(ManeuverMessage {
        target_station: StationId(3),
        maneuver_id: ManeuverId(5),
        update_id: ManeuverId(4),
        participants: vec![StationId(1), StationId(2), StationId(3)],
        content: ManeuverContent::Waypoints(Waypoints(vec![
            Waypoint {
                position: at(707, 1_545),
                min_arrival: TimestampMs(1_700_000_004_300),
                max_arrival: TimestampMs(1_700_000_034_300),
                preceding: Some(StationId(1)),
                following: None,
            },
            Waypoint {
                position: at(2_850, 400),
                min_arrival: TimestampMs(1_700_000_006_000),
                max_arrival: TimestampMs(1_700_000_036_000),
                preceding: Some(StationId(2)),
                following: None,
            },
        ])),
    }))
}

fn termination() -> EdgeMessage {
    wrap(Body::Maneuver(ManeuverMessage {
        target_station: StationId(3),
        maneuver_id: ManeuverId(5),
        update_id: ManeuverId(9),
        participants: vec![],
        content: ManeuverContent::Termination(Termination::ConstraintViolation),
    }))
}

fn examples() -> Vec<(&'static str, EdgeMessage)> {
    vec![
        ("environment_model", environment_model()),
        ("vehicle_status", vehicle_status()),
        ("maneuver", maneuver()),
        ("termination", termination()),
    ]
}

/// Prints the test vectors (after a deliberate change of the wire format, with a new protocol
/// version): `cargo test -p cimkit-edge --test messages -- --ignored --nocapture print_vectors`.
#[test]
#[ignore]
fn print_vectors() {
    for (name, m) in examples() {
        println!("{name} {}", hex(&encode(&m).unwrap()));
    }
}

#[test]
fn every_body_round_trips_and_matches_the_checked_in_test_vectors() {
    let expected = vectors(include_str!("../asn1/test-vectors-v1.txt"));
    assert_eq!(expected.len(), examples().len());
    for ((name, message), (vname, vhex)) in examples().into_iter().zip(expected) {
        let bytes = encode(&message).unwrap();
        assert_eq!(name, vname);
        assert_eq!(hex(&bytes), vhex, "{name}: the wire format changed (a new protocol version?)");
        assert_eq!(decode(&bytes).unwrap(), message, "{name}");
    }
}

#[test]
fn empty_oversized_other_versions_and_trailing_bytes_are_refused_with_their_reason() {
    let good = encode(&maneuver()).unwrap();
    assert_eq!(decode(&[]), Err(MessageError::Empty));
    assert_eq!(
        decode(&vec![PROTOCOL_VERSION; MAX_MESSAGE_BYTES + 1]),
        Err(MessageError::Oversized { size: MAX_MESSAGE_BYTES + 1 })
    );
    let mut v2 = good.clone();
    v2[0] = 2;
    let e = decode(&v2).unwrap_err();
    assert_eq!(e, MessageError::UnknownVersion { found: 2 });
    assert!(e.to_string().contains("protocol version 2 is not read here (this cimkit reads version 1)"));
    let mut longer = good.clone();
    longer.extend_from_slice(&[0, 0, 0]);
    assert_eq!(decode(&longer), Err(MessageError::TrailingBytes { extra: 3 }));
    let reasons: Vec<&str> =
        [MessageError::Empty, e, MessageError::TrailingBytes { extra: 1 }].iter().map(|e| e.reason()).collect();
    assert_eq!(reasons, ["empty", "unknown_version", "trailing_bytes"]);
}

#[test]
fn every_truncation_of_a_message_is_refused() {
    for (name, m) in examples() {
        let bytes = encode(&m).unwrap();
        for cut in 1..bytes.len() {
            assert!(decode(&bytes[..cut]).is_err(), "{name} cut to {cut} of {} bytes decoded", bytes.len());
        }
    }
}

#[test]
fn values_outside_the_module_cannot_be_sent() {
    let mut three = maneuver();
    if let Body::Maneuver(m) = &mut three.body {
        if let ManeuverContent::Waypoints(Waypoints(w)) = &mut m.content {
            w.push(w[0]);
        }
    }
    assert!(matches!(encode(&three), Err(MessageError::Unencodable(_))));
    let mut far = vehicle_status();
    if let Body::VehicleStatus(s) = &mut far.body {
        s.position.x = Coordinate(COORDINATE_LIMIT + 1);
    }
    assert!(matches!(encode(&far), Err(MessageError::Unencodable(_))));
    let mut long_route = vehicle_status();
    if let Body::VehicleStatus(s) = &mut long_route.body {
        s.desired_route = vec![at(0, 0); 129];
    }
    assert!(matches!(encode(&long_route), Err(MessageError::Unencodable(_))));
    let other = EdgeMessage { version: ProtocolVersion(2), ..maneuver() };
    assert!(encode(&other).unwrap_err().to_string().contains("this cimkit writes version 1"));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2_000))]

    #[test]
    fn arbitrary_bytes_never_panic(mut bytes in proptest::collection::vec(any::<u8>(), 0..600), v1 in any::<bool>()) {
        if v1 && !bytes.is_empty() {
            bytes[0] = PROTOCOL_VERSION; // past the version check, into the decoder
        }
        let _ = decode(&bytes);
    }

    #[test]
    fn random_statuses_round_trip(
        id in any::<u32>(), x in -COORDINATE_LIMIT..=COORDINATE_LIMIT, y in -COORDINATE_LIMIT..=COORDINATE_LIMIT,
        h in -HEADING_LIMIT..=HEADING_LIMIT, v in 0..=SPEED_LIMIT, l in 1..=DIMENSION_LIMIT,
        route in proptest::collection::vec((-COORDINATE_LIMIT..=COORDINATE_LIMIT, -COORDINATE_LIMIT..=COORDINATE_LIMIT), 0..=128),
        answer in proptest::option::of((any::<u32>(), any::<u32>(), 0..3usize)), t in 0..=MAX_TIMESTAMP_MS,
    ) {
        let m = EdgeMessage {
            version: ProtocolVersion(PROTOCOL_VERSION),
            site: SiteId(65_535),
            timestamp: TimestampMs(t),
            body: Body::VehicleStatus(VehicleStatus {
                station_id: StationId(id),
                station_type: StationType::ConnectedVehicle,
                position: at(x, y),
                heading: Heading(h),
                speed: Speed(v),
                length: Dimension(l),
                width: Dimension(l),
                desired_route: route.into_iter().map(|(x, y)| at(x, y)).collect(),
                response: answer.map(|(a, b, k)| ManeuverResponse {
                    maneuver_id: ManeuverId(a),
                    update_id: ManeuverId(b),
                    answer: [Answer::Accept, Answer::Reject, Answer::Pending][k],
                }),
            }),
        };
        prop_assert_eq!(decode(&encode(&m).unwrap()).unwrap(), m);
    }
}

#[test]
fn a_cores_maneuver_survives_the_wire_to_the_centimetre_and_the_millisecond() {
    let map = MapTables::new(builtin_map("ulm-lehr").unwrap());
    let route = map.map.route_index("N_to_E").unwrap();
    let clock = Clock { epoch_ms: 1_700_000_000_000 };
    let m = Maneuver {
        vehicle: 3,
        maneuver_id: 5,
        update_id: 4,
        waypoints: vec![
            CoreWaypoint { s: 6.07, t_min: 4.3, t_max: 34.3, preceding: Some(1), following: None },
            CoreWaypoint { s: 28.5, t_min: 6.0, t_max: 36.0, preceding: Some(2), following: None },
        ],
    };
    let msg = convert::maneuver_message(&map, route, &m, &[1, 2, 3], clock).unwrap();
    let wire = encode(&wrap(Body::Maneuver(msg))).unwrap();
    let Body::Maneuver(back) = decode(&wire).unwrap().body else { panic!() };
    let got = convert::maneuver_from_message(&map, route, &back, clock).unwrap();
    assert_eq!((got.vehicle, got.maneuver_id, got.update_id), (3, 5, 4));
    for (a, b) in got.waypoints.iter().zip(&m.waypoints) {
        assert!((a.s - b.s).abs() < 0.02, "{} vs {}", a.s, b.s);
        assert!((a.t_min - b.t_min).abs() <= 0.0005 && (a.t_max - b.t_max).abs() <= 0.0005);
        assert_eq!((a.preceding, a.following), (b.preceding, b.following));
    }
    // A withdrawal and a termination both arrive as a maneuver without waypoints.
    let withdrawn = Maneuver { waypoints: vec![], ..m.clone() };
    let msg = convert::maneuver_message(&map, route, &withdrawn, &[], clock).unwrap();
    assert!(convert::maneuver_from_message(&map, route, &msg, clock).unwrap().is_withdrawal());
    let Body::Maneuver(ended) = termination().body else { panic!() };
    assert!(convert::maneuver_from_message(&map, route, &ended, clock).unwrap().is_withdrawal());
}

#[test]
fn values_that_do_not_fit_a_field_are_refused_naming_it() {
    assert!(matches!(convert::speed(f64::NAN), Err(ConvertError::NonFinite { field: "speed", .. })));
    let e = convert::speed(1e9).unwrap_err().to_string();
    assert!(e.contains("speed = 1000000000 m/s is outside [0, 163.83] m/s"), "{e}");
    assert!(convert::position(2e5, 0.0).unwrap_err().to_string().contains("x = 200000 m is outside"));
    assert!(convert::dimension("length", 0.0).is_err());
    assert_eq!(convert::heading(std::f64::consts::PI * 3.0).unwrap(), Heading(31_416));
    let clock = Clock { epoch_ms: 1_000 };
    assert!(clock.stamp("t_min", -2.0).unwrap_err().to_string().contains("t_min = -2 s is outside"));
    assert_eq!(clock.seconds(clock.stamp("t", 12.345).unwrap()), 12.345);
}

#[test]
fn a_cycles_messages_frame_and_unframe_and_a_bad_frame_is_refused() {
    use cimkit_edge::client::{frame, objects_message, read_maneuver, status_message, unframe, RoadUser};
    let car = RoadUser { id: 4, x: -65.0, y: 1.5, heading: 0.1, speed: 8.0, length: 4.8, width: 1.85 };
    let status = status_message(7, 1_000, &car, true, &[(-55.0, 1.5), (-45.0, 1.6)], None).unwrap();
    let objects = objects_message(7, 1_000, 900, &[car]).unwrap();
    let framed = frame(&[status.clone(), objects.clone(), vec![]]);
    assert_eq!(unframe(&framed).unwrap(), vec![&status[..], &objects[..], &[][..]]);
    let one = frame(std::slice::from_ref(&status));
    assert!(unframe(&one[..one.len() - 1]).unwrap_err().to_string().contains("claims"));
    assert!(unframe(&[1, 0]).unwrap_err().to_string().contains("frame header cut off at byte 0"));
    assert!(read_maneuver(&status).unwrap_err().to_string().contains("not a maneuver message"));
    let fast = RoadUser { speed: 1e9, ..car };
    assert!(status_message(7, 1_000, &fast, true, &[], None)
        .unwrap_err()
        .to_string()
        .contains("speed = 1000000000 m/s"));
}
