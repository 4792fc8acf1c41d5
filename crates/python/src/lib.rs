//! The native core of the Python package `kernelnav` (imported as `kernelnav._native`): a thin
//! PyO3 layer over `sim2d`, `rkhs`, `knaf`, `compose` and `lab`. Nothing here learns or
//! simulates by itself; every number comes from those crates.
//!
//! - [`World`](world::PyWorld), [`Sim`](env::Sim) and [`VecSim`](env::VecSim): worlds, one
//!   environment and many stepped in parallel without the GIL (the Gymnasium classes in
//!   `python/kernelnav/envs.py` wrap them);
//! - [`SparseExpansion`](regress::Regressor): online sparse kernel regression (KOMP);
//! - [`Policy`](policy::Policy), [`train`](policy::train), [`compose`](policy::compose):
//!   KNAF policies and their files, the same files as `cargo xtask`;
//! - [`Shield`](shield::PyShield): the scan shield, for any scan; the environment and
//!   `Policy.evaluate` take `shield=` too.
//!
//! Errors are mapped to Python exceptions in one place ([`error`]).

/// A new `PyDict` holding each of `$src`'s fields named in the list under the field's name,
/// `?` on the first that fails.
macro_rules! fields_dict {
    ($py:expr, $src:expr, [$($field:ident),* $(,)?]) => {{
        let d = pyo3::types::PyDict::new($py);
        $(d.set_item(stringify!($field), $src.$field)?;)*
        d
    }};
}

mod env;
mod error;
mod policy;
mod regress;
mod render;
mod settings;
mod shield;
mod world;

use pyo3::prelude::*;

/// The native module `kernelnav._native`.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_class::<world::PyWorld>()?;
    m.add_class::<env::Sim>()?;
    m.add_class::<env::VecSim>()?;
    m.add_class::<regress::Regressor>()?;
    m.add_class::<policy::Policy>()?;
    m.add_class::<shield::PyShield>()?;
    m.add_function(wrap_pyfunction!(policy::train, m)?)?;
    m.add_function(wrap_pyfunction!(policy::compose, m)?)?;
    m.add_function(wrap_pyfunction!(world::paper_worlds, m)?)?;
    m.add_function(wrap_pyfunction!(world::paper_world_toml, m)?)?;
    Ok(())
}
