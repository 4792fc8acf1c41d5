//! The data behind the paper's Fig. 3: several seeds trained for a fixed number of steps in one
//! world, never stopping early.

use std::path::Path;

use knaf::{EpisodeRecord, Silent, TestRecord, TrainConfig, Trainer};
use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::paper;

/// One seed's learning curves.
#[derive(Debug, Clone)]
pub struct Curves {
    /// The seed.
    pub seed: u64,
    /// Every finished episode.
    pub episodes: Vec<EpisodeRecord>,
    /// Every periodic test.
    pub tests: Vec<TestRecord>,
    /// Model order at the end.
    pub model_order: usize,
    /// Windowed Bellman error at the end.
    pub bellman_error: f64,
}

/// Trains seeds `0..seeds` in `world` for exactly `steps` steps each with `base` (its seed,
/// step cap and early stop replaced), side by side.
pub fn fig3(world: &Path, base: &TrainConfig, seeds: u64, steps: u64) -> Result<Vec<Curves>> {
    if seeds == 0 || steps == 0 {
        return Err(Error::Invalid {
            what: "figures",
            message: format!("need at least 1 seed and 1 step, got {seeds} seeds of {steps} steps"),
        });
    }
    (0..seeds)
        .into_par_iter()
        .map(|seed| {
            let cfg = TrainConfig {
                seed,
                max_steps: steps,
                tests_to_pass: 0,
                ..base.clone()
            };
            let env = paper::env(world, &cfg.sim, seed)?;
            let mut t = Trainer::new(cfg, env, None)?;
            t.run(&mut Silent)?;
            Ok(Curves {
                seed,
                episodes: t.episodes().to_vec(),
                tests: t.tests().to_vec(),
                model_order: t.model().model_order(),
                bellman_error: t.bellman_error(),
            })
        })
        .collect()
}

/// Fig. 3 as the CLI makes it: [`fig3`] on the paper's Round world (under `worlds_dir`) with
/// the default config, the curves drawn into `out/fig3-round.svg`; returns one line per seed
/// and the picture's path.
///
/// # Errors
/// As [`fig3`], or the picture that could not be written.
pub fn write_fig3(
    worlds_dir: &Path,
    seeds: u64,
    steps: u64,
    out: &Path,
) -> Result<(Vec<String>, std::path::PathBuf)> {
    let world = paper::world_file(worlds_dir, "round");
    let runs = fig3(&world, &TrainConfig::default(), seeds, steps)?;
    let path = out.join("fig3-round.svg");
    crate::layout::create_parent(&path)?;
    let series: Vec<_> = runs
        .iter()
        .map(|c| (c.episodes.as_slice(), c.tests.as_slice()))
        .collect();
    let svg = crate::plot::curves_svg(&format!("Round, {seeds} seeds"), &series);
    sim2d::fsio::write_atomic(&path, svg.as_bytes())?;
    let lines = runs
        .iter()
        .map(|c| {
            format!(
                "seed {}: {} episodes, last episode reward {:.0}, model order {}, Bellman error {:.2}",
                c.seed,
                c.episodes.len(),
                c.episodes.last().map_or(0.0, |e| e.reward),
                c.model_order,
                c.bellman_error
            )
        })
        .collect();
    Ok((lines, path))
}
