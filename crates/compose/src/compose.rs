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
    /// Pooled atoms this close are merged into one before the solve: those whose kernel
    /// similarity is at least 1 - `merge` (0 merges only identical atoms). Must be in
    /// [0, 1). Default 1e-9: closer than the default ridge can tell apart, so a composite of
    /// copies of one policy is that policy, at the cost of one copy. A merged atom's target
    /// is the blend at it (every method's own: the mean of its atoms' own targets for
    /// [`Method::LeastSquares`] and [`Method::Sequential`]); the densities' coinciding atoms
    /// are merged too, their weights added.
    pub merge: f64,
    /// How the blend's weights are solved for. Default [`Solve::Auto`].
    pub solve: Solve,
    /// The most memory, in bytes, a solve may take: checked before allocating, so that a
    /// composition too large for it is an error ([`Error::TooLarge`]) instead of an
    /// allocation failure. Default 1 GiB.
    pub memory_limit: u64,
}

/// How [`compose`] finds the composite's weights from the targets at the N pooled atoms.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Solve {
    /// One ridged solve over every pooled atom, then KOMP: the exact interpolant, O(N^3)
    /// time and up to [`exact_memory`] bytes. Every method can use it.
    Exact,
    /// [`Method::Blend`] only: the pooled atoms in blocks of whole policies (packed in order
    /// up to `atoms` atoms; a larger policy is a block of its own), (K + ridge I) W = Y solved
    /// by block Gauss-Seidel (each block's own system factorised once; per sweep, block by
    /// block, W_b += (K_bb + ridge I)^{-1} R_b with the residual R_b at the block's atoms
    /// evaluated from every block's weights; at most [`MAX_SWEEPS`] sweeps), then each block
    /// compressed by KOMP with budget eps / B (B blocks: the blocks' squared distances sum to
    /// at most eps). Each step minimises the solve's energy over one block, so it converges
    /// for any blocks, but slowly along the Gram matrix's smallest eigenvalues: the result is
    /// a smoother fit than the exact interpolant, not the same one (on the generalist's ten
    /// specialists its actions are on average 0.030 from the run-time blend at the pooled
    /// atoms, where the exact interpolant's are 2e-4 from it, and 0.056 at states 0.2 m from
    /// every atom along each beam, where the exact one's are 0.068: `cargo run --release -p
    /// benches --example compose_blocked -- POLICY...`). O(N^2) kernel evaluations per sweep and O(sum_b n_b^3) for the factors,
    /// no N x N matrix: about linear in the number of policies of a given size. One block is
    /// the exact solve. Other methods reject it ([`Error::BlockedNeedsBlend`]).
    Blocked {
        /// The most atoms in one block; at least 1.
        atoms: usize,
    },
    /// [`Solve::Exact`] when its memory ([`exact_memory`]) fits within
    /// [`ComposeOptions::memory_limit`]; otherwise, for a blend, [`Solve::Blocked`] with
    /// [`BLOCK_ATOMS`], halved until the solve fits (other methods then get
    /// [`Error::TooLarge`]). The default: at the
    /// default limit, compositions of up to 5,792 pooled atoms are exact as before.
    #[default]
    Auto,
}

impl Solve {
    /// [`Solve::Blocked`] with [`BLOCK_ATOMS`].
    pub fn blocked() -> Self {
        Solve::Blocked { atoms: BLOCK_ATOMS }
    }
}

/// The most atoms [`Solve::Auto`] puts in one block of [`Solve::Blocked`]. Larger blocks
/// barely speed up convergence on the generalist's ten specialists (relative residual after
/// 20 sweeps 2.18e-2 with blocks of 300 atoms, 2.12e-2 of 1,000 and 2.02e-2 of 2,048), and
/// cost their cube.
pub const BLOCK_ATOMS: usize = 1024;

/// The most sweeps of [`Solve::Blocked`]'s Gauss-Seidel iteration; it stops earlier when the
/// relative residual ||Y - (K + ridge I) W|| / ||Y|| falls below 1e-6.
pub const MAX_SWEEPS: usize = 20;

