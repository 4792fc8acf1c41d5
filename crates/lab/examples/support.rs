//! How far from its atoms a policy is when it crashes: for every (world, start) pair of a
//! suite, the policy's largest kernel similarity max_n k(d_n, s) along the clean 1,000-step
//! test, and its minimum over the 20 steps before each crash.
//!
//! `cargo run --release -p lab --example support -- POLICY.knaf MANIFEST.toml`

use std::sync::Mutex;

use knaf::{Controller, Knaf, PolicyFile};
use lab::heldout::{CONDITIONS, test_from};
use lab::{Protocol, suite};

struct Recording<'a> {
    policy: &'a Knaf,
    sims: Mutex<Vec<f64>>,
}

impl Controller for Recording<'_> {
    fn state_dim(&self) -> usize {
        self.policy.state_dim()
    }
    fn action_dim(&self) -> usize {
        self.policy.action_dim()
    }
    fn act(&self, s: &[f64], out: &mut [f64]) {
        if let Ok(mut sims) = self.sims.lock() {
            sims.push(self.policy.expansion().max_similarity(s));
        }
        self.policy.act(s, out);
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let [_, policy, manifest] = args.as_slice() else {
        return Err("usage: support POLICY.knaf MANIFEST.toml".into());
    };
    let file = PolicyFile::load(policy.as_ref())?;
    let worlds = suite::load(manifest.as_ref(), lab::heldout::RANDOM_STARTS)?;
    let protocol = Protocol::default();
    let mut before_crash = Vec::new();
    let mut driving = Vec::new();
    for w in &worlds {
        for (i, &start) in w.starts.iter().enumerate() {
            let rec = Recording {
                policy: &file.model,
                sims: Mutex::new(Vec::new()),
            };
            let r = test_from(
                &rec,
                &w.path,
                start,
                file.sim_settings(),
                &CONDITIONS[0],
                protocol,
                None,
            )?
            .0;
            let sims = rec.sims.into_inner().unwrap_or_default();
            if sims.is_empty() {
                continue;
            }
            let mut mins = Vec::new();
            for (k, &c) in r.crash_indices.iter().enumerate() {
                let step = c - 1 - k;
                let lo = step.saturating_sub(20);
                let m = sims[lo..=step.min(sims.len() - 1)]
                    .iter()
                    .copied()
                    .fold(f64::INFINITY, f64::min);
                mins.push(m);
                before_crash.push(m);
            }
            if r.crashes == 0 {
                driving.extend(sims.iter().copied());
            }
            let mut sorted = sims.clone();
            sorted.sort_by(f64::total_cmp);
            println!(
                "{:<20} start {i}: reward {:>6.0}, crashes {:>2}, similarity p5 {:.3} median {:.3}; min before crashes {:?}",
                w.name,
                r.reward,
                r.crashes,
                sorted[sorted.len() / 20],
                sorted[sorted.len() / 2],
                mins.iter()
                    .map(|m| (m * 1000.0).round() / 1000.0)
                    .collect::<Vec<_>>()
            );
        }
    }
    let share =
        |v: &[f64], t: f64| v.iter().filter(|&&x| x < t).count() as f64 / v.len().max(1) as f64;
    for t in [0.05, 0.1, 0.2, 0.3, 0.5] {
        println!(
            "similarity < {t}: {:.0}% of the 20-step windows before {} crashes, {:.1}% of the steps of crash-free tests",
            100.0 * share(&before_crash, t),
            before_crash.len(),
            100.0 * share(&driving, t)
        );
    }
    Ok(())
}
