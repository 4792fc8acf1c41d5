//! Training throughput: the whole KNAF step at model orders 100 to 2000, in Maze with the
//! paper's sensor (5 beams) and bandwidth 0.75, the figures to compare with the authors' Python.
//!
//! Steady state: a run is grown first with a small KOMP budget (`GROW_EPS`, divided by 4
//! whenever the order stalls), until its model order reaches the target. The budget that
//! grew it is still letting it grow, so a holding budget is then calibrated (`hold`): the
//! budget, among the growing one times 1, 4, 16, ..., under which `CALIBRATION_STEPS` steps of
//! the recorded stream move the order least. Each measurement continues a clone of the grown
//! run with the holding budget; the range of orders it went through, and (simulator-free) the
//! share of steps that kept their atom, the density's order and how far the inverse Gram
//! matrix V has drifted from a fresh inverse at the end of a sample, are printed.
//!
//! - `knaf_step/maze/order=N/beams=5`: `Trainer::run`, the step as training runs it (pi(s) plus
//!   exploration noise, the `sim2d` step, the KNAF update with its KOMP append-and-prune, the
//!   density update).
//! - `knaf_step/nosim/order=N`: the same model fed a recorded stream of the simulator's
//!   transitions: `Knaf::act_into` then `Knaf::update` per step, nothing else. Beside
//!   criterion's estimate it prints the time per step of one fixed replay of the stream's first
//!   `FIXED_REPLAY` steps, comparable between runs where a few O(N^3) refreshes dominate.
//!
//! `RKHS_FORCE_BUILD=baseline|avx2|avx512` picks the build of rkhs's loops; the bench prints the
//! one that ran. `KNAF_BENCH_ORDERS=250,1000` measures only those orders (and grows no further).
//! Run with `cargo bench -p benches --bench knaf`.

use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use knaf::{Environment, Knaf, Silent, TrainConfig, Trainer};

/// The paper's bandwidth (metres).
const BANDWIDTH: f64 = 0.75;
/// The budget that lets the dictionary grow at first (see `grow` for how it shrinks).
const GROW_EPS: f64 = 1e-4;
/// The model orders measured.
const ORDERS: [usize; 5] = [100, 250, 500, 1000, 2000];
/// Transitions recorded for the simulator-free bench (replayed cyclically).
const RECORDED: usize = 4096;
/// Steps of the one fixed replay per order whose time is printed beside criterion's.
const FIXED_REPLAY: u64 = 2000;
/// Steps of the recorded stream per candidate budget when calibrating the holding budget.
const CALIBRATION_STEPS: u64 = 2000;

fn world() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../worlds/maze.toml")
}

fn config(eps: f64) -> TrainConfig {
    TrainConfig {
        eps: eps.into(),
        bandwidth: vec![BANDWIDTH],
        tests_to_pass: 0,
        test_interval: u64::MAX / 2,
        checkpoint_interval: u64::MAX / 2,
        max_steps: 0,
        seed: 1,
        // The settings docs/PERFORMANCE.md's numbers were measured with.
        l0: 0.01,
        noise_correlation: 0.0,
        ..TrainConfig::default()
    }
}

/// Continues `t` until its model order reaches `target`, in slices of 100 steps. A budget
/// lets the order grow only so far (at bandwidth 0.75 in Maze, eps = 1e-4 stops near 500
/// atoms), so whenever `STALL_STEPS` steps grew the order by less than 2%, the run restarts
/// from its model with a quarter of the budget (`eps` is updated).
fn grow(t: &mut Trainer<sim2d::Env>, eps: &mut f64, target: usize) {
    const STALL_STEPS: u64 = 20_000;
    let mut mark = (t.step(), t.model().model_order());
    while t.model().model_order() < target {
        t.set_max_steps(t.step() + 100);
        t.run(&mut Silent).expect("training runs");
        let order = t.model().model_order();
        if t.step() - mark.0 >= STALL_STEPS {
            if order * 50 < mark.1 * 51 {
                *eps /= 4.0;
                let cfg = config(*eps);
                let env = cfg.sim.env(&world(), 1).expect("maze loads");
                *t = Trainer::new(cfg, env, Some(t.model().clone())).expect("valid config");
            }
            mark = (t.step(), order);
        }
    }
}

/// One recorded step of the simulator: (s, a, r, s', terminal).
struct Recorded {
    s: Vec<f64>,
    a: Vec<f64>,
    r: f64,
    s_next: Vec<f64>,
    terminal: bool,
}

