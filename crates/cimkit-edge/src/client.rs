//! What a client of the service sends and reads, from SI values: a vehicle's status, the
//! perception's objects, a maneuver addressed to a vehicle; and the framing of one planning
//! cycle's messages into one payload (a lock-step client sends a cycle's words at once and gets
//! the cycle's maneuvers back at once).

use crate::codec::{decode, encode, MessageError, MAX_MESSAGE_BYTES};
use crate::convert::{dimension, heading, position, speed, ConvertError};
use crate::messages::{
    Answer, Body, EdgeMessage, EnvironmentModelInput, ManeuverId, ManeuverMessage, ManeuverResponse, ObjectClass,
    PerceivedObject, ProtocolVersion, SiteId, StationId, StationType, TimestampMs, VehicleStatus, VelocityComponent,
    PROTOCOL_VERSION,
};

/// Where every key expression of the service starts: `cimkit/site/<site>/<part>[/<station>]`.
pub const KEY_PREFIX: &str = "cimkit/site";

/// [ms] without a word from the service after which a CAV drops its maneuver and drives by
/// the priority rules (five opt periods; a real-time site re-sends every period).
pub const SILENCE_TIMEOUT_MS: u64 = 1000;

/// The service's key expression for `parts` of `site`: `key(1, &["status", "3"])` is
/// `cimkit/site/1/status/3`. The one definition of the key layout, for every client language.
pub fn key(site: u16, parts: &[&str]) -> String {
    let mut out = format!("{KEY_PREFIX}/{site}");
    for p in parts {
        out.push('/');
        out.push_str(p);
    }
    out
}

/// A message that could not be made or read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ClientError {
    #[error(transparent)]
    Convert(#[from] ConvertError),
    #[error(transparent)]
    Message(#[from] MessageError),
    #[error("{0}")]
    Frame(String),
}

/// One road user as a client describes it [m, rad, m/s].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RoadUser {
    pub id: u32,
    pub x: f64,
    pub y: f64,
    pub heading: f64,
    pub speed: f64,
    pub length: f64,
    pub width: f64,
}

fn wrap(site: u16, now: u64, body: Body) -> Result<Vec<u8>, ClientError> {
    Ok(encode(&EdgeMessage {
        version: ProtocolVersion(PROTOCOL_VERSION),
        site: SiteId(site),
        timestamp: TimestampMs(now),
        body,
    })?)
}

/// A vehicle's answer to a maneuver: (maneuver id, update id, the answer).
pub type Response = (u32, u32, Answer);

/// A vehicle's status: automated or not, with its desired route as waypoints [m], and its
/// answer to the maneuver it was sent, if any.
pub fn status_message(
    site: u16,
    now_ms: u64,
    v: &RoadUser,
    automated: bool,
    route: &[(f64, f64)],
    response: Option<Response>,
) -> Result<Vec<u8>, ClientError> {
    wrap(site, now_ms, Body::VehicleStatus(status(v, automated, route, response)?))
}

/// A vehicle's status as `status_message` sends it.
pub fn status(
    v: &RoadUser,
    automated: bool,
    route: &[(f64, f64)],
    response: Option<Response>,
) -> Result<VehicleStatus, ConvertError> {
    Ok(VehicleStatus {
        station_id: StationId(v.id),
        station_type: if automated { StationType::ConnectedAutomatedVehicle } else { StationType::ConnectedVehicle },
        position: position(v.x, v.y)?,
        heading: heading(v.heading)?,
        speed: speed(v.speed)?,
        length: dimension("length", v.length)?,
        width: dimension("width", v.width)?,
        desired_route: route.iter().take(128).map(|&(x, y)| position(x, y)).collect::<Result<_, _>>()?,
        response: response.map(|(m, u, answer)| ManeuverResponse {
            maneuver_id: ManeuverId(m),
            update_id: ManeuverId(u),
            answer,
        }),
    })
}

/// The perception's report: every road user as a perceived car, measured now.
pub fn objects_message(site: u16, now_ms: u64, sender: u32, users: &[RoadUser]) -> Result<Vec<u8>, ClientError> {
    let objects = users.iter().map(|u| object(u, now_ms)).collect::<Result<Vec<_>, ConvertError>>()?;
    wrap(site, now_ms, Body::EnvironmentModel(EnvironmentModelInput { sender: StationId(sender), objects }))
}

/// A road user as `objects_message` reports it: a car, measured at `now_ms`.
pub fn object(u: &RoadUser, now_ms: u64) -> Result<PerceivedObject, ConvertError> {
    let velocity = |field: &'static str, v: f64| -> Result<VelocityComponent, ConvertError> {
        if !v.is_finite() {
            return Err(ConvertError::NonFinite { field, value: v });
        }
        let c = (v * 100.0).round();
        if !(-16_383.0..=16_383.0).contains(&c) {
            return Err(ConvertError::OutOfRange { field, value: v, min: -163.83, max: 163.83, unit: "m/s" });
        }
        Ok(VelocityComponent(c as i16))
    };
    Ok(PerceivedObject {
        object_id: StationId(u.id),
        class: ObjectClass::Car,
        position: position(u.x, u.y)?,
        velocity_x: velocity("velocity_x", u.speed * u.heading.cos())?,
        velocity_y: velocity("velocity_y", u.speed * u.heading.sin())?,
        heading: heading(u.heading)?,
        length: dimension("length", u.length)?,
        width: dimension("width", u.width)?,
        covariance: None,
        measured: TimestampMs(now_ms),
    })
}

/// A received maneuver message (anything else is refused).
pub fn read_maneuver(bytes: &[u8]) -> Result<ManeuverMessage, ClientError> {
    match decode(bytes)?.body {
        Body::Maneuver(m) => Ok(m),
        _ => Err(ClientError::Frame("not a maneuver message".into())),
    }
}

/// Messages back to back, each behind its length (u32, little endian).
pub fn frame(messages: &[Vec<u8>]) -> Vec<u8> {
    let mut out = Vec::with_capacity(messages.iter().map(|m| m.len() + 4).sum());
    for m in messages {
        out.extend_from_slice(&(m.len() as u32).to_le_bytes());
        out.extend_from_slice(m);
    }
    out
}

/// The messages of a framed payload; a length beyond the payload or the message limit is an
/// error, naming where.
pub fn unframe(payload: &[u8]) -> Result<Vec<&[u8]>, ClientError> {
    let mut out = Vec::new();
    let mut at = 0;
    while at < payload.len() {
        let Some(head) = payload.get(at..at + 4) else {
            return Err(ClientError::Frame(format!("frame header cut off at byte {at}")));
        };
        let n = u32::from_le_bytes([head[0], head[1], head[2], head[3]]) as usize;
        if n > MAX_MESSAGE_BYTES || at + 4 + n > payload.len() {
            return Err(ClientError::Frame(format!(
                "frame at byte {at} claims {n} bytes of {} left",
                payload.len() - at - 4
            )));
        }
        out.push(&payload[at + 4..at + 4 + n]);
        at += 4 + n;
    }
    Ok(out)
}
