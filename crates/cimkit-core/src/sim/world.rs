//! The world: vehicles as one array per field, a fixed 50 ms step, spawning and leaving,
//! collision events between oriented boxes, maneuvers delivered after a latency, and a record of
//! every step. Deterministic: same map, spawns, config and seed give bit-identical runs.

use std::sync::Arc;

use crate::map::geometry::{OrientedBox, Vec2};

use super::cav::CavState;
use super::hdv::HdvState;
use super::interaction::{perceive, GapJudgement, Obstacle, Placement, YieldMemory, VIEW_DISTANCE};
use super::params::{CavParams, HdvParams, HumanDriver, VehicleKind, DT, HDV_LENGTH, HDV_WIDTH, HUMAN_MARGIN};
use super::rng::Rng;
use super::state::{check_spawns, Event, EventKind, Outcome, Record, VehicleSpawn, Vehicles};
use super::vehicle_model::{control, SingleTrack};
use crate::edge::Maneuver;
use crate::error::{Error, QueryError};
use crate::map::profile::RouteTable;
use crate::map::MapTables;

#[derive(Debug, Clone, PartialEq)]
pub struct SimConfig {
    pub seed: u64,
    /// Simulated time after which a run is cut off as a timeout [s].
    pub t_max: f64,
    pub cav: CavParams,
    /// The planner-to-CAV link [s] (the pilot site's 5G, 15 ms); a planner's own latency is
    /// added per submission (`World::submit_maneuvers`).
    pub comm_latency: f64,
    pub record: bool,
    /// How the human drivers decide at the junction, and the predictive driver's mean margin [s].
    pub human_driver: HumanDriver,
    pub human_margin: f64,
}

impl SimConfig {
    /// The CAV times a run may set: the follow time after a vehicle let go first, and the
    /// arrival gap a CAV needs before a prioritized vehicle. uulm-mrm/tpl gives an accepted gap
    /// up below 3 s; a shorter arrival gap is given up below itself.
    pub fn with_cav_times(mut self, follow_time: f64, arrival_gap: f64) -> Self {
        self.cav.follow_time = follow_time;
        self.cav.arrival_gap = arrival_gap;
        self.cav.abort_gap = CavParams::default().abort_gap.min(arrival_gap);
        self
    }

    /// Refuses a cut-off, latency or CAV time out of range.
    pub fn validate(&self) -> Result<(), Error> {
        let c = &self.cav;
        for (name, v) in [("follow_time", c.follow_time), ("arrival_gap", c.arrival_gap), ("abort_gap", c.abort_gap)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::Config(format!("{name} must be a finite time >= 0 s, not {v}")));
            }
        }
        if c.abort_gap > c.arrival_gap {
            return Err(Error::Config(format!(
                "abort_gap ({} s) must not exceed arrival_gap ({} s)",
                c.abort_gap, c.arrival_gap
            )));
        }
        if !(self.t_max.is_finite() && self.t_max > 0.0) {
            return Err(Error::Config(format!("t_max must be a finite time > 0 s, got {}", self.t_max)));
        }
        if !(self.human_margin.is_finite() && self.human_margin > 0.0) {
            return Err(Error::Config(format!("human_margin must be a finite time > 0 s, got {}", self.human_margin)));
        }
        if !(self.comm_latency.is_finite() && self.comm_latency >= 0.0) {
            return Err(Error::Config(format!("comm_latency must be a finite time >= 0 s, got {}", self.comm_latency)));
        }
        Ok(())
    }
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            seed: 0,
            t_max: 120.0,
            cav: CavParams::default(),
            comm_latency: 0.015,
            record: true,
            human_driver: HumanDriver::default(),
            human_margin: HUMAN_MARGIN,
        }
    }
}

#[derive(Debug, Clone)]
enum Model {
    Hdv(Box<HdvState>),
    Cav(Box<CavState>),
    /// Driven by another simulator (co-simulation): its state comes only from `World::sync`;
    /// the world neither moves it nor lets it perceive, but everyone else sees it.
    External,
}

/// How far a synced pose may lie from its vehicle's route before it is refused [m].
pub const SYNC_OFF_ROUTE: f64 = 3.0;

