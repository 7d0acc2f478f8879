//! The vehicle side of cimkit's edge service, for a CAV stack to embed (the Rust twin of
//! `cimkit.edge.client.Client`): publish the vehicle's status on its own key, receive the
//! maneuvers addressed to it, answer them, and fall back to the priority rules once the service
//! has been silent for longer than the silence timeout (a real-time site re-sends a CAV's
//! maneuver every planning period, so silence means it is gone or cut off).
//!
//! ```no_run
//! use cimkit_edge::client::RoadUser;
//! use cimkit_edge::messages::Answer;
//! use cimkit_vehicle::{ClientConfig, VehicleClient};
//!
//! let client = VehicleClient::connect("tcp/192.0.2.1:7447", 1, 3, ClientConfig::default())?;
//! let me = RoadUser { id: 3, x: 12.0, y: -40.0, heading: 1.57, speed: 8.0, length: 5.1, width: 1.89 };
//! client.publish(1_700_000_000_000, &me, &[(12.0, -30.0), (12.0, -20.0)])?;
//! if let Some(m) = client.maneuver(1_700_000_000_100) {
//!     client.answer(&m, Answer::Accept); // goes out with the next status
//! } // None: drive by the priority rules
//! # Ok::<(), cimkit_vehicle::VehicleError>(())
//! ```
//!
//! Messages are the versioned ASN.1 module of `cimkit-edge` (UPER); key expressions are the
//! service's: `cimkit/site/<site>/status/<station>` out, `cimkit/site/<site>/maneuver/<station>`
//! in. A message on the maneuver key that cannot be read is counted (`dropped`), never raised.

use std::sync::{Arc, Mutex, PoisonError};

use cimkit_edge::client::{read_maneuver, status_message, ClientError, RoadUser};
use cimkit_edge::messages::{Answer, ManeuverContent, ManeuverMessage};
use zenoh::Wait;

pub use cimkit_edge::client::SILENCE_TIMEOUT_MS;

/// The service's key for `part` ("status", "maneuver") of `station` at `site`
/// (`cimkit_edge::client::key`, the layout every client shares).
pub fn key(site: u16, part: &str, station: u32) -> String {
    cimkit_edge::client::key(site, &[part, &station.to_string()])
}

