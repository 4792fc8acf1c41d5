//! Tables and CSV files as text: Table I, Table II, per-run metrics. The caller writes them
//! (atomically) where a [`crate::RunLayout`] says.

use std::collections::HashMap;
use std::fmt::Write as _;

use knaf::{EpisodeRecord, Finish, TestRecord};

use crate::crossval::{Table2, label};
use crate::paper;
use crate::train::RunSummary;

/// What `cargo xtask train` prints when a run is done: steps, finish, model order, loss, the
/// final test's reward, wall time and where the files are.
pub fn train_line(s: &crate::RunSummary, dir: &std::path::Path) -> String {
    format!(
        "{}: {} steps ({:?}), model order {}, loss {:.2}, test reward {:.0}, {:.1} s; files in {}",
        s.world,
        s.steps,
        s.finish,
        s.model_order,
        s.loss,
        s.test_reward,
        s.wall_s,
        dir.display()
    )
}

/// An error and its causes, one per line, leaving out a cause whose text an earlier line
/// already holds: the library errors put their cause in their own message ("FILE: No such file
/// or directory") and also expose it as their source, which a plain report would print a
/// second time. What `cargo xtask` prints.
pub fn error_chain(e: &(dyn std::error::Error + 'static)) -> String {
    let mut out = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        let msg = c.to_string();
        if !out.contains(&msg) {
            out.push_str("\n  caused by: ");
            out.push_str(&msg);
        }
        cause = c.source();
    }
    out
}

/// 1000 as "1,000".
pub fn thousands(n: u64) -> String {
    let s = n.to_string();
    let mut out = String::new();
    for (i, c) in s.chars().enumerate() {
        if i > 0 && (s.len() - i).is_multiple_of(3) {
            out.push(',');
        }
        out.push(c);
    }
    out
}

/// A test drive (`knaf::evaluate`'s trajectory, crashes and resets) on its world, titled, as
/// SVG.
pub fn test_drive_svg(world: &sim2d::World, r: &knaf::TestResult, title: &str) -> String {
    let poses: Vec<sim2d::Pose> = r
        .trajectory
        .iter()
        .map(|&(x, y)| sim2d::Pose { x, y, yaw: 0.0 })
        .collect();
    sim2d::Picture::new(world)
        .title(title)
        .trajectory(&poses)
        .crashes(&r.crash_indices)
        .breaks(&r.breaks)
        .to_svg()
}

/// `metrics.csv`: one row per episode; `rates` holds the steps per second of wall time of
/// episodes timed by the caller (by the step at which each ended), blank for the others. The
/// last column counts the episode's commands a shield replaced (`[shielded_training]`; 0
/// without it).
pub fn metrics_csv(episodes: &[EpisodeRecord], rates: &HashMap<u64, f64>) -> String {
    let mut s = String::from(
        "step,episode,reward,length,bellman_error,model_order,density_order,steps_per_s,\
         interventions\n",
    );
    for e in episodes {
        let rate = rates
            .get(&e.step)
            .map_or(String::new(), |r| format!("{r:.0}"));
        let _ = writeln!(
            s,
            "{},{},{},{},{:.6},{},{},{rate},{}",
            e.step,
            e.episode,
            e.reward,
            e.length,
            e.bellman_error,
            e.model_order,
            e.density_order,
            e.interventions
        );
    }
    s
}

/// The share of the training commands a shield replaced (`[shielded_training]`) in each of
/// `parts` stretches of equal steps up to the last periodic test, by the tests in each (each
/// counts the replacements since the one before; `None` for a stretch without a test): how the
/// shield's share falls as the policy learns.
pub fn intervention_shares(tests: &[TestRecord], parts: usize) -> Vec<Option<f64>> {
    let last = tests.last().map_or(0, |t| t.step).max(1);
    let mut sums = vec![(0u64, 0u64); parts];
    let mut prev = 0;
    for t in tests {
        let k = ((t.step.saturating_sub(1) as u128 * parts as u128) / last as u128) as usize;
        let (replaced, steps) = &mut sums[k.min(parts.saturating_sub(1))];
        *replaced += t.interventions;
        *steps += t.step.saturating_sub(prev);
        prev = t.step;
    }
    sums.into_iter()
        .map(|(r, n)| (n > 0).then(|| r as f64 / n as f64))
        .collect()
}