/// The memory, in bytes, a blocked solve over `blocks` may take at most: each block's
/// Cholesky factor, kept for every sweep, and the largest block's compression
/// ([`exact_memory`]).
fn blocked_memory(blocks: &[Vec<usize>]) -> u64 {
    let factors: u64 = blocks.iter().map(|b| 8 * (b.len() as u64).pow(2)).sum();
    factors + exact_memory(blocks.iter().map(Vec::len).max().unwrap_or(0))
}

/// The memory, in bytes, an exact solve over `atoms` pooled atoms may take at most: the
/// Gram matrix (factorised in place) and its triangular inverse, and the compression's
/// columns of the inverse and its low-rank corrections (at most N each): 4 N^2 numbers.
pub fn exact_memory(atoms: usize) -> u64 {
    4 * 8 * (atoms as u64).pow(2)
}

impl Default for ComposeOptions {
    fn default() -> Self {
        ComposeOptions {
            method: Method::default(),
            eps: 3.0,
            ridge: 1e-9,
            merge: 1e-9,
            solve: Solve::Auto,
            memory_limit: 1 << 30,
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
        /// Sets how close pooled atoms are merged.
        merge: f64;
        /// Sets how the weights are solved for.
        solve: Solve;
        /// Sets the memory bound of a solve, in bytes.
        memory_limit: u64;
    }

    /// Checks every parameter once: eps ([`Error::InvalidEps`]), ridge
    /// ([`Error::InvalidRidge`]), merge ([`Error::InvalidMerge`]), the blend's temperature
    /// ([`Error::InvalidTemperature`]), that the resolution is not [`Resolution::Nearest`]
    /// ([`Error::NearestAtPooledAtoms`]) and that [`Solve::Blocked`] goes with the blend
    /// ([`Error::BlockedNeedsBlend`]).
    /// [`compose`] calls it first.
    pub fn validate(&self) -> Result<()> {
        if !(self.eps.is_finite() && self.eps >= 0.0) {
            return Err(Error::InvalidEps { value: self.eps });
        }
        if !(self.ridge.is_finite() && self.ridge >= 0.0) {
            return Err(Error::InvalidRidge { value: self.ridge });
        }
        if !(0.0..1.0).contains(&self.merge) {
            return Err(Error::InvalidMerge { value: self.merge });
        }
        if let Method::Blend(shares) = &self.method {
            shares.validate()?;
        }
        if let Solve::Blocked { atoms } = self.solve {
            if !matches!(self.method, Method::Blend(_)) {
                return Err(Error::BlockedNeedsBlend);
            }
            if atoms == 0 {
                return Err(Error::InvalidBlock);
            }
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

/// One pooled atom: its coordinates, its policy and its own policy's outputs there; after
/// [`merge`], every policy whose atom it stands for, and the mean of their own outputs.
struct Pooled {
    owner: usize,
    owners: Vec<usize>,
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
                owners: vec![owner],
                atom: atom.to_vec(),
                target: f.eval(atom),
            });
        }
    }
    out
}

