//! The map file format (`cimkit-map`, version 1): plain serde structs, parsed strictly.
//!
//! A map is a set of arms (road rank), lanes (a few centerline control points each, widths and
//! speed limit) and routes (lane sequences). Everything else (smooth geometry, conflict zones,
//! right of way, intersection entry and exit) is derived by `Map::build`. See docs/map-format.md.

use serde::{Deserialize, Serialize};

use crate::error::MapError;

pub const FORMAT: &str = "cimkit-map";
pub const VERSION: u32 = 1;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Rank {
    Major,
    Minor,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LaneKind {
    /// Leads into the junction; owned by one arm.
    Approach,
    /// Inside the junction, between an approach and an exit lane.
    Junction,
    /// Leads away from the junction; owned by one arm.
    Exit,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmSpec {
    pub id: String,
    pub rank: Rank,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LaneSpec {
    pub id: String,
    pub kind: LaneKind,
    /// Arm the lane belongs to (required for approach and exit lanes).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub arm: Option<String>,
    /// [m/s]
    pub speed_limit: f64,
    /// Distance from the centerline to the left / right drivable boundary [m].
    pub width_left: f64,
    pub width_right: f64,
    /// Centerline control points [[x, y], ...] in driving direction [m].
    pub points: Vec<[f64; 2]>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RouteSpec {
    pub id: String,
    pub lanes: Vec<String>,
}

/// The footprint for which conflict zones are computed [m].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleFootprint {
    pub length: f64,
    pub width: f64,
}

impl Default for VehicleFootprint {
    /// The research vehicle of uulm-mrm/tpl's scenario data.
    fn default() -> Self {
        Self { length: 5.1, width: 1.89 }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Georeference {
    pub epsg: u32,
    pub origin_east: f64,
    pub origin_north: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MapSpec {
    pub format: String,
    pub version: u32,
    pub name: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub description: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub georeference: Option<Georeference>,
    #[serde(default)]
    pub conflict_footprint: VehicleFootprint,
    pub arms: Vec<ArmSpec>,
    pub lanes: Vec<LaneSpec>,
    pub routes: Vec<RouteSpec>,
}

impl MapSpec {
    /// Parses a map file, checking format and version before the body so that a file of the
    /// wrong kind says so instead of listing missing fields.
    pub fn from_json(text: &str) -> Result<Self, MapError> {
        let value: serde_json::Value = serde_json::from_str(text).map_err(|e| MapError::Syntax(e.to_string()))?;
        let format = value.get("format").and_then(|f| f.as_str()).unwrap_or("<missing>");
        if format != FORMAT {
            return Err(MapError::Format { found: format.to_string() });
        }
        let version = value.get("version").and_then(|v| v.as_u64()).unwrap_or(0) as u32;
        if version != VERSION {
            return Err(MapError::Version { found: version, supported: VERSION });
        }
        serde_json::from_value(value).map_err(|e| MapError::Invalid(format!("map file: {e}")))
    }

    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("a MapSpec always serialises")
    }
}