/// Arc length of pose (x, y) on `table`'s route, by projection from a nearby guess `s`.
fn project_near(table: &RouteTable, mut s: f64, x: f64, y: f64) -> f64 {
    for _ in 0..2 {
        let (px, py, ph) = table.pose(s);
        s += (x - px) * ph.cos() + (y - py) * ph.sin();
    }
    s
}

/// Braking a later-entering vehicle must be able to stop with behind the one ahead [m/s^2].
pub const SPAWN_DECEL: f64 = 3.0;

pub struct World {
    /// Shared: many worlds (runs, training environments) use one precomputed map.
    pub map: Arc<MapTables>,
    pub config: SimConfig,
    pub t: f64,
    pub steps: u64,
    pub vehicles: Vehicles,
    models: Vec<Model>,
    memory: Vec<YieldMemory>,
    pending: Vec<VehicleSpawn>,
    maneuvers_in_flight: Vec<(f64, Maneuver)>,
    /// Later entries wait for `insert` (another simulator decides when they enter).
    external_entries: bool,
    pub events: Vec<Event>,
    pub record: Record,
    colliding: Vec<(u32, u32)>,
    obstacles: Vec<Obstacle>,
    /// Reused buffers of the step: placement, the collision sweep.
    placement: Placement,
    sweep: Vec<usize>,
    candidate_pairs: Vec<(usize, usize)>,
    boxes: Vec<OrientedBox>,
    extents: Vec<[f64; 4]>,
    /// This step's accelerations and steering angles.
    controls: (Vec<f64>, Vec<f64>),
    pub outcome: Outcome,
}

impl World {
    pub fn new(map: impl Into<Arc<MapTables>>, config: SimConfig, spawns: Vec<VehicleSpawn>) -> Result<Self, Error> {
        let map = map.into();
        config.validate()?;
        check_spawns(&map, &spawns)?;
        let mut pending = spawns;
        pending.sort_by(|a, b| a.t_spawn.total_cmp(&b.t_spawn).then(a.id.cmp(&b.id)));
        let mut w = Self {
            map,
            config,
            t: 0.0,
            steps: 0,
            vehicles: Vehicles::default(),
            models: Vec::new(),
            memory: Vec::new(),
            pending,
            maneuvers_in_flight: Vec::new(),
            external_entries: false,
            events: Vec::new(),
            record: Record::default(),
            colliding: Vec::new(),
            obstacles: Vec::new(),
            placement: Placement::default(),
            sweep: Vec::new(),
            candidate_pairs: Vec::new(),
            boxes: Vec::new(),
            extents: Vec::new(),
            controls: (Vec::new(), Vec::new()),
            outcome: Outcome::Running,
        };
        w.spawn_due();
        Ok(w)
    }

    /// Vehicles that enter later (continuous traffic) wait until their start is free.
    fn spawn_due(&mut self) {
        let mut k = 0;
        while k < self.pending.len() {
            let sp = &self.pending[k];
            if sp.t_spawn > self.t + 1e-9 {
                break;
            }
            if sp.t_spawn > 0.0 && (self.external_entries || self.start_blocked(sp)) {
                k += 1; // continuous traffic: wait until the start is free (or for `insert`)
                continue;
            }
            self.spawn(k);
        }
    }

    /// Whether a vehicle's start is taken: an overlap, or no room to stop behind whoever is ahead
    /// on the same lanes (braking at SPAWN_DECEL from the spawn speed, with a car length to spare).
    fn start_blocked(&self, sp: &VehicleSpawn) -> bool {
        let (len, wid) = self.size_of(sp.kind);
        let (x, y, h) = self.map.tables[sp.route].pose(sp.s);
        let spot = OrientedBox::new(Vec2::new(x, y), h, len + 2.0, wid);
        let route = self.map.map.route(sp.route);
        let room = sp.speed * sp.speed / (2.0 * SPAWN_DECEL) + len + 2.0;
        (0..self.vehicles.len()).any(|j| {
            let at = self.map.map.route(self.vehicles.route[j]).locate(self.vehicles.s[j]);
            spot.overlaps(&self.box_of(j))
                || route.arc_length_of(at.lane, at.lane_s).is_some_and(|sj| sj > sp.s - len && sj < sp.s + room)
        })
    }

