//! The no-merge baselines: act with whichever policy has the highest density at the current
//! state ([`Switching`]), or with the policies' actions mixed by their shares ([`Mixture`]).

use knaf::{Controller, Knaf};

use crate::compose::{ComposeOptions, Resolution, check_compatible, density, shares};
use crate::error::Result;

/// Switches between policies by density.
#[derive(Debug, Clone)]
pub struct Switching {
    policies: Vec<Knaf>,
    resolution: Resolution,
}

impl Switching {
    /// A switching controller over `policies`.
    pub fn new(policies: Vec<Knaf>, resolution: Resolution) -> Result<Self> {
        check_compatible(&policies.iter().collect::<Vec<_>>())?;
        Ok(Switching {
            policies,
            resolution,
        })
    }

    /// The index of the policy that acts at `s`.
    pub fn choose(&self, s: &[f64]) -> usize {
        let mut best = 0;
        let mut best_d = f64::NEG_INFINITY;
        for (i, p) in self.policies.iter().enumerate() {
            let d = density(p, s, self.resolution);
            if d > best_d {
                best_d = d;
                best = i;
            }
        }
        best
    }
}

impl Controller for Switching {
    fn state_dim(&self) -> usize {
        self.policies[0].state_dim()
    }
    fn action_dim(&self) -> usize {
        self.policies[0].action_dim()
    }
    fn act(&self, s: &[f64], out: &mut [f64]) {
        self.policies[self.choose(s)].policy_into(s, out);
    }
}

/// [`Method::Blend`](crate::Method::Blend) evaluated at run time instead of merged: pi(s) =
/// sum_i g_i(s) pi_i(s) (unclipped policies, then clipped to the bounds), with the
/// [`shares`] g_i(s) of the options. It is what the merged blend approximates between its
/// atoms: over 32 policy sets it kept 859 of 896 skill pairs, against 852 for the blend.
#[derive(Debug, Clone)]
pub struct Mixture {
    policies: Vec<Knaf>,
    opts: ComposeOptions,
}

impl Mixture {
    /// A mixture of `policies` with the shares of `opts` (its resolution and temperature).
    pub fn new(policies: Vec<Knaf>, opts: ComposeOptions) -> Result<Self> {
        check_compatible(&policies.iter().collect::<Vec<_>>())?;
        opts.check_temperature()?;
        Ok(Mixture { policies, opts })
    }

    /// The shares of the policies at `s`.
    pub fn shares(&self, s: &[f64]) -> Vec<f64> {
        shares(&self.policies.iter().collect::<Vec<_>>(), s, &self.opts)
    }
}

impl Controller for Mixture {
    fn state_dim(&self) -> usize {
        self.policies[0].state_dim()
    }
    fn action_dim(&self) -> usize {
        self.policies[0].action_dim()
    }
    fn act(&self, s: &[f64], out: &mut [f64]) {
        let g = self.shares(s);
        let q = out.len();
        out.fill(0.0);
        for (p, g) in self.policies.iter().zip(g) {
            let f = p.expansion().eval(s);
            for (o, x) in out.iter_mut().zip(&f[1..=q]) {
                *o += g * x;
            }
        }
        let (low, high) = self.policies[0].action_bounds();
        for ((o, lo), hi) in out.iter_mut().zip(low).zip(high) {
            *o = o.clamp(*lo, *hi);
        }
    }
}
