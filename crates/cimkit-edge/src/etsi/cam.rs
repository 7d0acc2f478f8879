//! CAM in (EN 302 637-2 V1.4.1): a connected vehicle's position, heading, speed, size and
//! station type. A CAM has no room for a desired route or an answer to a maneuver: those still
//! come in cimkit's vehicle status, joined to the CAM by station id (`Site`). A vehicle heard of
//! only by CAMs is a connected human-driven vehicle of unknown route.

use c_its_parser::standards::cam_1_4_1::cam_pdu_descriptions as pdu;
use c_its_parser::standards::cdd_1_3_1_1::its_container as cdd;

use super::geo::SiteFrame;
use super::{decode, encode, geodetic, its_time, lat_lon, site_heading, site_time, units, wgs84_heading, EtsiError};
use super::{MESSAGE_CAM, PROTOCOL_VERSION};
use crate::client::RoadUser;

/// TS 102 894-2 StationType: a passenger car (what the simulator's vehicles are).
pub const PASSENGER_CAR: u8 = 5;
/// Footprint [m] taken when a CAM says its length or width is unavailable: the map format's
/// default conflict footprint (the research vehicle of the paper's group).
pub const UNKNOWN_LENGTH: f64 = 5.1;
pub const UNKNOWN_WIDTH: f64 = 1.89;

/// What a site takes from one CAM, in the site's frame.
#[derive(Debug, Clone, PartialEq)]
pub struct CamStatus {
    /// The station (its id the station id) where it is, its heading, speed and size.
    pub state: RoadUser,
    pub station_type: u8,
    /// When the CAM was made, on the site clock [Unix ms] (from generationDeltaTime, the
    /// TimestampIts modulo 65 536, taken within 32.8 s of the site's `now`).
    pub generated_ms: u64,
    /// The reference position's 95 % confidence semi-axes [m], None where unavailable.
    pub position_confidence: Option<(f64, f64)>,
}

/// Reads a CAM received at site time `now_ms`.
pub fn read_cam(bytes: &[u8], frame: &SiteFrame, now_ms: u64) -> Result<CamStatus, EtsiError> {
    const KIND: &str = "CAM";
    let unusable = |what: &str| EtsiError::Unusable { kind: KIND, what: what.to_string() };
    let cam: pdu::CAM = decode(KIND, bytes)?;
    let p = &cam.cam.cam_parameters;
    let pdu::HighFrequencyContainer::basicVehicleContainerHighFrequency(hf) = &p.high_frequency_container else {
        return Err(unusable("a roadside unit's CAM, not a vehicle's"));
    };
    let r = &p.basic_container.reference_position;
    let g = geodetic(r.latitude.0, r.longitude.0).ok_or_else(|| unusable("reference position unavailable"))?;
    let (x, y) = frame.to_site(g)?;
    let (east, _) = frame.east_at(x, y)?;
    let heading = site_heading(hf.heading.heading_value.0, east).ok_or_else(|| unusable("heading unavailable"))?;
    if hf.speed.speed_value.0 == 16_383 {
        return Err(unusable("speed unavailable"));
    }
    let length = hf.vehicle_length.vehicle_length_value.0;
    let width = hf.vehicle_width.0;
    let axis = |a: u16| (a < 4094).then(|| f64::from(a) / 100.0);
    let e = &r.position_confidence_ellipse;
    let now_its = its_time(now_ms)?;
    Ok(CamStatus {
        state: RoadUser {
            id: cam.header.station_id.0,
            x,
            y,
            heading,
            speed: f64::from(hf.speed.speed_value.0) / 100.0,
            length: if length < 1023 { f64::from(length) / 10.0 } else { UNKNOWN_LENGTH },
            width: if width < 62 { f64::from(width) / 10.0 } else { UNKNOWN_WIDTH },
        },
        station_type: p.basic_container.station_type.0,
        generated_ms: site_time(unwrap_delta_time(cam.cam.generation_delta_time.0, now_its)),
        position_confidence: axis(e.semi_major_confidence.0).zip(axis(e.semi_minor_confidence.0)),
    })
}

/// The TimestampIts nearest to `now_its` whose remainder modulo 65 536 is `delta`.
fn unwrap_delta_time(delta: u16, now_its: u64) -> u64 {
    let base = now_its - now_its % 65_536 + u64::from(delta);
    [base.saturating_sub(65_536), base, base + 65_536]
        .into_iter()
        .min_by_key(|t| t.abs_diff(now_its))
        .expect("three candidates")
}

/// A vehicle's CAM at site time `now_ms` (the simulator's vehicles as standard clients): its
/// centre as the reference position, heading, speed and size; what it does not know
/// (acceleration, curvature, yaw rate, confidences) marked unavailable.
pub fn cam_message(frame: &SiteFrame, user: &RoadUser, station_type: u8, now_ms: u64) -> Result<Vec<u8>, EtsiError> {
    let (lat, lon) = lat_lon(frame.to_geodetic(user.x, user.y)?)?;
    let (east, _) = frame.east_at(user.x, user.y)?;
    let basic = pdu::BasicContainer::new(
        cdd::StationType(station_type),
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
    );
    let hf = pdu::BasicVehicleContainerHighFrequency::new(
        cdd::Heading::new(cdd::HeadingValue(wgs84_heading(user.heading, east)?), cdd::HeadingConfidence(127)),
        cdd::Speed::new(
            cdd::SpeedValue(units("speed", user.speed, 0.01, 0, 16_382, "m/s")? as u16),
            cdd::SpeedConfidence(127),
        ),
        cdd::DriveDirection::forward,
        cdd::VehicleLength::new(
            cdd::VehicleLengthValue(units("length", user.length, 0.1, 1, 1022, "m")? as u16),
            cdd::VehicleLengthConfidenceIndication::unavailable,
        ),
        cdd::VehicleWidth(units("width", user.width, 0.1, 1, 61, "m")? as u8),
        cdd::LongitudinalAcceleration::new(cdd::LongitudinalAccelerationValue(161), cdd::AccelerationConfidence(102)),
        cdd::Curvature::new(cdd::CurvatureValue(1023), cdd::CurvatureConfidence::unavailable),
        cdd::CurvatureCalculationMode::unavailable,
        cdd::YawRate::new(cdd::YawRateValue(32_767), cdd::YawRateConfidence::unavailable),
        None,
        None,
        None,
        None,
        None,
        None,
        None,
    );
    let params =
        pdu::CamParameters::new(basic, pdu::HighFrequencyContainer::basicVehicleContainerHighFrequency(hf), None, None);
    let delta = (its_time(now_ms)? % 65_536) as u16;
    let cam = pdu::CAM::new(
        cdd::ItsPduHeader::new(PROTOCOL_VERSION, MESSAGE_CAM, cdd::StationID(user.id)),
        pdu::CoopAwareness::new(pdu::GenerationDeltaTime(delta), params),
    );
    encode("CAM", &cam)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn delta_time_unwraps_to_the_nearest_wrap() {
        let now = 10 * 65_536 + 100;
        assert_eq!(unwrap_delta_time(90, now), 10 * 65_536 + 90);
        assert_eq!(unwrap_delta_time(65_500, now), 9 * 65_536 + 65_500);
        assert_eq!(unwrap_delta_time(200, 65_400), 65_536 + 200);
    }
}