    /// Later entries (t_spawn > 0) wait for `insert` instead of entering by the world's own rule:
    /// co-simulation, where the other simulator decides when a vehicle enters.
    pub fn enter_externally(&mut self) {
        self.external_entries = true;
    }

    /// The waiting vehicle `id` enters now, at its start.
    pub fn insert(&mut self, id: u32) -> Result<(), Error> {
        let k = self
            .pending
            .iter()
            .position(|sp| sp.id == id)
            .ok_or_else(|| QueryError::Invalid(format!("no vehicle {id} is waiting to enter")))?;
        self.spawn(k);
        Ok(())
    }

    fn size_of(&self, kind: VehicleKind) -> (f64, f64) {
        match kind {
            VehicleKind::Hdv => (HDV_LENGTH, HDV_WIDTH),
            VehicleKind::Cav => (self.config.cav.length, self.config.cav.width),
        }
    }

    fn spawn(&mut self, k: usize) {
        let sp = self.pending.remove(k);
        let (len, wid) = self.size_of(sp.kind);
        let table = &self.map.tables[sp.route];
        let (x, y, h) = table.pose(sp.s);
        let rng = Rng::derive(self.config.seed, u64::from(sp.id));
        let route = self.map.map.route(sp.route);
        let model = match sp.kind {
            VehicleKind::Hdv => {
                let mut r = rng.clone();
                let (human, margin) = (self.config.human_driver, self.config.human_margin);
                let params = HdvParams::sample(&mut r, self.map.major[sp.route], route.turn, human, margin);
                Model::Hdv(Box::new(HdvState::new(params, table, r, human)))
            }
            VehicleKind::Cav => Model::Cav(Box::new(CavState::new(
                SingleTrack::new(x, y, h, sp.speed, &self.config.cav),
                table,
                &self.config.cav,
            ))),
        };
        let v = &mut self.vehicles;
        v.id.push(sp.id);
        v.kind.push(sp.kind);
        v.route.push(sp.route);
        v.s.push(sp.s);
        v.v.push(sp.speed);
        v.a.push(0.0);
        v.x.push(x);
        v.y.push(y);
        v.heading.push(h);
        v.length.push(len);
        v.width.push(wid);
        v.collided.push(false);
        self.models.push(model);
        self.memory.push(YieldMemory::default());
        self.events.push(Event { t: self.t, vehicle: sp.id, kind: EventKind::Spawned });
    }

    pub fn box_of(&self, i: usize) -> OrientedBox {
        let v = &self.vehicles;
        OrientedBox::new(Vec2::new(v.x[i], v.y[i]), v.heading[i], v.length[i], v.width[i])
    }

    /// Commands CAV `id`'s acceleration from now on (None: back to its own planner).
    pub fn command(&mut self, id: u32, accel: Option<f64>) -> Result<(), Error> {
        let i = self.index_of(id).ok_or(QueryError::UnknownVehicle(id))?;
        match &mut self.models[i] {
            Model::Cav(c) => {
                c.command = accel;
                Ok(())
            }
            Model::Hdv(_) | Model::External => Err(QueryError::Invalid(format!(
                "vehicle {id} is an HDV or driven by another simulator: only the world's CAVs take commands"
            ))
            .into()),
        }
    }

    /// Hands vehicle `id` to another simulator: from now on its state comes only from `sync`.
    pub fn drive_externally(&mut self, id: u32) -> Result<(), Error> {
        let i = self.index_of(id).ok_or(QueryError::UnknownVehicle(id))?;
        self.models[i] = Model::External;
        Ok(())
    }

