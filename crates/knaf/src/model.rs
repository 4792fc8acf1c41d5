//! `Knaf`: V, pi and L in one vector-valued sparse kernel expansion, the advantage
//! A(s, a) = -1/2 (a - pi(s))^T L(s) L(s)^T (a - pi(s)), and one step of Algorithm 1.

use rkhs::{Gaussian, KompParams, SparseExpansion};
use serde::{Deserialize, Serialize};

use crate::density::Density;
use crate::error::{Error, Result};

/// The rates of one update (the schedules' values at the current step).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rates {
    /// Discount gamma.
    pub gamma: f64,
    /// Hilbert-norm regulariser lambda: every weight is shrunk by (1 - lambda) per step.
    pub lambda: f64,
    /// Step size of V.
    pub alpha: f64,
    /// Step size of pi.
    pub beta: f64,
    /// Step size of L.
    pub zeta: f64,
    /// KOMP budget eps (summed squared RKHS error over all outputs).
    pub eps: f64,
    /// How pi is updated at the action bounds.
    pub pi_update: PiUpdate,
}

/// How the pi coefficient of an update treats an output already at an action bound.
///
/// In a config file: `pi_update = "anti-windup"` (the default) or `pi_update = "paper"`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PiUpdate {
    /// The paper's update exactly: beta delta L L^T (a - pi(s)) for every output, so a pi
    /// saturated at a bound can keep growing beyond it.
    Paper,
    /// Anti-windup: the coefficient of an output already at an action bound is dropped when it
    /// would push further outward (the gradient through the clip is zero there). The default.
    #[default]
    AntiWindup,
}

/// What one update did. Borrows the model's scratch (for [`UpdateInfo::weights`]) until it is
/// dropped; copy out what is needed to keep.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UpdateInfo<'a> {
    /// The temporal difference delta = y - Q(s, a).
    pub delta: f64,
    /// The squared Bellman error 0.5 delta^2 (what the trainer averages as its loss).
    pub loss: f64,
    /// The weight row appended at s, one entry per output [V, pi_1..pi_q, L's lower
    /// triangle] (see [`Knaf`]), before KOMP pruned.
    pub weights: &'a [f64],
    /// Atoms removed by KOMP (the new one included, if it was dropped).
    pub removed: usize,
    /// Whether the new atom is in the dictionary after pruning (rkhs's
    /// [`rkhs::PruneReport::kept_new`]).
    pub kept: bool,
}

/// Builds a [`Knaf`] with non-default settings; start from [`Knaf::builder`].
#[derive(Debug, Clone)]
#[must_use]
pub struct KnafBuilder {
    kernel: Gaussian,
    low: Vec<f64>,
    high: Vec<f64>,
    l0: f64,
    density_tolerance: f64,
    komp: KompParams,
}

impl KnafBuilder {
    rkhs::setters! {
        /// The constant added to L's diagonal. Default 0.3 (as [`crate::TrainConfig::default`];
        /// the paper's is 0.01).
        l0: f64;
        /// The tolerance of the density rho (see [`Density`]). Default 0.7.
        density_tolerance: f64;
        /// The KOMP parameters of [V, pi, L] (jitter, refresh interval). Default
        /// [`KompParams::default`]. They are saved with the model.
        komp: KompParams;
    }

    /// The zero model (V = 0, pi = 0, L = l0 I, rho = 0); checks every setting.
    pub fn build(self) -> Result<Knaf> {
        let q = self.low.len();
        if q == 0 {
            return Err(Error::Config {
                what: "action bounds",
                message: "need at least one action dimension".into(),
            });
        }
        check_bounds(q, &self.low, &self.high)?;
        if !self.l0.is_finite() {
            return Err(Error::Config {
                what: "l0",
                message: format!("must be finite, got {}", self.l0),
            });
        }
        let f = SparseExpansion::new(self.kernel.clone(), outputs_for(q), self.komp)?;
        let density = Density::new(self.kernel, self.density_tolerance)?;
        Ok(Knaf {
            f,
            q,
            low: self.low,
            high: self.high,
            l0: self.l0,
            density,
            scratch: Scratch::default(),
        })
    }
}

