//! The one place where Rust errors become Python exceptions: each family gets its class of
//! `kernelnav.errors` (all under `kernelnav.Error`, each also the builtin earlier code caught):
//! an I/O error anywhere in the source chain gives `FileMissingError` (a `FileNotFoundError`),
//! `FilePermissionError` (a `PermissionError`) or `FileIOError` (an `OSError`); a divergence
//! `DivergenceError` (a `RuntimeError`); bad files `FormatError`, worlds `WorldError`, configs
//! `ConfigError`, compositions `ComposeError`, anything else `ParameterError` (all
//! `ValueError`s). The message is the error's own `Display`, the same text the `cargo xtask`
//! CLI prints.

use std::error::Error;
use std::io::ErrorKind;

use pyo3::exceptions::{
    PyFileNotFoundError, PyMemoryError, PyOSError, PyPermissionError, PyRuntimeError, PyValueError,
};
use pyo3::prelude::*;
use pyo3::{PyErr, PyTypeInfo};

/// A `kernelnav.errors` class with its builtin base.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Family {
    Parameter,
    Size,
    Format,
    World,
    Config,
    Compose,
    Divergence,
    Stopped,
    FileMissing,
    FilePermission,
    FileIo,
}

impl Family {
    fn class(self) -> &'static str {
        match self {
            Family::Parameter => "ParameterError",
            Family::Size => "SizeError",
            Family::Format => "FormatError",
            Family::World => "WorldError",
            Family::Config => "ConfigError",
            Family::Compose => "ComposeError",
            Family::Divergence => "DivergenceError",
            Family::Stopped => "StoppedError",
            Family::FileMissing => "FileMissingError",
            Family::FilePermission => "FilePermissionError",
            Family::FileIo => "FileIOError",
        }
    }

    /// The exception `message` of this family: its `kernelnav.errors` class, or the builtin
    /// it derives from when that module cannot be imported.
    pub fn err(self, message: impl Into<String>) -> PyErr {
        let message = message.into();
        Python::attach(|py| {
            let class = py
                .import("kernelnav.errors")
                .and_then(|m| m.getattr(self.class()));
            match class.and_then(|c| c.call1((message.clone(),))) {
                Ok(value) => PyErr::from_value(value),
                Err(_) => self.builtin(py, message),
            }
        })
    }

    fn builtin(self, py: Python<'_>, message: String) -> PyErr {
        let ty = match self {
            Family::Size => PyMemoryError::type_object(py),
            Family::Divergence | Family::Stopped => PyRuntimeError::type_object(py),
            Family::FileMissing => PyFileNotFoundError::type_object(py),
            Family::FilePermission => PyPermissionError::type_object(py),
            Family::FileIo => PyOSError::type_object(py),
            _ => PyValueError::type_object(py),
        };
        PyErr::from_type(ty, message)
    }
}

/// The family of `e`: the first I/O error in its source chain, else by its type and variant
/// (looking through the variants that only wrap another crate's error).
fn family(e: &(dyn Error + 'static)) -> Family {
    let mut cause: Option<&(dyn Error + 'static)> = Some(e);
    while let Some(c) = cause {
        if let Some(io) = c.downcast_ref::<std::io::Error>() {
            return match io.kind() {
                ErrorKind::NotFound => Family::FileMissing,
                ErrorKind::PermissionDenied => Family::FilePermission,
                _ => Family::FileIo,
            };
        }
        cause = c.source();
    }
    kind(e)
}

fn kind(e: &(dyn Error + 'static)) -> Family {
    if let Some(e) = e.downcast_ref::<lab::Error>() {
        return match e {
            lab::Error::Knaf(k) => kind(k),
            lab::Error::Compose(c) => kind(c),
            lab::Error::Sim(s) => kind(s),
            lab::Error::Training { source, .. } => kind(source.as_ref()),
            lab::Error::BadFile { .. } | lab::Error::BadRunRecord { .. } => Family::Format,
            lab::Error::SimMismatch { .. } | lab::Error::ResumeMismatch { .. } => Family::Config,
            lab::Error::Commit { source, .. } => kind(source.as_ref()),
            _ => Family::Parameter,
        };
    }
    if let Some(e) = e.downcast_ref::<knaf::Error>() {
        return match e {
            knaf::Error::Rkhs(r) => kind(r),
            knaf::Error::Sim(s) => kind(s),
            knaf::Error::Diverged { .. } | knaf::Error::NonFinite { .. } => Family::Divergence,
            knaf::Error::Stopped { .. } => Family::Stopped,
            knaf::Error::Config { .. }
            | knaf::Error::ConfigValue { .. }
            | knaf::Error::ConfigFile { .. }
            | knaf::Error::FixedSetting { .. } => Family::Config,
            _ => Family::Parameter,
        };
    }
    if let Some(e) = e.downcast_ref::<compose::Error>() {
        return match e {
            compose::Error::Rkhs(r) => kind(r),
            compose::Error::Knaf(k) => kind(k),
            _ => Family::Compose,
        };
    }
    if let Some(e) = e.downcast_ref::<rkhs::Error>() {
        return match e {
            rkhs::Error::BadFile { .. } => Family::Format,
            _ => Family::Parameter,
        };
    }
    if let Some(e) = e.downcast_ref::<sim2d::Error>() {
        return match e {
            sim2d::Error::Parse { .. } | sim2d::Error::InvalidWorld { .. } => Family::World,
            sim2d::Error::InvalidParam(_) => Family::Config,
            _ => Family::Parameter,
        };
    }
    Family::Parameter
}

/// The Python exception for `e`.
pub fn to_py<E: Error + 'static>(e: E) -> PyErr {
    family(&e).err(e.to_string())
}

/// `ParameterError(message)` (a `ValueError`), for arguments checked by the binding itself
/// (shapes, NaNs).
pub fn value_error(message: impl Into<String>) -> PyErr {
    Family::Parameter.err(message)
}

/// A size given from Python, checked before anything is allocated for it: `SizeError` (a
/// `MemoryError`) naming the parameter when it is above `max` (sizes no machine could hold are
/// refused instead of aborting the interpreter).
pub fn check_size(name: &str, n: usize, max: usize) -> PyResult<()> {
    if n > max {
        return Err(Family::Size.err(format!(
            "{name} = {n} is more than can be allocated (at most {max})"
        )));
    }
    Ok(())
}

/// A count or seed given from Python as `v`: `ParameterError` naming `name` when negative
/// (pyo3 alone would say "can't convert negative int to unsigned" without the parameter), and
/// when above 2^64 - 1.
pub fn unsigned(name: &str, v: i128) -> PyResult<u64> {
    if v < 0 {
        return Err(value_error(format!("{name} must be >= 0, got {v}")));
    }
    u64::try_from(v).map_err(|_| value_error(format!("{name} must be at most 2^64 - 1, got {v}")))
}

/// [`unsigned`] for a size.
pub fn unsigned_size(name: &str, v: i128) -> PyResult<usize> {
    usize::try_from(unsigned(name, v)?)
        .map_err(|_| value_error(format!("{name} is too large for this machine, got {v}")))
}

/// Extension: `.py()?` on any library result.
pub trait IntoPy<T> {
    /// The result with its error mapped by [`to_py`].
    fn py(self) -> pyo3::PyResult<T>;
}

impl<T, E: Error + 'static> IntoPy<T> for Result<T, E> {
    fn py(self) -> pyo3::PyResult<T> {
        self.map_err(to_py)
    }
}