    /// Sets vehicle `id`'s pose, speed and acceleration as another simulator has them; its arc
    /// length comes from projecting the pose onto its route near the last one. A CAV the world
    /// still drives takes the pose and speed into its vehicle model and plans on from there.
    pub fn sync(&mut self, id: u32, (x, y, heading): (f64, f64, f64), speed: f64, accel: f64) -> Result<(), Error> {
        let i = self.index_of(id).ok_or(QueryError::UnknownVehicle(id))?;
        for (what, value) in [("x", x), ("y", y), ("heading", heading), ("speed", speed), ("acceleration", accel)] {
            if !value.is_finite() {
                return Err(QueryError::NonFinite { what, value }.into());
            }
        }
        if speed < 0.0 {
            return Err(QueryError::Invalid(format!("vehicle {id}: speed {speed} m/s is negative")).into());
        }
        let route = self.vehicles.route[i];
        let table = &self.map.tables[route];
        let s = project_near(table, self.vehicles.s[i], x, y);
        let (px, py, _) = table.pose(s);
        let off = (x - px).hypot(y - py);
        if off > SYNC_OFF_ROUTE {
            return Err(QueryError::Invalid(format!(
                "vehicle {id} at ({x:.2}, {y:.2}) is {off:.2} m off its route {} (at most {SYNC_OFF_ROUTE} m)",
                self.map.map.route(route).id
            ))
            .into());
        }
        let v = &mut self.vehicles;
        (v.x[i], v.y[i], v.heading[i], v.s[i], v.v[i], v.a[i]) = (x, y, heading, s, speed, accel);
        if let Model::Cav(c) = &mut self.models[i] {
            c.car.sync(x, y, heading, speed);
        }
        Ok(())
    }

    /// Takes vehicle `id` out of the world (it left the other simulator).
    pub fn remove_vehicle(&mut self, id: u32) -> Result<(), Error> {
        let i = self.index_of(id).ok_or(QueryError::UnknownVehicle(id))?;
        self.events.push(Event { t: self.t, vehicle: id, kind: EventKind::Left });
        self.vehicles.remove(i);
        self.models.remove(i);
        self.memory.remove(i);
        Ok(())
    }

    pub fn index_of(&self, id: u32) -> Option<usize> {
        self.vehicles.id.iter().position(|&v| v == id)
    }

    /// Hands maneuvers to the link; each reaches its CAV after `comm_latency`.
    pub fn submit_maneuvers(&mut self, maneuvers: Vec<Maneuver>, extra_latency: f64) {
        let at = self.t + self.config.comm_latency + extra_latency.max(0.0);
        self.maneuvers_in_flight.extend(maneuvers.into_iter().map(|m| (at, m)));
    }

    fn deliver_maneuvers(&mut self) {
        let now = self.t + 1e-9;
        let (due, later): (Vec<_>, Vec<_>) =
            std::mem::take(&mut self.maneuvers_in_flight).into_iter().partition(|(at, _)| *at <= now);
        self.maneuvers_in_flight = later;
        for (_, m) in due {
            let reject = |reason: String| EventKind::ManeuverRejected { maneuver_id: m.maneuver_id, reason };
            let verdict = match self.index_of(m.vehicle) {
                None => Err(reject(format!("unknown vehicle {}", m.vehicle))),
                Some(i) if self.vehicles.kind[i] != VehicleKind::Cav => {
                    Err(reject(format!("vehicle {} is not a CAV", m.vehicle)))
                }
                Some(i) => m.validate().map_err(|e| reject(e.to_string())).and_then(|_| {
                    for other in m.following() {
                        match self.index_of(other) {
                            Some(j) if self.vehicles.kind[j] == VehicleKind::Hdv => {
                                return Err(reject(format!("a CAV may not take priority over HDV {other}")))
                            }
                            _ => {}
                        }
                    }
                    Ok(i)
                }),
            };
            match verdict {
                Ok(i) => {
                    self.events.push(Event {
                        t: self.t,
                        vehicle: m.vehicle,
                        kind: EventKind::ManeuverReceived { maneuver_id: m.maneuver_id, update_id: m.update_id },
                    });
                    if let Model::Cav(c) = &mut self.models[i] {
                        if m.is_withdrawal() {
                            if c.maneuver.as_ref().is_some_and(|old| old.maneuver_id == m.maneuver_id) {
                                c.maneuver = None;
                                c.next_plan = self.t;
                            }
                            continue;
                        }
                        let newer = c
                            .maneuver
                            .as_ref()
                            .is_none_or(|old| old.maneuver_id != m.maneuver_id || old.update_id <= m.update_id);
                        if newer {
                            c.maneuver = Some(m);
                            c.next_plan = self.t; // replan now
                        }
                    }
                }
                Err(kind) => self.events.push(Event { t: self.t, vehicle: m.vehicle, kind }),
            }
        }
    }