/// For each of `atoms` (in order), the index of the group it joins: the first earlier atom
/// that leads a group and whose similarity to it is at least 1 - `merge`, or itself. Groups
/// are found by a sweep along one direction in bandwidth units, in which atoms that similar
/// lie within sqrt(-2 ln(1 - merge)) of each other: O(N log N) plus the atoms in each window.
fn merge_leaders(kernel: &Gaussian, atoms: &[&[f64]], merge: f64) -> Vec<usize> {
    let n = atoms.len();
    let threshold = 1.0 - merge;
    let radius = (-2.0 * (-merge).ln_1p()).sqrt();
    let scale = 1.0 / (kernel.dim() as f64).sqrt();
    let proj: Vec<f64> = atoms
        .iter()
        .map(|a| {
            a.iter()
                .zip(kernel.bandwidths())
                .map(|(x, b)| x / b)
                .sum::<f64>()
                * scale
        })
        .collect();
    let mut sorted: Vec<usize> = (0..n).collect();
    sorted.sort_by(|&a, &b| proj[a].total_cmp(&proj[b]).then(a.cmp(&b)));
    let mut leader = vec![usize::MAX; n];
    for j in 0..n {
        let lo = sorted.partition_point(|&i| proj[i] < proj[j] - radius);
        let mut best = j;
        for &i in sorted[lo..]
            .iter()
            .take_while(|&&i| proj[i] <= proj[j] + radius)
        {
            if i < best && leader[i] == i && kernel.similarity(atoms[i], atoms[j]) >= threshold {
                best = i;
            }
        }
        leader[j] = best;
    }
    leader
}

/// `pooled` with the atoms within `merge` of an earlier one merged into it ([`merge_leaders`]),
/// in the order of their first atoms; a merged atom's target is the mean of its atoms'.
fn merge(kernel: &Gaussian, pooled: Vec<Pooled>, merge: f64) -> Vec<Pooled> {
    let atoms: Vec<&[f64]> = pooled.iter().map(|p| p.atom.as_slice()).collect();
    let leader = merge_leaders(kernel, &atoms, merge);
    if leader.iter().enumerate().all(|(j, &l)| j == l) {
        return pooled;
    }
    let mut slot = vec![usize::MAX; pooled.len()];
    let mut out: Vec<(Pooled, f64)> = Vec::new();
    for (j, p) in pooled.into_iter().enumerate() {
        let l = leader[j];
        if l == j {
            slot[j] = out.len();
            out.push((p, 1.0));
        } else {
            let (q, count) = &mut out[slot[l]];
            for (t, u) in q.target.iter_mut().zip(&p.target) {
                *t += u;
            }
            *count += 1.0;
            for o in p.owners {
                if !q.owners.contains(&o) {
                    q.owners.push(o);
                }
            }
        }
    }
    out.into_iter()
        .map(|(mut p, count)| {
            p.target.iter_mut().for_each(|t| *t /= count);
            p
        })
        .collect()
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

/// What [`compose_observed`] is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum Stage {
    /// Evaluating every policy at the pooled atoms (the blend's targets); `done` and `total`
    /// count atoms.
    Targets,
    /// Solving: `done` of `total` blocks ([`Solve::Blocked`]), or 0 then 1 of 1 for the one
    /// exact solve.
    Solve,
}

/// How far [`compose_observed`] has come.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Progress {
    /// What it is doing.
    pub stage: Stage,
    /// Work done in this stage.
    pub done: usize,
    /// All of this stage's work.
    pub total: usize,
    /// The pooled atoms after merging: the size of the problem.
    pub atoms: usize,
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
    compose_observed(policies, opts, weights, &mut |_| true)
}

