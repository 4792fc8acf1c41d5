//! Training throughput: the full KNAF step (exploration, simulation, update, KOMP prune, density
//! update) at steady model orders of about 250 and 1000, in Maze with the paper's sensor.
//!
//! A model of the wanted order is grown first (a small KOMP budget lets the dictionary grow);
//! each measurement then continues a clone of that run for the timed number of steps.

use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use knaf::{Silent, TrainConfig, Trainer};

fn world() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../worlds/maze.toml")
}

/// A run in Maze whose model order has reached `target`.
fn grown(target: usize, eps: f64, bandwidth: f64) -> Trainer<sim2d::Env> {
    let cfg = TrainConfig {
        eps: eps.into(),
        bandwidth: vec![bandwidth],
        tests_to_pass: 0,
        test_interval: u64::MAX / 2,
        checkpoint_interval: u64::MAX / 2,
        max_steps: 0,
        seed: 1,
        // The settings docs/PERFORMANCE.md's numbers were measured with.
        l0: 0.01,
        noise_correlation: 0.0,
        ..TrainConfig::default()
    };
    let env = cfg.sim.env(&world(), 1).expect("maze loads");
    let mut t = Trainer::new(cfg, env, None).expect("valid config");
    while t.model().model_order() < target && t.step() < 3_000_000 {
        t.set_max_steps(t.step() + 5_000);
        t.run(&mut Silent).expect("training runs");
    }
    t
}

fn bench_steps(c: &mut Criterion) {
    let mut group = c.benchmark_group("knaf_step");
    group.throughput(Throughput::Elements(1));
    group.measurement_time(Duration::from_secs(8));
    for (target, eps, bw) in [(250usize, 0.005, 0.75), (1000, 0.002, 0.35)] {
        let base = grown(target, eps, bw);
        let order = base.model().model_order();
        eprintln!(
            "knaf_step: grown to model order {order} after {} steps (eps {eps}, bandwidth {bw})",
            base.step()
        );
        group.bench_function(format!("maze/order={target}/beams=5"), |b| {
            b.iter_custom(|iters| {
                let mut t = base.clone();
                t.set_max_steps(t.step() + iters);
                let start = Instant::now();
                t.run(&mut Silent).expect("training runs");
                let e = start.elapsed();
                black_box(t.model().model_order());
                e
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench_steps);
criterion_main!(benches);
