//! Policy files: a whole KNAF model with where it came from, in the versioned `rkhs` format.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::Result;
use crate::model::Knaf;
use crate::train::Checkpoint;

/// The kind tag of policy files.
pub const POLICY_KIND: rkhs::file::Kind = rkhs::file::Kind::new("KNAFPOL");
/// The payload version of policy files this build writes and reads.
pub const POLICY_VERSION: u32 = 1;
/// The kind tag of checkpoint files.
pub const CHECKPOINT_KIND: rkhs::file::Kind = rkhs::file::Kind::new("KNAFCKPT");
/// The payload version of checkpoint files.
pub const CHECKPOINT_VERSION: u32 = 2;

/// Where a policy came from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct Provenance {
    /// The world (or environment) it was trained in, or the policies it was composed from.
    pub source: String,
    /// The training seed.
    pub seed: u64,
    /// Training steps.
    pub steps: u64,
    /// The crate version that wrote it.
    pub crate_version: String,
    /// The training config as TOML (empty for composites).
    pub config: String,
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

    /// Reads a policy; a bad file is an error naming the file and the problem.
    pub fn load(path: &Path) -> Result<Self> {
        Ok(rkhs::file::load(path, POLICY_KIND, POLICY_VERSION)?.0)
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

    /// Reads a checkpoint. Only the current payload version resumes: version 1 did not hold
    /// the exploration-noise state, and reading it as version 2 would misplace every field.
    pub fn load(path: &Path) -> Result<Self> {
        let bytes = std::fs::read(path).map_err(|source| rkhs::Error::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let bad = |problem| rkhs::Error::BadFile {
            path: path.to_path_buf(),
            problem,
        };
        let (header, _) = rkhs::file::split(&bytes).map_err(bad)?;
        if header.kind == CHECKPOINT_KIND && header.version < CHECKPOINT_VERSION {
            return Err(bad(rkhs::FileProblem::Invalid(format!(
                "checkpoint format version {} predates this build's version {CHECKPOINT_VERSION} \
                 (which also saves the exploration-noise state) and cannot be resumed; train \
                 again, or start from the run's policy.knaf with --init",
                header.version
            )))
            .into());
        }
        Ok(
            rkhs::file::decode(&bytes, CHECKPOINT_KIND, CHECKPOINT_VERSION)
                .map_err(bad)?
                .0,
        )
    }
}
