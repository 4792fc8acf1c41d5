//! Testing one controller in one world: the paper's test ([`Protocol`]) from the world's
//! spawn, optionally with its commands passing a scan shield. What `cargo xtask eval` and
//! Python's `Policy.evaluate` run.

use std::path::Path;

use knaf::{Controller, SimSettings, TestResult};
use sim2d::{Shield, ShieldParams};

use crate::error::Result;
use crate::heldout::{self, Condition};
use crate::paper::Protocol;

/// The outcome of [`eval`].
#[derive(Debug, Clone)]
pub struct Evaluation {
    /// The test: reward, crashes, steps, trajectory.
    pub result: TestResult,
    /// Behind a shield, the steps whose command it replaced.
    pub shield_replaced: Option<u64>,
}

impl Evaluation {
    /// Behind a shield, the share of the test's commands it replaced, in [0, 1].
    pub fn shield_replaced_share(&self) -> Option<f64> {
        self.shield_replaced
            .map(|n| n as f64 / self.result.steps.max(1) as f64)
    }

    /// The figures as one JSON object: `reward`, `crashes`, `steps`, `coverage` (distinct 0.5
    /// m cells visited) and, behind a shield, `shield_replaced` and `shield_replaced_share`
    /// (of the steps).
    pub fn json(&self) -> serde_json::Value {
        let r = &self.result;
        let mut j = serde_json::json!({
            "reward": r.reward,
            "crashes": r.crashes,
            "steps": r.steps,
            "coverage": r.coverage,
        });
        if let (Some(n), Some(share)) = (self.shield_replaced, self.shield_replaced_share()) {
            j["shield_replaced"] = n.into();
            j["shield_replaced_share"] = share.into();
        }
        j
    }

    /// The figures as a line of text.
    pub fn text(&self) -> String {
        let r = &self.result;
        let mut t = format!(
            "reward {:.0}, crashes {}, over {} steps, {} cells of 0.5 m visited",
            r.reward, r.crashes, r.steps, r.coverage
        );
        if let (Some(n), Some(share)) = (self.shield_replaced, self.shield_replaced_share()) {
            t.push_str(&format!(
                "; the shield replaced {n} commands ({:.1}%)",
                100.0 * share
            ));
        }
        t
    }
}

/// Tests `c` in `world` with `protocol` under `sim` (its range noise included). With `shield`,
/// the commands pass a [`Shield`] of those settings, built for the robot and crash distance of
/// `sim`, whose own scan has the same range noise.
///
/// # Errors
/// A world or settings that do not make an environment, or shield settings out of their
/// domain.
pub fn eval<C: Controller + ?Sized>(
    c: &C,
    world: &Path,
    sim: &SimSettings,
    protocol: Protocol,
    shield: Option<&ShieldParams>,
) -> Result<Evaluation> {
    let Some(params) = shield else {
        return Ok(Evaluation {
            result: crate::crossval::test_in(c, world, sim, protocol)?,
            shield_replaced: None,
        });
    };
    let env = sim.params(protocol.seed)?;
    let shield = Shield::new(params, env.robot(), env.crash().distance())?;
    let spawn = sim2d::World::load(world)?.spawn();
    // The policy's own noise, as the unshielded test has it.
    let condition = Condition {
        name: "eval",
        range_noise: sim.range_noise,
        turn_noise: 0.0,
    };
    let (result, replaced) =
        heldout::test_from(c, world, spawn, sim, &condition, protocol, Some(&shield))?;
    Ok(Evaluation {
        result,
        shield_replaced: Some(replaced),
    })
}
