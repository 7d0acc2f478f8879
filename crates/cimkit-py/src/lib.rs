//! `cimkit._core`: the PyO3 binding of cimkit-core. Conversion and error mapping only; every
//! function here forwards to a core function that Rust tests and benchmarks call directly.

use pyo3::prelude::*;

mod edge;
mod errors;
mod map;
mod metrics;
mod opt;
mod rl;
mod sim;

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    errors::register(m)?;
    map::register(m)?;
    sim::register(m)?;
    metrics::register(m)?;
    opt::register(m)?;
    rl::register(m)?;
    edge::register(m)?;
    Ok(())
}
