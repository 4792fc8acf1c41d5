//! Inputs shared by the crate's unit tests (test builds only).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::{Gaussian, KompParams, PruneReport, SparseExpansion};

/// The benches' online regression stream: `steps` samples x uniform in [0, 3)^5 (ChaCha8
/// seeded with `seed`) with three targets, each one POLK step on a Gaussian expansion of
/// bandwidth `sigma` (f(x) read, weights shrunk by 1 - 1e-6, then `append_and_prune` of
/// 0.5 (y - f(x)) within `eps`). `each` sees the expansion and the report after every step.
pub(crate) fn online_stream(
    sigma: f64,
    refresh: Option<usize>,
    eps: f64,
    seed: u64,
    steps: usize,
    mut each: impl FnMut(&SparseExpansion, PruneReport),
) -> SparseExpansion {
    let kernel = Gaussian::isotropic(5, sigma).unwrap();
    let params = KompParams::default().refresh_interval(refresh);
    let mut f = SparseExpansion::new(kernel, 3, params).unwrap();
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    for _ in 0..steps {
        let x: [f64; 5] = std::array::from_fn(|_| r.random_range(0.0..3.0));
        let y = [
            (1.3 * x[0]).sin() + 0.5 * x[1],
            x[2] * x[3] * 0.1,
            x[4].cos(),
        ];
        let fx = f.eval(&x);
        let w: [f64; 3] = std::array::from_fn(|j| 0.5 * (y[j] - fx[j]));
        f.scale_weights(1.0 - 1e-6);
        let report = f.append_and_prune(&x, &w, eps);
        each(&f, report);
    }
    f
}
