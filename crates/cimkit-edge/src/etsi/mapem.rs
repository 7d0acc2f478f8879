//! The junction as a MAPEM (TS 103 301 V2.2.1, the MapData of SAE J2735 / ETSI DSRC) and back.
//!
//! Out: one IntersectionGeometry whose reference point is the centre of the junction's stop
//! lines; every approach lane an ingress lane (its nodes from the stop line upstream, as the
//! standard orders them), every exit lane an egress lane (from the junction outward), node
//! offsets east and north of the previous node [cm]; each lane's speed limit and width on its
//! first node; a minor arm's ingress lanes and their connections marked `yieldAllwaysRequired`
//! (the signal-less priority); each route a connection from its approach lane to its exit lane
//! with its maneuver (straight, left, right). The standard has no lanes inside the junction:
//! cimkit's junction lanes go as vehicle lanes with no approach, which each connection names
//! by its `connectionID` (a cimkit convention; other readers see ordinary connections).
//! Lane names carry cimkit's ids as `ARM:LANE` (ingress and egress) or `LANE`.
//!
//! In: lanes and connections back into a map, junction lanes from the connections' named lanes
//! or, where a MAPEM has none (anyone else's), drawn as a cubic Bezier along the two lanes'
//! headings; an arm per approach id (named by the lanes, else `A<id>`), minor when its ingress
//! lanes yield, major otherwise.

use std::collections::{BTreeMap, HashMap};

use c_its_parser::standards::cdd_2_2_1::etsi_its_cdd as cdd;
use c_its_parser::standards::dsrc_2_2_1::etsi_its_dsrc as dsrc;
use c_its_parser::standards::mapem_2_2_1::mapem_pdu_descriptions::MAPEM;
use cimkit_core::map::spec::{ArmSpec, Georeference, LaneKind, LaneSpec, MapSpec, Rank, RouteSpec, FORMAT, VERSION};

use super::geo::{Geodetic, SiteFrame};
use super::{decode, encode, geodetic, lat_lon, EtsiError, MESSAGE_MAPEM, PROTOCOL_VERSION};

const KIND: &str = "MAPEM";
/// AllowedManeuvers bits (J2735).
const STRAIGHT: usize = 0;
const LEFT: usize = 1;
const RIGHT: usize = 2;
const YIELD_ALWAYS: usize = 8;
/// LaneDirection bits.
const INGRESS: usize = 0;
const EGRESS: usize = 1;
/// A turn of more than this [deg] between approach and exit is a left or right maneuver.
const STRAIGHT_WITHIN_DEG: f64 = 30.0;
/// Velocity's unit [m/s].
const VELOCITY_UNIT: f64 = 0.02;

fn unusable(what: impl Into<String>) -> EtsiError {
    EtsiError::Unusable { kind: KIND, what: what.into() }
}

fn heading_at(points: &[[f64; 2]], end: bool) -> f64 {
    let (a, b) = if end { (points[points.len() - 2], points[points.len() - 1]) } else { (points[0], points[1]) };
    (b[1] - a[1]).atan2(b[0] - a[0])
}

fn maneuver_bit(turn: f64) -> usize {
    let deg = cimkit_core::map::geometry::wrap_angle(turn).to_degrees();
    if deg > STRAIGHT_WITHIN_DEG {
        LEFT
    } else if deg < -STRAIGHT_WITHIN_DEG {
        RIGHT
    } else {
        STRAIGHT
    }
}

fn bits<const N: usize>(set: &[usize]) -> rasn_its::types::FixedBitString<N> {
    let mut b = rasn_its::types::FixedBitString::<N>::ZERO;
    for &i in set {
        b.set(i, true);
    }
    b
}

fn name(text: &str) -> Result<dsrc::DescriptiveName, EtsiError> {
    let t: String = text.chars().take(63).collect();
    rasn_its::types::Ia5String::try_from(t)
        .map(dsrc::DescriptiveName)
        .map_err(|_| unusable(format!("name '{text}' is not ASCII")))
}

