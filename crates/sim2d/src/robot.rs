//! The robot model the environment, the shield and the drivability check share: a unicycle at
//! constant forward speed whose turn rate is clipped to a limit and held for one time step
//! along the exact arc of [`Pose::advance`].

use crate::error::{ParamProblem, non_negative, positive};
use crate::pose::Pose;

/// The robot: a unicycle with constant forward speed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RobotParams {
    /// Forward speed, m/s (default 0.15).
    pub speed: f64,
    /// Turn-rate actions are clipped to `[-max_turn_rate, max_turn_rate]`, rad/s (default 0.3).
    pub max_turn_rate: f64,
    /// Simulated seconds per step (default 0.1: one 10 Hz scan).
    pub dt: f64,
    /// Body radius, metres (default 0.178, the Kobuki base); used for drawing. The crash test
    /// uses [`CrashRule`](crate::CrashRule)'s distance.
    pub radius: f64,
}

impl Default for RobotParams {
    fn default() -> Self {
        Self {
            speed: 0.15,
            max_turn_rate: 0.3,
            dt: 0.1,
            radius: 0.178,
        }
    }
}

impl RobotParams {
    /// Checks that the speed is finite and `>= 0` and that the turn limit, the time step and
    /// the radius are finite and `> 0`.
    ///
    /// # Errors
    /// [`ParamProblem`] naming the field (`speed`, `max_turn_rate`, `dt`, `radius`).
    pub fn validate(&self) -> Result<(), ParamProblem> {
        non_negative("speed", self.speed)?;
        positive("max_turn_rate", self.max_turn_rate)?;
        positive("dt", self.dt)?;
        positive("radius", self.radius)?;
        Ok(())
    }

    /// `w` clipped to the turn limit `[-max_turn_rate, max_turn_rate]`.
    #[inline]
    #[must_use]
    pub fn clip(&self, w: f64) -> f64 {
        w.clamp(-self.max_turn_rate, self.max_turn_rate)
    }

    /// The pose after one step at turn rate `w` (not clipped): the exact arc of
    /// [`Pose::advance`] at this robot's speed for its time step.
    #[inline]
    #[must_use]
    pub fn step(&self, pose: Pose, w: f64) -> Pose {
        pose.advance(self.speed, w, self.dt)
    }

    /// The distance one step drives, metres (`speed x dt`): no pose moves farther than this
    /// from the one before (the arc is at least as long as the chord).
    #[inline]
    #[must_use]
    pub fn step_length(&self) -> f64 {
        self.speed * self.dt
    }
}
