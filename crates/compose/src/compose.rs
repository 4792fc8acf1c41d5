//! Algorithm 2 (composition with conflict resolution) and the least-squares baseline.

use faer::Mat;
use faer::linalg::solvers::Solve;
use knaf::{Density, Knaf};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use rkhs::{Expansion, Gaussian, KompParams, SparseExpansion};

use crate::error::{Error, Result};

/// How conflicts between policies are resolved: whose density is highest at a state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Resolution {
    /// The learned density of visited states rho, as a count of visits.
    Learned,
    /// The paper's proxy: the sum of kernels over each policy's own dictionary, i.e. where the
    /// policy placed atoms. The default: over 16 independently trained policy sets (`cargo
    /// xtask train-all --seeds 16`, then `cargo xtask crossval --seeds 16`), composites kept
    /// their components' skill in 345 of 448 (set, cell) pairs with it, against 295 for
    /// [`Resolution::Learned`] and 276 for [`Resolution::Normalized`].
    #[default]
    Dictionary,
    /// The learned density divided by its mass (the number of training steps): a probability
    /// density, so a policy that trained longer does not outvote the others everywhere.
    Normalized,
    /// The policy with the nearest atom: max_n k(d_n, s) over each policy's own dictionary.
    /// For [`Switching`](crate::Switching) only, where it is the best rule measured (408 of
    /// 448 skill pairs over 16 policy sets, against 382 for the dictionary proxy). It cannot
    /// resolve conflicts at pooled atoms, where every atom is its own nearest atom, so
    /// [`compose`] rejects it.
    Nearest,
}

/// How the composite's weights are found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Method {
    /// Algorithm 2: visit the pooled atoms in seeded random order; where the atom's own policy
    /// has the highest density, set Pi <- Pi + (f_i(s) - Pi(s)) k(s, .); then KOMP. With
    /// [`ComposeOptions::refine`] the weights are then solved so that Pi fits each winning
    /// atom's own policy, the paper's stated goal and (at a vanishing ridge) the limit of
    /// repeating the loop (each repetition is a Gauss-Seidel sweep on K W = Y).
    #[default]
    Sequential,
    /// The authors' first approach: a least-squares interpolation of every policy at all of
    /// its pooled atoms, with no conflict resolution, then KOMP.
    LeastSquares,
}

/// Parameters of [`compose`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ComposeOptions {
    /// How the weights are found. Default [`Method::Sequential`] (Algorithm 2).
    pub method: Method,
    /// How conflicts are resolved. Default [`Resolution::Dictionary`], the paper's proxy.
    pub resolution: Resolution,
    /// KOMP budget of the final compression. Default 3.0 (the training budget).
    pub eps: f64,
    /// Seed of the visiting order. Default 0.
    pub seed: u64,
    /// Ridge added to the Gram matrix by the solving methods (kernel ridge regression; the
    /// kernel is 1 on the diagonal). Default 1e-9: an exact interpolant, so that composing one
    /// policy gives it back. Winning atoms of different policies can lie close together with
    /// different targets, and the exact interpolant then swings between them; a larger ridge
    /// smooths it at the price of shrinking every value a little. Measured over 16 policy sets
    /// (skill pairs of 448): 345 at 1e-9, 346 at 1e-4, 365 at 1e-2, 360 at 1e-1.
    pub ridge: f64,
    /// After Algorithm 2's single pass, solve for the interpolating weights on its dictionary
    /// (one Cholesky solve). Default true; false is the paper's loop exactly, which leaves the
    /// early atoms' values disturbed by the later corrections.
    pub refine: bool,
}

impl Default for ComposeOptions {
    fn default() -> Self {
        ComposeOptions {
            method: Method::Sequential,
            resolution: Resolution::default(),
            eps: 3.0,
            seed: 0,
            ridge: 1e-9,
            refine: true,
        }
    }
}

