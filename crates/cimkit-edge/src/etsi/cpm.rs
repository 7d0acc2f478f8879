//! CPM in (TS 103 324 V2.1.1): the perceived objects of a roadside unit (or a vehicle), each a
//! position and velocity east and north of the sender's reference position, an orientation,
//! dimensions, a class and confidences, at the message's reference time plus the object's
//! measurement delta. A site turns them into the perceived objects of cimkit's own module, in
//! its frame, known by (sender station, object id), and from there they go where cimkit's own
//! perception input goes (association with the statuses and the other senders, the
//! environment model). A CPM's objects are its sender's one picture (the standard's object ids
//! are unique per station, whichever sensors saw the object): one object, one road user.

use c_its_parser::standards::cdd_2_2_1::etsi_its_cdd as cdd;
use c_its_parser::standards::cpm_2_1_1::cpm_originating_station_containers::OriginatingRsuContainer;
use c_its_parser::standards::cpm_2_1_1::cpm_pdu_descriptions as pdu;
use c_its_parser::standards::cpm_2_1_1::cpm_perceived_object_container::{PerceivedObjectContainer, PerceivedObjects};

use super::geo::SiteFrame;
use super::{cartesian_angle, decode, encode, geodetic, its_time, lat_lon, site_angle, site_time, units, EtsiError};
use super::{MESSAGE_CPM, PROTOCOL_VERSION};
use crate::client::RoadUser;
use crate::convert::{dimension, heading, position, ConvertError};
use crate::messages::{ObjectClass, PerceivedObject, PositionCovariance, StationId, TimestampMs, VelocityComponent};

/// CpmContainerId of the containers a site reads or writes (TS 103 324 V2.1.1, 6.2).
pub const ORIGINATING_RSU_CONTAINER: u8 = 2;
pub const PERCEIVED_OBJECT_CONTAINER: u8 = 5;
/// A CoordinateConfidence is the half-width of the 95 % interval: sigma = confidence / 1.96.
const SIGMAS_95: f64 = 1.96;

/// What a site takes from one CPM: the sender, its objects (in the site's frame and clock), and
/// how many of its objects it could not use, by reason.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CpmReport {
    pub sender: u32,
    pub objects: Vec<PerceivedObject>,
    pub refused: Vec<&'static str>,
}

/// Reads a CPM.
pub fn read_cpm(bytes: &[u8], frame: &SiteFrame) -> Result<CpmReport, EtsiError> {
    const KIND: &str = "CPM";
    let cpm: pdu::CollectivePerceptionMessage = decode(KIND, bytes)?;
    let m = &cpm.payload.management_container;
    let r = &m.reference_position;
    let g = geodetic(r.latitude.0, r.longitude.0)
        .ok_or_else(|| EtsiError::Unusable { kind: KIND, what: "reference position unavailable".into() })?;
    let (x0, y0) = frame.to_site(g)?;
    let (east, scale) = frame.east_at(x0, y0)?;
    let reference_ms = site_time(m.reference_time.0);
    let mut report = CpmReport { sender: cpm.header.station_id.0, ..Default::default() };
    for c in &cpm.payload.cpm_containers.0 .0 {
        if c.container_id.0 != PERCEIVED_OBJECT_CONTAINER {
            continue; // the station's, the sensors' and the regions' containers: nothing to plan on
        }
        let container: PerceivedObjectContainer =
            decode("CPM perceived object container", c.container_data.as_bytes())?;
        for o in &container.perceived_objects.0 {
            match object(o, (x0, y0), east, scale, reference_ms) {
                Ok(p) => report.objects.push(p),
                Err(reason) => report.refused.push(reason),
            }
        }
    }
    Ok(report)
}

