//! One junction's edge service, without a transport: it takes the messages that arrive
//! (perceived objects from the infrastructure, statuses from the CAVs), keeps the newest word
//! of each road user, builds the environment model each planning cycle, runs the planner
//! (`opt` or `rl`, the core's) and answers with one maneuver message per constrained CAV. It
//! counts what it did and what it dropped, and why. A transport (zenoh, a socket, a test)
//! hands it bytes and sends what it returns.
//!
//! The environment model of a cycle: every CAV by its latest status (with the route its
//! desired waypoints lie on), every other road user the perception sees as an HDV (route
//! unknown). Perceived objects are known by sender and the sender's id; an object that matches
//! a status is that vehicle, and sightings of one vehicle by several sensors are one road user
//! (`association`). What has not been heard of for `stale_after` is left out, and a message
//! older than what is already known of the same road user (out of order) is dropped.
//!
//! Besides cimkit's own module a site reads the standard's messages (`etsi`) once it knows its
//! frame on the earth (`frame`): a CPM's objects join the perceived objects, a CAM gives a
//! station's state and, joined by station id with the station's own status (its route, its
//! answer), the newer of the two states is the one planned on; a station heard of only by CAMs
//! is a connected human-driven vehicle.

use std::collections::{BTreeMap, HashMap, VecDeque};
use std::sync::Arc;
use std::time::Instant;

use cimkit_core::driver::DriverModel;
use cimkit_core::edge::{EmVehicle, Maneuver};
use cimkit_core::map::MapTables;
use cimkit_core::opt::{OptConfig, OptPlanner};
use cimkit_core::rl::planner::RlPlanner;
use cimkit_core::rl::policy::Policy;

use crate::association::{Identity, ObjectKey, Sighting, Tracks};
use crate::codec::{decode, encode, MessageError};
use crate::convert::{em_from_cam, em_from_object, em_from_status, maneuver_message, Clock};
use crate::etsi::cam::{read_cam, CamStatus};
use crate::etsi::cpm::read_cpm;
use crate::etsi::geo::SiteFrame;
use crate::etsi::{self, EtsiError, MESSAGE_CAM, MESSAGE_CPM};
use crate::messages::{
    Body, EdgeMessage, PerceivedObject, ProtocolVersion, SiteId, StationType, TimestampMs, VehicleStatus,
    PROTOCOL_VERSION,
};

/// A route is a CAV's when its desired waypoints lie this close to the route's centerline [m].
pub const ROUTE_MATCH_DISTANCE: f64 = 3.0;
/// Default `Site::retention` [s]: ten times the default `stale_after`.
pub const RETENTION: f64 = 10.0;
/// Default `Site::future_tolerance` [s].
pub const FUTURE_TOLERANCE: f64 = 1.0;

/// Which of the core's planners a site runs.
pub enum SitePlanner {
    Opt(Box<OptPlanner>),
    Rl { planner: Box<RlPlanner>, policy: Box<Policy>, horizon: f64 },
}

impl SitePlanner {
    /// The paper's planners with the shipped driver model (and policy).
    pub fn opt(map: Arc<MapTables>) -> Self {
        SitePlanner::Opt(Box::new(
            OptPlanner::new(map, DriverModel::builtin(), OptConfig::default()).expect("the default config is valid"),
        ))
    }

    pub fn rl(map: Arc<MapTables>) -> Self {
        SitePlanner::Rl {
            planner: Box::new(RlPlanner::new(map, DriverModel::builtin())),
            policy: Box::new(Policy::builtin()),
            horizon: cimkit_core::rl::planner::HORIZON,
        }
    }

    fn plan(&mut self, em: &[EmVehicle], t: f64) -> Result<Vec<Maneuver>, cimkit_core::Error> {
        match self {
            SitePlanner::Opt(p) => p.plan(em, t),
            SitePlanner::Rl { planner, policy, horizon } => planner.plan(policy, em, t, *horizon).map(|(m, _report)| m),
        }
    }
}

/// How many of the latest planning cycles the planning-time quantiles are taken over: a site
/// that runs for weeks keeps a window, not every cycle.
pub const PLANNING_WINDOW: usize = 1000;

