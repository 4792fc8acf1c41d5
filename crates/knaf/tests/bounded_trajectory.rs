//! Regression: `knaf::evaluate` kept every visited position, so a long test drive grew without
//! bound (about 30 MB a second of `eval`, 4.6 GB for a large `test_steps`).

use knaf::{CRASH_MARKS, Controller, Environment, TRAJECTORY_POINTS, Transition, evaluate};

/// A 1-D walk that crashes every `period` steps; its position is `(steps so far, episode)`.
struct Walk {
    period: u64,
    t: u64,
    episode: u64,
    since_reset: u64,
}

impl Environment for Walk {
    fn observation_dim(&self) -> usize {
        1
    }
    fn action_bounds(&self) -> (Vec<f64>, Vec<f64>) {
        (vec![-1.0], vec![1.0])
    }
    fn reset(&mut self, _seed: Option<u64>, obs: &mut [f64]) {
        self.since_reset = 0;
        self.episode += 1;
        obs[0] = 0.0;
    }
    fn step(&mut self, _action: &[f64], obs: &mut [f64]) -> Transition {
        self.t += 1;
        self.since_reset += 1;
        obs[0] = self.since_reset as f64;
        let terminated = self.since_reset == self.period;
        Transition {
            reward: if terminated { -200.0 } else { 1.0 },
            terminated,
            truncated: false,
        }
    }
    fn position(&self) -> Option<(f64, f64)> {
        Some((self.t as f64, self.episode as f64))
    }
}

struct Still;

impl Controller for Still {
    fn state_dim(&self) -> usize {
        1
    }
    fn action_dim(&self) -> usize {
        1
    }
    fn act(&self, _s: &[f64], out: &mut [f64]) {
        out[0] = 0.0;
    }
}

fn walk(period: u64) -> Walk {
    Walk {
        period,
        t: 0,
        episode: 0,
        since_reset: 0,
    }
}

#[test]
fn a_short_drive_keeps_every_position_and_crash() {
    let r = evaluate(&Still, &mut walk(100), 1000, 0).unwrap();
    // 1 start + 1000 steps + 9 resets (the 10th crash is the last step, then a reset too).
    assert_eq!(r.trajectory.len(), 1 + 1000 + 10);
    assert_eq!(r.crashes, 10);
    assert_eq!(r.crash_indices.len(), 10);
    assert_eq!(r.breaks, r.crash_indices);
    for &c in &r.crash_indices {
        // The crash position is the last of its episode, the next one the reset.
        assert_eq!(r.trajectory[c].1 + 1.0, r.trajectory[c + 1].1);
    }
}

#[test]
fn a_long_drive_is_bounded_whatever_its_length() {
    let steps = 2_000_000;
    let r = evaluate(&Still, &mut walk(50), steps, 0).unwrap();
    assert_eq!(r.steps, steps);
    assert_eq!(r.crashes, steps / 50);
    assert!(
        r.trajectory.len() <= TRAJECTORY_POINTS + 1,
        "{}",
        r.trajectory.len()
    );
    assert!(r.crash_indices.len() <= CRASH_MARKS);
    assert!(r.crash_indices.len() > CRASH_MARKS / 2);
    // The whole drive is covered: first and last positions kept, in order.
    assert_eq!(r.trajectory[0], (0.0, 1.0));
    assert_eq!(r.trajectory.last().unwrap().0, steps as f64);
    assert!(r.trajectory.windows(2).all(|w| w[0].0 <= w[1].0));
    // No drawn segment joins two episodes.
    for i in 0..r.trajectory.len() - 1 {
        let joins = r.trajectory[i].1 != r.trajectory[i + 1].1;
        assert_eq!(joins, r.breaks.contains(&i), "segment {i}");
    }
    // The reward does not depend on what is kept.
    assert_eq!(
        r.reward,
        (steps - steps / 50) as f64 - 200.0 * (steps / 50) as f64
    );
}