/// The line `cargo xtask train` prints after a run behind the shield in training: the
/// replaced commands, their share, and their share by tenth of the run; `None` when the shield
/// replaced nothing (or was not in the loop).
pub fn intervention_line(summary: &crate::RunSummary, tests: &[TestRecord]) -> Option<String> {
    (summary.interventions > 0).then(|| {
        let tenths: Vec<String> = intervention_shares(tests, 10)
            .into_iter()
            .map(|x| x.map_or("-".into(), |x| format!("{:.1}%", 100.0 * x)))
            .collect();
        format!(
            "the shield replaced {} of {} training commands ({:.1}%); by tenth of the run: {}",
            summary.interventions,
            summary.steps,
            100.0 * summary.intervention_share(),
            tenths.join(" ")
        )
    })
}

/// `tests.csv`: one row per periodic test; the last column counts the training commands a
/// shield replaced since the previous test (`[shielded_training]`; 0 without it).
pub fn tests_csv(tests: &[TestRecord]) -> String {
    let mut t = String::from("step,test_reward,crashes,model_order,bellman_error,interventions\n");
    for r in tests {
        let _ = writeln!(
            t,
            "{},{},{},{},{:.6},{}",
            r.step, r.reward, r.crashes, r.model_order, r.bellman_error, r.interventions
        );
    }
    t
}

/// Table I as (Markdown, CSV), beside the paper's numbers; `total_s` is the wall time of all
/// runs together on `threads` threads.
pub fn table1(runs: &[RunSummary], total_s: f64, threads: usize) -> (String, String) {
    let mut csv = String::from("world,seed,steps,model_order,loss,test_reward,wall_s\n");
    let mut md = String::from("# Table I: training to a perfect 1,000-step test\n\n");
    md.push_str("| world | seed | steps | model order | loss | test reward | wall time | paper: steps | model order | loss | test reward |\n");
    md.push_str("|---|---|---|---|---|---|---|---|---|---|---|\n");
    for r in runs {
        let _ = writeln!(
            csv,
            "{},{},{},{},{:.4},{},{:.2}",
            r.world, r.seed, r.steps, r.model_order, r.loss, r.test_reward, r.wall_s
        );
        let paper = paper::table1(&r.world).map_or("- | - | - | -".to_string(), |(s, o, l)| {
            format!("{}K | {o} | {l:.2} | 1000", s / 1000)
        });
        let _ = writeln!(
            md,
            "| {} | {} | {}K{} | {} | {:.2} | {:.0} | {:.1} s | {paper} |",
            r.world,
            r.seed,
            r.steps / 1000,
            if r.finish == Finish::StepCap {
                " (cap)"
            } else {
                ""
            },
            r.model_order,
            r.loss,
            r.test_reward,
            r.wall_s,
        );
    }
    let _ = writeln!(
        md,
        "\nAll runs together: {total_s:.1} s of wall time on {threads} threads."
    );
    (md, csv)
}