    /// Advances one step of `DT`.
    pub fn step(&mut self) {
        if self.outcome != Outcome::Running {
            return;
        }
        self.deliver_maneuvers();
        let n = self.vehicles.len();
        let mut place = std::mem::take(&mut self.placement);
        place.refresh(&self.map, &self.vehicles);
        place.load_waits(&self.vehicles, &self.memory);
        let (mut accel, mut steer) = std::mem::take(&mut self.controls);
        accel.clear();
        accel.resize(n, 0.0);
        steer.clear();
        steer.resize(n, 0.0);
        let cav_params = self.config.cav;
        for i in 0..n {
            let judge = match &self.models[i] {
                Model::External => continue,
                Model::Hdv(h) => GapJudgement {
                    accel: h.params.accel,
                    safety_time: h.params.margin,
                    follow_time: h.params.margin,
                    // The predictive driver has no critical gap: its margin to the prediction decides.
                    critical_gap: if h.predictive { 0.0 } else { h.critical_gap() },
                    arrival_gap: 0.0,
                    abort_gap: 0.0,
                    must_follow: [None; 2],
                    goes_before: [None; 2],
                    planned_braking: 0.0,
                },
                Model::Cav(c) => {
                    let (mut pre, mut fol) = ([None; 2], [None; 2]);
                    if let Some(m) = &c.maneuver {
                        for (k, id) in m.preceding().take(2).enumerate() {
                            pre[k] = Some(id);
                        }
                        for (k, id) in m.following().take(2).enumerate() {
                            fol[k] = Some(id);
                        }
                    }
                    GapJudgement {
                        accel: cav_params.crossing_accel,
                        safety_time: cav_params.safety_time,
                        follow_time: cav_params.follow_time,
                        critical_gap: 0.0,
                        arrival_gap: cav_params.arrival_gap,
                        abort_gap: cav_params.abort_gap,
                        must_follow: pre,
                        goes_before: fol,
                        planned_braking: -cav_params.accel_min,
                    }
                }
            };
            perceive(&self.map, &self.vehicles, &mut place, i, &judge, &mut self.memory[i], &mut self.obstacles);
            let route = self.vehicles.route[i];
            let table = &self.map.tables[route];
            let (s, v) = (self.vehicles.s[i], self.vehicles.v[i]);
            match &mut self.models[i] {
                Model::Hdv(h) => {
                    let occluded = !self.map.major[route] && s + 0.5 * self.vehicles.length[i] < -VIEW_DISTANCE;
                    h.waited = if self.memory[i].waiting && v < 0.5 { h.waited + DT } else { h.waited };
                    accel[i] = h.accel(table, s, v, self.vehicles.length[i], occluded, &self.obstacles);
                }
                Model::External => {}
                Model::Cav(c) if c.command.is_some() => {
                    let a = c.command.unwrap();
                    (accel[i], steer[i]) = control(&c.car, s, a, v, table, &c.kappa_ff, &cav_params);
                }
                Model::Cav(c) => {
                    if !c.replan(table, self.t, s, &self.obstacles, &cav_params) {
                        let id = c.maneuver.take().map_or(0, |m| m.maneuver_id);
                        self.events.push(Event {
                            t: self.t,
                            vehicle: self.vehicles.id[i],
                            kind: EventKind::ManeuverInfeasible { maneuver_id: id },
                        });
                        c.replan(table, self.t, s, &self.obstacles, &cav_params);
                    }
                    let (a_plan, v_plan) = c.plan.at(self.t);
                    (accel[i], steer[i]) = control(&c.car, s, a_plan, v_plan, table, &c.kappa_ff, &cav_params);
                }
            }
        }
        self.placement = place;
        self.integrate(&accel, &steer);
        self.controls = (accel, steer);
        self.t = (self.steps + 1) as f64 * DT;
        self.steps += 1;
        self.detect_collisions();
        if self.config.record {
            self.record_step();
        }
        self.remove_departed();
        self.spawn_due();
        if self.vehicles.is_empty() && self.pending.is_empty() {
            self.outcome = Outcome::Completed;
        } else if self.t >= self.config.t_max - 1e-9 {
            self.outcome = Outcome::TimedOut;
            for &id in &self.vehicles.id {
                self.events.push(Event { t: self.t, vehicle: id, kind: EventKind::Timeout });
            }
        }
    }