/// The smallest node offset that holds (dx, dy) [cm].
fn offset(dx: i64, dy: i64) -> Result<dsrc::NodeOffsetPointXY, EtsiError> {
    let m = dx.abs().max(dy.abs());
    let (x, y) = (dx as i16, dy as i16);
    Ok(match m {
        0..=511 => dsrc::NodeOffsetPointXY::node_XY1(dsrc::NodeXY20b::new(dsrc::OffsetB10(x), dsrc::OffsetB10(y))),
        512..=1023 => dsrc::NodeOffsetPointXY::node_XY2(dsrc::NodeXY22b::new(dsrc::OffsetB11(x), dsrc::OffsetB11(y))),
        1024..=2047 => dsrc::NodeOffsetPointXY::node_XY3(dsrc::NodeXY24b::new(dsrc::OffsetB12(x), dsrc::OffsetB12(y))),
        2048..=4095 => dsrc::NodeOffsetPointXY::node_XY4(dsrc::NodeXY26b::new(dsrc::OffsetB13(x), dsrc::OffsetB13(y))),
        4096..=8191 => dsrc::NodeOffsetPointXY::node_XY5(dsrc::NodeXY28b::new(dsrc::OffsetB14(x), dsrc::OffsetB14(y))),
        8192..=32767 => dsrc::NodeOffsetPointXY::node_XY6(dsrc::NodeXY32b::new(dsrc::OffsetB16(x), dsrc::OffsetB16(y))),
        _ => return Err(unusable(format!("node offset ({dx}, {dy}) cm is beyond 327 m"))),
    })
}

