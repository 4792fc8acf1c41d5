//! The blend with each specialist weighted by its measured skill: the share of the (world,
//! start) pairs of the TRAINING worlds it drives (its own world included), raised to a power,
//! multiplies its shares ([`compose::compose_weighted`]); each composite is tested alone on a
//! suite (validation, never the held-out one).
//!
//! ```text
//! cargo run --release -p lab --example weighted -- TRAIN/manifest.toml SUITE/manifest.toml SPECIALIST.knaf...
//! ```

use compose::{ComposeOptions, compose_weighted};
use knaf::PolicyFile;
use lab::heldout::{self, CONDITIONS, Entry};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [train, suite, specialists @ ..] = args.as_slice() else {
        return Err(
            "usage: weighted TRAIN/manifest.toml SUITE/manifest.toml SPECIALIST.knaf...".into(),
        );
    };
    let files: Vec<PolicyFile> = specialists
        .iter()
        .map(|p| PolicyFile::load(p.as_ref()))
        .collect::<Result<_, _>>()?;
    let protocol = lab::Protocol::default();
    let train = lab::suite::load(train.as_ref(), heldout::RANDOM_STARTS)?;
    let entries: Vec<Entry<'_>> = files
        .iter()
        .zip(specialists)
        .map(|(f, name)| Entry {
            name,
            controller: &f.model,
            sim: f.sim_settings(),
            shield: None,
        })
        .collect();
    let out = heldout::run(&train, &entries, &CONDITIONS[..1], protocol)?;
    let skill: Vec<f64> = (0..files.len())
        .map(|c| out.summary(c, 0, |_| true).map_or(0.0, |s| s.share()))
        .collect();
    for (name, s) in specialists.iter().zip(&skill) {
        println!("skill on the training worlds: {name}: {:.2}", s);
    }
    let suite = lab::suite::load(suite.as_ref(), heldout::RANDOM_STARTS)?;
    let models: Vec<&knaf::Knaf> = files.iter().map(|f| &f.model).collect();
    for power in [0.0, 1.0, 2.0, 4.0, 8.0] {
        let weights: Vec<f64> = skill.iter().map(|s| s.powf(power)).collect();
        let composite = compose_weighted(&models, &ComposeOptions::default(), &weights)?;
        let entry = Entry {
            name: "composite",
            controller: &composite,
            sim: files[0].sim_settings(),
            shield: None,
        };
        let out = heldout::run(&suite, &[entry], &CONDITIONS[..1], protocol)?;
        let s = out.summary(0, 0, |_| true).ok_or("no pairs")?;
        println!(
            "skill^{power}: {} atoms, driven {} of {}, mean {:.0}, cells {:.1}",
            composite.model_order(),
            s.driven,
            s.pairs,
            s.mean,
            s.coverage
        );
    }
    Ok(())
}
