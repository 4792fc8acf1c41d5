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
        } else if name.starts_with(STAGING_PREFIX) && path.is_dir() {
            // A killed run's staged results (the lock holder is the only one who stages here).
            std::fs::remove_dir_all(&path).map_err(|source| Error::Io {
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

/// How the staging directories of [`Staged`] begin.
const STAGING_PREFIX: &str = ".staging-";

/// Results written as one: every file goes first into a staging directory inside `root`
/// (`.staging-<random>/`, at the same relative path), and only [`Staged::commit`], once all
/// of them are written, moves them over the earlier results, by renames. So a run that fails
/// or is killed before it has all its results leaves the earlier ones as they were; its
/// staging directory is removed when the value is dropped (and, after a kill, by the next
/// [`RunLock::acquire`] of `root`).
#[derive(Debug)]
pub struct Staged {
    root: PathBuf,
    staging: tempfile::TempDir,
}

impl Staged {
    /// Starts staging results for `root` (created if need be).
    ///
    /// # Errors
    /// [`Error::Io`] naming `root` when it or the staging directory cannot be created: before
    /// any work, so an output directory that cannot be written is found at once.
    pub fn new(root: &Path) -> Result<Self> {
        std::fs::create_dir_all(root).map_err(Error::io(root))?;
        let staging = tempfile::Builder::new()
            .prefix(STAGING_PREFIX)
            .tempdir_in(root)
            .map_err(Error::io(root))?;
        Ok(Staged {
            root: root.to_path_buf(),
            staging,
        })
    }

    /// The directory the results go to.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// Where to write the result whose final place is `path` (inside the root): the same
    /// relative path in the staging directory, whose parent directories are created.
    ///
    /// # Errors
    /// [`Error::Invalid`] when `path` is not inside the root; [`Error::Io`] when a directory
    /// cannot be created.
    pub fn path(&self, path: &Path) -> Result<PathBuf> {
        let rel = path.strip_prefix(&self.root).map_err(|_| Error::Invalid {
            what: "output",
            message: format!(
                "{} is not inside the output directory {}",
                path.display(),
                self.root.display()
            ),
        })?;
        let staged = self.staging.path().join(rel);
        crate::layout::create_parent(&staged)?;
        Ok(staged)
    }

    /// Where to write the results whose final directory is `dir` (inside the root), created.
    ///
    /// # Errors
    /// As [`Staged::path`].
    pub fn dir(&self, dir: &Path) -> Result<PathBuf> {
        let staged = self.path(&dir.join("_"))?;
        let staged = staged.parent().map(Path::to_path_buf).unwrap_or_default();
        crate::layout::create_dir(&staged)?;
        Ok(staged)
    }

    /// Writes `bytes` as the result whose final place is `path`.
    ///
    /// # Errors
    /// As [`Staged::path`], or [`Error::Io`] naming the staged file.
    pub fn write(&self, path: &Path, bytes: &[u8]) -> Result<()> {
        let staged = self.path(path)?;
        std::fs::write(&staged, bytes).map_err(Error::io(&staged))
    }

    /// Puts every staged file in its final place, replacing what is there, then removes
    /// `stale`: earlier results that the new ones do not replace (missing ones are skipped).
    /// The earlier files are moved aside into the staging directory first, and if any new
    /// file cannot be put in place, the ones already placed are taken out and the earlier
    /// ones put back: the directory holds either the earlier results or all of the new ones.
    /// Returns the final paths of the staged files.
    ///
    /// # Errors
    /// [`Error::Commit`] when a file cannot be put in place, naming it, and whether the
    /// earlier results were restored (if not, the kept staging directory holds them, under
    /// `.previous/`, with the new ones).
    pub fn commit(self, stale: &[PathBuf]) -> Result<Vec<PathBuf>> {
        let root = self.staging.path();
        let mut files = Vec::new();
        collect_files(root, &mut files).map_err(Error::io(root))?;
        files.sort();
        let rels: Vec<PathBuf> = files
            .iter()
            .map(|f| {
                f.strip_prefix(root)
                    .expect("collected inside")
                    .to_path_buf()
            })
            .collect();
        let aside = root.join(".previous");
        let targets: Vec<PathBuf> = rels.iter().map(|r| self.root.join(r)).collect();
        if let Some(t) = targets.iter().find(|t| t.is_dir()) {
            return Err(Error::Commit {
                path: t.clone(),
                source: Box::new(Error::Invalid {
                    what: "output",
                    message: "a directory is where the result goes".into(),
                }),
                restored: true,
                staged: None,
            });
        }
        // (target, its earlier file moved aside if it had one)
        let mut done: Vec<(PathBuf, Option<PathBuf>)> = Vec::new();
        let mut failure = None;
        for ((rel, staged), target) in rels.iter().zip(&files).zip(&targets) {
            let put = || -> Result<Option<PathBuf>> {
                let earlier = if target.exists() {
                    let to = aside.join(rel);
                    crate::layout::create_parent(&to)?;
                    std::fs::rename(target, &to).map_err(Error::io(target))?;
                    Some(to)
                } else {
                    None
                };
                crate::layout::create_parent(target)?;
                if let Err(e) = std::fs::rename(staged, target) {
                    if let Some(to) = &earlier {
                        let _ = std::fs::rename(to, target);
                    }
                    return Err(Error::io(target)(e));
                }
                Ok(earlier)
            };
            match put() {
                Ok(earlier) => done.push((target.clone(), earlier)),
                Err(e) => {
                    failure = Some((target.clone(), e));
                    break;
                }
            }
        }
        if let Some((path, source)) = failure {
            let mut restored = true;
            for (target, earlier) in done.iter().rev() {
                let undone = match earlier {
                    Some(to) => std::fs::rename(to, target),
                    None => std::fs::remove_file(target),
                };
                restored &= undone.is_ok();
            }
            return Err(Error::Commit {
                path,
                source: Box::new(source),
                restored,
                staged: (!restored).then(|| self.staging.keep()),
            });
        }
        for path in stale.iter().filter(|p| !targets.contains(p)) {
            match std::fs::remove_file(path) {
                Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                    return Err(Error::io(path)(e));
                }
                _ => {}
            }
        }
        if let Some(dir) = durable_dir(&self.root) {
            let _ = dir.sync_all();
        }
        Ok(targets)
    }
}

/// Every file under `dir`, recursively.
fn collect_files(dir: &Path, out: &mut Vec<PathBuf>) -> std::io::Result<()> {
    for entry in std::fs::read_dir(dir)? {
        let entry = entry?;
        if entry.file_type()?.is_dir() {
            collect_files(&entry.path(), out)?;
        } else {
            out.push(entry.path());
        }
    }
    Ok(())
}

/// The directory opened for a flush of its entries (Unix), if it can be.
fn durable_dir(dir: &Path) -> Option<File> {
    if cfg!(unix) {
        File::open(dir).ok()
    } else {
        None
    }
}
