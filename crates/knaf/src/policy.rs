//! Policy files: a whole KNAF model with where it came from, in the versioned `rkhs` format.

use std::path::Path;

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use crate::config::TrainConfig;
use crate::error::{Error, Result};
use crate::model::Knaf;
use crate::sim::SimSettings;
use crate::train::{Checkpoint, CheckpointV3};

/// The kind tag of policy files.
pub const POLICY_KIND: rkhs::file::Kind = rkhs::file::Kind::new("KNAFPOL");
/// The payload version of policy files this build writes. Version 3 adds
/// [`Provenance::changes`], the settings changed deliberately on resume; version 2 (the
/// simulator settings and the training config as typed data, no changes) is still read;
/// version 1 held the config as TOML text and is refused.
pub const POLICY_VERSION: u32 = 3;
/// The kind tag of checkpoint files.
pub const CHECKPOINT_KIND: rkhs::file::Kind = rkhs::file::Kind::new("KNAFCKPT");
/// The payload version of checkpoint files. Version 4 holds one [`crate::TrainerState`]
/// (the exploration generator's whole state included, and the commands a shield replaced,
/// [`crate::EpisodeRecord::interventions`]) and the environment's state; version 3 (the same
/// without the intervention counts) is still read, older versions are refused.
pub const CHECKPOINT_VERSION: u32 = 4;

/// Where a policy came from.
///
/// `sim` is always present: the settings a trained policy ran with (equal to `config.sim`),
/// or for a composite those of the policies composed. `config` is the whole training config
/// of a trained policy and `None` for a composite (which was not trained with one).
/// [`PolicyFile::load`] checks that the two agree.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct Provenance {
    /// The world (or environment) it was trained in, or the policies it was composed from.
    pub source: String,
    /// The training seed (for a composite: the composition's seed).
    pub seed: u64,
    /// Training steps (0 for a composite).
    pub steps: u64,
    /// The version of this crate that wrote it.
    pub crate_version: String,
    /// The simulator settings the policy runs with.
    pub sim: SimSettings,
    /// The training config (`None` for composites). Stored as TOML text inside the payload:
    /// the config's schedules are untagged, which bincode cannot decode.
    #[serde(with = "crate::config::option_as_toml")]
    pub config: Option<TrainConfig>,
    /// Settings changed deliberately when the run was resumed, in the order they were made
    /// (empty for a run trained with one config throughout, and for a composite). `config`
    /// holds the settings of the last stretch.
    pub changes: Vec<SettingChange>,
}

/// One setting changed deliberately when a run was resumed from a checkpoint.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct SettingChange {
    /// The training step the run was resumed at.
    pub step: u64,
    /// The setting, as a config key path (`beta`, `sim.range_noise`, `seed`, `world`).
    pub field: String,
    /// Its value before, as TOML text (a hash for a world's content).
    pub old: String,
    /// Its value after.
    pub new: String,
}

impl std::fmt::Display for SettingChange {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} changed from {} to {} at step {}",
            self.field, self.old, self.new, self.step
        )
    }
}

/// Version 2's provenance: [`Provenance`] without `changes`.
#[derive(Deserialize)]
struct ProvenanceV2 {
    source: String,
    seed: u64,
    steps: u64,
    crate_version: String,
    sim: SimSettings,
    #[serde(with = "crate::config::option_as_toml")]
    config: Option<TrainConfig>,
}

/// Version 2's policy file.
#[derive(Deserialize)]
struct PolicyFileV2 {
    model: Knaf,
    provenance: ProvenanceV2,
}

impl From<PolicyFileV2> for PolicyFile {
    fn from(p: PolicyFileV2) -> Self {
        let v = p.provenance;
        PolicyFile {
            model: p.model,
            provenance: Provenance {
                source: v.source,
                seed: v.seed,
                steps: v.steps,
                crate_version: v.crate_version,
                sim: v.sim,
                config: v.config,
                changes: Vec::new(),
            },
        }
    }
}

impl Provenance {
    /// The provenance of a policy trained in `source` for `steps` steps with `config` (seed
    /// and simulator settings taken from it).
    pub fn trained(source: impl Into<String>, steps: u64, config: TrainConfig) -> Self {
        Provenance {
            source: source.into(),
            seed: config.seed,
            steps,
            crate_version: env!("CARGO_PKG_VERSION").into(),
            sim: config.sim.clone(),
            config: Some(config),
            changes: Vec::new(),
        }
    }

    /// The provenance of a composite of `source` (a description of the policies composed),
    /// made with `seed`, running with `sim`.
    pub fn composite(source: impl Into<String>, seed: u64, sim: SimSettings) -> Self {
        Provenance {
            source: source.into(),
            seed,
            steps: 0,
            crate_version: env!("CARGO_PKG_VERSION").into(),
            sim,
            config: None,
            changes: Vec::new(),
        }
    }
}

/// A policy file's contents: the model (kernel and bandwidths, dictionary, [V, pi, L] weights,
/// the density rho, action bounds, l0) and its provenance.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PolicyFile {
    /// The model.
    pub model: Knaf,
    /// Where it came from.
    pub provenance: Provenance,
}

impl PolicyFile {
    /// Writes the policy atomically.
    pub fn save(&self, path: &Path) -> Result<()> {
        Ok(rkhs::file::save(path, POLICY_KIND, POLICY_VERSION, self)?)
    }

