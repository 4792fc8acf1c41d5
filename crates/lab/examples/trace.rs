//! Why a composite fails where one of its specialists drives: for every clean (world, start)
//! pair of a suite that the composite does not drive and some specialist does, the 20 steps
//! before the composite's first crash, with which specialist "speaks" there (the largest of
//! the default blend's shares, dictionary density times exp(V / 100)) and what each proposes.
//!
//! ```text
//! cargo run --release -p lab --example trace -- COMPOSITE.knaf MANIFEST.toml SPECIALIST.knaf...
//! ```
//!
//! Prints one line per such pair and a summary: how often the speaking specialist itself
//! drives the pair, and how far the composite's command was from the speaker's and from a
//! specialist that drives the pair.

use std::sync::Mutex;

use compose::Shares;
use knaf::{Controller, Knaf, PolicyFile};
use lab::heldout::{CONDITIONS, driven_threshold, test_from};
use lab::{Protocol, suite};

/// The composite, recording every state it acts on.
struct Recording<'a> {
    policy: &'a Knaf,
    states: Mutex<Vec<Vec<f64>>>,
}

impl Controller for Recording<'_> {
    fn state_dim(&self) -> usize {
        self.policy.state_dim()
    }
    fn action_dim(&self) -> usize {
        self.policy.action_dim()
    }
    fn act(&self, s: &[f64], out: &mut [f64]) {
        if let Ok(mut states) = self.states.lock() {
            states.push(s.to_vec());
        }
        self.policy.act(s, out);
    }
}

fn act(p: &Knaf, s: &[f64]) -> f64 {
    let mut a = [0.0];
    p.act(s, &mut a);
    a[0]
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [composite, manifest, specialists @ ..] = args.as_slice() else {
        return Err("usage: trace COMPOSITE.knaf MANIFEST.toml SPECIALIST.knaf...".into());
    };
    let composite = PolicyFile::load(composite.as_ref())?;
    let files: Vec<PolicyFile> = specialists
        .iter()
        .map(|p| PolicyFile::load(p.as_ref()))
        .collect::<Result<_, _>>()?;
    let names: Vec<String> = specialists
        .iter()
        .map(|p| {
            std::path::Path::new(p)
                .file_stem()
                .map_or(p.clone(), |s| s.to_string_lossy().replace("train-", ""))
        })
        .collect();
    let worlds = suite::load(manifest.as_ref(), lab::heldout::RANDOM_STARTS)?;
    let protocol = Protocol::default();
    let threshold = driven_threshold(protocol);
    let sim = composite.sim_settings().clone();
    let (mut traced, mut speaker_drives, mut far_from_speaker, mut far_from_driver) =
        (0, 0, 0.0, 0.0);
    let mut speakers = vec![0usize; files.len()];
    for w in &worlds {
        for (i, &start) in w.starts.iter().enumerate() {
            let rec = Recording {
                policy: &composite.model,
                states: Mutex::new(Vec::new()),
            };
            let (r, _) = test_from(&rec, &w.path, start, &sim, &CONDITIONS[0], protocol, None)?;
            if r.reward >= threshold {
                continue;
            }
            let drives: Vec<bool> = files
                .iter()
                .map(|f| {
                    test_from(
                        &f.model,
                        &w.path,
                        start,
                        f.sim_settings(),
                        &CONDITIONS[0],
                        protocol,
                        None,
                    )
                    .map(|(t, _)| t.reward >= threshold)
                })
                .collect::<Result<_, _>>()?;
            let Some(driver) = drives.iter().position(|&d| d) else {
                continue;
            };
            // The first crash, as an index into the drive's positions (all of them in a
            // 1,000-step test), which are the states the composite acted on, step by step.
            let states = rec.states.into_inner()?;
            let crash = r.crash_indices.first().map_or(states.len(), |&k| k);
            let window = crash.saturating_sub(20)..crash.min(states.len());
            let models: Vec<&Knaf> = files.iter().map(|f| &f.model).collect();
            let mut speaking = vec![0usize; files.len()];
            let (mut d_speaker, mut d_driver) = (0.0, 0.0);
            for s in &states[window.clone()] {
                let shares = Shares::default().at(&models, s);
                let top = (0..files.len())
                    .max_by(|&a, &b| shares[a].total_cmp(&shares[b]))
                    .unwrap_or(0);
                speaking[top] += 1;
                let c = act(&composite.model, s);
                d_speaker += (c - act(&files[top].model, s)).abs();
                d_driver += (c - act(&files[driver].model, s)).abs();
            }
            let n = window.len().max(1) as f64;
            let top = (0..files.len()).max_by_key(|&k| speaking[k]).unwrap_or(0);
            traced += 1;
            speakers[top] += 1;
            speaker_drives += usize::from(drives[top]);
            far_from_speaker += d_speaker / n;
            far_from_driver += d_driver / n;
            println!(
                "{}:{i} crash at step {crash}: speaker {} ({} of {} steps; drives it: {}), |composite - speaker| {:.3}, |composite - {} (drives it)| {:.3}; drivers: {}",
                w.name,
                names[top],
                speaking[top],
                window.len(),
                drives[top],
                d_speaker / n,
                names[driver],
                d_driver / n,
                drives.iter().filter(|&&d| d).count()
            );
        }
    }
    let t = traced.max(1) as f64;
    println!(
        "{traced} pairs failed by the composite and driven by a specialist; the speaker drives {speaker_drives} of them; mean |composite - speaker| {:.3} rad/s, |composite - a driver| {:.3} rad/s",
        far_from_speaker / t,
        far_from_driver / t
    );
    for (name, k) in names.iter().zip(&speakers) {
        println!("  {name}: speaker in {k}");
    }
    Ok(())
}
