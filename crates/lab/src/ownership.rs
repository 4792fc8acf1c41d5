//! One owner and one identity per run directory: [`RunLock`], an OS file lock held for the
//! life of a run (released by the OS on exit or crash), and [`RunRecord`], the `run.toml` that
//! says what the run is (world and its content hash, config, seed, sensor profile, format
//! versions, settings changed on resume).

use std::fs::{File, OpenOptions, TryLockError};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

use knaf::{SettingChange, TrainConfig};
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::layout::RunDir;

/// The exclusive lock of a run directory (its `run.lock` file), held while this value lives.
///
/// The lock file holds its holder's process id, host, start time and command line as text, so
/// that a second run into the directory is refused with an error naming the holder. The file
/// is never removed (removing it would let two runs lock two different files of one name).
#[derive(Debug)]
pub struct RunLock {
    _file: File,
    dir: PathBuf,
    removed: Vec<PathBuf>,
}

impl RunLock {
    /// Creates `dir` if needed and locks it, then removes the temporary files that atomic
    /// writes of the run's files left behind when killed (`.atomicwrite<random>/`, or
    /// `.<file>.<random>.tmp` from earlier builds).
    ///
    /// # Errors
    /// [`Error::RunLocked`] naming the holder if another process holds the directory;
    /// [`Error::Io`] if it cannot be created or locked.
    pub fn acquire(dir: &RunDir) -> Result<RunLock> {
        let d = dir.dir();
        std::fs::create_dir_all(d).map_err(Error::io(d))?;
        let path = dir.lock();
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(Error::io(&path))?;
        match file.try_lock() {
            Ok(()) => {}
            Err(TryLockError::WouldBlock) => {
                let holder = std::fs::read_to_string(&path).unwrap_or_default();
                let holder = holder.trim();
                return Err(Error::RunLocked {
                    dir: d.to_path_buf(),
                    holder: if holder.is_empty() {
                        "an unknown process".into()
                    } else {
                        holder.replace('\n', ", ")
                    },
                });
            }
            Err(TryLockError::Error(e)) => return Err(Error::io(&path)(e)),
        }
        file.set_len(0).map_err(Error::io(&path))?;
        file.write_all(holder().as_bytes())
            .map_err(Error::io(&path))?;
        file.sync_all().map_err(Error::io(&path))?;
        let removed = remove_stale_temporaries(dir)?;
        Ok(RunLock {
            _file: file,
            dir: d.to_path_buf(),
            removed,
        })
    }

    /// The directory locked.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The stale temporary files removed when the lock was taken.
    pub fn removed(&self) -> &[PathBuf] {
        &self.removed
    }
}

/// This process, as the lock file records it.
fn holder() -> String {
    let host = ["/proc/sys/kernel/hostname", "/etc/hostname"]
        .iter()
        .find_map(|p| std::fs::read_to_string(p).ok())
        .map(|h| h.trim().to_string())
        .filter(|h| !h.is_empty())
        .or_else(|| std::env::var("HOSTNAME").ok())
        .unwrap_or_else(|| "an unknown host".into());
    let command: Vec<String> = std::env::args().collect();
    let started = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    format!(
        "pid {}\nhost {host}\nstarted {}\ncommand {}\n",
        std::process::id(),
        utc(started),
        command.join(" ")
    )
}

/// Seconds since the Unix epoch as `YYYY-MM-DDTHH:MM:SSZ` (the civil-from-days algorithm of
/// H. Hinnant).
fn utc(secs: u64) -> String {
    let days = (secs / 86_400) as i64;
    let rem = secs % 86_400;
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1_460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}-{month:02}-{day:02}T{:02}:{:02}:{:02}Z",
        rem / 3_600,
        rem / 60 % 60,
        rem % 60
    )
}

/// Removes what an atomic write of the run's files leaves when killed before its rename: a
/// `.atomicwrite<random>/` directory holding only `tmpfile.tmp` (what `rkhs::file::write_atomic`
/// and `sim2d::fsio::write_atomic` write through, the `atomicwrites` crate), and
/// `.<name>.<random>.tmp` for every file name of the run directory (what earlier builds left).
/// The directory is the lock holder's, so no other writer can own them.
fn remove_stale_temporaries(dir: &RunDir) -> Result<Vec<PathBuf>> {
    let d = dir.dir();
    let entries = std::fs::read_dir(d).map_err(|source| Error::Io {
        path: d.to_path_buf(),
        source,
    })?;
    let names: Vec<String> = dir
        .files()
        .iter()
        .filter_map(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
        .collect();
    let mut removed = Vec::new();
    for entry in entries.flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        let stale = name.strip_prefix('.').is_some_and(|rest| {
            rest.ends_with(".tmp")
                && names.iter().any(|n| {
                    rest.strip_prefix(n.as_str())
                        .is_some_and(|r| r.starts_with('.'))
                })
        });
        let path = entry.path();
        if stale {
            std::fs::remove_file(&path).map_err(|source| Error::Io {
                path: path.clone(),
                source,
            })?;
            removed.push(path);
        } else if name.starts_with(".atomicwrite") && is_write_leftover(&path) {
            std::fs::remove_dir_all(&path).map_err(|source| Error::Io {
                path: path.clone(),
                source,
            })?;
            removed.push(path);
        }
    }
    removed.sort();
    Ok(removed)
}

/// Whether `path` is a directory an interrupted atomic write left: nothing in it but
/// `tmpfile.tmp` (or nothing at all).
fn is_write_leftover(path: &std::path::Path) -> bool {
    std::fs::read_dir(path).is_ok_and(|entries| {
        entries
            .flatten()
            .all(|e| e.file_name() == "tmpfile.tmp" && e.path().is_file())
    })
}