/// A KNAF model: V, pi and L over one shared dictionary, plus the density of visited states.
///
/// Outputs of the expansion, in order: V, pi_1..pi_q, then L's lower triangle row by row
/// (L_00, L_10, L_11, L_20, ...), q(q+1)/2 entries. L(s) = L_raw(s) + l0 I.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(try_from = "KnafRepr", into = "KnafRepr")]
pub struct Knaf {
    f: SparseExpansion<Gaussian>,
    q: usize,
    low: Vec<f64>,
    high: Vec<f64>,
    l0: f64,
    density: Density,
    scratch: Scratch,
}

#[derive(Debug, Clone, Default)]
struct Scratch {
    sims: Vec<f64>,
    /// Similarities of one state against the current dictionary, reused by the next
    /// [`Knaf::act_into`] or [`Knaf::update`] at that same state.
    cache: SimCache,
    out: Vec<f64>,
    out_next: Vec<f64>,
    w: Vec<f64>,
    x: Vec<f64>,
    l: Vec<f64>,
    tmp: Vec<f64>,
}

/// The similarity row k(d_n, state) of the current dictionary, valid until the atoms change.
#[derive(Debug, Clone, Default)]
struct SimCache {
    state: Vec<f64>,
    sims: Vec<f64>,
    valid: bool,
}

impl SimCache {
    /// The cached row if it belongs to `s` (compared bit for bit) and has `n` entries.
    fn get(&self, s: &[f64], n: usize) -> Option<&[f64]> {
        (self.valid && self.sims.len() == n && self.state == s).then_some(&self.sims[..])
    }

    /// Computes and keeps the row of state `s` against `f`'s dictionary.
    fn fill(&mut self, f: &SparseExpansion<Gaussian>, s: &[f64]) {
        self.sims.resize(f.len(), 0.0);
        f.similarities_into(s, &mut self.sims);
        self.state.clear();
        self.state.extend_from_slice(s);
        self.valid = true;
    }
}

#[derive(Serialize, Deserialize)]
struct KnafRepr {
    expansion: SparseExpansion<Gaussian>,
    action_dim: u64,
    low: Vec<f64>,
    high: Vec<f64>,
    l0: f64,
    density: Density,
}

impl TryFrom<KnafRepr> for Knaf {
    type Error = Error;
    fn try_from(r: KnafRepr) -> Result<Self> {
        let q = usize::try_from(r.action_dim).unwrap_or(usize::MAX);
        if q == 0 || q > 64 {
            return Err(Error::Config {
                what: "action_dim",
                message: format!("{q} is not in 1..=64"),
            });
        }
        let m = outputs_for(q);
        if r.expansion.outputs() != m {
            return Err(Error::Mismatch {
                what: "policy outputs (1 + q + q(q+1)/2)",
                expected: m.to_string(),
                got: r.expansion.outputs().to_string(),
            });
        }
        check_bounds(q, &r.low, &r.high)?;
        if !r.l0.is_finite() {
            return Err(Error::Config {
                what: "l0",
                message: format!("must be finite, got {}", r.l0),
            });
        }
        if r.density.dim() != r.expansion.dim() {
            return Err(Error::Mismatch {
                what: "density dimension",
                expected: r.expansion.dim().to_string(),
                got: r.density.dim().to_string(),
            });
        }
        Ok(Knaf {
            f: r.expansion,
            q,
            low: r.low,
            high: r.high,
            l0: r.l0,
            density: r.density,
            scratch: Scratch::default(),
        })
    }
}

impl From<Knaf> for KnafRepr {
    fn from(k: Knaf) -> Self {
        KnafRepr {
            expansion: k.f,
            action_dim: k.q as u64,
            low: k.low,
            high: k.high,
            l0: k.l0,
            density: k.density,
        }
    }
}

/// 1 + q + q(q+1)/2.
pub fn outputs_for(q: usize) -> usize {
    1 + q + q * (q + 1) / 2
}

fn check_bounds(q: usize, low: &[f64], high: &[f64]) -> Result<()> {
    if low.len() != q || high.len() != q {
        return Err(Error::Mismatch {
            what: "action bounds",
            expected: format!("{q} lower and upper bounds"),
            got: format!("{} and {}", low.len(), high.len()),
        });
    }
    for (l, h) in low.iter().zip(high) {
        if !(l.is_finite() && h.is_finite() && l < h) {
            return Err(Error::Config {
                what: "action bounds",
                message: format!("need finite low < high, got [{l}, {h}]"),
            });
        }
    }
    Ok(())
}

