//! Algorithm 2 (composition with conflict resolution) and the least-squares baseline.

use faer::Mat;
use knaf::{Density, Knaf};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use rkhs::{Expansion, Gaussian, Kernel, KompParams, SparseExpansion};

use crate::error::{Error, Result};

/// How conflicts are resolved: whose density is highest at a state, or for the shares of
/// [`Method::Blend`] and [`Mixture`](crate::Mixture), how much each policy speaks there.
///
/// Where each is valid: [`Resolution::Learned`], [`Resolution::Dictionary`] and
/// [`Resolution::Normalized`] everywhere ([`compose`], [`Switching`](crate::Switching),
/// [`Mixture`](crate::Mixture), [`density`]). [`Resolution::Nearest`] in the run-time
/// controllers and [`density`] only: [`compose`] rejects it with
/// [`Error::NearestAtPooledAtoms`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Resolution {
    /// The learned density of visited states rho, as a count of visits.
    Learned,
    /// The paper's proxy: the sum of kernels over each policy's own dictionary, i.e. where the
    /// policy placed atoms. The default.
    #[default]
    Dictionary,
    /// The learned density divided by its mass (the number of training steps): a probability
    /// density, so a policy that trained longer does not outvote the others everywhere.
    Normalized,
    /// The policy with the nearest atom: max_n k(d_n, s) over each policy's own dictionary.
    ///
    /// Valid at states the policies did not place atoms at, that is in the run-time
    /// controllers ([`Switching`](crate::Switching), [`Mixture`](crate::Mixture)), which
    /// evaluate it at the robot's state. [`compose`] evaluates densities at the pooled atoms,
    /// where every atom is its own nearest atom (similarity 1, the maximum): with
    /// [`Method::Sequential`] every atom would win (least squares under another name), with
    /// [`Method::Blend`] every atom's own policy would get the largest density there. So
    /// [`compose`] rejects it ([`Error::NearestAtPooledAtoms`]).
    Nearest,
}

/// How the [`Method::Blend`] and the run-time [`Mixture`](crate::Mixture) weigh the policies at
/// a state s: g_i(s) ∝ rho_i(s) exp(V_i(s) / T), normalised to sum to 1 (equal shares if no
/// policy has any density at s). A policy speaks in proportion to how densely it covers s
/// (the [`Resolution`] rho) and, with the temperature T, to how safe it expects s to be.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Shares {
    /// The density rho_i. Default [`Resolution::Dictionary`].
    pub resolution: Resolution,
    /// T, in units of reward; must be > 0, and `f64::INFINITY` shares by density alone.
    /// Default 100, the value 1 / (1 - gamma) of the robot task's +1 per step at gamma =
    /// 0.99, so a policy that expects to crash soon (V near -200) speaks e^-3 as loud as one
    /// that expects to go on (V near 100).
    pub temperature: f64,
}

impl Default for Shares {
    fn default() -> Self {
        Shares {
            resolution: Resolution::Dictionary,
            temperature: 100.0,
        }
    }
}

impl Shares {
    rkhs::setters! {
        /// Sets the density.
        resolution: Resolution;
        /// Sets the temperature.
        temperature: f64;
    }

    /// Checks the temperature: > 0, or infinite ([`Error::InvalidTemperature`]).
    pub fn validate(&self) -> Result<()> {
        if self.temperature.is_nan() || self.temperature <= 0.0 {
            return Err(Error::InvalidTemperature {
                value: self.temperature,
            });
        }
        Ok(())
    }

    /// The shares g_i(s) of `policies` at `s`; they sum to 1.
    pub fn at(&self, policies: &[&Knaf], s: &[f64]) -> Vec<f64> {
        let d: Vec<f64> = policies
            .iter()
            .map(|p| density(p, s, self.resolution))
            .collect();
        let v: Vec<f64> = policies.iter().map(|p| p.value(s)).collect();
        let mut g = vec![0.0; policies.len()];
        mix(&d, &v, self.temperature, &mut g);
        g
    }
}

/// How the composite's weights are found, with each method's own parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Method {
    /// A mixture of the policies, fitted at the pooled atoms (the default, with
    /// [`Shares::default`]). At every pooled atom s the target is sum_i g_i(s) f_i(s), each
    /// policy's whole [V, pi, L] output weighted by its [`Shares`] g_i(s). Then the
    /// interpolant of those targets over every pooled atom (one ridged solve), then KOMP.
    /// Where one policy dominates, the composite is that policy; where several overlap it
    /// changes smoothly from one to the other, with no winners-take-all seams for the
    /// interpolant to swing across.
    Blend(Shares),
    /// Algorithm 2: visit the pooled atoms in the order shuffled by `seed`; where the atom's
    /// own policy has the highest density (by `resolution`), set
    /// Pi <- Pi + (f_i(s) - Pi(s)) k(s, .); then KOMP.
    Sequential {
        /// Whose density is highest at an atom; [`Resolution::Nearest`] is rejected.
        resolution: Resolution,
        /// Seed of the visiting order.
        seed: u64,
        /// After the single pass, solve for the weights with which Pi fits each winning
        /// atom's own policy (one ridged solve): the paper's stated goal and (at a vanishing
        /// ridge) the limit of repeating the loop (each repetition is a Gauss-Seidel sweep on
        /// K W = Y). false is the paper's loop exactly, which leaves the early atoms' values
        /// disturbed by the later corrections.
        refine: bool,
    },
    /// The authors' first approach: a least-squares interpolation of every policy at all of
    /// its pooled atoms, with no conflict resolution, then KOMP.
    LeastSquares,
}