/// [`compose_weighted`] reporting its progress to `observe`, which stops it by returning
/// false ([`Error::Cancelled`]): between chunks of targets and between blocks.
///
/// # Errors
/// As [`compose_weighted`]; [`Error::TooLarge`] before a solve that would take more than
/// [`ComposeOptions::memory_limit`]; [`Error::Cancelled`].
pub fn compose_observed(
    policies: &[&Knaf],
    opts: &ComposeOptions,
    weights: &[f64],
    observe: &mut (dyn FnMut(&Progress) -> bool + Send),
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
    if let Method::Sequential { resolution, .. } = opts.method {
        pooled.retain(|p| wins(policies, p, resolution));
    }
    let pooled = merge(&kernel, pooled, opts.merge);
    let n = pooled.len();
    let blocks = match opts.solve {
        Solve::Exact => None,
        Solve::Blocked { atoms } => Some(pack_blocks(&pooled, policies.len(), atoms)),
        Solve::Auto if matches!(opts.method, Method::Blend(_)) => {
            (exact_memory(n) > opts.memory_limit).then(|| {
                // Blocks of BLOCK_ATOMS, halved until they fit the limit (if they can).
                let mut atoms = BLOCK_ATOMS;
                loop {
                    let blocks = pack_blocks(&pooled, policies.len(), atoms);
                    if atoms == 1 || blocked_memory(&blocks) <= opts.memory_limit {
                        break blocks;
                    }
                    atoms /= 2;
                }
            })
        }
        Solve::Auto => None,
    };
    let blocked = blocks.is_some();
    let blocks = blocks.unwrap_or_default();
    let bytes = if blocked {
        blocked_memory(&blocks)
    } else {
        exact_memory(n)
    };
    if bytes > opts.memory_limit {
        return Err(Error::TooLarge {
            atoms: n,
            bytes,
            limit: opts.memory_limit,
            blocked,
        });
    }

    let params = KompParams::default();
    // The interpolant of targets `y` at the chosen atoms, compressed with budget `eps`.
    let fit = |chosen: &[&Pooled], y: Option<Mat<f64>>, eps: f64| {
        let atoms = Mat::from_fn(chosen.len(), kernel.dim(), |i, j| chosen[i].atom[j]);
        let y = y.unwrap_or_else(|| Mat::from_fn(chosen.len(), m, |i, j| chosen[i].target[j]));
        SparseExpansion::interpolate(
            kernel.clone(),
            atoms.as_ref(),
            y.as_ref(),
            opts.ridge,
            params,
            eps,
        )
        .map(|(s, _)| s)
    };
    // Fitting and compressing the composite (O(N^3)) and summing the densities are
    // independent: the same result on any number of threads.
    let (sparse, density) = rayon::join(
        || -> Result<SparseExpansion<Gaussian>> {
            let all: Vec<&Pooled> = pooled.iter().collect();
            let solving = |done| Progress {
                stage: Stage::Solve,
                done,
                total: 1,
                atoms: n,
            };
            Ok(match opts.method {
                Method::Blend(shares) if blocked => {
                    let y = blend_targets(policies, &pooled, &shares, weights, false, observe)?;
                    let parts = solve_blocked(&kernel, &pooled, &y, &blocks, opts.ridge, observe)?;
                    let eps = opts.eps / blocks.len() as f64;
                    let mut sum = Expansion::new(kernel.clone(), m)?;
                    sum.reserve(n);
                    for part in parts {
                        let (part, _) = SparseExpansion::compress(part, params, eps)?;
                        for (atom, w) in part.expansion().iter() {
                            sum.try_push(atom, w)?;
                        }
                    }
                    SparseExpansion::deferred(sum, params)?
                }
                Method::Blend(shares) => {
                    let y = blend_targets(policies, &pooled, &shares, weights, false, observe)?;
                    if !observe(&solving(0)) {
                        return Err(Error::Cancelled);
                    }
                    fit(&all, Some(y), opts.eps)?
                }
                Method::Sequential { refine, .. } => {
                    if !observe(&solving(0)) {
                        return Err(Error::Cancelled);
                    }
                    if refine && !all.is_empty() {
                        fit(&all, None, opts.eps)?
                    } else {
                        let mut pi = Expansion::new(kernel.clone(), m)?;
                        let mut cur = vec![0.0; m];
                        let mut delta = vec![0.0; m];
                        for p in &all {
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
                    if !observe(&solving(0)) {
                        return Err(Error::Cancelled);
                    }
                    fit(&all, None, opts.eps)?
                }
            })
        },
        || sum_densities(policies, opts.merge),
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

/// The pooled atoms in blocks of whole policies taken in order, as many as fit in `cap` atoms
/// (a policy larger than `cap` is a block of its own).
fn pack_blocks(pooled: &[Pooled], policies: usize, cap: usize) -> Vec<Vec<usize>> {
    let mut by_owner: Vec<Vec<usize>> = vec![Vec::new(); policies];
    for (i, p) in pooled.iter().enumerate() {
        by_owner[p.owner].push(i);
    }
    let mut blocks: Vec<Vec<usize>> = Vec::new();
    for atoms in by_owner.into_iter().filter(|a| !a.is_empty()) {
        match blocks.last_mut() {
            Some(last) if last.len() + atoms.len() <= cap => last.extend(atoms),
            _ => blocks.push(atoms),
        }
    }
    blocks
}

/// The weights W solving (K + ridge I) W = Y over all pooled atoms by block Gauss-Seidel:
/// each block's own system K_bb + ridge I factorised once; per sweep, block by block,
/// W_b += (K_bb + ridge I)^{-1} (Y_b - ((K + ridge I) W)_b), the residual at the block's atoms
/// evaluated from every block's current weights (O(N n_b) kernel evaluations, no N x N
/// matrix). Each step minimises the energy 1/2 W^T (K + ridge I) W - W^T Y over one block, so
/// it converges for any blocks. Returns one expansion per block.
fn solve_blocked(
    kernel: &Gaussian,
    pooled: &[Pooled],
    y: &Mat<f64>,
    blocks: &[Vec<usize>],
    ridge: f64,
    observe: &mut (dyn FnMut(&Progress) -> bool + Send),
) -> Result<Vec<Expansion<Gaussian>>> {
    use faer::linalg::solvers::Solve as _;
    use rayon::prelude::*;
    let m = y.ncols();
    let n = pooled.len();
    let mut all = Expansion::new(kernel.clone(), m)?;
    all.reserve(n);
    let zeros = vec![0.0; m];
    let mut offset = Vec::with_capacity(blocks.len());
    for block in blocks {
        offset.push(all.len());
        for &i in block {
            all.try_push(&pooled[i].atom, &zeros)?;
        }
    }
    let y_norm = (0..n)
        .map(|i| (0..m).map(|j| y[(i, j)].powi(2)).sum::<f64>())
        .sum::<f64>()
        .sqrt()
        .max(f64::MIN_POSITIVE);
    let sweeps = MAX_SWEEPS;
    let total = sweeps * blocks.len();
    let mut factors: Vec<Option<faer::linalg::solvers::Llt<f64>>> =
        (0..blocks.len()).map(|_| None).collect();
    for sweep in 0..sweeps {
        let mut res = 0.0;
        for (b, block) in blocks.iter().enumerate() {
            let progress = Progress {
                stage: Stage::Solve,
                done: sweep * blocks.len() + b,
                total,
                atoms: n,
            };
            if !observe(&progress) {
                return Err(Error::Cancelled);
            }
            if factors[b].is_none() {
                let g = Mat::from_fn(block.len(), block.len(), |i, j| {
                    kernel.similarity(&pooled[block[i]].atom, &pooled[block[j]].atom)
                        + if i == j { ridge } else { 0.0 }
                });
                factors[b] =
                    Some(
                        g.llt(faer::Side::Lower)
                            .map_err(|_| Error::NotPositiveDefinite {
                                atoms: block.len(),
                                ridge,
                            })?,
                    );
            }
            let fitted: Vec<Vec<f64>> = (0..block.len())
                .into_par_iter()
                .map(|t| all.eval(all.atom(offset[b] + t)))
                .collect();
            let w = &all.weights()[offset[b] * m..(offset[b] + block.len()) * m];
            let r = Mat::from_fn(block.len(), m, |i, j| {
                y[(block[i], j)] - fitted[i][j] - ridge * w[i * m + j]
            });
            res += (0..block.len())
                .map(|i| (0..m).map(|j| r[(i, j)].powi(2)).sum::<f64>())
                .sum::<f64>();
            let delta = factors[b].as_ref().expect("factorised above").solve(&r);
            let w = &mut all.weights_mut()[offset[b] * m..(offset[b] + block.len()) * m];
            for (i, wi) in w.chunks_exact_mut(m).enumerate() {
                for (j, v) in wi.iter_mut().enumerate() {
                    *v += delta[(i, j)];
                }
            }
        }
        if blocks.len() == 1 || res.sqrt() / y_norm <= SOLVE_TOLERANCE {
            break;
        }
    }
    let mut parts = Vec::with_capacity(blocks.len());
    for (b, block) in blocks.iter().enumerate() {
        let mut part = Expansion::new(kernel.clone(), m)?;
        for t in 0..block.len() {
            let r = offset[b] + t;
            part.try_push(all.atom(r), &all.weights()[r * m..(r + 1) * m])?;
        }
        parts.push(part);
    }
    Ok(parts)
}

/// The relative residual ||Y - (K + ridge I) W|| / ||Y|| at which [`solve_blocked`] stops.
const SOLVE_TOLERANCE: f64 = 1e-6;

/// How many pooled atoms [`blend_targets`] evaluates between two reports of progress.
const TARGET_CHUNK: usize = 1024;

/// [`Method::Blend`]'s targets at the pooled atoms (in pool order): sum_i g_i(s) f_i(s), with
/// each policy's outputs and dictionary density from one pass over its atoms; with `own`, the
/// sum over the policies the atom stands for only (the blocks of [`Solve::Blocked`]).
fn blend_targets(
    policies: &[&Knaf],
    pooled: &[Pooled],
    shares: &Shares,
    weights: &[f64],
    own: bool,
    observe: &mut (dyn FnMut(&Progress) -> bool + Send),
) -> Result<Mat<f64>> {
    use rayon::prelude::*;
    let m = policies[0].expansion().outputs();
    let q = policies.len();
    let target = |p: &Pooled| {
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
            if own && !p.owners.contains(&b) {
                continue;
            }
            for (o, yo) in y.iter_mut().enumerate() {
                *yo += gb * f[b * m + o];
            }
        }
        y
    };
    let mut rows: Vec<Vec<f64>> = Vec::with_capacity(pooled.len());
    for chunk in pooled.chunks(TARGET_CHUNK) {
        let progress = Progress {
            stage: Stage::Targets,
            done: rows.len(),
            total: pooled.len(),
            atoms: pooled.len(),
        };
        if !observe(&progress) {
            return Err(Error::Cancelled);
        }
        rows.par_extend(chunk.par_iter().map(target));
    }
    Ok(Mat::from_fn(pooled.len(), m, |i, j| rows[i][j]))
}

/// rho of the composite: the sum of the components' densities (their masses add), exactly:
/// the atoms of every component, those within `merge` of an earlier one merged into it (their
/// weights added), with the first policy's density tolerance. Not pruned here (pruning would
/// cost O(N^3) in the pooled density atoms and remove little: each component is already
/// pruned); its inverse Gram matrix is computed if and when the composite trains on.
fn sum_densities(policies: &[&Knaf], merge: f64) -> Result<Density> {
    let first = policies[0].density();
    let kernel = first.expansion().kernel().clone();
    let atoms: Vec<(&[f64], f64)> = policies
        .iter()
        .flat_map(|p| p.density().expansion().iter().map(|(a, w)| (a, w[0])))
        .collect();
    let coords: Vec<&[f64]> = atoms.iter().map(|(a, _)| *a).collect();
    let leader = merge_leaders(&kernel, &coords, merge);
    let mut weight: Vec<f64> = atoms.iter().map(|(_, w)| *w).collect();
    for j in 0..atoms.len() {
        if leader[j] != j {
            weight[leader[j]] += weight[j];
        }
    }
    let mut e = Expansion::new(kernel, 1)?;
    for (j, (atom, _)) in atoms.iter().enumerate() {
        if leader[j] == j {
            e.try_push(atom, &[weight[j]])?;
        }
    }
    let mass = policies.iter().map(|p| p.density().mass()).sum();
    let tol = first.tolerance();
    let s = SparseExpansion::deferred(e, KompParams::default())?;
    Ok(Density::from_expansion(s, tol, mass)?)
}
