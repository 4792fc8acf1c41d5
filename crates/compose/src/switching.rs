//! The switching baseline: act with whichever policy has the highest density at the current
//! state, with no merging.

use knaf::{Controller, Knaf};

use crate::compose::{Resolution, check_compatible, density};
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
