//! Fixtures shared by knaf's integration tests: the Round world's environment and a small
//! untrained model.
#![allow(dead_code)]

use knaf::{Knaf, PolicyFile, Provenance};
use rkhs::Gaussian;

/// `worlds/round.toml` with the default environment parameters.
pub fn round_env() -> sim2d::Env {
    let world = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../worlds/round.toml");
    sim2d::Env::from_file(world, sim2d::EnvParams::builder().build().unwrap()).unwrap()
}

/// An empty model on the Round world's state space (R^5, bandwidth 0.75), one action in
/// [-0.3, 0.3], l0 = 0.01, density tolerance 0.7.
pub fn small_model() -> Knaf {
    Knaf::new(
        Gaussian::isotropic(5, 0.75).unwrap(),
        vec![-0.3],
        vec![0.3],
        0.01,
        0.7,
    )
    .unwrap()
}

/// The bytes of `m` as a policy file with a default provenance: what a run's policy is, to
/// compare runs byte for byte.
pub fn encode(m: &Knaf) -> Vec<u8> {
    rkhs::file::encode(
        knaf::POLICY_KIND,
        knaf::POLICY_VERSION,
        &PolicyFile {
            model: m.clone(),
            provenance: Provenance::default(),
        },
    )
    .unwrap()
}