/// What a site did, for `cimkit serve --stats` and the fault tests.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Stats {
    pub messages_in: u64,
    pub messages_out: u64,
    pub cycles: u64,
    /// Wall-clock time of each of the last `PLANNING_WINDOW` planning cycles [s].
    pub planning_seconds: VecDeque<f64>,
    /// Road users forgotten after `Site::retention` without a word.
    pub forgotten: u64,
    /// Messages dropped, by reason (`MessageError::reason`, and `other_site`, `stale`,
    /// `future`, `not_for_the_service`, `plan_failed`; for the standard's messages
    /// `EtsiError::reason`, `no_site_frame` and a CPM's refused objects' reasons).
    pub dropped: BTreeMap<&'static str, u64>,
}

impl Stats {
    fn drop(&mut self, reason: &'static str) {
        *self.dropped.entry(reason).or_default() += 1;
    }

    fn planned(&mut self, seconds: f64) {
        if self.planning_seconds.len() == PLANNING_WINDOW {
            self.planning_seconds.pop_front();
        }
        self.planning_seconds.push_back(seconds);
    }

    /// The planning time at quantile q in [0, 1] over the window [s] (None before the first
    /// cycle).
    pub fn planning_quantile(&self, q: f64) -> Option<f64> {
        let mut t: Vec<f64> = self.planning_seconds.iter().copied().collect();
        if t.is_empty() {
            return None;
        }
        t.sort_by(f64::total_cmp);
        Some(t[((t.len() - 1) as f64 * q.clamp(0.0, 1.0)).round() as usize])
    }
}

/// A CAV's position and desired waypoints ([0.01 m]) and the route they were matched to.
type RouteMatch = (Vec<(i32, i32)>, Option<usize>);

pub struct Site {
    pub site: u16,
    map: Arc<MapTables>,
    planner: SitePlanner,
    pub clock: Clock,
    /// Road users not heard of for this long are left out of the environment model [s].
    pub stale_after: f64,
    /// Road users not heard of for this long are forgotten with all they left (status, object,
    /// route match) [s]: what a site holds, and walks each cycle, is the traffic of the last
    /// `retention` seconds however long it runs. At least `stale_after`.
    pub retention: f64,
    /// A word stamped more than this far ahead of the site's clock is refused and counted
    /// (`future`) [s]: one wrong clock can neither lock a road user out (its later, correct
    /// words would be older) nor move the site's clock (`latest`).
    pub future_tolerance: f64,
    /// Each connected vehicle's latest status, with its time (site clock).
    statuses: HashMap<u32, (TimestampMs, VehicleStatus)>,
    /// Where the site's frame lies on the earth: needed to read CAMs and CPMs (None: they are
    /// dropped as `no_site_frame`).
    pub frame: Option<SiteFrame>,
    /// Each station's latest CAM (its time is `generated_ms`, site clock).
    cams: HashMap<u32, CamStatus>,
    /// Each perceived object's latest sighting, by sender and the sender's id for it.
    objects: HashMap<ObjectKey, PerceivedObject>,
    /// The road-user ids the objects were given (`association`).
    tracks: Tracks,
    /// The route each CAV's desired waypoints were matched to, with the waypoints matched.
    routes: HashMap<u32, RouteMatch>,
    pub stats: Stats,
}

impl Site {
    pub fn new(site: u16, map: Arc<MapTables>, planner: SitePlanner, clock: Clock) -> Self {
        Self {
            site,
            map,
            planner,
            clock,
            stale_after: 1.0,
            retention: RETENTION,
            future_tolerance: FUTURE_TOLERANCE,
            statuses: HashMap::new(),
            frame: None,
            cams: HashMap::new(),
            objects: HashMap::new(),
            tracks: Tracks::default(),
            routes: HashMap::new(),
            stats: Stats::default(),
        }
    }

    /// Takes one message off the wire at site time `now`, cimkit's own or (by its ITS PDU
    /// header) a CAM or CPM; what cannot be used is counted and dropped.
    pub fn receive(&mut self, bytes: &[u8], now: TimestampMs) {
        self.receive_as(bytes, now, None);
    }

    /// `receive` of a message that came on station `station`'s own key: a vehicle status or a
    /// CAM that speaks for another station is dropped as `wrong_station` (with the service's
    /// access rules a station may put only on its own key; this keeps it from speaking for
    /// another station there).
    pub fn receive_from(&mut self, bytes: &[u8], now: TimestampMs, station: u32) {
        self.receive_as(bytes, now, Some(station));
    }

