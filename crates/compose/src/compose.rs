//! Algorithm 2 (composition with conflict resolution) and the least-squares baseline.

use faer::Mat;
use faer::linalg::solvers::Solve;
use knaf::{Density, Knaf};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use rkhs::{Expansion, Gaussian, KompParams, SparseExpansion};

use crate::error::{Error, Result};

/// How conflicts between policies are resolved: whose density is highest at a state (or, for
/// [`Method::Blend`], how much each policy speaks there).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Resolution {
    /// The learned density of visited states rho, as a count of visits.
    Learned,
    /// The paper's proxy: the sum of kernels over each policy's own dictionary, i.e. where the
    /// policy placed atoms. The default: over 32 independently trained policy sets (`cargo
    /// xtask train-all --seeds 32`, then `cargo xtask crossval --seeds 32`), blended
    /// composites kept their components' skill in 852 of 896 (set, cell) pairs with it,
    /// against 810 for [`Resolution::Learned`] and 809 for [`Resolution::Normalized`]; with
    /// [`Method::Sequential`], 714 against 646 for the learned rho.
    #[default]
    Dictionary,
    /// The learned density divided by its mass (the number of training steps): a probability
    /// density, so a policy that trained longer does not outvote the others everywhere.
    Normalized,
    /// The policy with the nearest atom: max_n k(d_n, s) over each policy's own dictionary.
    /// For the run-time controllers only. With [`Switching`](crate::Switching) it is the best
    /// rule measured (845 of 896 skill pairs over 32 policy sets, against 781 for the
    /// dictionary proxy); with [`Mixture`](crate::Mixture) it scores 836. It cannot resolve
    /// conflicts at pooled atoms, where every atom is its own nearest atom, so [`compose`]
    /// rejects it.
    Nearest,
}

/// How the composite's weights are found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Method {
    /// A mixture of the policies, fitted at the pooled atoms (the default). At every pooled
    /// atom s the target is sum_i g_i(s) f_i(s), each policy's whole [V, pi, L] output
    /// weighted by its [`shares`] g_i(s) ∝ rho_i(s) exp(V_i(s) / T): a policy speaks in
    /// proportion to how densely it covers s (the [`Resolution`]) and, with the
    /// [`ComposeOptions::temperature`] T, to how safe it expects s to be. Then the interpolant
    /// of those targets over every pooled atom, then KOMP. Where one policy dominates, the
    /// composite is that policy; where several overlap it changes smoothly from one to the
    /// other, with no winners-take-all seams for the interpolant to swing across. Measured
    /// over 32 policy sets (skill pairs of 896; `cargo xtask train-all --seeds 32`, then
    /// `cargo xtask crossval --seeds 32`): 852, against 714 for [`Method::Sequential`] and 845
    /// for switching by the nearest atom.
    #[default]
    Blend,
    /// Algorithm 2: visit the pooled atoms in seeded random order; where the atom's own policy
    /// has the highest density, set Pi <- Pi + (f_i(s) - Pi(s)) k(s, .); then KOMP. With
    /// [`ComposeOptions::refine`] the weights are then solved so that Pi fits each winning
    /// atom's own policy, the paper's stated goal and (at a vanishing ridge) the limit of
    /// repeating the loop (each repetition is a Gauss-Seidel sweep on K W = Y).
    Sequential,
    /// The authors' first approach: a least-squares interpolation of every policy at all of
    /// its pooled atoms, with no conflict resolution, then KOMP.
    LeastSquares,
}

