//! `Density`: the learned density of visited states, rho = sum_t k(s_t, .), kept sparse by
//! KOMP with a budget of its own.

use rkhs::{Gaussian, KompParams, SparseExpansion};
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// rho_{t+1} = rho_t + k(s_t, .), pruned after every visit with the per-step budget
/// `tolerance^2`: the squared norm of one step's increment (1 for a normalised kernel) times
/// tolerance^2. A visit then adds an atom only where the state is novel (its Schur complement
/// against the dictionary exceeds tolerance^2); elsewhere its unit mass is projected onto the
/// nearby atoms. The V/pi/L budget could not serve here: rho's mass grows with every visit,
/// and a fixed absolute budget would either absorb everything or nothing.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(try_from = "DensityRepr", into = "DensityRepr")]
pub struct Density {
    f: SparseExpansion<Gaussian>,
    tolerance: f64,
    mass: f64,
}

#[derive(Serialize, Deserialize)]
struct DensityRepr {
    expansion: SparseExpansion<Gaussian>,
    tolerance: f64,
    mass: f64,
}

impl TryFrom<DensityRepr> for Density {
    type Error = Error;
    fn try_from(r: DensityRepr) -> Result<Self> {
        check_tolerance(r.tolerance)?;
        if r.expansion.outputs() != 1 {
            return Err(Error::Mismatch {
                what: "density outputs",
                expected: "1".into(),
                got: r.expansion.outputs().to_string(),
            });
        }
        if !(r.mass.is_finite() && r.mass >= 0.0) {
            return Err(Error::Config {
                what: "density mass",
                message: format!("must be finite and >= 0, got {}", r.mass),
            });
        }
        Ok(Density {
            f: r.expansion,
            tolerance: r.tolerance,
            mass: r.mass,
        })
    }
}

impl From<Density> for DensityRepr {
    fn from(d: Density) -> Self {
        DensityRepr {
            expansion: d.f,
            tolerance: d.tolerance,
            mass: d.mass,
        }
    }
}

fn check_tolerance(t: f64) -> Result<()> {
    if t.is_finite() && t > 0.0 && t <= 1.0 {
        Ok(())
    } else {
        Err(Error::Config {
            what: "density tolerance",
            message: format!("must be in (0, 1], got {t}"),
        })
    }
}

impl Density {
    /// rho = 0 over the kernel's space.
    pub fn new(kernel: Gaussian, tolerance: f64) -> Result<Self> {
        check_tolerance(tolerance)?;
        Ok(Density {
            f: SparseExpansion::new(kernel, 1, KompParams::default())?,
            tolerance,
            mass: 0.0,
        })
    }

    /// A density from an existing expansion (for composition and tests).
    pub fn from_expansion(f: SparseExpansion<Gaussian>, tolerance: f64, mass: f64) -> Result<Self> {
        Density::try_from(DensityRepr {
            expansion: f,
            tolerance,
            mass,
        })
    }

    /// The state dimension.
    pub fn dim(&self) -> usize {
        self.f.dim()
    }

    /// The tolerance.
    pub fn tolerance(&self) -> f64 {
        self.tolerance
    }

    /// The number of visits so far.
    pub fn mass(&self) -> f64 {
        self.mass
    }

    /// The expansion.
    pub fn expansion(&self) -> &SparseExpansion<Gaussian> {
        &self.f
    }

    /// The number of atoms.
    pub fn len(&self) -> usize {
        self.f.len()
    }

    /// Whether rho = 0.
    pub fn is_empty(&self) -> bool {
        self.f.is_empty()
    }

    /// rho(s).
    pub fn value(&self, s: &[f64]) -> f64 {
        let mut out = [0.0];
        self.f.eval_into(s, &mut out);
        out[0]
    }

    /// Recomputes the inverse Gram matrix from scratch.
    pub fn refresh(&mut self) -> Result<()> {
        Ok(self.f.refresh()?)
    }

    /// Records a visit to `s`.
    pub fn visit(&mut self, s: &[f64]) {
        self.f
            .append_and_prune(s, &[1.0], self.tolerance * self.tolerance);
        self.mass += 1.0;
    }
}
