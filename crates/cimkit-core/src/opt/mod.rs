//! The optimization-based cooperative planner (the paper's sections III-C and III-E): priority
//! assignment search over scene predictions with the learned driver model.

pub mod dependency;
pub mod maneuvers;
pub mod planner;
pub mod search;

pub use dependency::Rule;
pub use planner::{CycleReport, EmVehicle, OptConfig, OptPlanner, PlanError};
