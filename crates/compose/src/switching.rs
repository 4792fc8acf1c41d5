//! The no-merge baselines: act with whichever policy has the highest density at the current
//! state ([`Switching`]), or with the policies' actions mixed by their shares ([`Mixture`]).
//! Both borrow the policies, like [`compose`](crate::compose).

use knaf::{Controller, Knaf};

use crate::compose::{Resolution, Shares, check_compatible, density};
use crate::error::Result;

/// Switches between policies by density: at every state, acts with the policy whose density
/// (by the [`Resolution`]; every resolution is valid here) is highest, the first on ties.
#[derive(Debug, Clone)]
pub struct Switching<'a> {
    policies: Vec<&'a Knaf>,
    resolution: Resolution,
}

impl<'a> Switching<'a> {
    /// A switching controller over `policies`.
    pub fn new(policies: &[&'a Knaf], resolution: Resolution) -> Result<Self> {
        check_compatible(policies)?;
        Ok(Switching {
            policies: policies.to_vec(),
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

impl Controller for Switching<'_> {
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
/// [`Shares`] g_i(s) (every resolution is valid here). It is what the merged blend
/// approximates between its atoms.
#[derive(Debug, Clone)]
pub struct Mixture<'a> {
    policies: Vec<&'a Knaf>,
    shares: Shares,
}

impl<'a> Mixture<'a> {
    /// A mixture of `policies` with `shares`; rejects a bad temperature.
    pub fn new(policies: &[&'a Knaf], shares: Shares) -> Result<Self> {
        check_compatible(policies)?;
        shares.validate()?;
        Ok(Mixture {
            policies: policies.to_vec(),
            shares,
        })
    }

    /// The shares of the policies at `s`.
    pub fn shares(&self, s: &[f64]) -> Vec<f64> {
        self.shares.at(&self.policies, s)
    }
}

impl Controller for Mixture<'_> {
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