/// Table II as (Markdown, CSV of the means, CSV of every set's cells or `None` for one set),
/// for the paper's four policies (beside its numbers, in brackets).
pub fn table2(t: &Table2) -> (String, String, Option<String>) {
    let sets = &t.sets;
    let n = sets.len() as f64;
    let perfect = t.protocol.steps as f64;
    let mut csv = String::from("policy,round,maze,circuit2,circuit1\n");
    let mut md = String::from("# Table II: cross-validation of single and composed policies\n\n");
    let _ = writeln!(
        md,
        "Each cell: our 1,000-step test reward (mean over {} policy set{}), then the paper's. Policies: 1 Round, 2 Maze, 3 Circuit 2, 4 Circuit 1.\n",
        sets.len(),
        if sets.len() > 1 {
            "s, ± standard deviation"
        } else {
            ""
        }
    );
    md.push_str("| policy | Round | Maze | Circuit 2 | Circuit 1 | model order | compose time |\n|---|---|---|---|---|---|---|\n");
    let mut pairs_kept = 0;
    for (r, row) in sets[0].iter().enumerate() {
        let lab = label(&row.subset);
        let paper_row = paper::TABLE2
            .iter()
            .find(|(l, _)| *l == lab)
            .map(|(_, p)| p);
        let composite = row.subset.len() > 1;
        let mut cols = String::new();
        let mut csv_cells = Vec::new();
        for w in 0..row.rewards.len() {
            let vals: Vec<f64> = sets.iter().map(|s| s[r].rewards[w]).collect();
            let mean = vals.iter().sum::<f64>() / n;
            let sd = (vals.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n).sqrt();
            csv_cells.push(format!("{mean}"));
            let own = row.subset.contains(&w);
            let bold = own && mean >= perfect;
            let ours = if sets.len() > 1 {
                format!("{mean:.0} ± {sd:.0}")
            } else {
                format!("{mean:.0}")
            };
            let b = if bold { "**" } else { "" };
            let paper_cell = paper_row.map_or("-".to_string(), |p| p[w].to_string());
            let _ = write!(cols, " {b}{ours}{b} ({paper_cell}) |");
            if own && composite {
                pairs_kept += vals.iter().filter(|v| **v >= perfect).count();
            }
        }
        let _ = writeln!(csv, "{lab},{}", csv_cells.join(","));
        let order = sets.iter().map(|s| s[r].order as f64).sum::<f64>() / n;
        let ms = sets.iter().map(|s| s[r].compose_ms).sum::<f64>() / n;
        let _ = writeln!(
            md,
            "| {lab} |{cols} {order:.0} | {} |",
            if composite {
                format!("{ms:.1} ms")
            } else {
                "-".into()
            }
        );
    }
    let cells = t.cells();
    let _ = writeln!(
        md,
        "\nComposites that keep their components' skill (1000 on every world whose policy they contain): {} of {cells} cells (the paper: 17 of 28).",
        t.kept_in_all_sets()
    );
    let mut per = None;
    if sets.len() > 1 {
        let _ = writeln!(
            md,
            "Cells counted above need all {} sets at 1000; counting each set's cells separately: {pairs_kept} of {}.",
            sets.len(),
            cells * sets.len()
        );
        let per_set: Vec<usize> = (0..sets.len()).map(|k| t.skill_cells(k)).collect();
        let _ = writeln!(
            md,
            "Per set: {} of {cells} cells; {} of {} sets keep all {cells}; the 1/2/3/4 composite scores 1000 on all four worlds in {} of {} sets.",
            per_set
                .iter()
                .map(|k| k.to_string())
                .collect::<Vec<_>>()
                .join(", "),
            per_set.iter().filter(|k| **k == cells).count(),
            sets.len(),
            t.full_sets(),
            sets.len(),
        );
        let mut s = String::from("set,policy,round,maze,circuit2,circuit1\n");
        for (k, set) in sets.iter().enumerate() {
            for row in set {
                let cells: Vec<String> = row.rewards.iter().map(|v| v.to_string()).collect();
                let _ = writeln!(s, "{k},{},{}", label(&row.subset), cells.join(","));
            }
        }
        per = Some(s);
    }
    (md, csv, per)
}