/// The map as a MAPEM of intersection `id`, its geometry placed on the earth by `frame`.
pub fn map_to_mapem(spec: &MapSpec, frame: &SiteFrame, id: u16) -> Result<Vec<u8>, EtsiError> {
    let junction: Vec<&LaneSpec> = spec.lanes.iter().filter(|l| l.kind == LaneKind::Junction).collect();
    let starts: Vec<[f64; 2]> = junction.iter().map(|l| l.points[0]).collect();
    if starts.is_empty() {
        return Err(unusable("the map has no junction lanes"));
    }
    let centre = [
        starts.iter().map(|p| p[0]).sum::<f64>() / starts.len() as f64,
        starts.iter().map(|p| p[1]).sum::<f64>() / starts.len() as f64,
    ];
    let reference = frame.to_geodetic(centre[0], centre[1])?;
    let (ref_lat, ref_lon) = lat_lon(reference)?;
    let enu = SiteFrame::Tangent { reference, orientation: 0.0 };
    let minor: Vec<&str> = spec.arms.iter().filter(|a| a.rank == Rank::Minor).map(|a| a.id.as_str()).collect();
    let approach_of: HashMap<&str, u8> =
        spec.arms.iter().enumerate().map(|(k, a)| (a.id.as_str(), k as u8 + 1)).collect();
    if spec.arms.len() > 15 {
        return Err(unusable(format!("{} arms, a MAPEM's approach ids go to 15", spec.arms.len())));
    }
    let lane_id: HashMap<&str, u8> = spec.lanes.iter().enumerate().map(|(k, l)| (l.id.as_str(), k as u8 + 1)).collect();
    if spec.lanes.len() > 255 {
        return Err(unusable(format!("{} lanes, a MAPEM holds 255", spec.lanes.len())));
    }
    let widths: Vec<i64> = spec.lanes.iter().map(|l| ((l.width_left + l.width_right) * 100.0).round() as i64).collect();
    let default_width = *widths.iter().min().expect("a map has lanes");
    let by_id: HashMap<&str, &LaneSpec> = spec.lanes.iter().map(|l| (l.id.as_str(), l)).collect();
    let mut lanes = Vec::new();
    for (k, l) in spec.lanes.iter().enumerate() {
        let yields = l.kind == LaneKind::Approach && l.arm.as_deref().is_some_and(|a| minor.contains(&a));
        let mut points = l.points.clone();
        if l.kind == LaneKind::Approach {
            points.reverse(); // ingress nodes start at the stop line
        }
        let mut nodes = Vec::with_capacity(points.len());
        let mut last = (0i64, 0i64);
        for (j, p) in points.iter().enumerate() {
            let g = frame.to_geodetic(p[0], p[1])?;
            let (e, n) = enu.to_site(g)?;
            let at = ((e * 100.0).round() as i64, (n * 100.0).round() as i64);
            let attributes = (j == 0).then(|| {
                let speed = (l.speed_limit / VELOCITY_UNIT).round().clamp(0.0, 8191.0) as u16;
                dsrc::NodeAttributeSetXY::new(
                    None,
                    None,
                    None,
                    Some(dsrc::LaneDataAttributeList(vec![dsrc::LaneDataAttribute::speedLimits(
                        dsrc::SpeedLimitList(vec![dsrc::RegulatorySpeedLimit::new(
                            dsrc::SpeedLimitType::vehicleMaxSpeed,
                            dsrc::Velocity(speed),
                        )]),
                    )])),
                    Some(dsrc::OffsetB10((widths[k] - default_width).clamp(-511, 511) as i16)),
                    None,
                    None,
                )
            });
            nodes.push(dsrc::NodeXY::new(offset(at.0 - last.0, at.1 - last.1)?, attributes));
            last = at;
        }
        let mut connections = Vec::new();
        if l.kind == LaneKind::Approach {
            for r in spec.routes.iter().filter(|r| r.lanes.first() == Some(&l.id)) {
                let (Some(exit), Some(through)) = (r.lanes.last(), r.lanes.get(1)) else { continue };
                let turn = heading_at(&by_id[exit.as_str()].points, false) - heading_at(&l.points, true);
                let mut set = vec![maneuver_bit(turn)];
                if yields {
                    set.push(YIELD_ALWAYS);
                }
                let via = (r.lanes.len() == 3).then(|| dsrc::LaneConnectionID(lane_id[through.as_str()]));
                connections.push(dsrc::Connection::new(
                    dsrc::ConnectingLane::new(
                        dsrc::LaneID(lane_id[exit.as_str()]),
                        Some(dsrc::AllowedManeuvers(bits(&set))),
                    ),
                    None,
                    None,
                    None,
                    via,
                ));
            }
        }
        let (direction, ingress, egress): (&[usize], _, _) = match l.kind {
            LaneKind::Approach => (&[INGRESS], l.arm.as_deref().map(|a| dsrc::ApproachID(approach_of[a])), None),
            LaneKind::Exit => (&[EGRESS], None, l.arm.as_deref().map(|a| dsrc::ApproachID(approach_of[a]))),
            LaneKind::Junction => (&[INGRESS, EGRESS], None, None),
        };
        let label = match &l.arm {
            Some(arm) => format!("{arm}:{}", l.id),
            None => l.id.clone(),
        };
        let mut allowed: Vec<usize> = Vec::new();
        for c in &connections {
            if let Some(m) = &c.connecting_lane.maneuver {
                allowed.extend(m.0.iter_ones().filter(|&b| b < 12));
            }
        }
        allowed.sort_unstable();
        allowed.dedup();
        lanes.push(dsrc::GenericLane::new(
            dsrc::LaneID(k as u8 + 1),
            Some(name(&label)?),
            ingress,
            egress,
            dsrc::LaneAttributes::new(
                dsrc::LaneDirection(bits(direction)),
                dsrc::LaneSharing(bits(&[])),
                dsrc::LaneTypeAttributes::vehicle(dsrc::LaneAttributesVehicle(rasn_its::types::BitString::repeat(
                    false, 8,
                ))),
                None,
            ),
            (!allowed.is_empty()).then(|| dsrc::AllowedManeuvers(bits(&allowed))),
            dsrc::NodeListXY::nodes(dsrc::NodeSetXY(nodes)),
            (!connections.is_empty()).then_some(dsrc::ConnectsToList(connections)),
            None,
            None,
        ));
    }
    let geometry = dsrc::IntersectionGeometry::new(
        Some(name(&spec.name)?),
        dsrc::IntersectionReferenceID::new(None, dsrc::IntersectionID(id)),
        dsrc::MsgCount(0),
        dsrc::Position3D::new(cdd::Latitude(ref_lat), cdd::Longitude(ref_lon), None, None),
        Some(dsrc::LaneWidth(default_width.clamp(0, 32767) as u16)),
        None,
        dsrc::LaneList(lanes),
        None,
        None,
    );
    let map = dsrc::MapData::new(
        None,
        dsrc::MsgCount(0),
        Some(dsrc::LayerType::intersectionData),
        None,
        Some(dsrc::IntersectionGeometryList(vec![geometry])),
        None,
        None,
        None,
        None,
    );
    let header = cdd::ItsPduHeader::new(
        cdd::OrdinalNumber1B(PROTOCOL_VERSION),
        cdd::MessageId(MESSAGE_MAPEM),
        cdd::StationId(u32::from(id)),
    );
    encode(KIND, &MAPEM::new(header, map))
}