    fn receive_as(&mut self, bytes: &[u8], now: TimestampMs, station: Option<u32>) {
        if etsi::is_its_pdu(bytes) {
            return self.receive_etsi_as(bytes, now, station);
        }
        self.stats.messages_in += 1;
        match decode(bytes) {
            Ok(EdgeMessage { body: Body::VehicleStatus(ref s), .. })
                if station.is_some_and(|id| id != s.station_id.0) =>
            {
                self.stats.drop("wrong_station")
            }
            Ok(m) => self.ingest(m, now),
            Err(e) => self.stats.drop(e.reason()),
        }
    }

    /// Takes one ETSI message (CAM or CPM, UPER, bare or in a GeoNetworking packet with its BTP
    /// header) at site time `now`; what cannot be used is counted and dropped.
    pub fn receive_etsi(&mut self, bytes: &[u8], now: TimestampMs) {
        self.receive_etsi_as(bytes, now, None);
    }

    /// `receive_etsi`, a CAM refused as `wrong_station` unless from `station` (where given).
    fn receive_etsi_as(&mut self, bytes: &[u8], now: TimestampMs, station: Option<u32>) {
        self.stats.messages_in += 1;
        if let Err(e) = etsi::without_gn_btp(bytes).and_then(|pdu| self.ingest_etsi(pdu, now, station)) {
            self.stats.drop(e.reason());
        }
    }

    fn ingest_etsi(&mut self, bytes: &[u8], now: TimestampMs, station: Option<u32>) -> Result<(), EtsiError> {
        let (version, message_id, sender) = etsi::header(bytes)?;
        if message_id == MESSAGE_CAM && station.is_some_and(|id| id != sender) {
            self.stats.drop("wrong_station");
            return Ok(());
        }
        let Some(frame) = self.frame else {
            self.stats.drop("no_site_frame");
            return Ok(());
        };
        let latest_allowed = now.0.saturating_add((self.future_tolerance.max(0.0) * 1e3) as u64);
        match (version, message_id) {
            (etsi::PROTOCOL_VERSION, MESSAGE_CAM) => {
                let cam = read_cam(bytes, &frame, now.0)?;
                if cam.generated_ms > latest_allowed {
                    self.stats.drop("future");
                } else if self.cams.get(&cam.state.id).is_some_and(|known| cam.generated_ms < known.generated_ms) {
                    self.stats.drop("stale");
                } else {
                    self.cams.insert(cam.state.id, cam);
                }
            }
            (etsi::PROTOCOL_VERSION, MESSAGE_CPM) => {
                let report = read_cpm(bytes, &frame)?;
                for reason in report.refused {
                    self.stats.drop(reason);
                }
                self.take_objects(report.sender, report.objects, latest_allowed);
            }
            _ => return Err(EtsiError::Unsupported { message_id, version }),
        }
        Ok(())
    }

    /// Keeps each object's newest sighting, known by (sender, the sender's id for it).
    fn take_objects(&mut self, sender: u32, objects: Vec<PerceivedObject>, latest_allowed: u64) {
        for o in objects {
            let key = (sender, o.object_id.0);
            if o.measured.0 > latest_allowed {
                self.stats.drop("future");
                continue;
            }
            if self.objects.get(&key).is_some_and(|known| o.measured < known.measured) {
                continue; // an older sighting adds nothing
            }
            self.objects.insert(key, o);
        }
    }

    /// Takes one decoded message at site time `now`.
    pub fn ingest(&mut self, m: EdgeMessage, now: TimestampMs) {
        if m.site.0 != self.site {
            return self.stats.drop("other_site");
        }
        let latest_allowed = now.0.saturating_add((self.future_tolerance.max(0.0) * 1e3) as u64);
        match m.body {
            Body::VehicleStatus(s) => {
                let id = s.station_id.0;
                if m.timestamp.0 > latest_allowed {
                    return self.stats.drop("future");
                }
                if self.statuses.get(&id).is_some_and(|(known, _)| m.timestamp < *known) {
                    return self.stats.drop("stale");
                }
                self.statuses.insert(id, (m.timestamp, s));
            }
            Body::EnvironmentModel(em) => {
                if m.timestamp.0 > latest_allowed {
                    return self.stats.drop("future");
                }
                self.take_objects(em.sender.0, em.objects, latest_allowed);
            }
            Body::Maneuver(_) => self.stats.drop("not_for_the_service"),
        }
    }