    fn integrate(&mut self, accel: &[f64], steer: &[f64]) {
        let cav_params = self.config.cav;
        for i in 0..self.vehicles.len() {
            let table = &self.map.tables[self.vehicles.route[i]];
            let v = &mut self.vehicles;
            match &mut self.models[i] {
                Model::External => {}
                Model::Hdv(_) => {
                    let a = accel[i];
                    let dv = (a * DT).max(-v.v[i]);
                    v.s[i] += (v.v[i] + 0.5 * dv) * DT;
                    v.v[i] += dv;
                    v.a[i] = dv / DT;
                    (v.x[i], v.y[i], v.heading[i]) = table.pose(v.s[i]);
                }
                Model::Cav(c) => {
                    c.car.step(accel[i], steer[i], &cav_params);
                    // Arc length by projecting the new pose onto the route near the old one.
                    v.s[i] = project_near(table, v.s[i] + c.car.v * DT, c.car.x, c.car.y);
                    v.v[i] = c.car.v;
                    v.a[i] = c.car.a;
                    (v.x[i], v.y[i], v.heading[i]) = (c.car.x, c.car.y, c.car.heading);
                }
            }
        }
    }

    fn detect_collisions(&mut self) {
        let n = self.vehicles.len();
        let mut boxes = std::mem::take(&mut self.boxes);
        boxes.clear();
        boxes.extend((0..n).map(|i| self.box_of(i)));
        // Sweep and prune: only boxes whose circumscribed extents overlap in x and y can touch.
        // The candidate pairs are then tested in (i, j) order, so events come as before.
        let extent = &mut self.extents;
        extent.clear();
        extent.extend(boxes.iter().map(|b| {
            let r = 0.5 * (b.length * b.length + b.width * b.width).sqrt() + 1e-9;
            [b.center.x - r, b.center.x + r, b.center.y - r, b.center.y + r]
        }));
        let order = &mut self.sweep;
        order.clear();
        order.extend(0..n);
        order.sort_unstable_by(|&a, &b| extent[a][0].total_cmp(&extent[b][0]));
        let pairs = &mut self.candidate_pairs;
        pairs.clear();
        for (k, &i) in order.iter().enumerate() {
            for &j in &order[k + 1..] {
                if extent[j][0] > extent[i][1] {
                    break;
                }
                if extent[j][2] <= extent[i][3] && extent[i][2] <= extent[j][3] {
                    pairs.push((i.min(j), i.max(j)));
                }
            }
        }
        pairs.sort_unstable();
        let mut now = Vec::new();
        for &(i, j) in pairs.iter() {
            {
                if boxes[i].overlaps(&boxes[j]) {
                    let (a, b) = (self.vehicles.id[i], self.vehicles.id[j]);
                    let pair = (a.min(b), a.max(b));
                    now.push(pair);
                    if !self.colliding.contains(&pair) {
                        self.vehicles.collided[i] = true;
                        self.vehicles.collided[j] = true;
                        self.events.push(Event {
                            t: self.t,
                            vehicle: pair.0,
                            kind: EventKind::Collision { other: pair.1 },
                        });
                    }
                }
            }
        }
        self.colliding = now;
        self.boxes = boxes;
    }

    fn record_step(&mut self) {
        let (v, r) = (&self.vehicles, &mut self.record);
        for i in 0..v.len() {
            r.t.push(self.t);
            r.id.push(v.id[i]);
            r.x.push(v.x[i]);
            r.y.push(v.y[i]);
            r.heading.push(v.heading[i]);
            r.speed.push(v.v[i]);
            r.accel.push(v.a[i]);
            r.route.push(v.route[i] as u32);
            r.s.push(v.s[i]);
            r.kind.push(v.kind[i]);
            r.length.push(v.length[i]);
            r.width.push(v.width[i]);
        }
    }

