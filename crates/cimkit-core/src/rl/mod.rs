//! The RL planner's pieces in the core (the paper's section III-D): the scene graph, the safety
//! shield on the policy's actions, the batched multi-agent training environment over the
//! simulator's world and the planner's rollout.

pub mod env;
pub mod graph;
pub mod planner;
pub mod shield;

pub use env::{TrafficConfig, TrafficEnv, WorldView, REWARD_TERMS};
pub use graph::{scene_graph, SceneGraph, ShieldView, CROSSING, EDGE_FEATURES, NODE_FEATURES, SAME_LANE};
