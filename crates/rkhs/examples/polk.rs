//! Online sparse kernel regression with `rkhs`: POLK (parsimonious online learning with
//! kernels, Koppel et al. 2017) = functional stochastic gradient descent + KOMP pruning.
//!
//! The task: learn y = sin(3x) + 0.5x from a stream of noisy samples (x uniform in [-2, 2],
//! noise N(0, 0.1^2)), one sample at a time. Every few hundred steps the example prints the
//! model order (number of atoms) and the RMSE on a held-out grid against the noise-free
//! function. Run with `cargo run --release -p rkhs --example polk`.
//!
//! [`rkhs::Polk`] takes one step per sample, for the squared loss l(f) = 1/2 (f(x) - y)^2 with
//! a small regulariser lambda:
//!
//! 1. f <- (1 - step * lambda) f                    (the regulariser's gradient: shrink);
//! 2. f <- f + step * (y - f(x)) k(x, .)             (the loss's functional gradient: one atom);
//! 3. prune with budget eps = K step^2: KOMP removes the atoms whose removal, with the others
//!    re-projected, moves f by at most sqrt(eps) in RKHS norm. Usually it is the new atom
//!    itself that goes (its information is folded into the old atoms), so the model order stays
//!    bounded while the error keeps falling.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use rkhs::{Gaussian, KompParams, Polk, PolkParams, SparseExpansion};

/// The function to learn.
fn truth(x: f64) -> f64 {
    (3.0 * x).sin() + 0.5 * x
}

/// Root-mean-square error of f against the noise-free function on a grid of held-out points.
fn rmse(f: &SparseExpansion, grid: &[f64]) -> f64 {
    let mut out = [0.0];
    let sum: f64 = grid
        .iter()
        .map(|&x| {
            // `eval_into` evaluates without allocating; `eval` returns a Vec.
            f.eval_into(&[x], &mut out);
            (out[0] - truth(x)).powi(2)
        })
        .sum();
    (sum / grid.len() as f64).sqrt()
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // The kernel: a Gaussian of bandwidth 0.2 on R^1 (one bandwidth per input dimension).
    let kernel = Gaussian::new([0.2])?;
    // POLK's parameters: a constant step, a tiny regulariser, and the compression budget
    // eps = K * step^2 (Koppel et al.: the pruning error per step must shrink with the step
    // for SGD to converge to a neighbourhood of the optimum).
    let step = 0.1;
    let params = PolkParams::default()
        .step_size(step)
        .regularizer(1e-4)
        .eps(1e-2 * step * step);
    // One output (M = 1); the default KOMP parameters (jitter 1e-9, periodic refresh of the
    // inverse Gram matrix against drift).
    let mut polk = Polk::new(kernel, 1, KompParams::default(), params)?;

    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let noise = Normal::new(0.0, 0.1)?;
    // Held out: a regular grid, never trained on.
    let grid: Vec<f64> = (0..201).map(|i| -2.0 + 4.0 * i as f64 / 200.0).collect();

    println!(
        "{:>6}  {:>5}  {:>8}  {:>6}",
        "step", "atoms", "rmse", "kept"
    );
    let mut kept = 0;
    for t in 1..=6000 {
        // A new sample from the stream.
        let x = rng.random_range(-2.0..2.0);
        let y = truth(x) + noise.sample(&mut rng);

        // 1. shrink, 2. append the new atom with weight step * (y - f(x)), 3. prune.
        let report = polk.fit_one(&[x], &[y]);
        // `report.removed` atoms went (counting the new one if it was dropped at once) and
        // `report.error_sq <= eps` is how far, in squared RKHS norm, pruning moved f.
        if report.kept_new {
            kept += 1;
        }

        if t % 500 == 0 || t == 50 || t == 200 {
            let f = polk.expansion();
            println!(
                "{t:>6}  {:>5}  {:>8.4}  {:>6}",
                f.len(),
                rmse(f, &grid),
                kept
            );
            kept = 0;
        }
    }

    // The learnt model is an ordinary expansion: iterate its atoms and weights, evaluate it,
    // or save it with `Expansion::save` (a versioned file format).
    let f = polk.into_expansion();
    let (lo, hi) = f
        .iter()
        .map(|(a, _)| a[0])
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), a| {
            (l.min(a), h.max(a))
        });
    println!(
        "final: {} atoms spread over [{lo:.2}, {hi:.2}], squared RKHS norm {:.3}, rmse {:.4} \
         (noise std 0.1)",
        f.len(),
        f.norm_sq(),
        rmse(&f, &grid)
    );
    Ok(())
}
