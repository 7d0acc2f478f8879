//! The RL planner's pieces in the core (the paper's section III-D): the scene graph and the
//! batched multi-agent training environment over the simulator's world.

pub mod env;
pub mod graph;
pub mod planner;

pub use env::{TrafficConfig, TrafficEnv, WorldView, REWARD_TERMS};
pub use graph::{scene_graph, SceneGraph, CROSSING, EDGE_FEATURES, NODE_FEATURES, SAME_LANE};
