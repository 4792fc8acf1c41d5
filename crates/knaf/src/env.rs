//! The environment trait (Gymnasium semantics) and its implementation for `sim2d`.

/// What one step of an environment returned (the observation is written to a buffer).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transition {
    /// The reward of the step.
    pub reward: f64,
    /// The episode ended in a terminal state (a crash): no value is bootstrapped from it.
    pub terminated: bool,
    /// The episode was cut short (a step limit): the next state still has a value.
    pub truncated: bool,
}

/// An episodic environment with continuous observations and actions, with the Gymnasium
/// semantics of `terminated` (the next state is terminal) and `truncated` (the episode was cut
/// short; bootstrap as usual).
///
/// Implementations write observations into caller-provided buffers so that a training loop
/// allocates nothing per step.
pub trait Environment: Send {
    /// The observation dimension p.
    fn observation_dim(&self) -> usize;
    /// Lower and upper bounds of each action dimension (q = their length).
    fn action_bounds(&self) -> (Vec<f64>, Vec<f64>);
    /// Starts an episode (reseeding the environment's randomness if `seed` is given) and writes
    /// the first observation into `obs`.
    fn reset(&mut self, seed: Option<u64>, obs: &mut [f64]);
    /// Applies `action` and writes the next observation into `obs`.
    fn step(&mut self, action: &[f64], obs: &mut [f64]) -> Transition;
    /// A position to draw for trajectories, if the environment has one (x, y).
    fn position(&self) -> Option<(f64, f64)> {
        None
    }
    /// The robot in a world that this environment drives, if it has one: what the trainer's
    /// shield scans when the config asks for training with the shield in the loop
    /// ([`crate::ShieldedTraining`]). `None` by default; a `sim2d::Env` is its own robot, and
    /// wrappers give their inner environment's.
    fn robot(&self) -> Option<&dyn crate::Robot> {
        None
    }
}

impl Environment for sim2d::Env {
    fn observation_dim(&self) -> usize {
        sim2d::Env::observation_dim(self)
    }

    fn action_bounds(&self) -> (Vec<f64>, Vec<f64>) {
        let b = sim2d::Env::action_bounds(self);
        (b.low, b.high)
    }

    fn reset(&mut self, seed: Option<u64>, obs: &mut [f64]) {
        self.reset_into(seed, obs);
    }

    fn step(&mut self, action: &[f64], obs: &mut [f64]) -> Transition {
        let o = self.step_into(action[0], obs);
        Transition {
            reward: o.reward,
            terminated: o.terminated,
            truncated: o.truncated,
        }
    }

    fn position(&self) -> Option<(f64, f64)> {
        let p = self.pose();
        Some((p.x, p.y))
    }

    fn robot(&self) -> Option<&dyn crate::Robot> {
        Some(self)
    }
}
