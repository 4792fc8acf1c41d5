//! [`ShieldScan`]: the run-time half of a shield, what it keeps between the steps of an
//! episode beside the filter's own state: its scan's buffers and, when the scan is noisy, the
//! noisy lidar and the noise's generator.

use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;

use super::{Shield, ShieldState, Verdict};
use crate::error::{Result, non_negative};
use crate::lidar::Lidar;
use crate::pose::Pose;
use crate::world::World;

/// Mixed into the seed of a shield scan's noise (`"SHIELD"` in ASCII), so that its stream is
/// apart from the robot's range noise of the same seed.
pub const NOISE_SEED_MIX: u64 = 0x5348_4945_4c44;

/// What a shield keeps between the steps of an episode beside the filter's own state: its
/// scan's buffers and, when the scan is noisy, the noisy lidar and the noise's generator.
/// Owned, so that any environment (a wrapper around [`crate::Env`], a Python binding's) can
/// filter its commands the same way.
///
/// Each [`ShieldScan::filter`] scans the world with the shield's own lidar at the robot's
/// pose, adds the noise (when there is any) from a ChaCha8 generator seeded with
/// `seed ^ NOISE_SEED_MIX`, and calls [`Shield::filter`].
#[derive(Debug, Clone)]
pub struct ShieldScan {
    state: ShieldState,
    scan: Vec<f64>,
    rays: Vec<f64>,
    /// The shield's lidar with the range noise, and the noise's generator.
    noise: Option<(Lidar, ChaCha8Rng)>,
}

/// The noise stream of a shield's scan for `seed`.
fn noise_rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed ^ NOISE_SEED_MIX)
}

impl ShieldScan {
    /// Buffers for `shield` (pass the same shield to [`ShieldScan::filter`]); `range_noise`
    /// (the standard deviation of Gaussian range noise, metres, 0 for none) and `seed` set the
    /// noise of its scan.
    ///
    /// # Errors
    /// [`crate::Error::InvalidParam`] naming `shield range_noise` if it is negative or not
    /// finite.
    pub fn new(shield: &Shield, range_noise: f64, seed: u64) -> Result<Self> {
        non_negative("shield range_noise", range_noise)?;
        let noise = if range_noise > 0.0 {
            let params = shield.lidar().params().clone().noise(range_noise, 0);
            Some((Lidar::new(params)?, noise_rng(seed)))
        } else {
            None
        };
        Ok(Self {
            state: shield.state(),
            scan: vec![0.0; shield.lidar().scan_len()],
            rays: vec![0.0; shield.lidar().scratch_len()],
            noise,
        })
    }

    /// Restarts the scan's noise stream as [`ShieldScan::new`] with `seed` would (nothing
    /// without noise).
    pub fn reseed(&mut self, seed: u64) {
        if let Some((_, rng)) = &mut self.noise {
            *rng = noise_rng(seed);
        }
    }

    /// Forgets the manoeuvre under way (a new episode, or the robot was moved).
    pub fn reset(&mut self) {
        self.state.reset();
    }

    /// The last scan [`ShieldScan::filter`] read (zeros before the first).
    #[must_use]
    pub fn scan(&self) -> &[f64] {
        &self.scan
    }

    /// Scans `world` from `pose` with the shield's lidar (and the noise) and filters
    /// `action`. Allocates nothing.
    ///
    /// # Panics
    /// If `shield` is not the one the buffers were made for (its scan has another length), or
    /// `action` is NaN.
    #[track_caller]
    pub fn filter(&mut self, shield: &Shield, world: &World, pose: Pose, action: f64) -> Verdict {
        shield
            .lidar()
            .scan_into(world, pose, &mut self.rays, &mut self.scan);
        if let Some((noisy, rng)) = &mut self.noise {
            noisy.add_noise(rng, &mut self.scan);
        }
        shield.filter(&self.scan, action, &mut self.state)
    }
}
