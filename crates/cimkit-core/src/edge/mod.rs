//! What any cooperative planner on an edge server needs and no planner owns: the environment
//! model and its association with the map, the maneuver (the paper's eq. 1) and its derivation
//! from a priority relation, the dependency rules that keep maneuvers independent of HDV
//! behaviour, and maneuver ids with their updates. `opt` and `rl` build on it; the simulator's
//! planner slot and a network service speak its `Maneuver`.

pub mod dependency;
pub mod derive;
pub mod issuer;
pub mod maneuver;
pub mod model;

pub use dependency::Rule;
pub use derive::{derive, Constraints};
pub use issuer::Issuer;
pub use maneuver::{Maneuver, Waypoint, MAX_WAYPOINTS};
pub use model::{associate, EmVehicle};
