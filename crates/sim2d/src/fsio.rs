//! Atomic file writes, through the `atomicwrites` crate (as `rkhs::file::write_atomic`: the
//! layering keeps sim2d free of rkhs, so both wrap the same crate).

use std::io::Write;
use std::path::Path;

use crate::error::{Error, Result};

/// Writes `bytes` to `path` atomically: a reader sees the old file or the new one, never part
/// of one. The temporary file (made by the `atomicwrites` crate in a fresh hidden directory,
/// `.atomicwrite<random>`) lives in `path`'s own directory, so the rename stays on one file
/// system; it is flushed to disk before the rename, the directories are flushed after it (on
/// Unix), and a failure (the rename's too) removes the temporary directory and file. The new
/// file gets the permissions of a newly created file (0o666 less the umask on Unix), not a
/// temporary file's 0o600.
///
/// # Errors
/// [`Error::Io`] naming `path` (`InvalidInput` when it names no file, such as `/` or `a/..`).
pub fn write_atomic(path: impl AsRef<Path>, bytes: &[u8]) -> Result<()> {
    let path = path.as_ref();
    let written = match path.file_name() {
        // `atomicwrites` would panic at the rename on a path that names no file.
        None => Err(std::io::Error::other("not a file path")),
        Some(_) => atomicwrites::AtomicFile::new(path, atomicwrites::AllowOverwrite)
            .write(|f| f.write_all(bytes))
            .map_err(std::io::Error::from),
    };
    written.map_err(|source| Error::Io {
        path: path.display().to_string(),
        source,
    })
}