    fn remove_departed(&mut self) {
        let mut i = 0;
        while i < self.vehicles.len() {
            if self.vehicles.s[i] >= self.map.leave_s[self.vehicles.route[i]] {
                self.events.push(Event { t: self.t, vehicle: self.vehicles.id[i], kind: EventKind::Left });
                self.vehicles.remove(i);
                self.models.remove(i);
                self.memory.remove(i);
            } else {
                i += 1;
            }
        }
    }

    /// Steps until the run ends or `t_until` is reached.
    pub fn run_until(&mut self, t_until: f64) -> Outcome {
        while self.outcome == Outcome::Running && self.t < t_until - 1e-9 {
            self.step();
        }
        self.outcome
    }

    pub fn run(&mut self) -> Outcome {
        self.run_until(f64::INFINITY)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::builder::JunctionParams;
    use crate::map::builtin::ulm_lehr;
    use crate::Map;

    /// `per_arm` vehicles on each approach, every `spacing` m from 60 m out, routes and kinds
    /// taken in turn, a few entering later.
    fn traffic(map: &Map, per_arm: usize, spacing: f64) -> Vec<VehicleSpawn> {
        let mut out = Vec::new();
        for arm in 0..map.arms.len() {
            let routes: Vec<usize> = (0..map.routes.len()).filter(|&r| map.routes[r].from_arm == arm).collect();
            for k in 0..per_arm {
                let id = out.len() as u32;
                out.push(VehicleSpawn {
                    id,
                    route: routes[k % routes.len()],
                    s: -60.0 - spacing * (k % 4) as f64,
                    speed: 8.0,
                    kind: if id.is_multiple_of(3) { VehicleKind::Cav } else { VehicleKind::Hdv },
                    t_spawn: 4.0 * (k / 4) as f64,
                });
            }
        }
        out
    }

    /// The pair loop of `perceive` looks only at the vehicles that can matter this step; a run
    /// that looks at everyone is bit for bit the same (HDVs and CAVs, queues, later entries).
    #[test]
    fn looking_only_at_the_vehicles_that_can_matter_changes_nothing() {
        let mut four_way = JunctionParams::four_way([0.0, 90.0, 180.0, 270.0], 13.9);
        four_way.arm_length = 300.0;
        let four_way = Map::build(four_way.build_spec().unwrap()).unwrap();
        let ulm = ulm_lehr();
        let mut cases = vec![(four_way, 20, 14.0, 1)];
        for seed in 1..=4 {
            cases.extend([(ulm.clone(), 8, 14.0, seed), (ulm.clone(), 8, 30.0, seed)]);
        }
        let mut cases: Vec<(Map, Vec<VehicleSpawn>, u64)> = cases
            .into_iter()
            .map(|(map, per_arm, spacing, seed)| (map.clone(), traffic(&map, per_arm, spacing), seed))
            .collect();
        // At each conflict, one who must yield has stopped inside the zone, and one with the
        // right of way comes up to it (it waits: the rarest reason to look at someone).
        for c in &ulm.conflicts {
            let priority = if c.yielding == c.route_a { c.route_b } else { c.route_a };
            let at = |r: usize| c.zone_on(r).unwrap()[0];
            let spawn = |id: u32, route: usize, s: f64, speed: f64| VehicleSpawn {
                id,
                route,
                s,
                speed,
                kind: VehicleKind::Hdv,
                t_spawn: 0.0,
            };
            cases.push((
                ulm.clone(),
                vec![spawn(0, c.yielding, at(c.yielding) + 0.5, 0.0), spawn(1, priority, at(priority) - 30.0, 8.0)],
                1,
            ));
        }
        for (map, spawns, seed) in cases {
            let tables = Arc::new(MapTables::new(map));
            let run = |everyone: bool| {
                let config = SimConfig { t_max: 60.0, seed, ..SimConfig::default() };
                let mut w = World::new(tables.clone(), config, spawns.clone()).unwrap();
                w.placement.everyone = everyone;
                w.run();
                (w.record, w.events)
            };
            let (relevant, all) = (run(false), run(true));
            assert!(relevant == all, "the runs differ");
        }
    }
}
