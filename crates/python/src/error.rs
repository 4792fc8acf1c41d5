//! The one place where Rust errors become Python exceptions: an I/O error anywhere in the
//! source chain gives `FileNotFoundError`, `PermissionError` or `OSError`; everything else
//! (bad files, bad parameters) gives `ValueError`. The message is the error's own `Display`,
//! the same text the `cargo xtask` CLI prints.

use std::error::Error;
use std::io::ErrorKind;

use pyo3::PyErr;
use pyo3::exceptions::{PyFileNotFoundError, PyOSError, PyPermissionError, PyValueError};

/// The Python exception for `e`.
pub fn to_py<E: Error + 'static>(e: E) -> PyErr {
    let message = e.to_string();
    let mut cause: Option<&(dyn Error + 'static)> = Some(&e);
    while let Some(c) = cause {
        if let Some(io) = c.downcast_ref::<std::io::Error>() {
            return match io.kind() {
                ErrorKind::NotFound => PyFileNotFoundError::new_err(message),
                ErrorKind::PermissionDenied => PyPermissionError::new_err(message),
                _ => PyOSError::new_err(message),
            };
        }
        cause = c.source();
    }
    PyValueError::new_err(message)
}

/// `ValueError(message)`, for arguments checked by the binding itself (shapes, NaNs).
pub fn value_error(message: impl Into<String>) -> PyErr {
    PyValueError::new_err(message.into())
}

/// A size given from Python, checked before anything is allocated for it: `MemoryError`
/// naming the parameter when it is above `max` (sizes no machine could hold are refused
/// instead of aborting the interpreter).
pub fn check_size(name: &str, n: usize, max: usize) -> pyo3::PyResult<()> {
    if n > max {
        return Err(pyo3::exceptions::PyMemoryError::new_err(format!(
            "{name} = {n} is more than can be allocated (at most {max})"
        )));
    }
    Ok(())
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
