//! Atomic file writes: a temporary file next to the target (from the `tempfile` crate),
//! flushed, renamed over the target, then the directory flushed.
//!
//! The same steps as `rkhs::file::write_atomic` (the layering keeps sim2d free of rkhs, so
//! both call `tempfile` the same way). The `atomic-write-file` crate (0.3.1) would do for
//! both but for one promise: its `commit` marks the file finished before the rename, so a
//! rename that fails leaves the temporary file behind (`tests/fsio.rs` checks that ours
//! does not).

use std::io::Write;
use std::path::Path;

use crate::error::{Error, Result};

/// Writes `bytes` to `path` atomically: a reader sees the old file or the new one, never part
/// of one. The temporary file (`.<file name>.<random>.tmp`, made by the `tempfile` crate) lives
/// in the same directory, so the rename stays on one file system; it is flushed to disk before
/// the rename, the directory is flushed after it (on Unix), and a failure removes the
/// temporary file. The new file gets the permissions of a newly created file (0o666 less the
/// umask on Unix), not a temporary file's 0o600.
///
/// # Errors
/// [`Error::Io`] naming `path`.
pub fn write_atomic(path: impl AsRef<Path>, bytes: &[u8]) -> Result<()> {
    let path = path.as_ref();
    write_atomic_io(path, bytes).map_err(|source| Error::Io {
        path: path.display().to_string(),
        source,
    })
}

fn write_atomic_io(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let name = path
        .file_name()
        .ok_or_else(|| std::io::Error::other("not a file path"))?;
    let mut prefix = std::ffi::OsString::from(".");
    prefix.push(name);
    prefix.push(".");
    let mut builder = tempfile::Builder::new();
    builder.prefix(&prefix).suffix(".tmp");
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        builder.permissions(std::fs::Permissions::from_mode(0o666));
    }
    // Dropping the temporary file on any error below deletes it.
    let mut tmp = builder.tempfile_in(dir)?;
    tmp.write_all(bytes)?;
    tmp.as_file().sync_all()?;
    tmp.persist(path).map_err(|e| e.error)?;
    sync_dir(dir)
}

/// Flushes a directory's entries (the rename) to disk.
#[cfg(unix)]
fn sync_dir(dir: &Path) -> std::io::Result<()> {
    std::fs::File::open(dir)?.sync_all()
}

/// Elsewhere a directory cannot be opened as a file; the rename is as durable as the OS makes
/// it.
#[cfg(not(unix))]
fn sync_dir(_dir: &Path) -> std::io::Result<()> {
    Ok(())
}