    /// Forgets every road user not heard of within `retention` of `now`, with all it left.
    fn forget_before(&mut self, now: TimestampMs) {
        let keep_ms = (self.retention.max(self.stale_after).max(0.0) * 1e3) as u64;
        let cutoff = TimestampMs(now.0.saturating_sub(keep_ms));
        let before = self.known();
        self.statuses.retain(|id, (t, _)| {
            let keep = *t >= cutoff;
            if !keep {
                self.routes.remove(id);
            }
            keep
        });
        self.cams.retain(|_, c| c.generated_ms >= cutoff.0);
        self.objects.retain(|key, o| {
            let keep = o.measured >= cutoff;
            if !keep {
                self.tracks.forget(key);
            }
            keep
        });
        self.stats.forgotten += (before - self.known()) as u64;
    }

    /// How many statuses, CAMs and perceived objects the site holds (heard of within
    /// `retention`).
    pub fn known(&self) -> usize {
        self.statuses.len() + self.cams.len() + self.objects.len()
    }

    /// The latest site time any road user was heard of at (0 before the first): a client whose
    /// clock starts later is heard as newer.
    pub fn latest(&self) -> TimestampMs {
        let statuses = self.statuses.values().map(|(t, _)| *t);
        let cams = self.cams.values().map(|c| TimestampMs(c.generated_ms));
        statuses.chain(cams).chain(self.objects.values().map(|o| o.measured)).max().unwrap_or(TimestampMs(0))
    }

    /// The route a CAV's desired waypoints (and its position) lie on, if one is close enough.
    fn route_of(&mut self, s: &VehicleStatus) -> Option<usize> {
        let key: Vec<(i32, i32)> =
            std::iter::once(&s.position).chain(&s.desired_route).map(|p| (p.x.0, p.y.0)).collect();
        if let Some((known, route)) = self.routes.get(&s.station_id.0) {
            if *known == key {
                return *route;
            }
        }
        let map = &self.map.map;
        let mean_distance = |r: usize| {
            let d: f64 = key
                .iter()
                .map(|&(x, y)| {
                    map.project_on_route(r, f64::from(x) / 100.0, f64::from(y) / 100.0, None)
                        .map_or(f64::INFINITY, |p| p.distance)
                })
                .sum();
            d / key.len() as f64
        };
        // The route matched before while it still fits: past a merge two routes share the lane,
        // and only where the vehicle came from tells them apart.
        let before = self.routes.get(&s.station_id.0).and_then(|(_, r)| *r);
        let best = match before.filter(|&r| mean_distance(r) < ROUTE_MATCH_DISTANCE) {
            Some(r) => Some(r),
            None => (0..map.routes.len())
                .map(|r| (r, mean_distance(r)))
                .filter(|&(_, d)| d < ROUTE_MATCH_DISTANCE)
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .map(|(r, _)| r),
        };
        self.routes.insert(s.station_id.0, (key, best));
        best
    }

    /// The environment model at site time `now` (what was heard of within `stale_after`).
    pub fn environment_model(&mut self, now: TimestampMs) -> Vec<EmVehicle> {
        self.environment_model_within(now, self.stale_after)
    }