impl Knaf {
    /// The zero model (V = 0, pi = 0, L = l0 I, rho = 0) for states in R^p (p = bandwidths'
    /// length) and actions in the box [low, high], with the default KOMP parameters; see
    /// [`Knaf::builder`] for those.
    pub fn new(
        kernel: Gaussian,
        low: Vec<f64>,
        high: Vec<f64>,
        l0: f64,
        density_tolerance: f64,
    ) -> Result<Self> {
        Knaf::builder(kernel, low, high)
            .l0(l0)
            .density_tolerance(density_tolerance)
            .build()
    }

    /// A builder of the zero model for states in R^p (p = the kernel's dimension) and actions
    /// in the box [low, high], to set l0, the density's tolerance and the KOMP parameters.
    ///
    /// ```
    /// let kernel = rkhs::Gaussian::isotropic(5, 0.75)?;
    /// let m = knaf::Knaf::builder(kernel, vec![-0.3], vec![0.3])
    ///     .l0(0.01)
    ///     .komp(rkhs::KompParams::default().jitter(1e-8).refresh_interval(None))
    ///     .build()?;
    /// assert_eq!(m.expansion().params().jitter, 1e-8);
    /// Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn builder(kernel: Gaussian, low: Vec<f64>, high: Vec<f64>) -> KnafBuilder {
        KnafBuilder {
            kernel,
            low,
            high,
            l0: 0.3,
            density_tolerance: 0.7,
            komp: KompParams::default(),
        }
    }

    /// Recomputes the inverse Gram matrices of [V, pi, L] and of rho from scratch (what loading
    /// a saved model does).
    pub fn refresh(&mut self) -> Result<()> {
        self.f.refresh()?;
        self.density.refresh()
    }

    /// The expansion holding [V, pi, L].
    pub fn expansion(&self) -> &SparseExpansion<Gaussian> {
        &self.f
    }

    /// Replaces the expansion (for composition); it must have the same kernel and outputs.
    pub fn with_expansion(mut self, f: SparseExpansion<Gaussian>) -> Result<Self> {
        if f.outputs() != self.f.outputs() || f.kernel() != self.f.kernel() {
            return Err(Error::Mismatch {
                what: "expansion",
                expected: format!(
                    "{} outputs, kernel {:?}",
                    self.f.outputs(),
                    self.f.kernel().bandwidths()
                ),
                got: format!(
                    "{} outputs, kernel {:?}",
                    f.outputs(),
                    f.kernel().bandwidths()
                ),
            });
        }
        self.f = f;
        self.scratch.cache.valid = false;
        Ok(self)
    }

    /// Replaces the density (for composition).
    pub fn with_density(mut self, density: Density) -> Self {
        self.density = density;
        self
    }

    /// The kernel.
    pub fn kernel(&self) -> &Gaussian {
        self.f.kernel()
    }

    /// The state dimension p.
    pub fn state_dim(&self) -> usize {
        self.f.dim()
    }

    /// The action dimension q.
    pub fn action_dim(&self) -> usize {
        self.q
    }

    /// The action bounds.
    pub fn action_bounds(&self) -> (&[f64], &[f64]) {
        (&self.low, &self.high)
    }

    /// l0, the constant added to L's diagonal.
    pub fn l0(&self) -> f64 {
        self.l0
    }

    /// The model order (dictionary size) of [V, pi, L].
    pub fn model_order(&self) -> usize {
        self.f.len()
    }

    /// The learned density of visited states.
    pub fn density(&self) -> &Density {
        &self.density
    }

    /// The paper's density proxy: sum of kernels over this model's own dictionary.
    pub fn proxy_density(&self, s: &[f64]) -> f64 {
        self.f.density(s)
    }

    /// V(s).
    pub fn value(&self, s: &[f64]) -> f64 {
        self.f.eval(s)[0]
    }

    /// pi(s), clipped to the action bounds, written into `out` (length q).
    pub fn policy_into(&self, s: &[f64], out: &mut [f64]) {
        let m = self.f.outputs();
        let mut buf = [0.0; 64];
        let mut heap;
        let f: &mut [f64] = if m <= 64 {
            &mut buf[..m]
        } else {
            heap = vec![0.0; m];
            &mut heap
        };
        self.f.eval_into(s, f);
        self.clip_policy(f, out);
    }

    /// pi from evaluated outputs `f`, clipped to the bounds, into `out`.
    fn clip_policy(&self, f: &[f64], out: &mut [f64]) {
        for (i, o) in out[..self.q].iter_mut().enumerate() {
            *o = f[1 + i].clamp(self.low[i], self.high[i]);
        }
    }

    /// [`Knaf::policy_into`] for a learner about to act: the same bits, and the similarities
    /// of `s` are kept so that an [`Knaf::update`] at the same `s` right after does not compute
    /// them again. (An update in turn keeps those of `s'`, so in the common step where the
    /// dictionary does not change, acting at `s'` next costs no kernel evaluations either.)
    pub fn act_into(&mut self, s: &[f64], out: &mut [f64]) {
        let n = self.f.len();
        let m = self.f.outputs();
        let mut sc = std::mem::take(&mut self.scratch);
        sc.out.resize(m, 0.0);
        if sc.cache.get(s, n).is_none() {
            sc.cache.fill(&self.f, s);
        }
        self.f.eval_from_similarities(&sc.cache.sims, &mut sc.out);
        self.clip_policy(&sc.out, out);
        self.scratch = sc;
    }

    /// pi(s), clipped.
    pub fn policy(&self, s: &[f64]) -> Vec<f64> {
        let mut out = vec![0.0; self.q];
        self.policy_into(s, &mut out);
        out
    }

    /// L(s) = L_raw(s) + l0 I as a dense row-major q x q lower-triangular matrix.
    pub fn l_matrix(&self, s: &[f64]) -> Vec<f64> {
        let f = self.f.eval(s);
        let mut l = vec![0.0; self.q * self.q];
        self.fill_l(&f, &mut l);
        l
    }

    fn fill_l(&self, f: &[f64], l: &mut [f64]) {
        let q = self.q;
        l.fill(0.0);
        let mut k = 1 + q;
        for i in 0..q {
            for j in 0..=i {
                l[i * q + j] = f[k] + if i == j { self.l0 } else { 0.0 };
                k += 1;
            }
        }
    }

    /// Q(s, a) = V(s) - 1/2 (a - pi(s))^T L L^T (a - pi(s)).
    pub fn q_value(&self, s: &[f64], a: &[f64]) -> f64 {
        let f = self.f.eval(s);
        let mut l = vec![0.0; self.q * self.q];
        let mut x = vec![0.0; self.q];
        let mut t = vec![0.0; self.q];
        self.q_from_outputs(&f, a, &mut l, &mut x, &mut t)
    }

    /// Q from evaluated outputs `f`; leaves L in `l`, x = a - pi in `x` and L^T x in `t`.
    fn q_from_outputs(
        &self,
        f: &[f64],
        a: &[f64],
        l: &mut [f64],
        x: &mut [f64],
        t: &mut [f64],
    ) -> f64 {
        let q = self.q;
        self.fill_l(f, l);
        for i in 0..q {
            x[i] = a[i] - f[1 + i].clamp(self.low[i], self.high[i]);
        }
        // t = L^T x; A = -1/2 |t|^2.
        for j in 0..q {
            let mut acc = 0.0;
            for i in j..q {
                acc += l[i * q + j] * x[i];
            }
            t[j] = acc;
        }
        f[0] - 0.5 * t.iter().map(|v| v * v).sum::<f64>()
    }

    /// One step of Algorithm 1 on the sample (s, a, r, s'): `s_next` is `Some(s')`, or `None`
    /// when the step ended in a terminal state (then y = r). Then rho += k(s, .), pruned with
    /// its own budget.
    ///
    /// delta is computed from the model before the (1 - lambda) shrink; pi(s) and L(s) in the
    /// new coefficients are read after it; the new atom is not shrunk:
    /// V: alpha delta; pi: beta delta L L^T x (zero for an output at a bound pushing outward,
    /// with [`PiUpdate::AntiWindup`]); L: -zeta delta (x x^T L), lower triangle, with
    /// x = a - pi(s). For q = 1 the last is the paper's -zeta delta L x^2; for q > 1 it is
    /// the exact semi-gradient of the advantage under the L L^T convention used in Q.
    ///
    /// A non-finite delta or new weight is [`Error::NonFinite`] and appends nothing (after a
    /// non-finite weight the existing weights have already been shrunk by (1 - lambda)).
    pub fn update(
        &mut self,
        s: &[f64],
        a: &[f64],
        r: f64,
        s_next: Option<&[f64]>,
        rates: &Rates,
    ) -> Result<UpdateInfo<'_>> {
        let q = self.q;
        let m = self.f.outputs();
        let n = self.f.len();
        let mut sc = std::mem::take(&mut self.scratch);
        sc.sims.resize(n, 0.0);
        sc.out.resize(m, 0.0);
        sc.out_next.resize(m, 0.0);
        sc.w.resize(m, 0.0);
        sc.x.resize(q, 0.0);
        sc.l.resize(q * q, 0.0);
        sc.tmp.resize(q, 0.0);

        if sc.cache.get(s, n).is_some() {
            std::mem::swap(&mut sc.sims, &mut sc.cache.sims);
        } else {
            self.f.similarities_into(s, &mut sc.sims);
        }
        sc.cache.valid = false;
        self.f.eval_from_similarities(&sc.sims, &mut sc.out);
        let q_sa = self.q_from_outputs(&sc.out, a, &mut sc.l, &mut sc.x, &mut sc.tmp);
        let v_next = match s_next {
            None => 0.0,
            Some(s_next) => {
                // Same bits as eval_into; the row is kept for acting at s' next.
                sc.cache.fill(&self.f, s_next);
                self.f
                    .eval_from_similarities(&sc.cache.sims, &mut sc.out_next);
                sc.out_next[0]
            }
        };
        let y = r + rates.gamma * v_next;
        let delta = y - q_sa;
        if !delta.is_finite() {
            self.scratch = sc;
            let what = if !q_sa.is_finite() {
                "Q(s, a) (from V, pi and L: step sizes alpha, beta and zeta)"
            } else if !y.is_finite() {
                "the target y (from V: step size alpha)"
            } else {
                "the TD error (from V, pi and L: step sizes alpha, beta and zeta)"
            };
            return Err(Error::NonFinite { what, value: delta });
        }

        let shrink = 1.0 - rates.lambda;
        self.f.scale_weights(shrink);
        for v in sc.out.iter_mut() {
            *v *= shrink;
        }
        self.q_from_outputs(&sc.out, a, &mut sc.l, &mut sc.x, &mut sc.tmp);
        // sc.tmp = L^T x; L L^T x = L tmp.
        sc.w[0] = rates.alpha * delta;
        for i in 0..q {
            let mut acc = 0.0;
            for j in 0..=i {
                acc += sc.l[i * q + j] * sc.tmp[j];
            }
            sc.w[1 + i] = rates.beta * delta * acc;
            if rates.pi_update == PiUpdate::AntiWindup {
                let p = sc.out[1 + i];
                let outward = (p >= self.high[i] && sc.w[1 + i] > 0.0)
                    || (p <= self.low[i] && sc.w[1 + i] < 0.0);
                if outward {
                    sc.w[1 + i] = 0.0;
                }
            }
        }
        // x x^T L: entry (i, j) = x_i * (L^T x)_j = x_i tmp_j.
        let mut k = 1 + q;
        for i in 0..q {
            for j in 0..=i {
                sc.w[k] = -rates.zeta * delta * sc.x[i] * sc.tmp[j];
                k += 1;
            }
        }
        if let Some(k) = sc.w.iter().position(|v| !v.is_finite()) {
            let value = sc.w[k];
            self.scratch = sc;
            return Err(Error::NonFinite {
                what: crate::error::new_weight_of(k, q),
                value,
            });
        }
        let report = self
            .f
            .append_and_prune_with_similarities(s, &sc.sims, &sc.w, rates.eps);
        // Removing exactly one atom without keeping the new one means the new one was the one
        // removed (dropped at once, or appended last and removed, which moves nothing): the
        // dictionary is unchanged and the row of s' stays valid.
        if report.removed != 1 || report.kept_new {
            sc.cache.valid = false;
        }
        self.density.visit(s);
        self.scratch = sc;
        Ok(UpdateInfo {
            delta,
            loss: 0.5 * delta * delta,
            weights: &self.scratch.w,
            removed: report.removed,
            kept: report.kept_new,
        })
    }
}
