//! Shared helpers for the criterion benchmarks: synthetic policies to compose.

use knaf::{Density, Knaf};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rkhs::{Expansion, Gaussian, Kernel, KompParams, SparseExpansion};

/// The robot's state: 5 lidar ranges in [0, `MAX_RANGE`] m.
pub const STATE_DIM: usize = 5;
/// The lidar's maximum range, m.
pub const MAX_RANGE: f64 = 5.0;
/// The training bandwidth of the paper's robot task.
pub const BANDWIDTH: f64 = 0.75;

/// `k` synthetic policies of `n` atoms each, the same for the same `seed`, shaped like policies
/// trained in `k` different worlds: 5-D states of lidar ranges in [0, 5] m, bandwidth 0.75, one
/// action in [-1, 1].
///
/// Policy p's atoms are drawn around a centre of its own (the scans typical of its world,
/// spread 0.8 m per beam, clipped to the sensor's range), kept only if no earlier atom of p is
/// more similar than 0.9 (a KOMP dictionary keeps no near-duplicates); so neighbouring
/// policies overlap, as policies of similar worlds do. Its [V, pi, L] output interpolates a
/// smooth function of its own at its atoms (V in about [-100, 100], |pi| < 1, L > 0), and its
/// learned density counts 1 to 200 visits at each of its atoms.
pub fn synthetic_policies(k: usize, n: usize, seed: u64) -> Vec<Knaf> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..k).map(|_| synthetic_policy(n, &mut rng)).collect()
}

fn synthetic_policy(n: usize, rng: &mut ChaCha8Rng) -> Knaf {
    let kernel = Gaussian::isotropic(STATE_DIM, BANDWIDTH).expect("valid bandwidth");
    let centre: Vec<f64> = (0..STATE_DIM)
        .map(|_| rng.random_range(1.0..MAX_RANGE - 1.0))
        .collect();
    let (bias, turn): (f64, f64) = (rng.random_range(-30.0..30.0), rng.random_range(-1.0..1.0));
    let mut atoms: Vec<Vec<f64>> = Vec::with_capacity(n);
    while atoms.len() < n {
        let s: Vec<f64> = centre
            .iter()
            .map(|c| (c + 0.8 * normal(rng)).clamp(0.0, MAX_RANGE))
            .collect();
        if atoms.iter().all(|a| kernel.similarity(a, &s) < 0.9) {
            atoms.push(s);
        }
    }
    // Targets: V, pi, L at every atom; weights W = (K + 1e-6 I)^{-1} Y.
    let y = faer::Mat::from_fn(n, 3, |i, j| {
        let s = &atoms[i];
        let mean = s.iter().sum::<f64>() / STATE_DIM as f64;
        match j {
            0 => 100.0 * (mean - 1.5).tanh() + bias,
            1 => 0.8 * (s[0] - s[4] + turn).tanh(),
            _ => 0.3 + 0.05 * s[2],
        }
    });
    let g = faer::Mat::from_fn(n, n, |i, j| {
        kernel.similarity(&atoms[i], &atoms[j]) + if i == j { 1e-6 } else { 0.0 }
    });
    let w = {
        use faer::linalg::solvers::Solve;
        g.llt(faer::Side::Lower)
            .expect("a Gram matrix of distinct atoms is positive definite")
            .solve(&y)
    };
    let mut f = Expansion::new(kernel.clone(), 3).expect("3 outputs");
    let mut rho = Expansion::new(kernel.clone(), 1).expect("1 output");
    let mut mass = 0.0;
    for (i, a) in atoms.iter().enumerate() {
        f.push(a, &[w[(i, 0)], w[(i, 1)], w[(i, 2)]]);
        let visits = rng.random_range(1..=200) as f64;
        rho.push(a, &[visits]);
        mass += visits;
    }
    let f = SparseExpansion::from_expansion(f, KompParams::default()).expect("factorises");
    let rho = SparseExpansion::from_expansion(rho, KompParams::default()).expect("factorises");
    Knaf::new(kernel, vec![-1.0], vec![1.0], 0.3, 0.7)
        .expect("valid model")
        .with_expansion(f)
        .expect("same kernel and outputs")
        .with_density(Density::from_expansion(rho, 0.7, mass).expect("valid density"))
}

/// A standard normal draw (Box-Muller), so that the helper needs no distribution crate.
fn normal(rng: &mut ChaCha8Rng) -> f64 {
    let u: f64 = rng.random_range(f64::EPSILON..1.0);
    let v: f64 = rng.random();
    (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
}
