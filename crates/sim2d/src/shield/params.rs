//! [`ShieldParams`]: the filter's settings, their defaults, their serde form (a `[shield]`
//! table) and their validation.

use serde::{Deserialize, Serialize};

use super::{MAX_CANDIDATES, MAX_HORIZON};
use crate::error::{ParamProblem, non_negative, positive};

/// The filter's settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
#[non_exhaustive]
pub struct ShieldParams {
    /// Rays of the filter's own scan, spread evenly over the full circle (default 360: one a
    /// degree, as a 2D lidar on a mobile base reports).
    pub rays: usize,
    /// Longest range of that scan, metres (default 20; the filter's lidar stops at the look-ahead
    /// distance plus the margins when that is shorter, which decides the same).
    pub max_range: f64,
    /// Look-ahead, in steps: a command passes when some manoeuvre from the pose it leads to
    /// stays clear this long (default 200: 20 s, nearly a whole circle at the default turn
    /// limit, 21 s).
    pub horizon: usize,
    /// Added to the crash distance, metres (default 0.03).
    pub margin: f64,
    /// Turn rates the filter may command instead, spread evenly over the turn limit (default
    /// 9, both limits and straight ahead among them; at most [`MAX_CANDIDATES`]).
    pub candidates: usize,
    /// Cell size of the obstacle grid, metres (default 0.03). New manoeuvres keep about 4.2
    /// cells more than the crash distance plus margin from every hit (0.36 m in all by
    /// default), the one under way about 1.4 cells more (0.27 m), so smaller cells are less
    /// cautious.
    pub cell: f64,
    /// `false` (the default): a new manoeuvre must also stay where the scan sees free space,
    /// the crash distance short of the nearest hit along each of its three nearest rays, so
    /// that nothing hidden behind an obstacle can block it later. `true`: space no ray
    /// reached counts as free.
    pub unseen_is_free: bool,
    /// The share of the horizon the command's own check looks ahead, in (0, 1] (default
    /// 0.75: 150 of the 200 steps): a command passes when some manoeuvre from the pose it
    /// leads to stays clear that long, while a replacement must clear the whole horizon. 1 is
    /// the filter before 0.x, which replaced a third of the commands of controllers that
    /// need no help. Chosen on the validation worlds (README, "The scan shield"): at 0.75
    /// straight ahead still drives all 105 pairs under each condition and the generalist
    /// composite's replaced commands fall from 34% to 13% (clean); at 0.6 straight ahead
    /// drives 94.
    pub pass_fraction: f64,
    /// `true`: a replacement is the nearest passing turn rate of the filter's first-step
    /// levels (four per gap between candidates: 33 by default) rather than of the candidates,
    /// so it changes the command less (default `false`: on the validation worlds it replaced
    /// as many commands, took twice the time and left straight ahead one pair fewer under
    /// noise).
    pub fine: bool,
    /// `true`: the filter also tries manoeuvres that turn a corner (a candidate held for a
    /// while, the turn limit through 45 or 90 degrees, then straight ahead), so that in a
    /// corridor that bends within the look-ahead a command can pass and a replacement can be
    /// found that follows the bend. `false` (the default): manoeuvres of one or two turn
    /// rates only.
    pub corners: bool,
}

impl Default for ShieldParams {
    fn default() -> Self {
        Self {
            rays: 360,
            max_range: 20.0,
            horizon: 200,
            margin: 0.03,
            candidates: 9,
            cell: 0.03,
            unseen_is_free: false,
            pass_fraction: 0.75,
            fine: false,
            corners: false,
        }
    }
}

impl ShieldParams {
    /// Checks every setting on its own (the sizes of the tables they make with a robot are
    /// checked by [`Shield::new`](super::Shield::new)): at least one and at most 65,535
    /// rays, 2 to [`MAX_CANDIDATES`] candidates, a horizon of 2 to [`MAX_HORIZON`] steps, a
    /// finite cell and range `> 0`, a finite margin `>= 0`.
    ///
    /// # Errors
    /// [`crate::Error::InvalidParam`] naming the setting: `shield rays`, `shield candidates`,
    /// `shield horizon`, `shield cell`, `shield max_range`, `shield margin` or
    /// `shield pass_fraction` (in (0, 1]).
    pub fn validate(&self) -> crate::Result<()> {
        if self.rays == 0 {
            return Err(ParamProblem::Empty {
                name: "shield rays",
            }
            .into());
        }
        let count = |name, value: usize, min: usize, max: usize| {
            if (min..=max).contains(&value) {
                Ok(())
            } else {
                Err(ParamProblem::OutOfRange {
                    name,
                    value: value as f64,
                    min: min as f64,
                    max: max as f64,
                })
            }
        };
        count("shield rays", self.rays, 1, usize::from(u16::MAX))?;
        count("shield candidates", self.candidates, 2, MAX_CANDIDATES)?;
        count("shield horizon", self.horizon, 2, MAX_HORIZON)?;
        positive("shield cell", self.cell)?;
        positive("shield max_range", self.max_range)?;
        non_negative("shield margin", self.margin)?;
        if !(self.pass_fraction > 0.0 && self.pass_fraction <= 1.0) {
            return Err(ParamProblem::OutOfRange {
                name: "shield pass_fraction",
                value: self.pass_fraction,
                min: 0.0,
                max: 1.0,
            }
            .into());
        }
        Ok(())
    }
}