impl ComposeOptions {
    /// Sets the method.
    #[must_use]
    pub fn method(mut self, m: Method) -> Self {
        self.method = m;
        self
    }
    /// Sets the conflict resolution.
    #[must_use]
    pub fn resolution(mut self, r: Resolution) -> Self {
        self.resolution = r;
        self
    }
    /// Sets the KOMP budget.
    #[must_use]
    pub fn eps(mut self, eps: f64) -> Self {
        self.eps = eps;
        self
    }
    /// Sets whether [`Method::Sequential`] refines its weights to the exact interpolant.
    #[must_use]
    pub fn refine(mut self, refine: bool) -> Self {
        self.refine = refine;
        self
    }
    /// Sets the ridge of the solves.
    #[must_use]
    pub fn ridge(mut self, ridge: f64) -> Self {
        self.ridge = ridge;
        self
    }

    /// Sets the seed.
    #[must_use]
    pub fn seed(mut self, seed: u64) -> Self {
        self.seed = seed;
        self
    }

    fn validate(&self) -> Result<()> {
        if !(self.eps.is_finite() && self.eps >= 0.0) {
            return Err(Error::Parameter {
                what: "eps",
                message: format!("must be finite and >= 0, got {}", self.eps),
            });
        }
        if self.method == Method::Sequential && self.resolution == Resolution::Nearest {
            return Err(Error::Parameter {
                what: "resolution",
                message: "Nearest cannot resolve conflicts at pooled atoms (each atom is its own \
                          nearest atom); use it with the Switching controller, and Dictionary, \
                          Learned or Normalized to compose"
                    .into(),
            });
        }
        if !(self.ridge.is_finite() && self.ridge > 0.0) {
            return Err(Error::Parameter {
                what: "ridge",
                message: format!("must be finite and > 0, got {}", self.ridge),
            });
        }
        Ok(())
    }
}

/// The density of policy `p` at `s` under `resolution`.
pub fn density(p: &Knaf, s: &[f64], resolution: Resolution) -> f64 {
    match resolution {
        Resolution::Learned => p.density().value(s),
        Resolution::Dictionary => p.proxy_density(s),
        Resolution::Normalized => p.density().value(s) / p.density().mass().max(1.0),
        Resolution::Nearest => p.expansion().max_similarity(s),
    }
}

/// Checks that the policies can be composed: same kernel and bandwidths, state and action
/// dimensions, action bounds and l0.
pub fn check_compatible(policies: &[&Knaf]) -> Result<()> {
    let first = policies.first().ok_or(Error::Empty)?;
    for (index, p) in policies.iter().enumerate().skip(1) {
        let mismatch = |what, a: String, b: String| {
            Err(Error::Mismatch {
                index,
                what,
                first: a,
                other: b,
            })
        };
        if p.state_dim() != first.state_dim() {
            return mismatch(
                "state dimension",
                first.state_dim().to_string(),
                p.state_dim().to_string(),
            );
        }
        if p.kernel().bandwidths() != first.kernel().bandwidths() {
            return mismatch(
                "kernel bandwidths",
                format!("{:?}", first.kernel().bandwidths()),
                format!("{:?}", p.kernel().bandwidths()),
            );
        }
        if p.action_dim() != first.action_dim() {
            return mismatch(
                "action dimension",
                first.action_dim().to_string(),
                p.action_dim().to_string(),
            );
        }
        if p.action_bounds() != first.action_bounds() {
            return mismatch(
                "action bounds",
                format!("{:?}", first.action_bounds()),
                format!("{:?}", p.action_bounds()),
            );
        }
        if p.l0() != first.l0() {
            return mismatch("l0", first.l0().to_string(), p.l0().to_string());
        }
    }
    Ok(())
}

/// One pooled atom: its coordinates, its policy and its own policy's outputs there.
struct Pooled {
    owner: usize,
    atom: Vec<f64>,
    target: Vec<f64>,
}

fn pool(policies: &[&Knaf]) -> Vec<Pooled> {
    let mut out = Vec::new();
    for (owner, p) in policies.iter().enumerate() {
        let f = p.expansion();
        for (atom, _) in f.iter() {
            out.push(Pooled {
                owner,
                atom: atom.to_vec(),
                target: f.eval(atom),
            });
        }
    }
    out
}

