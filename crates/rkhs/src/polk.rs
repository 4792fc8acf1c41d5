//! `Polk`: online sparse kernel regression, functional stochastic gradient descent on the
//! squared loss pruned by KOMP after every sample (POLK, Koppel et al. 2017).

use serde::{Deserialize, Serialize};

use crate::error::{Result, check_non_negative, check_positive};
use crate::expansion::Expansion;
use crate::kernel::{Gaussian, Kernel};
use crate::sparse::{KompParams, PruneReport, SparseExpansion};

/// The learning parameters of [`Polk`], validated once by [`PolkParams::validate`] (which
/// [`Polk::new`] and [`Polk::from_sparse`] call).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PolkParams {
    /// The gradient step eta: each sample adds the atom x with weights eta (y - f(x)).
    /// Finite and > 0; default 0.5.
    pub step_size: f64,
    /// The KOMP budget per sample, in squared (jittered) RKHS norm: the pruning after a sample
    /// moves f by at most sqrt(eps). Finite and >= 0; default 1e-4.
    pub eps: f64,
    /// The regulariser lambda of the loss 1/2 (f(x) - y)^2 + lambda/2 ||f||^2: before each new
    /// atom, f is shrunk by the factor 1 - step_size * lambda (nothing is done when it is 0).
    /// Finite and >= 0; default 0.
    pub regularizer: f64,
}

impl Default for PolkParams {
    fn default() -> Self {
        PolkParams {
            step_size: 0.5,
            eps: 1e-4,
            regularizer: 0.0,
        }
    }
}

impl PolkParams {
    setters! {
        /// Sets the gradient step.
        step_size: f64;
        /// Sets the KOMP budget per sample.
        eps: f64;
        /// Sets the regulariser lambda.
        regularizer: f64;
    }

    /// Checks the parameters, in the order step size, budget, regulariser. An error is
    /// [`Error::InvalidParameter`](crate::Error::InvalidParameter) with `what` the field's
    /// name and a message such as `"must be finite and > 0, got 0"`.
    pub fn validate(&self) -> Result<()> {
        check_positive("step_size", self.step_size)?;
        check_non_negative("eps", self.eps)?;
        check_non_negative("regularizer", self.regularizer)?;
        Ok(())
    }
}

/// An online sparse kernel regressor: POLK (parsimonious online learning with kernels).
///
/// Each sample (x, y) takes one step of functional stochastic gradient descent on the squared
/// loss 1/2 (f(x) - y)^2 + lambda/2 ||f||^2, then prunes with KOMP:
///
/// 1. f <- (1 - eta lambda) f (skipped when lambda = 0);
/// 2. f <- f + eta (y - f(x)) k(x, .), with f(x) read before step 1;
/// 3. KOMP removes atoms while the squared RKHS change stays within eps
///    ([`SparseExpansion::append_and_prune`]); usually the new atom itself goes, its
///    information projected onto the old atoms, so the model order stays bounded.
///
/// ```
/// use rkhs::{Gaussian, KompParams, Polk, PolkParams};
///
/// let params = PolkParams::default().step_size(0.5).eps(1e-4);
/// let mut f = Polk::new(Gaussian::new([0.3])?, 1, KompParams::default(), params)?;
/// for t in 0..2000 {
///     let x = [(t as f64 * 0.618_034) % 1.0 * 6.0 - 3.0];
///     f.fit_one(&x, &[x[0].sin()]);
/// }
/// assert!((f.predict(&[1.0])[0] - 1.0f64.sin()).abs() < 0.05);
/// assert!(f.expansion().len() < 60);
/// Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone)]
pub struct Polk<K = Gaussian> {
    f: SparseExpansion<K>,
    params: PolkParams,
    /// f(x), then the new atom's weights.
    scratch: Vec<f64>,
}

impl<K: Kernel> Polk<K> {
    /// A model with no atoms: `outputs` values per sample, KOMP with `komp`.
    pub fn new(kernel: K, outputs: usize, komp: KompParams, params: PolkParams) -> Result<Self> {
        params.validate()?;
        Self::from_sparse(SparseExpansion::new(kernel, outputs, komp)?, params)
    }

    /// Goes on learning from an expansion (for example one loaded with [`Expansion::load`]).
    pub fn from_expansion(f: Expansion<K>, komp: KompParams, params: PolkParams) -> Result<Self> {
        params.validate()?;
        Self::from_sparse(SparseExpansion::from_expansion(f, komp)?, params)
    }

    /// Goes on learning from a sparse expansion.
    pub fn from_sparse(f: SparseExpansion<K>, params: PolkParams) -> Result<Self> {
        params.validate()?;
        Ok(Polk {
            f,
            params,
            scratch: Vec::new(),
        })
    }

