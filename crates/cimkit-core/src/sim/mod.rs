//! The mixed-traffic simulator: HDVs and CAVs on a map, stepped at 50 ms.

pub mod cav;
pub mod hdv;
pub mod interaction;
pub mod maneuver;
pub mod params;
pub mod profile;
pub mod rng;
pub mod setup;
pub mod vehicle_model;
pub mod world;

pub use params::{CavParams, VehicleKind, DT};
pub use setup::SimMap;
pub use world::{Event, EventKind, Outcome, SimConfig, VehicleSpawn, World};
