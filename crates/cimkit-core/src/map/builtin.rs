//! Maps shipped inside the library, so an installed cimkit needs no data files.

use crate::error::MapError;
use crate::map::Map;

/// (name, map file text)
pub const BUILTIN_MAPS: &[(&str, &str)] = &[("ulm-lehr", include_str!("../../maps/ulm-lehr.json"))];

pub const DEFAULT_MAP: &str = "ulm-lehr";

pub fn builtin_names() -> Vec<&'static str> {
    BUILTIN_MAPS.iter().map(|(n, _)| *n).collect()
}

pub fn builtin_map(name: &str) -> Result<Map, MapError> {
    let (_, text) = BUILTIN_MAPS.iter().find(|(n, _)| *n == name).ok_or_else(|| {
        MapError::Invalid(format!("no built-in map '{name}' (built-in: {})", builtin_names().join(", ")))
    })?;
    Map::from_json(text)
}

/// The paper's junction.
pub fn ulm_lehr() -> Map {
    builtin_map("ulm-lehr").expect("the shipped Ulm-Lehr map is valid")
}