    /// One sample: `x` (dim values), `y` (outputs values). Returns what the prune did
    /// ([`PruneReport::kept_new`]: whether x stayed as an atom). Does not allocate once the
    /// scratch has grown. Non-finite values make the model non-finite.
    #[track_caller]
    pub fn fit_one(&mut self, x: &[f64], y: &[f64]) -> PruneReport {
        let m = self.f.outputs();
        assert_eq!(y.len(), m, "y has the wrong length");
        self.scratch.resize(m, 0.0);
        self.f.eval_into(x, &mut self.scratch);
        let step = self.params.step_size;
        for (w, yi) in self.scratch.iter_mut().zip(y) {
            *w = step * (yi - *w);
        }
        if self.params.regularizer != 0.0 {
            self.f.scale_weights(1.0 - step * self.params.regularizer);
        }
        let w = std::mem::take(&mut self.scratch);
        let report = self.f.append_and_prune(x, &w, self.params.eps);
        self.scratch = w;
        report
    }

    /// Every sample in order: `xs` holds the inputs row by row (dim values each), `ys` the
    /// targets (outputs values each). The same as [`Polk::fit_one`] on each row.
    #[track_caller]
    pub fn fit(&mut self, xs: &[f64], ys: &[f64]) {
        let (d, m) = (self.f.dim(), self.f.outputs());
        assert_eq!(xs.len() % d, 0, "xs is not a whole number of rows");
        assert_eq!(
            xs.len() / d * m,
            ys.len(),
            "xs and ys have different numbers of rows"
        );
        for (x, y) in xs.chunks_exact(d).zip(ys.chunks_exact(m)) {
            self.fit_one(x, y);
        }
    }

    /// f(x) into `out` (outputs values), without allocating.
    #[track_caller]
    pub fn predict_into(&self, x: &[f64], out: &mut [f64]) {
        self.f.eval_into(x, out);
    }

    /// f(x).
    #[track_caller]
    pub fn predict(&self, x: &[f64]) -> Vec<f64> {
        self.f.eval(x)
    }

    /// f at every row of `xs` (dim values each) into the rows of `out` (outputs values each),
    /// row by row with the bits of [`Polk::predict_into`].
    #[track_caller]
    pub fn predict_rows_into(&self, xs: &[f64], out: &mut [f64]) {
        let (d, m) = (self.f.dim(), self.f.outputs());
        assert_eq!(xs.len() % d, 0, "xs is not a whole number of rows");
        assert_eq!(xs.len() / d * m, out.len(), "out has the wrong length");
        for (x, o) in xs.chunks_exact(d).zip(out.chunks_exact_mut(m)) {
            self.f.eval_into(x, o);
        }
    }

    /// The learnt function: atoms, weights, kernel, norms, KOMP state.
    pub fn expansion(&self) -> &SparseExpansion<K> {
        &self.f
    }

    /// Gives the learnt function back.
    pub fn into_expansion(self) -> SparseExpansion<K> {
        self.f
    }

    /// The learning parameters.
    pub fn params(&self) -> &PolkParams {
        &self.params
    }
}

#[cfg(test)]
mod tests {
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    use super::*;
    use crate::error::Error;

    fn truth(x: f64) -> f64 {
        (3.0 * x).sin() + 0.5 * x
    }

    /// The example's stream: x uniform in [-2, 2], y = truth(x) + N(0, 0.1^2).
    fn stream(n: usize) -> Vec<(f64, f64)> {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let noise = Normal::new(0.0, 0.1).unwrap();
        (0..n)
            .map(|_| {
                let x = rng.random_range(-2.0..2.0);
                (x, truth(x) + noise.sample(&mut rng))
            })
            .collect()
    }

    fn bits(f: &SparseExpansion) -> Vec<u64> {
        let mut out: Vec<u64> = f
            .atoms()
            .iter()
            .chain(f.weights())
            .map(|v| v.to_bits())
            .collect();
        out.extend(f.atom_ids());
        out
    }

    /// The loop `examples/polk.rs` ran by hand before `Polk` existed, with its parameters.
    #[test]
    fn equals_the_hand_written_loop_bit_for_bit() {
        let (step, lambda) = (0.1, 1e-4);
        let eps = 1e-2 * step * step;
        let mut reference =
            SparseExpansion::new(Gaussian::new([0.2]).unwrap(), 1, KompParams::default()).unwrap();
        let params = PolkParams::default()
            .step_size(step)
            .eps(eps)
            .regularizer(lambda);
        let mut polk = Polk::new(
            Gaussian::new([0.2]).unwrap(),
            1,
            KompParams::default(),
            params,
        )
        .unwrap();
        let mut kept = 0;
        for (x, y) in stream(3000) {
            let residual = y - reference.eval(&[x])[0];
            reference.scale_weights(1.0 - step * lambda);
            let expected = reference.append_and_prune(&[x], &[step * residual], eps);
            let got = polk.fit_one(&[x], &[y]);
            assert_eq!(got, expected);
            kept += usize::from(got.kept_new);
        }
        assert!(kept > 10, "only {kept} atoms were ever kept");
        assert_eq!(bits(polk.expansion()), bits(&reference));
        assert_eq!(polk.expansion().inverse_gram(), reference.inverse_gram());
    }