/// `RECORDED` transitions of the simulator under the model's policy plus white exploration
/// noise, uniform with standard deviation 0.3 (the noise's seed is fixed).
fn record(model: &Knaf, cfg: &TrainConfig) -> Vec<Recorded> {
    use rand::{Rng, SeedableRng};
    let mut env = cfg.sim.env(&world(), 2).expect("maze loads");
    let mut model = model.clone();
    let mut r = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let (low, high) = Environment::action_bounds(&env);
    let mut s = vec![0.0; Environment::observation_dim(&env)];
    Environment::reset(&mut env, None, &mut s);
    let mut a = vec![0.0; low.len()];
    let mut s_next = s.clone();
    let mut out = Vec::with_capacity(RECORDED);
    while out.len() < RECORDED {
        model.act_into(&s, &mut a);
        for (i, v) in a.iter_mut().enumerate() {
            *v = (*v + r.random_range(-0.52..0.52)).clamp(low[i], high[i]);
        }
        let tr = Environment::step(&mut env, &a, &mut s_next);
        out.push(Recorded {
            s: s.clone(),
            a: a.clone(),
            r: tr.reward,
            s_next: s_next.clone(),
            terminal: tr.terminated,
        });
        if tr.terminated || tr.truncated {
            Environment::reset(&mut env, None, &mut s);
        } else {
            std::mem::swap(&mut s, &mut s_next);
        }
    }
    out
}

/// Replays `steps` steps of `stream` on `model` with budget `eps` (the learning rates of step
/// `t0` on); returns (steps that kept their atom, minimum order, maximum order).
fn replay(
    model: &mut Knaf,
    stream: &[Recorded],
    cfg: &TrainConfig,
    t0: u64,
    steps: u64,
    eps: f64,
) -> (u64, usize, usize) {
    let mut a = vec![0.0; model.action_dim()];
    let (mut kept, mut lo, mut hi) = (0, usize::MAX, 0);
    for i in 0..steps {
        let tr = &stream[i as usize % stream.len()];
        model.act_into(&tr.s, &mut a);
        let mut rates = cfg.rates(t0 + i);
        rates.eps = eps;
        let next = (!tr.terminal).then_some(tr.s_next.as_slice());
        let info = model
            .update(&tr.s, &tr.a, tr.r, next, &rates)
            .expect("update runs");
        kept += u64::from(info.kept);
        black_box(info.delta);
        let order = model.model_order();
        lo = lo.min(order);
        hi = hi.max(order);
    }
    (kept, lo, hi)
}

/// The budget that holds `model`'s order: among `eps` times 1, 4, 16, 64 and 256, the one under
/// which `CALIBRATION_STEPS` steps of `stream` change the order least (stopping at the first
/// that shrinks it: larger budgets shrink it more).
fn hold(model: &Knaf, stream: &[Recorded], cfg: &TrainConfig, t0: u64, eps: f64) -> f64 {
    let start = model.model_order() as i64;
    let mut best = (i64::MAX, eps);
    for k in 0..5 {
        let e = eps * 4f64.powi(k);
        let mut m = model.clone();
        replay(&mut m, stream, cfg, t0, CALIBRATION_STEPS, e);
        let drift = m.model_order() as i64 - start;
        eprintln!("knaf_step: calibration: eps {e:e} moves order {start} by {drift:+}");
        if drift.abs() < best.0 {
            best = (drift.abs(), e);
        }
        if drift < 0 {
            break;
        }
    }
    best.1
}

