//! What the composition tests share: small trained policies.

use knaf::{Knaf, Rates};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rkhs::Gaussian;

/// A policy trained by KNAF updates on random transitions in the box centre +- 1 (states in
/// R^3), with a reward that prefers turning towards `pref`.
pub fn policy(centre: f64, pref: f64, seed: u64) -> Knaf {
    let mut m = Knaf::new(
        Gaussian::isotropic(3, 0.5).unwrap(),
        vec![-0.3],
        vec![0.3],
        0.01,
        0.7,
    )
    .unwrap();
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    let rates = Rates {
        gamma: 0.9,
        lambda: 1e-6,
        alpha: 0.25,
        beta: 0.25,
        zeta: 0.001,
        eps: 0.005,
        pi_update: knaf::PiUpdate::AntiWindup,
    };
    for _ in 0..3000 {
        let s: Vec<f64> = (0..3).map(|_| centre + r.random_range(-1.0..1.0)).collect();
        let s2: Vec<f64> = s.iter().map(|v| v + r.random_range(-0.1..0.1)).collect();
        let a = [r.random_range(-0.3..0.3)];
        let reward = 1.0 - 10.0 * (a[0] - pref).powi(2);
        m.update(&s, &a, reward, Some(&s2), &rates).unwrap();
    }
    m
}