/// Anything the client refuses or the network refuses it.
#[derive(Debug, thiserror::Error)]
pub enum VehicleError {
    #[error(transparent)]
    Message(#[from] ClientError),
    #[error("zenoh: {0}")]
    Network(String),
    #[error("{0}")]
    Config(String),
}

fn network(e: impl std::fmt::Display) -> VehicleError {
    VehicleError::Network(e.to_string())
}

/// The site CA and this vehicle's certificate and key (PEM files, as `scripts/site-ca.sh` makes
/// them): the link is then mutual TLS (`tls/...` endpoints).
#[derive(Debug, Clone)]
pub struct TlsFiles {
    pub ca: String,
    pub cert: String,
    pub key: String,
}

#[derive(Debug, Clone)]
pub struct ClientConfig {
    pub silence_timeout_ms: u64,
    pub tls: Option<TlsFiles>,
}

impl Default for ClientConfig {
    fn default() -> Self {
        Self { silence_timeout_ms: SILENCE_TIMEOUT_MS, tls: None }
    }
}

/// A waypoint as it arrived: (x [m], y [m], earliest arrival, latest arrival [ms, site clock],
/// preceding road user, following road user).
pub type ReceivedWaypoint = (f64, f64, u64, u64, Option<u32>, Option<u32>);

/// A maneuver as it arrived: waypoints as positions [m] with arrival windows [ms, site clock].
#[derive(Debug, Clone, PartialEq)]
pub struct ReceivedManeuver {
    pub maneuver_id: u32,
    pub update_id: u32,
    pub participants: Vec<u32>,
    pub waypoints: Vec<ReceivedWaypoint>,
    pub received_ms: u64,
}

#[derive(Default)]
struct State {
    current: Option<ReceivedManeuver>,
    heard_ms: Option<u64>,
    now_ms: u64,
    response: Option<(u32, u32, Answer)>,
    dropped: u64,
}

impl State {
    /// Takes one message off the maneuver key: a newer revision replaces the held one, a
    /// termination or withdrawal ends it, an older revision arriving late is ignored, and so is
    /// the end of a maneuver it no longer holds (a planner sends a withdrawal in several cycles).
    fn receive(&mut self, station: u32, bytes: &[u8]) {
        let m: ManeuverMessage = match read_maneuver(bytes) {
            Ok(m) => m,
            Err(_) => {
                self.dropped += 1;
                return;
            }
        };
        if m.target_station.0 != station {
            return;
        }
        self.heard_ms = Some(self.now_ms);
        let (id, update) = (m.maneuver_id.0, m.update_id.0);
        if self.current.as_ref().is_some_and(|old| old.maneuver_id == id && old.update_id > update) {
            return;
        }
        let ends = !matches!(&m.content, ManeuverContent::Waypoints(w) if !w.0.is_empty());
        if ends && self.current.as_ref().is_some_and(|old| old.maneuver_id != id) {
            return;
        }
        self.current = match &m.content {
            ManeuverContent::Waypoints(w) if !w.0.is_empty() => Some(ReceivedManeuver {
                maneuver_id: id,
                update_id: update,
                participants: m.participants.iter().map(|p| p.0).collect(),
                waypoints: w
                    .0
                    .iter()
                    .map(|p| {
                        let (x, y) = (f64::from(p.position.x.0) / 100.0, f64::from(p.position.y.0) / 100.0);
                        (x, y, p.min_arrival.0, p.max_arrival.0, p.preceding.map(|s| s.0), p.following.map(|s| s.0))
                    })
                    .collect(),
                received_ms: self.now_ms,
            }),
            _ => None,
        };
    }
}

fn zenoh_config(endpoint: &str, tls: Option<&TlsFiles>) -> Result<zenoh::Config, VehicleError> {
    let mut c = zenoh::Config::default();
    let json = |v: &str| format!("{v:?}"); // a JSON string: Rust's debug quoting of plain paths
    let set = |c: &mut zenoh::Config, k: &str, v: String| c.insert_json5(k, &v).map_err(network);
    set(&mut c, "mode", json("peer"))?;
    set(&mut c, "scouting/multicast/enabled", "false".into())?;
    set(&mut c, "connect/endpoints", format!("[{}]", json(endpoint)))?;
    if let Some(t) = tls {
        let link = format!(
            "{{root_ca_certificate: {}, enable_mtls: true, listen_certificate: {c}, listen_private_key: {k}, \
             connect_certificate: {c}, connect_private_key: {k}}}",
            json(&t.ca),
            c = json(&t.cert),
            k = json(&t.key),
        );
        set(&mut c, "transport/link/tls", link)?;
    }
    Ok(c)
}

/// One CAV's link to the service.
pub struct VehicleClient {
    site: u16,
    station: u32,
    silence_timeout_ms: u64,
    state: Arc<Mutex<State>>,
    session: zenoh::Session,
    _subscriber: zenoh::pubsub::Subscriber<()>,
}

impl VehicleClient {
    /// Opens a zenoh session to `endpoint` (e.g. `tcp/<edge>:7447`, `tls/<edge>:7448`) and
    /// listens for the maneuvers of `station` at `site`.
    pub fn connect(endpoint: &str, site: u16, station: u32, config: ClientConfig) -> Result<Self, VehicleError> {
        if config.tls.is_some() != endpoint.starts_with("tls/") {
            return Err(VehicleError::Config(format!(
                "endpoint {endpoint}: TLS files go with a tls/ endpoint, and a tls/ endpoint needs them"
            )));
        }
        let session = zenoh::open(zenoh_config(endpoint, config.tls.as_ref())?).wait().map_err(network)?;
        let state = Arc::new(Mutex::new(State::default()));
        let heard = state.clone();
        let subscriber = session
            .declare_subscriber(key(site, "maneuver", station))
            .callback(move |sample| {
                let bytes = sample.payload().to_bytes();
                heard.lock().unwrap_or_else(PoisonError::into_inner).receive(station, &bytes);
            })
            .wait()
            .map_err(network)?;
        Ok(Self {
            site,
            station,
            silence_timeout_ms: config.silence_timeout_ms,
            state,
            session,
            _subscriber: subscriber,
        })
    }

