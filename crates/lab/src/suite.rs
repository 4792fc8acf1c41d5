//! Suites of worlds for the held-out benchmark and for training specialists: a manifest of
//! generated worlds (`worlds/heldout/manifest.toml`), the paper's worlds as a control, and the
//! start poses each world is tested from.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Deserialize;
use sim2d::{Drivability, Family, FamilyParams, LatticeParams, Pose, World};

use crate::error::{Error, Result};
use crate::heldout::SuiteWorld;
use crate::paper;

/// One `[[world]]` of a manifest: a generated world's name, family, seed and parameters.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ManifestEntry {
    /// The world's name; its file is `<name>.toml` beside the manifest.
    pub name: String,
    /// The generator family.
    pub family: String,
    /// The generator seed.
    pub seed: u64,
    /// Family parameters that differ from the defaults.
    #[serde(default)]
    pub params: BTreeMap<String, toml::Value>,
}

impl ManifestEntry {
    /// The generator parameters: the family's defaults with this entry's overrides.
    pub fn family_params(&self) -> Result<FamilyParams> {
        let bad = |message: String| Error::Invalid {
            what: "manifest",
            message: format!("world {:?}: {message}", self.name),
        };
        let family: Family = self.family.parse().map_err(|e| bad(format!("{e}")))?;
        let mut params = FamilyParams::defaults(family);
        for (k, v) in &self.params {
            let value = match v {
                toml::Value::Float(f) => *f,
                toml::Value::Integer(i) => *i as f64,
                other => return Err(bad(format!("parameter {k} must be a number, got {other}"))),
            };
            params.set(k, value).map_err(|e| bad(format!("{e}")))?;
        }
        Ok(params)
    }
}

/// A manifest file: the worlds, and the seed of the random start poses.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    /// Seed of the start poses drawn in each world (mixed with the world's name).
    #[serde(default)]
    pub start_seed: u64,
    /// The worlds.
    pub world: Vec<ManifestEntry>,
}

impl Manifest {
    /// Reads a manifest; names must be unique plain file names.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(Error::io(path))?;
        let m: Manifest = toml::from_str(&text).map_err(|e| Error::Invalid {
            what: "manifest",
            message: format!("{}: {e}", path.display()),
        })?;
        let mut seen = std::collections::HashSet::new();
        for e in &m.world {
            if e.name.is_empty() || e.name.contains(['/', '\\']) || e.name.starts_with('.') {
                return Err(Error::Invalid {
                    what: "manifest",
                    message: format!(
                        "{}: world name {:?} is not a plain file name",
                        path.display(),
                        e.name
                    ),
                });
            }
            if !seen.insert(e.name.clone()) {
                return Err(Error::Invalid {
                    what: "manifest",
                    message: format!("{}: world {:?} is listed twice", path.display(), e.name),
                });
            }
        }
        Ok(m)
    }
}

/// FNV-1a of a name, to give each world its own stream of start poses.
fn name_hash(name: &str) -> u64 {
    name.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

/// The start poses of `world`: its spawn, then `random` poses drawn from its viability kernel
/// (poses from which this robot can drive forever without a crash) with `seed`.
pub fn starts(world: &World, random: usize, seed: u64) -> Result<Vec<Pose>> {
    let kernel = Drivability::check(world, &LatticeParams::default())?;
    let mut poses = vec![world.spawn()];
    let drawn = kernel.viable_poses(random, seed ^ name_hash(world.name()));
    if drawn.len() < random {
        return Err(Error::Invalid {
            what: "starts",
            message: format!(
                "{}: only {} viable start poses, {random} wanted",
                world.origin(),
                drawn.len()
            ),
        });
    }
    poses.extend(drawn);
    Ok(poses)
}

/// The worlds of the manifest at `path` (files beside it, family as listed), each with its
/// spawn and `random` start poses.
pub fn load(path: &Path, random: usize) -> Result<Vec<SuiteWorld>> {
    let m = Manifest::load(path)?;
    let dir = path.parent().unwrap_or(Path::new("."));
    m.world
        .iter()
        .map(|e| {
            let file = dir.join(format!("{}.toml", e.name));
            let w = World::load(&file)?;
            Ok(SuiteWorld {
                name: e.name.clone(),
                family: e.family.clone(),
                starts: starts(&w, random, m.start_seed)?,
                path: file,
            })
        })
        .collect()
}

/// The paper's four worlds as a control (family `paper`), each with its spawn and `random`
/// start poses drawn with `seed`.
pub fn paper_worlds(worlds_dir: &Path, random: usize, seed: u64) -> Result<Vec<SuiteWorld>> {
    paper::WORLDS
        .iter()
        .map(|name| {
            let file: PathBuf = paper::world_file(worlds_dir, name);
            let w = World::load(&file)?;
            Ok(SuiteWorld {
                name: (*name).to_string(),
                family: "paper".into(),
                starts: starts(&w, random, seed)?,
                path: file,
            })
        })
        .collect()
}
