//! A policy (the composite of the specialists, say) fine-tuned on all the training worlds of a
//! manifest ([`lab::generalist::finetune`]): domain randomisation that starts from the policy
//! instead of zero, with the config's training (behind the shield when it has
//! `[shielded_training]`) and the baseline's checkpoint selection. Writes `finetuned.knaf` and
//! the run (`runs/finetuned/`) into OUT; prints progress, the selection score of the policy
//! it started from and of the checkpoint selected, and the wall time. Test the result with
//! `cargo xtask heldout` on the validation suite (never the held-out one).
//!
//! The default composite (ridge 1e-9, an exact interpolant) has pi weights beyond the
//! trainer's divergence bound and is refused; compose the specialists with
//! `cargo xtask compose --ridge 1e-4` to fine-tune one.
//!
//! ```text
//! cargo run --release -p lab --example finetune -- POLICY.knaf TRAIN/manifest.toml \
//!     CONFIG.toml STEPS OUT [select-starts=9]
//! ```

use std::path::Path;
use std::process::ExitCode;
use std::time::Instant;

use knaf::{Observer, PolicyFile, Progress, TrainConfig};
use lab::generalist::{GeneralistLayout, Plan, finetune};

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

/// Prints a line every tenth of the run.
struct Lines {
    start: Instant,
    next: u64,
}

impl Observer for Lines {
    fn progress(&mut self, p: &Progress) -> bool {
        if p.step >= self.next {
            self.next = p.step + p.max_steps.div_ceil(10).max(1);
            eprintln!(
                "step {:>8}/{}: order {}, last test {:?}, shield replaced {}, {:.0} s",
                p.step,
                p.max_steps,
                p.model_order,
                p.last_test.map(f64::round),
                p.interventions,
                self.start.elapsed().as_secs_f64()
            );
        }
        true
    }
}

fn run() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [policy, train, config, steps, out, rest @ ..] = args.as_slice() else {
        return Err(
            "usage: finetune POLICY.knaf TRAIN/manifest.toml CONFIG.toml STEPS OUT \
                    [select-starts=9]"
                .into(),
        );
    };
    let mut select_starts = 9;
    for kv in rest {
        match kv.split_once('=') {
            Some(("select-starts", v)) => select_starts = v.parse()?,
            _ => return Err(format!("unknown setting {kv:?}").into()),
        }
    }
    let steps: u64 = steps.parse()?;
    let init = PolicyFile::load(Path::new(policy))?;
    let plan = Plan::from_manifest(
        Path::new(train),
        TrainConfig::load(Path::new(config))?,
        select_starts,
    )?;
    let layout = GeneralistLayout::new(out);
    if let Some(sel) = plan.randomized_selection()? {
        let s = sel.score(&init.model)?;
        println!(
            "{policy} (order {}) in the selection tests: {} of {} driven, mean {:.0}",
            init.model.model_order(),
            s.driven,
            s.tests,
            s.mean
        );
    }
    let start = Instant::now();
    let mut lines = Lines { start, next: 0 };
    let (summary, selected) = finetune(&plan, &init, policy, steps, &layout, &mut lines)?;
    let wall = start.elapsed().as_secs_f64();
    println!("fine-tuned: {}", summary.line(selected.as_ref()));
    if let Some(s) = &selected {
        println!(
            "selected checkpoint at step {}: {} of {} selection tests driven, mean {:.0}, order {}",
            s.step,
            s.score.driven,
            s.score.tests,
            s.score.mean,
            s.model.model_order()
        );
    }
    println!(
        "wrote {} ({wall:.0} s wall, training {:.0} s)",
        layout.finetuned().display(),
        summary.wall_s
    );
    Ok(())
}