/// The version of the `run.toml` layout this build writes and reads.
pub const RUN_RECORD_VERSION: u32 = 1;

/// What a run directory holds: its `run.toml`, written atomically when a run starts (and
/// again when a resumed run changes its settings).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunRecord {
    /// The layout version ([`RUN_RECORD_VERSION`]).
    pub format: u32,
    /// The world file, as given.
    pub world: PathBuf,
    /// The world file's content hash ([`content_hash`]).
    pub world_hash: String,
    /// The run's seed (also `config.seed`).
    pub seed: u64,
    /// The sensor profile (also `config.sim.profile`).
    pub profile: String,
    /// The policy file format version of the build that started the run.
    pub policy_version: u32,
    /// The checkpoint format version of the build that started the run.
    pub checkpoint_version: u32,
    /// How the run started: `fresh`, or `init` (from an existing policy or checkpoint).
    pub start: String,
    /// Settings changed deliberately when the run was resumed, in order.
    #[serde(default)]
    pub changes: Vec<SettingChange>,
    /// The whole config the run trains with now.
    pub config: TrainConfig,
}

impl RunRecord {
    /// The record of a run in `world` (read to hash it) with `config`, started as `start`.
    ///
    /// # Errors
    /// [`Error::Io`] if the world file cannot be read.
    pub fn new(world: &Path, config: &TrainConfig, start: &str) -> Result<RunRecord> {
        Ok(RunRecord {
            format: RUN_RECORD_VERSION,
            world: world.to_path_buf(),
            world_hash: content_hash(world)?,
            seed: config.seed,
            profile: config.sim.profile.name().into(),
            policy_version: knaf::POLICY_VERSION,
            checkpoint_version: knaf::CHECKPOINT_VERSION,
            start: start.into(),
            changes: Vec::new(),
            config: config.clone(),
        })
    }

    /// Reads a `run.toml`.
    ///
    /// # Errors
    /// [`Error::Missing`] if there is none, [`Error::BadRunRecord`] naming the file if it
    /// cannot be read as this build's layout.
    pub fn load(path: &Path) -> Result<RunRecord> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::Missing {
            path: path.to_path_buf(),
            problem: format!(
                "resuming needs the run's record ({e}); a run directory written by an older \
                 build has none: train it again, or start a new run from its checkpoint with \
                 --init"
            ),
        })?;
        let r: RunRecord = toml::from_str(&text).map_err(|e| Error::BadRunRecord {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        if r.format != RUN_RECORD_VERSION {
            return Err(Error::BadRunRecord {
                path: path.to_path_buf(),
                message: format!(
                    "format {} is not this build's {RUN_RECORD_VERSION}",
                    r.format
                ),
            });
        }
        r.config.validate().map_err(|e| Error::BadRunRecord {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        Ok(r)
    }

    /// Writes the record atomically.
    ///
    /// # Errors
    /// [`Error::Sim`] (the atomic write's I/O error, naming the file).
    pub fn save(&self, path: &Path) -> Result<()> {
        let text = toml::to_string(self).map_err(|e| Error::BadRunRecord {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        sim2d::fsio::write_atomic(path, text.as_bytes())?;
        Ok(())
    }
}

/// The settings in which two configs differ, the step cap aside: every config key that
/// differs, by its key path (`beta`, `seed`, `sim.profile`), as (field, `a`'s value, `b`'s).
pub fn config_differences(a: &TrainConfig, b: &TrainConfig) -> Vec<(String, String, String)> {
    let table = |c: &TrainConfig| {
        toml::Value::try_from(TrainConfig {
            max_steps: 0,
            ..c.clone()
        })
        .expect("a config serialises")
    };
    let mut out = Vec::new();
    diff_values("", &table(a), &table(b), &mut out);
    out
}

/// Every leaf where `a` and `b` differ, by key path.
fn diff_values(
    prefix: &str,
    a: &toml::Value,
    b: &toml::Value,
    out: &mut Vec<(String, String, String)>,
) {
    match (a, b) {
        (toml::Value::Table(ta), toml::Value::Table(tb)) => {
            let mut keys: Vec<&String> = ta.keys().chain(tb.keys()).collect();
            keys.sort();
            keys.dedup();
            for k in keys {
                let path = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                match (ta.get(k), tb.get(k)) {
                    (Some(x), Some(y)) => diff_values(&path, x, y, out),
                    (x, y) => out.push((path, show(x), show(y))),
                }
            }
        }
        _ if a != b => out.push((prefix.to_string(), a.to_string(), b.to_string())),
        _ => {}
    }
}

fn show(v: Option<&toml::Value>) -> String {
    v.map_or("(none)".into(), ToString::to_string)
}

/// A file's content hash: `fnv1a64:` and the 16 hex digits of FNV-1a 64 over its bytes
/// (catches a changed file, not a forged one).
///
/// # Errors
/// [`Error::Io`] naming the file.
pub fn content_hash(path: &Path) -> Result<String> {
    let bytes = std::fs::read(path).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in &bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    Ok(format!("fnv1a64:{h:016x}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn utc_dates_match_known_instants() {
        for (secs, date) in [
            (0, "1970-01-01T00:00:00Z"),
            (951_782_400, "2000-02-29T00:00:00Z"),
            (1_765_872_367, "2025-12-16T08:06:07Z"),
        ] {
            assert_eq!(utc(secs), date);
        }
    }
}