/// One lane as read: its id, name, approach (ingress or egress), nodes in the site frame in
/// driving direction, width, speed limit, connections (egress lane, maneuver bits, via lane).
struct ReadLane {
    id: u8,
    label: Option<String>,
    ingress: Option<u8>,
    egress: Option<u8>,
    points: Vec<[f64; 2]>,
    width: f64,
    speed_limit: Option<f64>,
    yields: bool,
    connections: Vec<(u8, Option<u8>)>,
}

/// The default output frame of a MAPEM: WGS84 UTM of the reference point's zone, with the
/// reference point's metre as origin.
pub fn default_frame(bytes: &[u8]) -> Result<SiteFrame, EtsiError> {
    let g = geometry(&decode::<MAPEM>(KIND, bytes)?)?.1;
    let zone = (((g.lon + 180.0) / 6.0).floor() as u32).clamp(0, 59) + 1;
    let epsg = if g.lat >= 0.0 { 32600 + zone } else { 32700 + zone };
    let probe = SiteFrame::from_epsg(epsg, 0.0, 0.0).map_err(unusable)?;
    let (e, n) = probe.to_site(g)?;
    SiteFrame::from_epsg(epsg, e.round(), n.round()).map_err(unusable)
}

fn geometry(m: &MAPEM) -> Result<(&dsrc::IntersectionGeometry, Geodetic), EtsiError> {
    let list = m.map.intersections.as_ref().map(|l| l.0.as_slice()).unwrap_or_default();
    let [g] = list else {
        return Err(unusable(format!("{} intersections; cimkit reads a MAPEM of one", list.len())));
    };
    let p = &g.ref_point;
    let at = geodetic(p.lat.0, p.long.0).ok_or_else(|| unusable("reference point unavailable"))?;
    Ok((g, at))
}

/// A MAPEM as a cimkit map in `frame` (a UTM frame becomes the map's georeference).
pub fn map_from_mapem(bytes: &[u8], frame: &SiteFrame) -> Result<MapSpec, EtsiError> {
    let m: MAPEM = decode(KIND, bytes)?;
    let (g, reference) = geometry(&m)?;
    let enu = SiteFrame::Tangent { reference, orientation: 0.0 };
    let default_width = g.lane_width.as_ref().map_or(400, |w| i64::from(w.0));
    let default_speed = g.speed_limits.as_ref().and_then(|s| vehicle_max(&s.0));
    let mut lanes: Vec<ReadLane> = Vec::new();
    for l in &g.lane_set.0 {
        if !matches!(l.lane_attributes.lane_type, dsrc::LaneTypeAttributes::vehicle(_)) {
            continue; // crosswalks, bike lanes, sidewalks: not a car's
        }
        let dsrc::NodeListXY::nodes(nodes) = &l.node_list else {
            return Err(unusable(format!("lane {}: computed lanes are not read", l.lane_id.0)));
        };
        let mut points = Vec::with_capacity(nodes.0.len());
        let (mut e, mut n) = (0.0, 0.0);
        let (mut width, mut speed) = (default_width, default_speed);
        for node in &nodes.0 {
            match &node.delta {
                dsrc::NodeOffsetPointXY::node_LatLon(ll) => {
                    let at = geodetic(ll.lat.0, ll.lon.0)
                        .ok_or_else(|| unusable(format!("lane {}: a node's position unavailable", l.lane_id.0)))?;
                    (e, n) = enu.to_site(at)?;
                }
                d => {
                    let (dx, dy) =
                        delta(d).ok_or_else(|| unusable(format!("lane {}: a regional node offset", l.lane_id.0)))?;
                    e += dx as f64 / 100.0;
                    n += dy as f64 / 100.0;
                }
            }
            if let Some(a) = &node.attributes {
                if let Some(dw) = &a.d_width {
                    width += i64::from(dw.0);
                }
                if let Some(data) = &a.data {
                    for d in &data.0 {
                        if let dsrc::LaneDataAttribute::speedLimits(s) = d {
                            speed = vehicle_max(&s.0).or(speed);
                        }
                    }
                }
            }
            let p = frame.to_site(enu.to_geodetic(e, n)?)?;
            points.push([(p.0 * 1000.0).round() / 1000.0, (p.1 * 1000.0).round() / 1000.0]);
        }
        if points.len() < 2 {
            return Err(unusable(format!("lane {}: {} node(s), a lane needs two", l.lane_id.0, points.len())));
        }
        let dir = &l.lane_attributes.directional_use.0;
        let (is_in, is_out) = (dir[INGRESS], dir[EGRESS]);
        if is_in && !is_out {
            points.reverse(); // back into driving direction
        }
        let yields = l.maneuvers.as_ref().is_some_and(|m| m.0[YIELD_ALWAYS]);
        let mut connections = Vec::new();
        for c in l.connects_to.iter().flat_map(|c| c.0.iter()) {
            if c.remote_intersection.is_some() {
                continue; // a lane of another intersection
            }
            connections.push((c.connecting_lane.lane.0, c.connection_id.as_ref().map(|v| v.0)));
        }
        lanes.push(ReadLane {
            id: l.lane_id.0,
            label: l.name.as_ref().map(|n| n.0.to_string()),
            ingress: l.ingress_approach.as_ref().map(|a| a.0).filter(|_| is_in && !is_out),
            egress: l.egress_approach.as_ref().map(|a| a.0).filter(|_| is_out && !is_in),
            points,
            width: width.max(1) as f64 / 100.0,
            speed_limit: speed,
            yields,
            connections,
        });
    }
    build_spec(g, &lanes, frame)
}