impl Default for Method {
    fn default() -> Self {
        Method::Blend(Shares::default())
    }
}

impl Method {
    /// Algorithm 2 refined to the interpolant of its winning atoms, with the dictionary proxy
    /// and visiting order seed 0.
    pub fn sequential() -> Self {
        Method::Sequential {
            resolution: Resolution::Dictionary,
            seed: 0,
            refine: true,
        }
    }

    /// The conflict resolution, if the method resolves conflicts.
    pub fn resolution(&self) -> Option<Resolution> {
        match self {
            Method::Blend(s) => Some(s.resolution),
            Method::Sequential { resolution, .. } => Some(*resolution),
            Method::LeastSquares => None,
        }
    }
}

/// Parameters of [`compose`]: the method with its own parameters, and the two that every
/// method shares.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ComposeOptions {
    /// How the weights are found. Default [`Method::Blend`] with [`Shares::default`].
    pub method: Method,
    /// KOMP budget of the final compression: the squared RKHS distance (summed over the
    /// outputs) that pruning may move the composite. Must be finite and >= 0 (0 removes only
    /// atoms that cost nothing). Default 3.0 (the training budget).
    pub eps: f64,
    /// Ridge added to the Gram matrix (the kernel is 1 on the diagonal) by the methods that
    /// solve a system (all but the unrefined single pass, which ignores it): kernel ridge
    /// regression. Must be finite and >= 0. Default 1e-9: an exact interpolant, so that
    /// composing one policy gives it back. Winning atoms of different policies can lie close
    /// together with different targets, and the exact interpolant then swings between them;
    /// a larger ridge smooths it at the price of shrinking every value a little.
    pub ridge: f64,
}

impl Default for ComposeOptions {
    fn default() -> Self {
        ComposeOptions {
            method: Method::default(),
            eps: 3.0,
            ridge: 1e-9,
        }
    }
}

impl ComposeOptions {
    rkhs::setters! {
        /// Sets the method.
        method: Method;
        /// Sets the KOMP budget.
        eps: f64;
        /// Sets the ridge of the solves.
        ridge: f64;
    }

