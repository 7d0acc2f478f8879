//! The mixed-traffic simulator: HDVs and CAVs on a map, stepped at 50 ms, executing the
//! maneuvers of the planner slot (`edge::Maneuver`).

pub mod cav;
pub mod hdv;
pub mod interaction;
pub mod params;
pub mod rng;
pub mod state;
pub mod vehicle_model;
pub mod world;

pub use params::{CavParams, HumanDriver, VehicleKind, DT, HDV_LENGTH, HDV_WIDTH, HUMAN_MARGIN, STOP_SPEED};
pub use state::{Event, EventKind, Outcome, Record, VehicleSpawn, Vehicles};
pub use world::{SimConfig, World};