    fn state(&self) -> std::sync::MutexGuard<'_, State> {
        self.state.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// The vehicle's status at `now_ms` (site clock) [m, rad, m/s], with its desired route
    /// ahead as waypoints and the answer given since the last status.
    pub fn publish(&self, now_ms: u64, me: &RoadUser, route: &[(f64, f64)]) -> Result<(), VehicleError> {
        if me.id != self.station {
            return Err(VehicleError::Config(format!("station {} cannot speak for station {}", self.station, me.id)));
        }
        let response = {
            let mut s = self.state();
            s.now_ms = now_ms;
            s.response.take()
        };
        let message = status_message(self.site, now_ms, me, true, route, response)?;
        self.session.put(key(self.site, "status", self.station), message).wait().map_err(network)
    }

    /// The maneuver to follow at `now_ms`: None when there is none, it was withdrawn or
    /// terminated, or the service has been silent for longer than the silence timeout (then:
    /// priority rules).
    pub fn maneuver(&self, now_ms: u64) -> Option<ReceivedManeuver> {
        let s = self.state();
        match s.heard_ms {
            Some(heard) if now_ms.saturating_sub(heard) <= self.silence_timeout_ms => s.current.clone(),
            _ => None,
        }
    }

    /// Accept, reject or keep pending `m`: sent with the next status.
    pub fn answer(&self, m: &ReceivedManeuver, answer: Answer) {
        self.state().response = Some((m.maneuver_id, m.update_id, answer));
    }

    /// Messages on this station's maneuver key that could not be read.
    pub fn dropped(&self) -> u64 {
        self.state().dropped
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use cimkit_edge::codec::encode;
    use cimkit_edge::messages::{
        Body, Coordinate, EdgeMessage, ManeuverId, Position, ProtocolVersion, SiteId, StationId, TimestampMs, Waypoint,
        Waypoints, PROTOCOL_VERSION,
    };

    fn message(id: u32, update: u32, waypoints: usize) -> Vec<u8> {
        let w = Waypoint {
            position: Position { x: Coordinate(100), y: Coordinate(200) },
            min_arrival: TimestampMs(1_000),
            max_arrival: TimestampMs(9_000),
            preceding: Some(StationId(2)),
            following: None,
        };
        let m = ManeuverMessage {
            target_station: StationId(1),
            maneuver_id: ManeuverId(id),
            update_id: ManeuverId(update),
            participants: vec![StationId(1), StationId(2)],
            content: ManeuverContent::Waypoints(Waypoints(vec![w; waypoints])),
        };
        let body = Body::Maneuver(m);
        encode(&EdgeMessage {
            version: ProtocolVersion(PROTOCOL_VERSION),
            site: SiteId(1),
            timestamp: TimestampMs(0),
            body,
        })
        .unwrap()
    }

    #[test]
    fn a_withdrawal_ends_only_the_maneuver_it_names() {
        let mut st = State::default();
        st.receive(1, &message(7, 0, 1));
        st.receive(1, &message(7, 1, 0)); // withdrawn
        assert!(st.current.is_none());
        st.receive(1, &message(8, 0, 1)); // a new maneuver
        st.receive(1, &message(7, 2, 0)); // the withdrawal of 7 sent again
        assert_eq!(st.current.as_ref().map(|m| m.maneuver_id), Some(8), "the new maneuver stays");
        st.receive(1, &message(8, 1, 0));
        assert!(st.current.is_none(), "its own withdrawal ends it");
    }
}