fn vehicle_max(limits: &[dsrc::RegulatorySpeedLimit]) -> Option<f64> {
    limits
        .iter()
        .find(|l| l.r_type == dsrc::SpeedLimitType::vehicleMaxSpeed)
        .filter(|l| l.speed.0 < 8191)
        .map(|l| f64::from(l.speed.0) * VELOCITY_UNIT)
}

fn delta(d: &dsrc::NodeOffsetPointXY) -> Option<(i64, i64)> {
    use dsrc::NodeOffsetPointXY as N;
    Some(match d {
        N::node_XY1(p) => (p.x.0.into(), p.y.0.into()),
        N::node_XY2(p) => (p.x.0.into(), p.y.0.into()),
        N::node_XY3(p) => (p.x.0.into(), p.y.0.into()),
        N::node_XY4(p) => (p.x.0.into(), p.y.0.into()),
        N::node_XY5(p) => (p.x.0.into(), p.y.0.into()),
        N::node_XY6(p) => (p.x.0.into(), p.y.0.into()),
        _ => return None,
    })
}

/// A cubic Bezier from the end of `a` to the start of `b` along their headings, sampled at
/// five points: a turn where the MAPEM names no lane for it.
fn turn_between(a: &[[f64; 2]], b: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let (p0, p3) = (a[a.len() - 1], b[0]);
    let reach = (p3[0] - p0[0]).hypot(p3[1] - p0[1]) / 3.0;
    let (ha, hb) = (heading_at(a, true), heading_at(b, false));
    let p1 = [p0[0] + reach * ha.cos(), p0[1] + reach * ha.sin()];
    let p2 = [p3[0] - reach * hb.cos(), p3[1] - reach * hb.sin()];
    (0..5)
        .map(|k| {
            let t = f64::from(k) / 4.0;
            let u = 1.0 - t;
            let w = [u * u * u, 3.0 * u * u * t, 3.0 * u * t * t, t * t * t];
            [
                w[0] * p0[0] + w[1] * p1[0] + w[2] * p2[0] + w[3] * p3[0],
                w[0] * p0[1] + w[1] * p1[1] + w[2] * p2[1] + w[3] * p3[1],
            ]
        })
        .collect()
}