    /// Without a regulariser no shrink is taken: the binding's loop, several outputs.
    #[test]
    fn unregularised_fit_equals_the_plain_step_and_fit_one() {
        let kernel = Gaussian::new([0.5, 0.7]).unwrap();
        let mut reference = SparseExpansion::new(kernel.clone(), 2, KompParams::default()).unwrap();
        let mut polk = Polk::new(kernel, 2, KompParams::default(), PolkParams::default()).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let rows: Vec<[f64; 2]> = (0..400)
            .map(|_| std::array::from_fn(|_| rng.random_range(-3.0..3.0)))
            .collect();
        let xs: Vec<f64> = rows.iter().flatten().copied().collect();
        let ys: Vec<f64> = rows
            .iter()
            .flat_map(|x| [x[0].sin() + x[1].sin(), x[0] * x[1] * 0.1])
            .collect();
        for (x, y) in xs.chunks_exact(2).zip(ys.chunks_exact(2)) {
            let fx = reference.eval(x);
            let w = [0.5 * (y[0] - fx[0]), 0.5 * (y[1] - fx[1])];
            reference.append_and_prune(x, &w, 1e-4);
        }
        polk.fit(&xs, &ys);
        assert_eq!(bits(polk.expansion()), bits(&reference));
        let mut one_by_one = Polk::new(
            Gaussian::new([0.5, 0.7]).unwrap(),
            2,
            KompParams::default(),
            PolkParams::default(),
        )
        .unwrap();
        for (x, y) in xs.chunks_exact(2).zip(ys.chunks_exact(2)) {
            one_by_one.fit_one(x, y);
        }
        assert_eq!(bits(one_by_one.expansion()), bits(&reference));
        let mut rows_out = vec![0.0; 2 * 50];
        polk.predict_rows_into(&xs[..100], &mut rows_out);
        for (x, o) in xs[..100].chunks_exact(2).zip(rows_out.chunks_exact(2)) {
            assert_eq!(polk.predict(x), o);
        }
    }

    /// The example's task: within 0.05 RMSE of the noise-free function (noise std 0.1) on a
    /// held-out grid, with far fewer atoms than samples.
    #[test]
    fn learns_a_one_dimensional_function() {
        let params = PolkParams::default()
            .step_size(0.1)
            .eps(1e-4)
            .regularizer(1e-4);
        let mut f = Polk::new(
            Gaussian::new([0.2]).unwrap(),
            1,
            KompParams::default(),
            params,
        )
        .unwrap();
        let grid: Vec<f64> = (0..201)
            .map(|i| -2.0 + 4.0 * f64::from(i) / 200.0)
            .collect();
        let rmse = |f: &Polk| {
            let s: f64 = grid
                .iter()
                .map(|&x| (f.predict(&[x])[0] - truth(x)).powi(2))
                .sum();
            (s / grid.len() as f64).sqrt()
        };
        let before = rmse(&f);
        for (x, y) in stream(6000) {
            f.fit_one(&[x], &[y]);
        }
        let after = rmse(&f);
        assert!(
            before > 0.5,
            "the untrained model is already close: {before}"
        );
        assert!(after < 0.05, "rmse {after}");
        assert!(
            f.expansion().len() < 100,
            "model order {}",
            f.expansion().len()
        );
    }

    #[test]
    fn bad_parameters_are_refused_naming_the_field() {
        let cases = [
            (
                PolkParams::default().step_size(0.0),
                "step_size",
                "must be finite and > 0, got 0",
            ),
            (
                PolkParams::default().step_size(f64::NAN),
                "step_size",
                "must be finite and > 0, got NaN",
            ),
            (
                PolkParams::default().eps(-1e-3),
                "eps",
                "must be finite and >= 0, got -0.001",
            ),
            (
                PolkParams::default().eps(f64::INFINITY),
                "eps",
                "must be finite and >= 0, got inf",
            ),
            (
                PolkParams::default().regularizer(-1.0),
                "regularizer",
                "must be finite and >= 0, got -1",
            ),
        ];
        for (params, field, text) in cases {
            for result in [
                Polk::new(
                    Gaussian::new([1.0]).unwrap(),
                    1,
                    KompParams::default(),
                    params,
                )
                .err(),
                Polk::from_expansion(
                    Expansion::new(Gaussian::new([1.0]).unwrap(), 1).unwrap(),
                    KompParams::default(),
                    params,
                )
                .err(),
            ] {
                match result {
                    Some(Error::InvalidParameter { what, message }) => {
                        assert_eq!((what, message.as_str()), (field, text));
                    }
                    other => panic!("{params:?}: {other:?}"),
                }
            }
        }
        assert!(PolkParams::default().eps(0.0).validate().is_ok());
        // The KOMP parameters are checked too.
        let komp = KompParams::default().jitter(0.0);
        assert!(matches!(
            Polk::new(
                Gaussian::new([1.0]).unwrap(),
                1,
                komp,
                PolkParams::default()
            ),
            Err(Error::InvalidParameter { what: "jitter", .. })
        ));
    }
}
