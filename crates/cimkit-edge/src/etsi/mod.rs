//! The standard V2X messages a site takes besides cimkit's own module: ETSI Collective
//! Perception Messages (CPM, TS 103 324 V2.1.1) from roadside sensors, Cooperative Awareness
//! Messages (CAM, EN 302 637-2 V1.4.1) from vehicles, and the junction as a MAP extended
//! message (MAPEM, TS 103 301 V2.2.1 / SAE J2735 MapData). UPER, by the `c-its-parser` crate
//! (MIT), whose types are generated from the standards' ASN.1.
//!
//! `c-its-parser` is built on rasn 0.28 and cimkit's own module on rasn 0.30: the two live side
//! by side (`rasn_its` is the crate's rasn, used only for its open types and bit strings here);
//! none of the crate's types leaves this module.

pub mod cam;
pub mod cpm;
pub mod geo;
pub mod mapem;

use crate::codec::MAX_MESSAGE_BYTES;
use crate::convert::ConvertError;

/// ItsPduHeader `messageId`s (TS 102 894-2).
pub const MESSAGE_CAM: u8 = 2;
pub const MESSAGE_MAPEM: u8 = 5;
pub const MESSAGE_CPM: u8 = 14;
/// ItsPduHeader `protocolVersion` of CAM V1.4.1, CPM V2.1.1 and MAPEM V2.2.1.
pub const PROTOCOL_VERSION: u8 = 2;