/// The held-out benchmark as (Markdown, CSV): per condition, each controller's mean, worst and
/// share of driven (world, start) pairs over the held-out worlds (family other than `paper`)
/// and over the paper's worlds as a control; then each world's mean reward per controller
/// (clean). The CSV has one row per test.
pub fn heldout(out: &crate::heldout::Outcome) -> (String, String) {
    use crate::heldout::driven_threshold;
    let held = |w: &crate::heldout::SuiteWorld| !w.is_control();
    let paper = |w: &crate::heldout::SuiteWorld| w.is_control();
    let n_held = out.worlds.iter().filter(|w| held(w)).count();
    let starts = out.worlds.first().map_or(0, |w| w.starts.len());
    let mut md = String::from("# Held-out benchmark\n\n");
    let _ = writeln!(
        md,
        "{n_held} held-out worlds and {} control worlds (the paper's), each from {starts} starts; {}-step tests; a pair is driven when its reward is at least {:.0} (at most one crash).\n",
        out.worlds.len() - n_held,
        out.protocol.steps,
        driven_threshold(out.protocol)
    );
    for (k, cond) in out.conditions.iter().enumerate() {
        let _ = writeln!(
            md,
            "## {} (range noise {} m, turn-rate noise {} rad/s)\n",
            cond.name, cond.range_noise, cond.turn_noise
        );
        md.push_str("| controller | held-out: mean | worst | driven | cells visited | control: mean | driven | steps the shield replaced: held-out / control |\n|---|---|---|---|---|---|---|---|\n");
        for (c, name) in out.names.iter().enumerate() {
            let h = out.summary(c, k, held);
            let p = out.summary(c, k, paper);
            let held_cols = h.map_or("- | - | - | -".into(), |s| {
                format!(
                    "{:.0} | {:.0} ({} start {}) | {} of {} ({:.0}%) | {:.0}",
                    s.mean,
                    s.worst.reward,
                    out.worlds[s.worst.world].name,
                    s.worst.start,
                    s.driven,
                    s.pairs,
                    100.0 * s.share(),
                    s.coverage
                )
            });
            let paper_cols = p.map_or("- | -".into(), |s| {
                format!("{:.0} | {} of {}", s.mean, s.driven, s.pairs)
            });
            let share = |s: Option<crate::heldout::Summary>| {
                s.map_or("-".into(), |s| {
                    format!(
                        "{:.1}%",
                        100.0 * s.overridden as f64 / (s.pairs as f64 * out.protocol.steps as f64)
                    )
                })
            };
            let replaced = if out.shielded[c] {
                format!("{} / {}", share(h), share(p))
            } else {
                "-".into()
            };
            let _ = writeln!(md, "| {name} | {held_cols} | {paper_cols} | {replaced} |");
        }
        md.push('\n');
    }
    md.push_str("## Per world (clean): mean reward over the starts, worst in brackets\n\n| world | family |");
    for name in &out.names {
        let _ = write!(md, " {name} |");
    }
    md.push_str("\n|---|---|");
    md.push_str(&"---|".repeat(out.names.len()));
    md.push('\n');
    for (w, world) in out.worlds.iter().enumerate() {
        let _ = write!(md, "| {} | {} |", world.name, world.family);
        for c in 0..out.names.len() {
            let r: Vec<f64> = out
                .cells
                .iter()
                .filter(|x| x.controller == c && x.condition == 0 && x.world == w)
                .map(|x| x.reward)
                .collect();
            let mean = r.iter().sum::<f64>() / r.len().max(1) as f64;
            let worst = r.iter().copied().fold(f64::INFINITY, f64::min);
            let _ = write!(md, " {mean:.0} ({worst:.0}) |");
        }
        md.push('\n');
    }
    let mut csv = String::from(
        "controller,condition,world,family,start,x,y,yaw,reward,crashes,overridden,coverage\n",
    );
    for c in &out.cells {
        let w = &out.worlds[c.world];
        let p = w.starts[c.start];
        let _ = writeln!(
            csv,
            "{},{},{},{},{},{},{},{},{},{},{},{}",
            out.names[c.controller],
            out.conditions[c.condition].name,
            w.name,
            w.family,
            c.start,
            p.x,
            p.y,
            p.yaw,
            c.reward,
            c.crashes,
            c.overridden,
            c.coverage
        );
    }
    (md, csv)
}