    /// Reads a policy (the current payload version or version 2); a bad file is an error
    /// naming the file and the problem, and a file of an older payload version is refused
    /// with both versions named.
    pub fn load(path: &Path) -> Result<Self> {
        Self::from_bytes(&read(path)?, path)
    }

    /// The bytes [`PolicyFile::save`] writes (for pickling, say).
    ///
    /// # Errors
    /// A value the format cannot encode.
    pub fn to_bytes(&self) -> Result<Vec<u8>> {
        Ok(rkhs::file::encode(POLICY_KIND, POLICY_VERSION, self)?)
    }

    /// Reads a policy from the bytes of a policy file, as [`PolicyFile::load`] does; `origin`
    /// names it in errors.
    ///
    /// # Errors
    /// As [`PolicyFile::load`], without the I/O part.
    pub fn from_bytes(bytes: &[u8], origin: &Path) -> Result<Self> {
        let path = origin;
        let is_v2 =
            rkhs::file::split(bytes).is_ok_and(|(h, _)| h.kind == POLICY_KIND && h.version == 2);
        let p: PolicyFile = if is_v2 {
            decode::<PolicyFileV2>(path, bytes, POLICY_KIND, 2)?.into()
        } else {
            decode_current(
                path,
                bytes,
                POLICY_KIND,
                POLICY_VERSION,
                "policy",
                "which records the simulator settings and the training config as typed data; \
                 train again to write the current version",
            )?
        };
        if let Some(c) = &p.provenance.config
            && c.sim != p.provenance.sim
        {
            return Err(bad_file(
                path,
                "the provenance's simulator settings differ from its training config's".into(),
            ));
        }
        Ok(p)
    }

    /// The simulator settings the policy runs with (what it was trained with, or for a
    /// composite what its parts were trained with).
    pub fn sim_settings(&self) -> &SimSettings {
        &self.provenance.sim
    }

    /// The training config, for a trained policy (`None` for a composite).
    pub fn config(&self) -> Option<&TrainConfig> {
        self.provenance.config.as_ref()
    }
}

impl Checkpoint {
    /// Writes the checkpoint atomically.
    pub fn save(&self, path: &Path) -> Result<()> {
        Ok(rkhs::file::save(
            path,
            CHECKPOINT_KIND,
            CHECKPOINT_VERSION,
            self,
        )?)
    }

    /// Reads a checkpoint: the current payload version, or version 3 (no command replaced
    /// by a shield). An older one has another layout, and reading it as the current one would
    /// misplace every field.
    pub fn load(path: &Path) -> Result<Self> {
        let bytes = read(path)?;
        let is_v3 = rkhs::file::split(&bytes)
            .is_ok_and(|(h, _)| h.kind == CHECKPOINT_KIND && h.version == 3);
        if is_v3 {
            return Ok(decode::<CheckpointV3>(path, &bytes, CHECKPOINT_KIND, 3)?.into());
        }
        decode_current(
            path,
            &bytes,
            CHECKPOINT_KIND,
            CHECKPOINT_VERSION,
            "checkpoint",
            "which saves the whole trainer state in another layout, and cannot be resumed \
             from an older one; train again, or start from a current-version policy file with \
             --init",
        )
    }
}

/// Reads the model of a policy file or of a checkpoint (to start a run from either).
///
/// # Errors
/// As [`PolicyFile::load`] or [`Checkpoint::load`], whichever the file's kind says it is.
pub fn load_model(path: &Path) -> Result<Knaf> {
    let bytes = read(path)?;
    if rkhs::file::split(&bytes).is_ok_and(|(h, _)| h.kind == CHECKPOINT_KIND) {
        Ok(Checkpoint::load(path)?.state.model)
    } else {
        Ok(PolicyFile::load(path)?.model)
    }
}

fn bad_file(path: &Path, message: String) -> Error {
    rkhs::Error::BadFile {
        path: path.to_path_buf(),
        problem: rkhs::FileProblem::Invalid(message),
    }
    .into()
}

fn read(path: &Path) -> Result<Vec<u8>> {
    Ok(std::fs::read(path).map_err(|source| rkhs::Error::Io {
        path: path.to_path_buf(),
        source,
    })?)
}

/// Decodes the bytes of a `kind` file of payload version `version` read from `path`.
fn decode<T: DeserializeOwned>(
    path: &Path,
    bytes: &[u8],
    kind: rkhs::file::Kind,
    version: u32,
) -> Result<T> {
    let bad = |problem| rkhs::Error::BadFile {
        path: path.to_path_buf(),
        problem,
    };
    Ok(rkhs::file::decode(bytes, kind, version).map_err(bad)?.0)
}

/// Decodes a `kind` file of exactly payload version `version`; an older version is an error
/// naming the file, what it is (`what`), both versions and why it cannot be read (`why`).
fn decode_current<T: DeserializeOwned>(
    path: &Path,
    bytes: &[u8],
    kind: rkhs::file::Kind,
    version: u32,
    what: &str,
    why: &str,
) -> Result<T> {
    let (header, _) = rkhs::file::split(bytes).map_err(|problem| rkhs::Error::BadFile {
        path: path.to_path_buf(),
        problem,
    })?;
    if header.kind == kind && header.version < version {
        return Err(bad_file(
            path,
            format!(
                "{what} format version {} predates this build's version {version} ({why})",
                header.version
            ),
        ));
    }
    decode(path, bytes, kind, version)
}
