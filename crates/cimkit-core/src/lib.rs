//! cimkit-core: the pure-Rust core of cimkit (no Python here; `cimkit-py` binds it).

pub mod builder;
pub mod builtin;
pub mod conflict;
pub mod driver;
pub mod error;
pub mod geometry;
pub mod index;
pub mod info;
pub mod lane;
pub mod map;
pub mod metrics;
pub mod opt;
pub mod predict;
pub mod right_of_way;
pub mod rl;
pub mod route;
pub mod sim;
pub mod spec;
pub mod spline;

pub use error::{MapError, QueryError};
pub use map::Map;
pub use spec::MapSpec;