    /// The environment model of what was heard of within `fresh` seconds of `now` (0: only
    /// what was stamped `now`, a lock-step cycle's complete picture).
    pub fn environment_model_within(&mut self, now: TimestampMs, fresh: f64) -> Vec<EmVehicle> {
        self.forget_before(now);
        let fresh_ms = (fresh.max(0.0) * 1e3) as u64;
        let fresh = |t: TimestampMs| now.0.saturating_sub(t.0) <= fresh_ms;
        let mut statuses: Vec<u32> = self.statuses.iter().filter(|(_, (t, _))| fresh(*t)).map(|(&id, _)| id).collect();
        statuses.extend(self.cams.values().filter(|c| fresh(TimestampMs(c.generated_ms))).map(|c| c.state.id));
        statuses.sort_unstable();
        statuses.dedup();
        let mut objects: Vec<ObjectKey> =
            self.objects.iter().filter(|(_, o)| fresh(o.measured)).map(|(&k, _)| k).collect();
        objects.sort_unstable();
        let mut em: Vec<EmVehicle> = Vec::new();
        let mut sightings = Vec::new();
        for &id in &statuses {
            let status = self.statuses.get(&id).filter(|(t, _)| fresh(*t)).cloned();
            let cam = self.cams.get(&id).filter(|c| fresh(TimestampMs(c.generated_ms))).cloned();
            let (t, v) = match (status, cam) {
                (Some((t, s)), cam) => {
                    let cav = s.station_type == StationType::ConnectedAutomatedVehicle;
                    let route = if cav { self.route_of(&s) } else { None };
                    let v = em_from_status(&s, route);
                    // The newer word on where the vehicle is (a CAM, its state message, on a tie);
                    // the status alone says where it goes.
                    match cam.filter(|c| c.generated_ms >= t.0) {
                        Some(c) => {
                            (TimestampMs(c.generated_ms), EmVehicle { cav: v.cav, route: v.route, ..em_from_cam(&c) })
                        }
                        None => (t, v),
                    }
                }
                (None, Some(c)) => (TimestampMs(c.generated_ms), em_from_cam(&c)),
                (None, None) => unreachable!("a listed station has a fresh status or CAM"),
            };
            let (vx, vy) = (v.speed * v.heading.cos(), v.speed * v.heading.sin());
            sightings.push((id, Sighting { x: v.x, y: v.y, vx, vy, t_ms: t.0 }));
            em.push(v);
        }
        let seen: Vec<(ObjectKey, Sighting)> = objects
            .iter()
            .map(|k| {
                let o = &self.objects[k];
                let v = em_from_object(o);
                let (vx, vy) = (f64::from(o.velocity_x.0) / 100.0, f64::from(o.velocity_y.0) / 100.0);
                (*k, Sighting { x: v.x, y: v.y, vx, vy, t_ms: o.measured.0 })
            })
            .collect();
        // One entry per road user only the perception sees: its newest sighting.
        let mut newest: BTreeMap<u32, &PerceivedObject> = BTreeMap::new();
        for (k, identity) in objects.iter().zip(self.tracks.associate(&sightings, &seen)) {
            if let Identity::Track(id) = identity {
                let o = &self.objects[k];
                if newest.get(&id).is_none_or(|n| o.measured > n.measured) {
                    newest.insert(id, o);
                }
            }
        }
        em.extend(newest.into_iter().map(|(id, o)| EmVehicle { id, ..em_from_object(o) }));
        em.sort_by_key(|v| v.id);
        em
    }

    /// One planning cycle at site time `now`: the maneuver messages to send, encoded, each with
    /// the station it is for.
    pub fn plan(&mut self, now: TimestampMs) -> Vec<(u32, Vec<u8>)> {
        self.plan_within(now, self.stale_after)
    }

    /// `plan` on the road users heard of within `fresh` seconds of `now` (see
    /// `environment_model_within`).
    pub fn plan_within(&mut self, now: TimestampMs, fresh: f64) -> Vec<(u32, Vec<u8>)> {
        let started = Instant::now();
        let em = self.environment_model_within(now, fresh);
        let t = self.clock.seconds(now);
        let maneuvers = match self.planner.plan(&em, t) {
            Ok(m) => m,
            Err(_) => {
                self.stats.drop("plan_failed");
                Vec::new()
            }
        };
        let route: HashMap<u32, usize> = em.iter().filter_map(|v| Some((v.id, v.route?))).collect();
        let mut out = Vec::new();
        for m in maneuvers {
            let Some(&r) = route.get(&m.vehicle) else { continue };
            let mut participants: Vec<u32> =
                std::iter::once(m.vehicle).chain(m.preceding()).chain(m.following()).collect();
            participants.sort_unstable();
            participants.dedup();
            let message = maneuver_message(&self.map, r, &m, &participants, self.clock).map(|body| EdgeMessage {
                version: ProtocolVersion(PROTOCOL_VERSION),
                site: SiteId(self.site),
                timestamp: now,
                body: Body::Maneuver(body),
            });
            match message.map_err(|e| MessageError::Unencodable(e.to_string())).and_then(|m| encode(&m)) {
                Ok(bytes) => out.push((m.vehicle, bytes)),
                Err(e) => self.stats.drop(e.reason()),
            }
        }
        self.stats.cycles += 1;
        self.stats.messages_out += out.len() as u64;
        self.stats.planned(started.elapsed().as_secs_f64());
        out
    }
}