/// Parameters of [`compose`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ComposeOptions {
    /// How the weights are found. Default [`Method::Blend`].
    pub method: Method,
    /// How conflicts are resolved. Default [`Resolution::Dictionary`], the paper's proxy.
    pub resolution: Resolution,
    /// KOMP budget of the final compression. Default 3.0 (the training budget).
    pub eps: f64,
    /// Seed of [`Method::Sequential`]'s visiting order (the other methods visit no order). Default 0.
    pub seed: u64,
    /// Ridge added to the Gram matrix by the solving methods (kernel ridge regression; the
    /// kernel is 1 on the diagonal). Default 1e-9: an exact interpolant, so that composing one
    /// policy gives it back. Winning atoms of different policies can lie close together with
    /// different targets, and the exact interpolant then swings between them; a larger ridge
    /// smooths it at the price of shrinking every value a little. Measured with
    /// [`Method::Sequential`] over 16 policy sets (skill pairs of 448): 345 at 1e-9, 346 at
    /// 1e-4, 365 at 1e-2, 360 at 1e-1. [`Method::Blend`] has no such seams: 852 of 896 over 32
    /// sets at 1e-9, 849 at 1e-2.
    pub ridge: f64,
    /// After Algorithm 2's single pass, solve for the interpolating weights on its dictionary
    /// (one Cholesky solve). Default true; false is the paper's loop exactly, which leaves the
    /// early atoms' values disturbed by the later corrections.
    pub refine: bool,
    /// T of [`Method::Blend`]'s shares rho_i exp(V_i / T), in units of reward. Default 100, the
    /// value 1 / (1 - gamma) of the robot task's +1 per step at gamma = 0.99, so a policy that
    /// expects to crash soon (V near -200) speaks e^-3 as loud as one that expects to go on
    /// (V near 100). `f64::INFINITY` shares by density alone. Measured over 32 policy sets
    /// (skill pairs of 896): 831 by density alone, 850 at T = 50, 852 at 100, 836 at 200.
    pub temperature: f64,
}