fn build_spec(g: &dsrc::IntersectionGeometry, lanes: &[ReadLane], frame: &SiteFrame) -> Result<MapSpec, EtsiError> {
    // cimkit's names: `ARM:LANE` or `LANE`; anyone else's lanes are `L<id>` on arm `A<approach>`.
    let split = |l: &ReadLane| -> (Option<String>, String) {
        match l.label.as_deref().map(|s| s.split_once(':').map_or((None, s), |(a, b)| (Some(a), b))) {
            Some((arm, id)) if !id.is_empty() => (arm.map(str::to_string), id.to_string()),
            _ => (None, format!("L{}", l.id)),
        }
    };
    let by_id: HashMap<u8, &ReadLane> = lanes.iter().map(|l| (l.id, l)).collect();
    let mut arms: BTreeMap<u8, (String, bool)> = BTreeMap::new();
    for l in lanes {
        if let Some(a) = l.ingress.or(l.egress) {
            let name = split(l).0.unwrap_or_else(|| format!("A{a}"));
            let e = arms.entry(a).or_insert((name, false));
            e.1 |= l.ingress.is_some() && l.yields;
        }
    }
    let speed_of = |l: &ReadLane| l.speed_limit.ok_or_else(|| unusable(format!("lane {}: no speed limit", l.id)));
    let lane_spec = |l: &ReadLane, kind: LaneKind, id: String, arm: Option<String>| -> Result<LaneSpec, EtsiError> {
        Ok(LaneSpec {
            id,
            kind,
            arm,
            speed_limit: speed_of(l)?,
            width_left: l.width / 2.0,
            width_right: l.width / 2.0,
            points: l.points.clone(),
        })
    };
    let mut out_lanes = Vec::new();
    let mut routes = Vec::new();
    let mut lane_name: HashMap<u8, String> = HashMap::new();
    for l in lanes.iter().filter(|l| l.ingress.is_some() || l.egress.is_some()) {
        let id = split(l).1;
        let (kind, arm) = match (l.ingress, l.egress) {
            (Some(a), _) => (LaneKind::Approach, a),
            (_, Some(a)) => (LaneKind::Exit, a),
            _ => unreachable!(),
        };
        lane_name.insert(l.id, id.clone());
        out_lanes.push(lane_spec(l, kind, id, Some(arms[&arm].0.clone()))?);
    }
    let mut drawn = 0usize;
    let mut used_junction: Vec<u8> = Vec::new();
    for l in lanes.iter().filter(|l| l.ingress.is_some()) {
        for &(to, via) in &l.connections {
            let Some(exit) = by_id.get(&to).filter(|e| e.egress.is_some()) else { continue };
            let junction = match via.and_then(|v| by_id.get(&v)).filter(|v| v.ingress.is_none() && v.egress.is_none()) {
                Some(j) => {
                    if !used_junction.contains(&j.id) {
                        used_junction.push(j.id);
                        out_lanes.push(lane_spec(j, LaneKind::Junction, split(j).1, None)?);
                    }
                    split(j).1
                }
                None => {
                    drawn += 1;
                    let id = format!("{}_{}", lane_name[&l.id], lane_name[&to]);
                    out_lanes.push(LaneSpec {
                        id: id.clone(),
                        kind: LaneKind::Junction,
                        arm: None,
                        speed_limit: speed_of(l)?.min(speed_of(exit)?),
                        width_left: l.width / 2.0,
                        width_right: l.width / 2.0,
                        points: turn_between(&l.points, &exit.points),
                    });
                    id
                }
            };
            let (from_arm, to_arm) = (&arms[&l.ingress.unwrap()].0, &arms[&exit.egress.unwrap()].0);
            routes.push(RouteSpec {
                id: format!("{from_arm}_to_{to_arm}"),
                lanes: vec![lane_name[&l.id].clone(), junction, lane_name[&to].clone()],
            });
        }
    }
    // Arms with several lanes give several routes between two arms: name those by their lanes.
    let mut count: HashMap<String, usize> = HashMap::new();
    for r in &routes {
        *count.entry(r.id.clone()).or_default() += 1;
    }
    for r in &mut routes {
        if count[&r.id] > 1 {
            r.id = format!("{}_to_{}", r.lanes[0], r.lanes[2]);
        }
    }
    if routes.is_empty() {
        return Err(unusable("no connection from an ingress to an egress lane"));
    }
    let georeference = match *frame {
        SiteFrame::Utm { epsg, origin_east, origin_north, .. } => {
            Some(Georeference { epsg, origin_east, origin_north })
        }
        SiteFrame::Tangent { .. } => None,
    };
    let drawn_note =
        if drawn > 0 { format!("; {drawn} turn(s) drawn, the MAPEM gave no path for them") } else { String::new() };
    Ok(MapSpec {
        format: FORMAT.to_string(),
        version: VERSION,
        name: g.name.as_ref().map_or_else(|| format!("intersection-{}", g.id.id.0), |n| n.0.to_string()),
        description: Some(format!("imported from a MAPEM (intersection {}){drawn_note}", g.id.id.0)),
        georeference,
        conflict_footprint: Default::default(),
        arms: arms
            .into_values()
            .map(|(id, yields)| ArmSpec { id, rank: if yields { Rank::Minor } else { Rank::Major }, name: None })
            .collect(),
        lanes: out_lanes,
        routes,
    })
}