    /// Checks every parameter once: eps ([`Error::InvalidEps`]), ridge
    /// ([`Error::InvalidRidge`]), the blend's temperature ([`Error::InvalidTemperature`]) and
    /// that the resolution is not [`Resolution::Nearest`] ([`Error::NearestAtPooledAtoms`]).
    /// [`compose`] calls it first.
    pub fn validate(&self) -> Result<()> {
        if !(self.eps.is_finite() && self.eps >= 0.0) {
            return Err(Error::InvalidEps { value: self.eps });
        }
        if !(self.ridge.is_finite() && self.ridge >= 0.0) {
            return Err(Error::InvalidRidge { value: self.ridge });
        }
        if let Method::Blend(shares) = &self.method {
            shares.validate()?;
        }
        if self.method.resolution() == Some(Resolution::Nearest) {
            return Err(Error::NearestAtPooledAtoms);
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
    compose_weighted(policies, opts, &vec![1.0; policies.len()])
}

/// [`compose`] with a prior weight per policy in the blend's shares: g_i(s) ∝ w_i rho_i(s)
/// exp(V_i(s) / T), for instance each policy's measured skill, so that a policy that covers
/// much of the state space but drives little of it speaks less. Weights of 1 give
/// [`compose`] bit for bit.
///
/// # Errors
/// As [`compose`], and [`Error::InvalidWeights`] for weights that are not one finite value
/// `>= 0` per policy, all zero, or not all equal with a method other than [`Method::Blend`].
pub fn compose_weighted(
    policies: &[&Knaf],
    opts: &ComposeOptions,
    weights: &[f64],
) -> Result<Knaf> {
    opts.validate()?;
    check_compatible(policies)?;
    let bad = |message: String| Err(Error::InvalidWeights { message });
    if weights.len() != policies.len() {
        return bad(format!(
            "{} weights for {} policies",
            weights.len(),
            policies.len()
        ));
    }
    if let Some(w) = weights.iter().find(|w| !(w.is_finite() && **w >= 0.0)) {
        return bad(format!("each must be finite and >= 0, got {w}"));
    }
    if weights.iter().all(|&w| w == 0.0) {
        return bad("all are 0".into());
    }
    if !matches!(opts.method, Method::Blend(_)) && weights.iter().any(|&w| w != weights[0]) {
        return bad("only the blend weighs its policies".into());
    }
    let first = policies[0];
    let kernel = first.kernel().clone();
    let m = first.expansion().outputs();
    let mut pooled = pool(policies);
    // Algorithm 2 visits the atoms in a seeded random order. Least squares visits no order,
    // but its atoms are shuffled with seed 0 too: the interpolant does not depend on the
    // order except by rounding, and this keeps its composites bit for bit what they were
    // when it shared Algorithm 2's seed (default 0).
    let order_seed = match opts.method {
        Method::Blend(_) => None,
        Method::Sequential { seed, .. } => Some(seed),
        Method::LeastSquares => Some(0),
    };
    if let Some(seed) = order_seed {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        pooled.shuffle(&mut rng);
    }

    let params = KompParams::default();
    // The interpolant of targets `y` at the chosen atoms, compressed.
    let fit = |chosen: &[&Pooled], y: Option<Mat<f64>>| {
        let atoms = Mat::from_fn(chosen.len(), kernel.dim(), |i, j| chosen[i].atom[j]);
        let y = y.unwrap_or_else(|| Mat::from_fn(chosen.len(), m, |i, j| chosen[i].target[j]));
        SparseExpansion::interpolate(
            kernel.clone(),
            atoms.as_ref(),
            y.as_ref(),
            opts.ridge,
            params,
            opts.eps,
        )
        .map(|(s, _)| s)
    };
    // Fitting and compressing the composite (O(N^3)) and summing the densities (O(N^3) in
    // their own atoms) are independent: the same result on any number of threads.
    let (sparse, density) = rayon::join(
        || -> Result<SparseExpansion<Gaussian>> {
            Ok(match opts.method {
                Method::Blend(shares) => {
                    let all: Vec<&Pooled> = pooled.iter().collect();
                    fit(
                        &all,
                        Some(blend_targets(policies, &pooled, &shares, weights)),
                    )?
                }
                Method::Sequential {
                    resolution, refine, ..
                } => {
                    let winners: Vec<&Pooled> = pooled
                        .iter()
                        .filter(|p| wins(policies, p, resolution))
                        .collect();
                    if refine && !winners.is_empty() {
                        fit(&winners, None)?
                    } else {
                        let mut pi = Expansion::new(kernel.clone(), m)?;
                        let mut cur = vec![0.0; m];
                        let mut delta = vec![0.0; m];
                        for p in &winners {
                            pi.eval_into(&p.atom, &mut cur);
                            for ((d, t), c) in delta.iter_mut().zip(&p.target).zip(&cur) {
                                *d = t - c;
                            }
                            pi.push(&p.atom, &delta);
                        }
                        SparseExpansion::compress(pi, params, opts.eps)?.0
                    }
                }
                Method::LeastSquares => {
                    let all: Vec<&Pooled> = pooled.iter().collect();
                    fit(&all, None)?
                }
            })
        },
        || sum_densities(policies),
    );
    let (sparse, density) = (sparse?, density?);
    Ok(first.clone().with_expansion(sparse)?.with_density(density))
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

/// [`Method::Blend`]'s targets at the pooled atoms (in pool order): sum_i g_i(s) f_i(s), with
/// each policy's outputs and dictionary density from one pass over its atoms.
fn blend_targets(
    policies: &[&Knaf],
    pooled: &[Pooled],
    shares: &Shares,
    weights: &[f64],
) -> Mat<f64> {
    use rayon::prelude::*;
    let m = policies[0].expansion().outputs();
    let q = policies.len();
    let rows: Vec<Vec<f64>> = pooled
        .par_iter()
        .map(|p| {
            let (mut f, mut d, mut v, mut g) =
                (vec![0.0; q * m], vec![0.0; q], vec![0.0; q], vec![0.0; q]);
            let mut sims = Vec::new();
            for (b, policy) in policies.iter().enumerate() {
                let e = policy.expansion();
                sims.resize(e.len(), 0.0);
                e.similarities_into(&p.atom, &mut sims);
                let fb = &mut f[b * m..(b + 1) * m];
                e.eval_from_similarities(&sims, fb);
                d[b] = weights[b]
                    * if shares.resolution == Resolution::Dictionary {
                        sims.iter().sum()
                    } else {
                        density(policy, &p.atom, shares.resolution)
                    };
                v[b] = fb[0];
            }
            mix(&d, &v, shares.temperature, &mut g);
            let mut y = vec![0.0; m];
            for (b, gb) in g.iter().enumerate() {
                for (o, yo) in y.iter_mut().enumerate() {
                    *yo += gb * f[b * m + o];
                }
            }
            y
        })
        .collect();
    Mat::from_fn(pooled.len(), m, |i, j| rows[i][j])
}

/// rho of the composite: the sum of the components' densities (their masses add), exactly:
/// the atoms of every component, with the first policy's density tolerance. Not pruned here
/// (pruning would cost O(N^3) in the pooled density atoms and remove little: each component is
/// already pruned); its inverse Gram matrix is computed if and when the composite trains on.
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
    let s = SparseExpansion::deferred(e, KompParams::default())?;
    Ok(Density::from_expansion(s, tol, mass)?)
}