/// Whether `p`'s own policy is strictly denser at its atom than every other policy.
fn wins(policies: &[&Knaf], p: &Pooled, resolution: Resolution) -> bool {
    let own = density(policies[p.owner], &p.atom, resolution);
    policies
        .iter()
        .enumerate()
        .filter(|(k, _)| *k != p.owner)
        .all(|(_, q)| own > density(q, &p.atom, resolution))
}

/// Composes `policies` into one complete KNAF model (the whole [V, pi, L] output, and the sum
/// of the densities), which can be evaluated, composed again and trained further.
pub fn compose(policies: &[&Knaf], opts: &ComposeOptions) -> Result<Knaf> {
    opts.validate()?;
    check_compatible(policies)?;
    let first = policies[0];
    let kernel = first.kernel().clone();
    let m = first.expansion().outputs();
    let mut pooled = pool(policies);
    let mut rng = ChaCha8Rng::seed_from_u64(opts.seed);
    pooled.shuffle(&mut rng);

    let mut pi = Expansion::new(kernel.clone(), m)?;
    match opts.method {
        Method::Sequential => {
            let winners: Vec<&Pooled> = pooled
                .iter()
                .filter(|p| wins(policies, p, opts.resolution))
                .collect();
            let mut cur = vec![0.0; m];
            let mut delta = vec![0.0; m];
            for p in &winners {
                pi.eval_into(&p.atom, &mut cur);
                for ((d, t), c) in delta.iter_mut().zip(&p.target).zip(&cur) {
                    *d = t - c;
                }
                pi.push(&p.atom, &delta);
            }
            if opts.refine && !winners.is_empty() {
                let weights = solve_interpolation(&kernel, &winners, m, opts.ridge)?;
                for (i, w) in pi.weights_mut().chunks_exact_mut(m).enumerate() {
                    for (j, v) in w.iter_mut().enumerate() {
                        *v = weights[(i, j)];
                    }
                }
            }
        }
        Method::LeastSquares => {
            let all: Vec<&Pooled> = pooled.iter().collect();
            let weights = solve_interpolation(&kernel, &all, m, opts.ridge)?;
            for (i, p) in all.iter().enumerate() {
                let w: Vec<f64> = (0..m).map(|j| weights[(i, j)]).collect();
                pi.try_push(&p.atom, &w)?;
            }
        }
    }
    let mut sparse = SparseExpansion::from_expansion(pi, KompParams::default())?;
    sparse.prune(opts.eps);
    let density = sum_densities(policies)?;
    Ok(first.clone().with_expansion(sparse)?.with_density(density))
}

/// W = (K + ridge I)^{-1} Y over the chosen atoms.
fn solve_interpolation(
    kernel: &Gaussian,
    chosen: &[&Pooled],
    m: usize,
    ridge: f64,
) -> Result<Mat<f64>> {
    use rkhs::Kernel;
    let n = chosen.len();
    let k = Mat::from_fn(n, n, |i, j| {
        kernel.similarity(&chosen[i].atom, &chosen[j].atom) + if i == j { ridge } else { 0.0 }
    });
    let y = Mat::from_fn(n, m, |i, j| chosen[i].target[j]);
    if n == 0 {
        return Ok(y);
    }
    let llt = k
        .as_ref()
        .llt(faer::Side::Lower)
        .map_err(|_| Error::Parameter {
            what: "ridge",
            message: format!(
                "the Gram matrix of {n} pooled atoms is not positive definite; increase the ridge"
            ),
        })?;
    Ok(llt.solve(y.as_ref()))
}

/// rho of the composite: the sum of the components' densities (their masses add), pruned with
/// the first policy's density tolerance.
fn sum_densities(policies: &[&Knaf]) -> Result<Density> {
    let first = policies[0].density();
    let mut e = Expansion::new(first.expansion().kernel().clone(), 1)?;
    let mut mass = 0.0;
    for p in policies {
        for (atom, w) in p.density().expansion().iter() {
            e.try_push(atom, w)?;
        }
        mass += p.density().mass();
    }
    let tol = first.tolerance();
    let mut s = SparseExpansion::from_expansion(e, KompParams::default())?;
    s.prune(tol * tol);
    Ok(Density::from_expansion(s, tol, mass)?)
}