/// One perceived object in the site's frame, or why it cannot be used.
fn object(
    o: &cdd::PerceivedObject,
    (x0, y0): (f64, f64),
    east: f64,
    scale: f64,
    reference_ms: u64,
) -> Result<PerceivedObject, &'static str> {
    let id = o.object_id.as_ref().ok_or("etsi_object_without_id")?.0;
    if o.object_perception_quality.as_ref().is_some_and(|q| q.0 == 0) {
        return Err("etsi_object_without_confidence");
    }
    let (c, s) = (east.cos(), east.sin());
    // East/north [m] at the reference -> the site's axes (turned by `east`, scaled by the
    // projection's scale there).
    let turn = |e: f64, n: f64| (scale * (c * e - s * n), scale * (s * e + c * n));
    let p = &o.position;
    let (dx, dy) = turn(f64::from(p.x_coordinate.value.0) / 100.0, f64::from(p.y_coordinate.value.0) / 100.0);
    let velocity = match &o.velocity {
        Some(cdd::Velocity3dWithConfidence::cartesianVelocity(v))
            if v.x_velocity.value.0.abs() < 16_383 && v.y_velocity.value.0.abs() < 16_383 =>
        {
            Some((f64::from(v.x_velocity.value.0) / 100.0, f64::from(v.y_velocity.value.0) / 100.0))
        }
        Some(cdd::Velocity3dWithConfidence::polarVelocity(v)) if v.velocity_magnitude.speed_value.0 < 16_383 => {
            let a = site_angle(v.velocity_direction.value.0, 0.0).ok_or("etsi_object_without_velocity")?;
            let speed = f64::from(v.velocity_magnitude.speed_value.0) / 100.0;
            Some((speed * a.cos(), speed * a.sin()))
        }
        _ => None,
    };
    let (ve, vn) = velocity.ok_or("etsi_object_without_velocity")?;
    let (vx, vy) = turn(ve, vn);
    // The box's orientation, else (moving) the velocity's direction.
    let yaw = o.angles.as_ref().and_then(|a| site_angle(a.z_angle.value.0, east));
    let yaw = yaw.or_else(|| (vx.hypot(vy) > 0.5).then(|| vy.atan2(vx))).ok_or("etsi_object_without_heading")?;
    let size = |d: &Option<cdd::ObjectDimension>, unknown: f64| {
        d.as_ref().filter(|d| d.value.0 < 256).map_or(unknown, |d| f64::from(d.value.0) / 10.0)
    };
    let out_of_range = |_: ConvertError| "etsi_out_of_range";
    let component = |v: f64| -> Result<VelocityComponent, &'static str> {
        Ok(VelocityComponent(units("velocity", v, 0.01, -16_383, 16_383, "m/s").map_err(out_of_range)? as i16))
    };
    let measured = reference_ms as i64 + i64::from(o.measurement_delta_time.0);
    Ok(PerceivedObject {
        object_id: StationId(u32::from(id)),
        class: class(o.classification.as_ref()),
        position: position(x0 + dx, y0 + dy).map_err(out_of_range)?,
        velocity_x: component(vx)?,
        velocity_y: component(vy)?,
        heading: heading(yaw).map_err(out_of_range)?,
        length: dimension("length", size(&o.object_dimension_x, super::cam::UNKNOWN_LENGTH)).map_err(out_of_range)?,
        width: dimension("width", size(&o.object_dimension_y, super::cam::UNKNOWN_WIDTH)).map_err(out_of_range)?,
        covariance: covariance(&p.x_coordinate.confidence, &p.y_coordinate.confidence, east, scale),
        measured: TimestampMs(measured.max(0) as u64),
    })
}

/// The position's 95 % confidences (east, north; CoordinateConfidence [0.01 m], 4095 and above
/// unknown) as the module's covariance in the site's axes [0.0001 m^2].
fn covariance(
    ce: &cdd::CoordinateConfidence,
    cn: &cdd::CoordinateConfidence,
    east: f64,
    scale: f64,
) -> Option<PositionCovariance> {
    if ce.0 >= 4095 || cn.0 >= 4095 {
        return None;
    }
    let var = |c: u16| (scale * f64::from(c) / 100.0 / SIGMAS_95).powi(2);
    let (ve, vn) = (var(ce.0), var(cn.0));
    let (c, s) = (east.cos(), east.sin());
    let xx = c * c * ve + s * s * vn;
    let yy = s * s * ve + c * c * vn;
    let xy = c * s * (ve - vn);
    let fixed = |v: f64| (v * 1e4).round().clamp(-1e6, 1e6);
    Some(PositionCovariance { xx: fixed(xx).max(0.0) as u32, xy: fixed(xy) as i32, yy: fixed(yy).max(0.0) as u32 })
}

/// The most confident class of the object's classification.
fn class(c: Option<&cdd::ObjectClassDescription>) -> ObjectClass {
    let Some(best) = c.and_then(|c| c.0.iter().max_by_key(|k| k.confidence.0)) else {
        return ObjectClass::Unknown;
    };
    match &best.object_class {
        cdd::ObjectClass::vehicleSubClass(t) => match t.0 {
            1 => ObjectClass::Pedestrian,
            2 => ObjectClass::Bicycle,
            3 | 4 => ObjectClass::Motorcycle,
            5 => ObjectClass::Car,
            6 => ObjectClass::Bus,
            7 | 8 => ObjectClass::Truck,
            _ => ObjectClass::Unknown,
        },
        cdd::ObjectClass::vruSubClass(cdd::VruProfileAndSubprofile::pedestrian(_)) => ObjectClass::Pedestrian,
        cdd::ObjectClass::vruSubClass(cdd::VruProfileAndSubprofile::bicyclistAndLightVruVehicle(_)) => {
            ObjectClass::Bicycle
        }
        cdd::ObjectClass::vruSubClass(cdd::VruProfileAndSubprofile::motorcyclist(_)) => ObjectClass::Motorcycle,
        _ => ObjectClass::Unknown,
    }
}

