//! The Rust form of `asn1/cimkit-edge-v1.asn` (the module is the specification; names and
//! constraints match it one to one), encoded with UPER by rasn. Units as in the module:
//! [0.01 m], [0.01 m/s], [0.0001 rad], [ms].

use rasn::prelude::*;

/// The version of `asn1/cimkit-edge-v1.asn` this crate reads and writes.
pub const PROTOCOL_VERSION: u8 = 1;

#[derive(AsnType, Debug, Clone, PartialEq, Eq, Encode, Decode)]
#[rasn(automatic_tags)]
pub struct EdgeMessage {
    pub version: ProtocolVersion,
    pub site: SiteId,
    pub timestamp: TimestampMs,
    pub body: Body,
}

#[derive(AsnType, Debug, Clone, PartialEq, Eq, Encode, Decode)]
#[rasn(choice, automatic_tags)]
pub enum Body {
    EnvironmentModel(EnvironmentModelInput),
    VehicleStatus(VehicleStatus),
    Maneuver(ManeuverMessage),
}

#[derive(AsnType, Debug, Clone, Copy, PartialEq, Eq, Encode, Decode)]
#[rasn(delegate, value("0..=255"))]
pub struct ProtocolVersion(pub u8);

#[derive(AsnType, Debug, Clone, Copy, PartialEq, Eq, Encode, Decode)]
#[rasn(delegate, value("0..=65535"))]
pub struct SiteId(pub u16);

#[derive(AsnType, Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Encode, Decode)]
#[rasn(delegate, value("0..=4294967295"))]
pub struct StationId(pub u32);

/// The largest time the module can carry [ms] (2^42 - 1).
pub const MAX_TIMESTAMP_MS: u64 = (1 << 42) - 1;

#[derive(AsnType, Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Encode, Decode)]
#[rasn(delegate, value("0..=4398046511103"))]
pub struct TimestampMs(pub u64);

#[derive(AsnType, Debug, Clone, Copy, PartialEq, Eq, Encode, Decode)]
#[rasn(delegate, value("0..=4294967295"))]
pub struct ManeuverId(pub u32);

/// [0.01 m] in the site's local frame.
pub const COORDINATE_LIMIT: i32 = 10_000_000;

#[derive(AsnType, Debug, Clone, Copy, PartialEq, Eq, Encode, Decode)]
#[rasn(delegate, value("-10000000..=10000000"))]
pub struct Coordinate(pub i32);

#[derive(AsnType, Debug, Clone, Copy, PartialEq, Eq, Encode, Decode)]
#[rasn(automatic_tags)]
pub struct Position {
    pub x: Coordinate,
    pub y: Coordinate,
}

/// [0.0001 rad], in [-pi, pi].
pub const HEADING_LIMIT: i16 = 31_416;

#[derive(AsnType, Debug, Clone, Copy, PartialEq, Eq, Encode, Decode)]
#[rasn(delegate, value("-31416..=31416"))]
pub struct Heading(pub i16);

/// [0.01 m/s].
pub const SPEED_LIMIT: u16 = 16_383;

#[derive(AsnType, Debug, Clone, Copy, PartialEq, Eq, Encode, Decode)]
#[rasn(delegate, value("0..=16383"))]
pub struct Speed(pub u16);

#[derive(AsnType, Debug, Clone, Copy, PartialEq, Eq, Encode, Decode)]
#[rasn(delegate, value("-16383..=16383"))]
pub struct VelocityComponent(pub i16);

/// [0.01 m], from 1 to 4095.
pub const DIMENSION_LIMIT: u16 = 4095;

#[derive(AsnType, Debug, Clone, Copy, PartialEq, Eq, Encode, Decode)]
#[rasn(delegate, value("1..=4095"))]
pub struct Dimension(pub u16);

#[derive(AsnType, Debug, Clone, PartialEq, Eq, Encode, Decode)]
#[rasn(automatic_tags)]
pub struct EnvironmentModelInput {
    pub sender: StationId,
    #[rasn(size("0..=255"))]
    pub objects: SequenceOf<PerceivedObject>,
}