impl Default for ComposeOptions {
    fn default() -> Self {
        ComposeOptions {
            method: Method::Blend,
            resolution: Resolution::default(),
            eps: 3.0,
            seed: 0,
            ridge: 1e-9,
            refine: true,
            temperature: 100.0,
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

    /// Sets the temperature of [`Method::Blend`]'s shares.
    #[must_use]
    pub fn temperature(mut self, t: f64) -> Self {
        self.temperature = t;
        self
    }

    /// Sets the seed.
    #[must_use]
    pub fn seed(mut self, seed: u64) -> Self {
        self.seed = seed;
        self
    }

    /// The temperature must be > 0 (or infinite).
    pub(crate) fn check_temperature(&self) -> Result<()> {
        if self.temperature.is_nan() || self.temperature <= 0.0 {
            return Err(Error::Parameter {
                what: "temperature",
                message: format!("must be > 0 (or infinite), got {}", self.temperature),
            });
        }
        Ok(())
    }

    fn validate(&self) -> Result<()> {
        if !(self.eps.is_finite() && self.eps >= 0.0) {
            return Err(Error::Parameter {
                what: "eps",
                message: format!("must be finite and >= 0, got {}", self.eps),
            });
        }
        if self.method != Method::LeastSquares && self.resolution == Resolution::Nearest {
            return Err(Error::Parameter {
                what: "resolution",
                message: "Nearest cannot resolve conflicts at pooled atoms (each atom is its own \
                          nearest atom); use it with the Switching or Mixture controllers, and \
                          Dictionary, Learned or Normalized to compose"
                    .into(),
            });
        }
        self.check_temperature()?;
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
    if opts.method != Method::Blend {
        let mut rng = ChaCha8Rng::seed_from_u64(opts.seed);
        pooled.shuffle(&mut rng);
    }

    let mut pi = Expansion::new(kernel.clone(), m)?;
    match opts.method {
        Method::Blend => {
            let weights = solve_blend(policies, &pooled, opts)?;
            for (i, p) in pooled.iter().enumerate() {
                let w: Vec<f64> = (0..m).map(|j| weights[(i, j)]).collect();
                pi.try_push(&p.atom, &w)?;
            }
        }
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
    // The two O(N^3) steps are independent: compress the composite while summing the
    // densities (the same result on any number of threads).
    let (sparse, density) = rayon::join(
        || -> Result<_> {
            let mut sparse = SparseExpansion::from_expansion(pi, KompParams::default())?;
            sparse.prune(opts.eps);
            Ok(sparse)
        },
        || sum_densities(policies),
    );
    let (sparse, density) = (sparse?, density?);
    Ok(first.clone().with_expansion(sparse)?.with_density(density))
}

/// The shares g_i(s) with which [`Method::Blend`] mixes `policies` at `s`: g_i ∝ rho_i(s)
/// exp(V_i(s) / T), rho by `opts.resolution` and T = `opts.temperature`; they sum to 1 (equal
/// shares if no policy has any density at s).
pub fn shares(policies: &[&Knaf], s: &[f64], opts: &ComposeOptions) -> Vec<f64> {
    let d: Vec<f64> = policies
        .iter()
        .map(|p| density(p, s, opts.resolution))
        .collect();
    let v: Vec<f64> = policies.iter().map(|p| p.value(s)).collect();
    let mut g = vec![0.0; policies.len()];
    mix(&d, &v, opts.temperature, &mut g);
    g
}

/// g_i ∝ max(d_i, 0) exp((v_i - max v) / t), normalised; equal shares if they sum to 0.
fn mix(d: &[f64], v: &[f64], t: f64, g: &mut [f64]) {
    let vmax = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    for ((g, d), v) in g.iter_mut().zip(d).zip(v) {
        let tilt = if t.is_infinite() {
            1.0
        } else {
            ((v - vmax) / t).exp()
        };
        *g = d.max(0.0) * tilt;
    }
    let total: f64 = g.iter().sum();
    if total > 0.0 && total.is_finite() {
        g.iter_mut().for_each(|x| *x /= total);
    } else {
        let n = g.len() as f64;
        g.iter_mut().for_each(|x| *x = 1.0 / n);
    }
}

/// [`Method::Blend`]'s weights over the pooled atoms (in policy order): one Gram matrix K of
/// the pooled atoms gives every policy's outputs f_i = K_i W_i and dictionary density at every
/// atom, then (K + ridge I) W = sum_i g_i f_i.
fn solve_blend(policies: &[&Knaf], pooled: &[Pooled], opts: &ComposeOptions) -> Result<Mat<f64>> {
    use rkhs::Kernel;
    let kernel = policies[0].kernel();
    let m = policies[0].expansion().outputs();
    let n = pooled.len();
    let mut k = Mat::<f64>::zeros(n, n);
    for j in 0..n {
        k[(j, j)] = 1.0;
        for i in j + 1..n {
            let v = kernel.similarity(&pooled[i].atom, &pooled[j].atom);
            k[(i, j)] = v;
            k[(j, i)] = v;
        }
    }
    // Blocks of the pooled atoms by policy, with their weights.
    let mut blocks = Vec::with_capacity(policies.len());
    let mut start = 0;
    for p in policies {
        let w: Vec<f64> = p.expansion().iter().flat_map(|(_, w)| w.to_vec()).collect();
        let len = w.len() / m;
        blocks.push((start, len, w));
        start += len;
    }
    let q = policies.len();
    let (mut f, mut d, mut v, mut g) = (vec![0.0; q * m], vec![0.0; q], vec![0.0; q], vec![0.0; q]);
    let mut y = Mat::<f64>::zeros(n, m);
    for (i, p) in pooled.iter().enumerate() {
        for (b, (start, len, w)) in blocks.iter().enumerate() {
            let fb = &mut f[b * m..(b + 1) * m];
            fb.fill(0.0);
            let mut dict = 0.0;
            for (j, wj) in (*start..start + len).zip(w.chunks_exact(m)) {
                let kij = k[(i, j)];
                dict += kij;
                for (o, x) in fb.iter_mut().zip(wj) {
                    *o += kij * x;
                }
            }
            d[b] = if opts.resolution == Resolution::Dictionary {
                dict
            } else {
                density(policies[b], &p.atom, opts.resolution)
            };
            v[b] = fb[0];
        }
        mix(&d, &v, opts.temperature, &mut g);
        for (b, gb) in g.iter().enumerate() {
            for o in 0..m {
                y[(i, o)] += gb * f[b * m + o];
            }
        }
    }
    for i in 0..n {
        k[(i, i)] += opts.ridge;
    }
    solve_ridged(&k, y)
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
    solve_ridged(&k, y)
}

/// K^{-1} Y for the ridged Gram matrix K of the pooled atoms, by Cholesky.
fn solve_ridged(k: &Mat<f64>, y: Mat<f64>) -> Result<Mat<f64>> {
    let n = k.nrows();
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