/// A roadside unit's CPM at site time `now_ms` (the simulator's sensor as a standard client):
/// its reference position at site point `reference` [m], each road user a perceived passenger
/// car measured now with the given 95 % position confidence [m] (None: unavailable).
pub fn cpm_message(
    frame: &SiteFrame,
    sender: u32,
    reference: (f64, f64),
    users: &[RoadUser],
    confidence: Option<f64>,
    now_ms: u64,
) -> Result<Vec<u8>, EtsiError> {
    let g = frame.to_geodetic(reference.0, reference.1)?;
    let (east, scale) = frame.east_at(reference.0, reference.1)?;
    let (c, s) = (east.cos(), east.sin());
    let to_enu = |x: f64, y: f64| ((c * x + s * y) / scale, (-s * x + c * y) / scale);
    let conf = match confidence {
        Some(m) => cdd::CoordinateConfidence(units("confidence", m, 0.01, 1, 4094, "m")? as u16),
        None => cdd::CoordinateConfidence(4096),
    };
    if users.len() > 255 {
        return Err(EtsiError::Unusable { kind: "CPM", what: format!("{} objects, at most 255", users.len()) });
    }
    let mut objects = Vec::with_capacity(users.len());
    for u in users {
        let id = u16::try_from(u.id).map_err(|_| EtsiError::Unusable {
            kind: "CPM",
            what: format!("object id {} does not fit the standard's 0..65535", u.id),
        })?;
        let (e, n) = to_enu(u.x - reference.0, u.y - reference.1);
        let (ve, vn) = to_enu(u.speed * u.heading.cos(), u.speed * u.heading.sin());
        let coordinate = |field, v| -> Result<cdd::CartesianCoordinateWithConfidence, ConvertError> {
            Ok(cdd::CartesianCoordinateWithConfidence::new(
                cdd::CartesianCoordinateLarge(units(field, v, 0.01, -131_071, 131_070, "m")? as i32),
                conf.clone(),
            ))
        };
        let velocity = |field, v| -> Result<cdd::VelocityComponent, ConvertError> {
            Ok(cdd::VelocityComponent::new(
                cdd::VelocityComponentValue(units(field, v, 0.01, -16_382, 16_382, "m/s")? as i16),
                cdd::SpeedConfidence(127),
            ))
        };
        let dim = |field, v| -> Result<cdd::ObjectDimension, ConvertError> {
            Ok(cdd::ObjectDimension::new(
                cdd::ObjectDimensionValue(units(field, v, 0.1, 1, 255, "m")? as u16),
                cdd::ObjectDimensionConfidence(32),
            ))
        };
        objects.push(cdd::PerceivedObject::new(
            Some(cdd::Identifier2B(id)),
            cdd::DeltaTimeMilliSecondSigned(0),
            cdd::CartesianPosition3dWithConfidence::new(coordinate("x", e)?, coordinate("y", n)?, None),
            Some(cdd::Velocity3dWithConfidence::cartesianVelocity(cdd::VelocityCartesian::new(
                velocity("velocity_x", ve)?,
                velocity("velocity_y", vn)?,
                None,
            ))),
            None,
            Some(cdd::EulerAnglesWithConfidence::new(
                cdd::CartesianAngle::new(
                    cdd::CartesianAngleValue(cartesian_angle(u.heading, east)?),
                    cdd::AngleConfidence(127),
                ),
                None,
                None,
            )),
            None,
            None,
            None,
            Some(dim("width", u.width)?),
            Some(dim("length", u.length)?),
            None,
            None,
            None,
            Some(cdd::ObjectClassDescription(vec![cdd::ObjectClassWithConfidence::new(
                cdd::ObjectClass::vehicleSubClass(cdd::TrafficParticipantType(super::cam::PASSENGER_CAR)),
                cdd::ConfidenceLevel(101),
            )])),
            None,
        ));
    }
    let n = objects.len() as u8;
    let wrapped =
        |id: u8, data: Vec<u8>| pdu::WrappedCpmContainer::new(pdu::CpmContainerId(id), rasn_its::types::Any::new(data));
    let containers = vec![
        wrapped(ORIGINATING_RSU_CONTAINER, encode("CPM", &OriginatingRsuContainer::new(None))?),
        wrapped(
            PERCEIVED_OBJECT_CONTAINER,
            encode("CPM", &PerceivedObjectContainer::new(cdd::CardinalNumber1B(n), PerceivedObjects(objects)))?,
        ),
    ];
    let (lat, lon) = lat_lon(g)?;
    let management = pdu::ManagementContainer::new(
        cdd::TimestampIts(its_time(now_ms)?),
        cdd::ReferencePosition::new(
            cdd::Latitude(lat),
            cdd::Longitude(lon),
            cdd::PosConfidenceEllipse::new(
                cdd::SemiAxisLength(4095),
                cdd::SemiAxisLength(4095),
                cdd::HeadingValue(3601),
            ),
            cdd::Altitude::new(cdd::AltitudeValue(800_001), cdd::AltitudeConfidence::unavailable),
        ),
        None,
        None,
    );
    let cpm = pdu::CollectivePerceptionMessage::new(
        cdd::ItsPduHeader::new(
            cdd::OrdinalNumber1B(PROTOCOL_VERSION),
            cdd::MessageId(MESSAGE_CPM),
            cdd::StationId(sender),
        ),
        pdu::CpmPayload::new(management, pdu::ConstraintWrappedCpmContainers(pdu::WrappedCpmContainers(containers))),
    );
    encode("CPM", &cpm)
}