#[derive(AsnType, Debug, Clone, PartialEq, Eq, Encode, Decode)]
#[rasn(automatic_tags)]
pub struct PerceivedObject {
    pub object_id: StationId,
    pub class: ObjectClass,
    pub position: Position,
    pub velocity_x: VelocityComponent,
    pub velocity_y: VelocityComponent,
    pub heading: Heading,
    pub length: Dimension,
    pub width: Dimension,
    pub covariance: Option<PositionCovariance>,
    pub measured: TimestampMs,
}

#[derive(AsnType, Debug, Clone, Copy, PartialEq, Eq, Encode, Decode)]
#[rasn(enumerated)]
pub enum ObjectClass {
    Unknown,
    Car,
    Truck,
    Bus,
    Motorcycle,
    Bicycle,
    Pedestrian,
}

#[derive(AsnType, Debug, Clone, Copy, PartialEq, Eq, Encode, Decode)]
#[rasn(automatic_tags)]
pub struct PositionCovariance {
    #[rasn(value("0..=1000000"))]
    pub xx: u32,
    #[rasn(value("-1000000..=1000000"))]
    pub xy: i32,
    #[rasn(value("0..=1000000"))]
    pub yy: u32,
}

#[derive(AsnType, Debug, Clone, PartialEq, Eq, Encode, Decode)]
#[rasn(automatic_tags)]
pub struct VehicleStatus {
    pub station_id: StationId,
    pub station_type: StationType,
    pub position: Position,
    pub heading: Heading,
    pub speed: Speed,
    pub length: Dimension,
    pub width: Dimension,
    #[rasn(size("0..=128"))]
    pub desired_route: SequenceOf<Position>,
    pub response: Option<ManeuverResponse>,
}

#[derive(AsnType, Debug, Clone, Copy, PartialEq, Eq, Encode, Decode)]
#[rasn(enumerated)]
pub enum StationType {
    ConnectedVehicle,
    ConnectedAutomatedVehicle,
}

#[derive(AsnType, Debug, Clone, Copy, PartialEq, Eq, Encode, Decode)]
#[rasn(automatic_tags)]
pub struct ManeuverResponse {
    pub maneuver_id: ManeuverId,
    pub update_id: ManeuverId,
    pub answer: Answer,
}

#[derive(AsnType, Debug, Clone, Copy, PartialEq, Eq, Encode, Decode)]
#[rasn(enumerated)]
pub enum Answer {
    Accept,
    Reject,
    Pending,
}

#[derive(AsnType, Debug, Clone, PartialEq, Eq, Encode, Decode)]
#[rasn(automatic_tags)]
pub struct ManeuverMessage {
    pub target_station: StationId,
    pub maneuver_id: ManeuverId,
    pub update_id: ManeuverId,
    #[rasn(size("0..=64"))]
    pub participants: SequenceOf<StationId>,
    pub content: ManeuverContent,
}

#[derive(AsnType, Debug, Clone, PartialEq, Eq, Encode, Decode)]
#[rasn(choice, automatic_tags)]
pub enum ManeuverContent {
    /// None withdraws the maneuver.
    Waypoints(Waypoints),
    Termination(Termination),
}

/// `SEQUENCE (SIZE (0..2)) OF Waypoint`: a CAV gets at most two (zone entry and exit).
#[derive(AsnType, Debug, Clone, PartialEq, Eq, Encode, Decode)]
#[rasn(delegate, size("0..=2"))]
pub struct Waypoints(pub SequenceOf<Waypoint>);

/// The paper's mu = (p, t_min, t_max, preceding, following).
#[derive(AsnType, Debug, Clone, Copy, PartialEq, Eq, Encode, Decode)]
#[rasn(automatic_tags)]
pub struct Waypoint {
    pub position: Position,
    pub min_arrival: TimestampMs,
    pub max_arrival: TimestampMs,
    pub preceding: Option<StationId>,
    pub following: Option<StationId>,
}

#[derive(AsnType, Debug, Clone, Copy, PartialEq, Eq, Encode, Decode)]
#[rasn(enumerated)]
pub enum Termination {
    RegularEnd,
    Rejected,
    Timeout,
    ConstraintViolation,
}