fn bench_steps(c: &mut Criterion) {
    eprintln!(
        "knaf_step: rkhs build {} (RKHS_FORCE_BUILD={:?})",
        rkhs::SimdLevel::active(),
        rkhs::SimdLevel::from_env().map_err(|e| e.to_string())
    );
    let only: Option<Vec<usize>> = std::env::var("KNAF_BENCH_ORDERS")
        .ok()
        .map(|v| v.split(',').filter_map(|x| x.trim().parse().ok()).collect());
    let mut group = c.benchmark_group("knaf_step");
    group.throughput(Throughput::Elements(1));
    group.sample_size(10);
    group.warm_up_time(Duration::from_millis(500));
    group.measurement_time(Duration::from_secs(2));
    let mut eps = GROW_EPS;
    let env = config(eps).sim.env(&world(), 1).expect("maze loads");
    let mut run = Trainer::new(config(eps), env, None).expect("valid config");
    let last = only
        .as_ref()
        .and_then(|o| o.iter().copied().max())
        .unwrap_or(usize::MAX);
    for target in ORDERS.into_iter().filter(|&t| t <= last) {
        grow(&mut run, &mut eps, target);
        if only.as_ref().is_some_and(|o| !o.contains(&target)) {
            continue;
        }
        let order = run.model().model_order();
        let stream = record(run.model(), &config(eps));
        let eps_hold = hold(run.model(), &stream, &config(eps), run.step(), eps);
        let cfg = config(eps_hold);
        let env = cfg.sim.env(&world(), 1).expect("maze loads");
        let base = Trainer::new(cfg.clone(), env, Some(run.model().clone())).expect("valid config");
        eprintln!(
            "knaf_step: grown to model order {order} after {} steps of the last restart (eps \
             {eps:e}, bandwidth {BANDWIDTH}); measured with the holding budget {eps_hold:e}",
            run.step()
        );
        let (mut lo, mut hi) = (order, order);
        group.bench_function(format!("maze/order={target}/beams=5"), |b| {
            b.iter_custom(|iters| {
                let mut t = base.clone();
                t.set_max_steps(t.step() + iters);
                let start = Instant::now();
                t.run(&mut Silent).expect("training runs");
                let e = start.elapsed();
                let o = black_box(t.model().model_order());
                (lo, hi) = (lo.min(o), hi.max(o));
                e
            })
        });
        eprintln!("knaf_step/maze/order={target}: model order {lo}..={hi} at the ends of samples");

        let (mut lo, mut hi, mut kept, mut steps) = (order, order, 0, 0);
        let (mut near_duplicate, mut interval) = (0, 0);
        let (mut inverse_err, mut fresh_failed) = (0.0f64, 0);
        group.bench_function(format!("nosim/order={target}"), |b| {
            b.iter_custom(|iters| {
                let mut model = base.model().clone();
                let before = model.expansion().refreshes();
                let start = Instant::now();
                let (k, l, h) = replay(&mut model, &stream, &cfg, 0, iters, eps_hold);
                let e = start.elapsed();
                (lo, hi, kept, steps) = (lo.min(l), hi.max(h), kept + k, steps + iters);
                let after = model.expansion().refreshes();
                near_duplicate += after.near_duplicate - before.near_duplicate;
                interval += after.interval - before.interval;
                match inverse_error(model.expansion()) {
                    Some(e) => inverse_err = inverse_err.max(e),
                    None => fresh_failed += 1,
                }
                e
            })
        });
        // Criterion's samples replay different lengths of the same stream, so at orders where
        // a few steps refresh V in O(N^3) their times depend on which refresh steps a length
        // covers. One fixed replay of the same steps gives a figure comparable between runs.
        {
            let mut model = base.model().clone();
            let before = model.expansion().refreshes();
            let start = Instant::now();
            replay(&mut model, &stream, &cfg, 0, FIXED_REPLAY, eps_hold);
            let e = start.elapsed();
            let after = model.expansion().refreshes();
            eprintln!(
                "knaf_step/nosim/order={target}: fixed replay of the first {FIXED_REPLAY} steps: \
                 {:.2} us per step, {} refreshes after a near-duplicate atom",
                e.as_secs_f64() * 1e6 / FIXED_REPLAY as f64,
                after.near_duplicate - before.near_duplicate
            );
        }
        // The O(N^3) refreshes of V (rkhs::Refreshes) over every measured and warm-up step.
        eprintln!(
            "knaf_step/nosim/order={target}: model order {lo}..={hi} measured, {:.1}% of {steps} \
             steps kept their atom; {near_duplicate} refreshes after a near-duplicate atom, \
             {interval} by the interval; density order {}; V against a fresh inverse: {inverse_err:.1e} \
             (largest relative difference at the end of a sample; {fresh_failed} fresh inverses \
             failed)",
            100.0 * kept as f64 / steps.max(1) as f64,
            base.model().density().len()
        );
    }
    group.finish();
}

/// The largest entry of |V - V_fresh| over the largest of |V_fresh|: how far the incremental
/// inverse Gram matrix has drifted from a fresh one.
/// `None` if the fresh inverse could not be computed.
fn inverse_error(e: &rkhs::SparseExpansion) -> Option<f64> {
    let v = e.inverse_gram();
    let fresh = e.fresh_inverse_gram().ok()?;
    let (mut diff, mut top) = (0.0f64, 0.0f64);
    for j in 0..v.ncols() {
        for i in 0..v.nrows() {
            diff = diff.max((v[(i, j)] - fresh[(i, j)]).abs());
            top = top.max(fresh[(i, j)].abs());
        }
    }
    Some(diff / top)
}

criterion_group!(benches, bench_steps);
criterion_main!(benches);