/// Why an ETSI message was refused: each kind a dropped message to count, never a crash.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EtsiError {
    #[error("empty message")]
    Empty,
    #[error("message of {size} bytes is over the limit of {MAX_MESSAGE_BYTES}")]
    Oversized { size: usize },
    #[error("ITS message {message_id} (protocol version {version}) is not one this site reads (CAM, CPM)")]
    Unsupported { message_id: u8, version: u8 },
    #[error("not a valid {kind} (garbage or truncated): {reason}")]
    Malformed { kind: &'static str, reason: String },
    #[error("{kind}: {what}")]
    Unusable { kind: &'static str, what: String },
    #[error(transparent)]
    Convert(#[from] ConvertError),
}

impl EtsiError {
    /// A short name for counting dropped messages by reason.
    pub fn reason(&self) -> &'static str {
        match self {
            EtsiError::Empty => "empty",
            EtsiError::Oversized { .. } => "oversized",
            EtsiError::Unsupported { .. } => "etsi_unsupported",
            EtsiError::Malformed { .. } => "etsi_malformed",
            EtsiError::Unusable { .. } => "etsi_unusable",
            EtsiError::Convert(_) => "etsi_out_of_range",
        }
    }
}

/// The (protocolVersion, messageId, stationId) of an ITS PDU: its first 6 bytes, as UPER writes
/// two INTEGER (0..255) and one INTEGER (0..4294967295).
pub fn header(bytes: &[u8]) -> Result<(u8, u8, u32), EtsiError> {
    if bytes.is_empty() {
        return Err(EtsiError::Empty);
    }
    if bytes.len() > MAX_MESSAGE_BYTES {
        return Err(EtsiError::Oversized { size: bytes.len() });
    }
    let Some(h) = bytes.get(..6) else {
        return Err(EtsiError::Malformed { kind: "ITS message", reason: format!("{} bytes, no header", bytes.len()) });
    };
    Ok((h[0], h[1], u32::from_be_bytes([h[2], h[3], h[4], h[5]])))
}

/// The ITS PDU of a packet as an RSU's radio hands it on: a GeoNetworking packet (its basic
/// header's version, 1, in the first byte's high nibble) loses its basic, common and extended
/// headers and its BTP header (EN 302 636-4-1, EN 302 636-5-1); anything else is taken as the
/// bare PDU. Read here, not with the `geonetworking` crate `c-its-parser` offers: 2,000 random
/// packets made that one panic (a position vector's speed out of its 15 bits). Secured packets
/// are refused: their signature is the RSU's to check.
pub fn without_gn_btp(bytes: &[u8]) -> Result<&[u8], EtsiError> {
    let Some(&first) = bytes.first() else { return Ok(bytes) };
    if first >> 4 != GN_BASIC_HEADER_VERSION {
        return Ok(bytes);
    }
    let bad = |reason: String| EtsiError::Malformed { kind: "GeoNetworking packet", reason };
    match first & 0x0f {
        1 => {}
        2 => {
            return Err(
                bad("a secured packet (its signature is the RSU's to check, the PDU inside is not read)".into()),
            )
        }
        n => return Err(bad(format!("basic header's next header {n} is not a common header"))),
    }
    let common = bytes.get(4..12).ok_or_else(|| bad(format!("{} bytes, cut inside its headers", bytes.len())))?;
    if !matches!(common[0] >> 4, 1 | 2) {
        return Err(bad(format!("common header's next header {} is not BTP", common[0] >> 4)));
    }
    // The extended header's length by header type and subtype [bytes].
    let extended = match (common[1] >> 4, common[1] & 0x0f) {
        (1, _) => 24,     // beacon
        (2, _) => 48,     // geo-unicast
        (3 | 4, _) => 44, // geo-anycast, geo-broadcast
        // single-hop broadcast (source position vector, media-dependent data) and multi-hop
        // topologically-scoped broadcast (sequence number, reserved, source position vector)
        (5, _) => 28,
        (6, 0) => 36, // location service request
        (6, _) => 48, // location service reply
        (t, st) => return Err(bad(format!("header type {t}.{st} is not one GeoNetworking defines"))),
    };
    let payload = usize::from(u16::from_be_bytes([common[4], common[5]]));
    let start = 12 + extended;
    let body = bytes.get(start..start + payload).ok_or_else(|| {
        bad(format!("payload of {payload} bytes after {start} bytes of headers, {} in all", bytes.len()))
    })?;
    body.get(4..).filter(|_| start + payload == bytes.len()).ok_or_else(|| {
        bad(format!(
            "BTP header cut off or {} bytes beyond the packet's payload",
            bytes.len().saturating_sub(start + payload)
        ))
    })
}

/// The GeoNetworking basic header's version (EN 302 636-4-1).
pub const GN_BASIC_HEADER_VERSION: u8 = 1;

/// Whether a message is an ETSI one: cimkit's own begin with their version (1), the standard's
/// with the ItsPduHeader's protocolVersion (2) and a CAM or CPM id, or are GeoNetworking packets
/// (0x1_).
pub fn is_its_pdu(bytes: &[u8]) -> bool {
    bytes.first().is_some_and(|b| b >> 4 == GN_BASIC_HEADER_VERSION)
        || matches!(header(bytes), Ok((PROTOCOL_VERSION, MESSAGE_CAM | MESSAGE_CPM, _)))
}

/// Decodes one ETSI type from UPER, refusing trailing garbage (UPER pads to the byte).
fn decode<T: rasn_its::Decode>(kind: &'static str, bytes: &[u8]) -> Result<T, EtsiError> {
    let (value, rest) = rasn_its::uper::decode_with_remainder::<T>(bytes)
        .map_err(|e| EtsiError::Malformed { kind, reason: e.to_string() })?;
    if !rest.is_empty() {
        return Err(EtsiError::Malformed { kind, reason: format!("{} bytes beyond its encoding", rest.len()) });
    }
    Ok(value)
}

fn encode<T: rasn_its::Encode>(kind: &'static str, value: &T) -> Result<Vec<u8>, EtsiError> {
    let bytes = rasn_its::uper::encode(value).map_err(|e| EtsiError::Unusable { kind, what: e.to_string() })?;
    if bytes.len() > MAX_MESSAGE_BYTES {
        return Err(EtsiError::Oversized { size: bytes.len() });
    }
    Ok(bytes)
}

/// TimestampIts counts TAI milliseconds since 2004-01-01 00:00:00 UTC; the site's clock is UTC
/// (Unix) milliseconds. 2004-01-01 in Unix ms, and the leap seconds since (2005, 2008, 2012,
/// 2015, 2016: none announced after): this holds for site times after 2017-01-01.
pub const ITS_EPOCH_UNIX_MS: u64 = 1_072_915_200_000;
pub const LEAP_MS: u64 = 5_000;

/// A site time [Unix ms] as TimestampIts.
pub fn its_time(site_ms: u64) -> Result<u64, ConvertError> {
    if site_ms < ITS_EPOCH_UNIX_MS {
        return Err(ConvertError::OutOfRange {
            field: "site time",
            value: site_ms as f64,
            min: ITS_EPOCH_UNIX_MS as f64,
            max: f64::INFINITY,
            unit: "Unix ms (the ETSI messages' time starts in 2004)",
        });
    }
    Ok(site_ms - ITS_EPOCH_UNIX_MS + LEAP_MS)
}

/// A TimestampIts as site time [Unix ms].
pub fn site_time(its_ms: u64) -> u64 {
    (its_ms + ITS_EPOCH_UNIX_MS).saturating_sub(LEAP_MS)
}

/// An SI value in the standard's integer unit `per_unit`, refused outside [lo, hi] units
/// (naming the field).
fn units(
    field: &'static str,
    v: f64,
    per_unit: f64,
    lo: i64,
    hi: i64,
    unit: &'static str,
) -> Result<i64, ConvertError> {
    crate::convert::fixed(field, v, 1.0 / per_unit, lo as f64 * per_unit, hi as f64 * per_unit, unit)
}

/// A WGS84 position as the standard's Latitude and Longitude [1e-7 deg].
fn lat_lon(g: geo::Geodetic) -> Result<(i32, i32), ConvertError> {
    let lat = units("latitude", g.lat, 1e-7, -900_000_000, 900_000_000, "deg")?;
    let lon = units("longitude", g.lon, 1e-7, -1_800_000_000, 1_800_000_000, "deg")?;
    Ok((lat as i32, lon as i32))
}

/// The standard's Latitude and Longitude [1e-7 deg] as a WGS84 position; None where either is
/// the standard's "unavailable".
fn geodetic(lat: i32, lon: i32) -> Option<geo::Geodetic> {
    (lat != 900_000_001 && lon != 1_800_000_001)
        .then(|| geo::Geodetic { lat: f64::from(lat) / 1e7, lon: f64::from(lon) / 1e7 })
}

/// A site-frame heading [rad, counter-clockwise from the site's x] at a point whose true east
/// lies `east` [rad] from x, as a WGS84 heading [0.1 deg clockwise from true north, 0..3599].
fn wgs84_heading(h: f64, east: f64) -> Result<u16, ConvertError> {
    if !h.is_finite() {
        return Err(ConvertError::NonFinite { field: "heading", value: h });
    }
    let deg = (90.0 - (h - east).to_degrees()).rem_euclid(360.0);
    Ok(((deg * 10.0).round() as u16) % 3600)
}

/// A WGS84 heading [0.1 deg] as the site frame's [rad]; None for 3601 (unavailable).
fn site_heading(tenths: u16, east: f64) -> Option<f64> {
    (tenths < 3600)
        .then(|| cimkit_core::map::geometry::wrap_angle((90.0 - f64::from(tenths) / 10.0).to_radians() + east))
}

/// A Cartesian angle [0.1 deg counter-clockwise from east] as site heading [rad]; None for 3601.
fn site_angle(tenths: u16, east: f64) -> Option<f64> {
    (tenths < 3600).then(|| cimkit_core::map::geometry::wrap_angle((f64::from(tenths) / 10.0).to_radians() + east))
}

/// A site heading [rad] as a Cartesian angle [0.1 deg counter-clockwise from east, 0..3599].
fn cartesian_angle(h: f64, east: f64) -> Result<u16, ConvertError> {
    if !h.is_finite() {
        return Err(ConvertError::NonFinite { field: "heading", value: h });
    }
    Ok((((h - east).to_degrees().rem_euclid(360.0) * 10.0).round() as u16) % 3600)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn its_time_and_site_time_are_inverse_and_2004_based() {
        let t = 1_798_000_000_123; // 2026-12-23
        assert_eq!(site_time(its_time(t).unwrap()), t);
        assert_eq!(its_time(ITS_EPOCH_UNIX_MS).unwrap(), LEAP_MS);
        assert!(its_time(1_000).is_err());
    }

    #[test]
    fn headings_turn_between_the_frames() {
        // Site heading 0 (along x = true east when east = 0) is WGS84 90 deg.
        assert_eq!(wgs84_heading(0.0, 0.0).unwrap(), 900);
        assert_eq!(wgs84_heading(std::f64::consts::FRAC_PI_2, 0.0).unwrap(), 0);
        let h = site_heading(wgs84_heading(1.234, 0.3).unwrap(), 0.3).unwrap();
        assert!((h - 1.234).abs() < 1e-3, "{h}");
        let a = site_angle(cartesian_angle(-2.5, 0.1).unwrap(), 0.1).unwrap();
        assert!((a + 2.5).abs() < 1e-3, "{a}");
        assert_eq!(site_heading(3601, 0.0), None);
    }
}
