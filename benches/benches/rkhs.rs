//! Benchmarks of the `rkhs` crate: single-point and batch evaluation of a Gaussian expansion
//! (d = 5 laser ranges, M = 3 outputs), the floor of the exponentials that evaluation has to
//! compute, and one steady-state append-plus-prune step of online sparse regression (POLK).
//!
//! The floors: `floor/fma_peak` (the core's fused multiply-add rate at 256 and 512 bits) and
//! `floor/triangle_pass/n=N` (one read of the lower triangle of an N x N matrix laid out like the
//! inverse Gram matrix, the memory floor of every O(N^2) KOMP step) and
//! `floor/triangle_rw_pass/n=N` (one read-modify-write pass over it, the floor of a step that
//! updates V).
//!
//! `RKHS_FORCE_BUILD=baseline|avx2|avx512` picks the build of rkhs's loops; the bench prints the
//! one that ran. Run with `cargo bench -p benches --bench rkhs`; the figures and the machine
//! they were measured on are in docs/PERFORMANCE.md.

use std::cell::RefCell;
use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{BatchSize, Criterion, Throughput, criterion_group, criterion_main};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rkhs::{Expansion, Gaussian, KompParams, SparseExpansion};

/// Input dimension: five laser ranges.
const D: usize = 5;
/// Outputs: three actions' values, as in the robot's Q-function.
const M: usize = 3;
/// Bandwidth in metres, the paper's value.
const SIGMA: f64 = 0.75;
/// Laser ranges are drawn uniformly from [0, RANGE]^5.
const RANGE: f64 = 3.0;

fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

fn random_state(r: &mut ChaCha8Rng) -> [f64; D] {
    std::array::from_fn(|_| r.random_range(0.0..RANGE))
}

/// N atoms uniform in [0, 3]^5 with weights uniform in [-1, 1]^3.
fn random_expansion(seed: u64, n: usize) -> Expansion {
    let mut r = rng(seed);
    let mut f = Expansion::new(Gaussian::isotropic(D, SIGMA).unwrap(), M).unwrap();
    f.reserve(n);
    for _ in 0..n {
        let x = random_state(&mut r);
        let w: [f64; M] = std::array::from_fn(|_| r.random_range(-1.0..1.0));
        f.push(&x, &w);
    }
    f
}

/// Single-point evaluation, and next to it the floor: the same number of exponentials, by
/// `f64::exp` (libm, one call per value) and by the crate's vectorised exp. The exponents are
/// the real ones of a query against the atoms, so both floors see the evaluation's inputs.
fn eval(c: &mut Criterion) {
    eprintln!(
        "rkhs bench: build {} (RKHS_FORCE_BUILD={:?})",
        rkhs::SimdLevel::active(),
        rkhs::SimdLevel::from_env().map_err(|e| e.to_string())
    );
    let mut group = c.benchmark_group("eval");
    for n in [100, 250, 1000, 4000] {
        let f = random_expansion(1, n);
        let mut r = rng(2);
        let queries: Vec<[f64; D]> = (0..64).map(|_| random_state(&mut r)).collect();
        let mut out = [0.0; M];
        let mut q = 0;
        group.bench_function(format!("n={n}/d={D}/m={M}"), |b| {
            b.iter(|| {
                q = (q + 1) % queries.len();
                f.eval_into(black_box(&queries[q]), &mut out);
                black_box(&out);
            })
        });

        // ln k(d_n, x) for one query: what the floor exponentiates.
        let mut exponents = vec![0.0; n];
        f.similarities_into(&queries[0], &mut exponents);
        for e in &mut exponents {
            *e = e.ln();
        }
        let mut buf = vec![0.0; n];
        group.bench_function(format!("exp_floor/n={n}"), |b| {
            b.iter(|| {
                for (o, &e) in buf.iter_mut().zip(black_box(&exponents)) {
                    *o = e.exp();
                }
                black_box(&buf);
            })
        });
        group.bench_function(format!("vexp_floor/n={n}"), |b| {
            b.iter_batched_ref(
                || exponents.clone(),
                |v| rkhs::bench::exp_nonpositive_in_place(black_box(v)),
                BatchSize::SmallInput,
            )
        });
    }
    group.finish();
}

/// 1024 queries against 4096 atoms; the throughput is in atom-query pairs per second.
fn eval_batch(c: &mut Criterion) {
    const Q: usize = 1024;
    const N: usize = 4096;
    let mut group = c.benchmark_group("eval_batch");
    let f = random_expansion(3, N);
    let mut r = rng(4);
    let queries = faer::Mat::from_fn(Q, D, |_, _| r.random_range(0.0..RANGE));
    let mut out = faer::Mat::<f64>::zeros(Q, M);
    group.throughput(Throughput::Elements((Q * N) as u64));
    group.sample_size(20);
    group.bench_function(format!("q={Q}/n={N}/d={D}/m={M}"), |b| {
        b.iter(|| f.eval_batch_into(black_box(queries.as_ref()), out.as_mut()))
    });
    group.finish();
}

/// The regression target of the append-plus-prune benchmark: smooth, three outputs.
fn target(x: &[f64; D]) -> [f64; M] {
    [
        (1.3 * x[0]).sin() + 0.5 * x[1],
        (x[2] - 1.5) * (x[3] - 1.5) * 0.4,
        (0.9 * (x[4] + x[0])).cos(),
    ]
}

/// One step of online sparse regression, as the benchmark and its warm-up run it: the
/// functional-SGD shrink and the new atom's weights from the residual at the new state.
struct Polk {
    f: SparseExpansion,
    eps: f64,
    r: ChaCha8Rng,
}

/// Learning rate of functional SGD, and the (1 - lambda) shrink of the regulariser.
const STEP: f64 = 0.5;
const SHRINK: f64 = 1.0 - 1e-6;

impl Polk {
    fn new(eps: f64, seed: u64) -> Self {
        let kernel = Gaussian::isotropic(D, SIGMA).unwrap();
        let f = SparseExpansion::new(kernel, M, KompParams::default()).unwrap();
        Polk {
            f,
            eps,
            r: rng(seed),
        }
    }

    /// A new state and the weights functional SGD gives it (untimed: an evaluation).
    fn next_sample(&mut self) -> ([f64; D], [f64; M]) {
        let x = random_state(&mut self.r);
        let y = target(&x);
        let noise: [f64; M] = std::array::from_fn(|_| self.r.random_range(-0.05..0.05));
        let fx = self.f.eval(&x);
        let w = std::array::from_fn(|j| STEP * (y[j] + noise[j] - fx[j]));
        (x, w)
    }

    /// The timed part: shrink, append, prune. Returns whether the new atom was kept.
    fn step(&mut self, x: &[f64; D], w: &[f64; M]) -> bool {
        self.f.scale_weights(SHRINK);
        self.f.append_and_prune(x, w, self.eps).kept_new
    }
}

/// Timings of the steps, split by whether the appended atom was kept.
#[derive(Default)]
struct StepStats {
    dropped: (u64, Duration),
    kept: (u64, Duration),
    min_len: usize,
    max_len: usize,
}

/// One append-plus-prune step at steady state. The model is grown first by streaming
/// samples until its order has settled (eps is chosen so that it settles near the target N),
/// then the timed loop goes on streaming: each iteration draws a state, evaluates the
/// residual (untimed), and times the shrink plus `append_and_prune`. Both paths are in the
/// mean; the split and the fraction of steps that kept their atom are printed after the run.
fn append_and_prune(c: &mut Criterion) {
    let mut group = c.benchmark_group("append_and_prune");
    // (target order, eps) found by streaming this benchmark's data with these eps.
    for (n, eps) in POLK_ORDERS {
        if !order_selected(n) {
            continue;
        }
        let mut polk = Polk::new(eps, 5);
        for _ in 0..warmup_steps(n) {
            let (x, w) = polk.next_sample();
            polk.step(&x, &w);
        }
        let settled = polk.f.len();
        let stats = RefCell::new(StepStats {
            min_len: usize::MAX,
            ..StepStats::default()
        });
        group.bench_function(format!("n={n}/d={D}/m={M}"), |b| {
            b.iter_custom(|iters| {
                let mut s = stats.borrow_mut();
                let mut total = Duration::ZERO;
                for _ in 0..iters {
                    let (x, w) = polk.next_sample();
                    let start = Instant::now();
                    let kept = polk.step(black_box(&x), black_box(&w));
                    let t = start.elapsed();
                    total += t;
                    let slot = if kept { &mut s.kept } else { &mut s.dropped };
                    slot.0 += 1;
                    slot.1 += t;
                    let len = polk.f.len();
                    s.min_len = s.min_len.min(len);
                    s.max_len = s.max_len.max(len);
                }
                total
            })
        });
        let s = stats.into_inner();
        let steps = s.kept.0 + s.dropped.0;
        let mean_us = |(k, t): (u64, Duration)| t.as_secs_f64() * 1e6 / k.max(1) as f64;
        eprintln!(
            "append_and_prune/n={n}: eps {eps:e}, order {settled} after warm-up, {}..={} while \
             measured; {steps} steps, {:.2}% kept the new atom; mean {:.2} us when dropped, \
             {:.2} us when kept",
            s.min_len,
            s.max_len,
            100.0 * s.kept.0 as f64 / steps.max(1) as f64,
            mean_us(s.dropped),
            mean_us(s.kept),
        );
    }
    group.finish();
}

/// Budgets that hold the model order near 100, 250, 500, 1000, 2000 and 4000 atoms on this
/// benchmark's stream.
const POLK_ORDERS: [(usize, f64); 6] = [
    (100, 0.2),
    (250, 2.5e-2),
    (500, 5e-3),
    (1000, 9e-4),
    (2000, 1.7e-4),
    (4000, 3e-5),
];

/// Steps streamed before measuring: 20 per atom of the target order, enough for it to settle,
/// but at most 40,000 (at order 4000 a step reads 64 MB, and 40,000 steps already take minutes;
/// the printed range of orders shows whether it settled).
fn warmup_steps(n: usize) -> usize {
    (20 * n).min(40_000)
}

/// Whether the order `n` is among `RKHS_BENCH_ORDERS` (comma-separated; all when unset).
fn order_selected(n: usize) -> bool {
    std::env::var("RKHS_BENCH_ORDERS")
        .map_or(true, |v| v.split(',').any(|x| x.trim().parse() == Ok(n)))
}

/// The machine's f64 fused multiply-add peak: `FMA_CHAINS` independent chains of fused
/// multiply-adds, `LANES` wide (enough chains to cover the FMA latency), nothing loaded from
/// memory, compiled for AVX2 + FMA (`f64x4`) and for AVX-512 (`f64x8`) when the CPU has them.
/// Every O(N^2) product with the inverse Gram matrix needs N^2 multiply-adds, so N^2 / this
/// rate is a floor on one append-and-prune step (and on one KNAF training step) at order N.
fn fma_peak(c: &mut Criterion) {
    const FMA_CHAINS: usize = 12;
    const ROUNDS: usize = 25_000;
    let mut group = c.benchmark_group("floor");
    group.measurement_time(Duration::from_secs(2));
    group.throughput(Throughput::Elements((ROUNDS * FMA_CHAINS * 4) as u64));
    group.bench_function("fma_peak/f64x4", |b| {
        b.iter(|| {
            let mut acc = [[1.0f64; 4]; FMA_CHAINS];
            let (a, c) = (black_box(0.999_999), black_box(1e-9));
            fma_rounds(&mut acc, a, c, ROUNDS, false);
            black_box(acc)
        })
    });
    if has_avx512() {
        group.throughput(Throughput::Elements((ROUNDS * FMA_CHAINS * 8) as u64));
        group.bench_function("fma_peak/f64x8", |b| {
            b.iter(|| {
                let mut acc = [[1.0f64; 8]; FMA_CHAINS];
                let (a, c) = (black_box(0.999_999), black_box(1e-9));
                fma_rounds(&mut acc, a, c, ROUNDS, true);
                black_box(acc)
            })
        });
    }
    group.finish();
}

fn has_avx512() -> bool {
    rkhs::SimdLevel::Avx512.is_supported()
}

#[inline(always)]
fn fma_rounds_body<const L: usize, const C: usize>(
    acc: &mut [[f64; L]; C],
    a: f64,
    c: f64,
    rounds: usize,
) {
    for _ in 0..rounds {
        for chain in acc.iter_mut() {
            for v in chain.iter_mut() {
                *v = v.mul_add(a, c);
            }
        }
    }
}

/// `rounds` rounds of acc = acc * a + c on every lane, where the lanes of one chain become one
/// `vfmadd` (256-bit, or 512-bit when `wide512`).
fn fma_rounds<const L: usize, const C: usize>(
    acc: &mut [[f64; L]; C],
    a: f64,
    c: f64,
    rounds: usize,
    wide512: bool,
) {
    #[cfg(target_arch = "x86_64")]
    {
        #[target_feature(enable = "avx512f,avx512vl,avx2,fma")]
        fn w512<const L: usize, const C: usize>(
            acc: &mut [[f64; L]; C],
            a: f64,
            c: f64,
            rounds: usize,
        ) {
            fma_rounds_body(acc, a, c, rounds);
        }
        #[target_feature(enable = "avx2,fma")]
        fn w256<const L: usize, const C: usize>(
            acc: &mut [[f64; L]; C],
            a: f64,
            c: f64,
            rounds: usize,
        ) {
            fma_rounds_body(acc, a, c, rounds);
        }
        if wide512 && has_avx512() {
            // SAFETY: the CPU supports AVX-512 F and VL, checked just above.
            return unsafe { w512(acc, a, c, rounds) };
        }
        if rkhs::SimdLevel::Avx2.is_supported() {
            // SAFETY: the CPU supports AVX2 and FMA, checked just above.
            return unsafe { w256(acc, a, c, rounds) };
        }
    }
    fma_rounds_body(acc, a, c, rounds);
}

/// The memory floor of a KOMP step: one pass over the lower triangle of an N x N matrix stored
/// as `GramInverse` stores it (rows contiguous, the stride the capacity, a power of two here as
/// there), summing with 32 independent accumulators so that nothing but the loads limits it.
/// Throughput in bytes of the triangle (N (N + 1) / 2 f64).
fn triangle_pass(c: &mut Criterion) {
    let mut group = c.benchmark_group("floor");
    group.measurement_time(Duration::from_secs(2));
    for n in [100usize, 250, 500, 1000, 2000, 4000] {
        let stride = n.next_power_of_two().max(4);
        let mut r = rng(9);
        let data: Vec<f64> = (0..n * stride).map(|_| r.random_range(-1.0..1.0)).collect();
        group.throughput(Throughput::Bytes((n * (n + 1) / 2 * 8) as u64));
        group.bench_function(format!("triangle_pass/n={n}"), |b| {
            b.iter(|| black_box(sum_lower(black_box(&data), stride, n)))
        });
    }
    group.finish();
}

#[inline(always)]
fn sum_lower_body(data: &[f64], stride: usize, n: usize) -> f64 {
    let mut acc = [0.0f64; 32];
    for i in 0..n {
        let row = &data[i * stride..i * stride + i + 1];
        let mut chunks = row.chunks_exact(32);
        for ch in &mut chunks {
            for (a, &v) in acc.iter_mut().zip(ch) {
                *a += v;
            }
        }
        // The row's last (i + 1) mod 32 entries into the first accumulators: no serial chain.
        for (a, &v) in acc.iter_mut().zip(chunks.remainder()) {
            *a += v;
        }
    }
    acc.iter().sum::<f64>()
}

fn sum_lower(data: &[f64], stride: usize, n: usize) -> f64 {
    #[cfg(target_arch = "x86_64")]
    {
        #[target_feature(enable = "avx512f,avx512vl,avx2,fma")]
        fn w512(data: &[f64], stride: usize, n: usize) -> f64 {
            sum_lower_body(data, stride, n)
        }
        #[target_feature(enable = "avx2,fma")]
        fn w256(data: &[f64], stride: usize, n: usize) -> f64 {
            sum_lower_body(data, stride, n)
        }
        if has_avx512() {
            // SAFETY: the CPU supports AVX-512 F and VL, checked just above.
            return unsafe { w512(data, stride, n) };
        }
        if rkhs::SimdLevel::Avx2.is_supported() {
            // SAFETY: the CPU supports AVX2 and FMA, checked just above.
            return unsafe { w256(data, stride, n) };
        }
    }
    sum_lower_body(data, stride, n)
}

/// The memory floor of a step that rewrites the triangle (a rank-one update): one
/// read-modify-write pass, a_ij += c for a constant c, no dependence between entries.
/// Throughput in bytes of the triangle, counted once.
fn triangle_rw_pass(c: &mut Criterion) {
    let mut group = c.benchmark_group("floor");
    group.measurement_time(Duration::from_secs(2));
    for n in [100usize, 250, 500, 1000, 2000, 4000] {
        let stride = n.next_power_of_two().max(4);
        let mut r = rng(9);
        let mut data: Vec<f64> = (0..n * stride).map(|_| r.random_range(-1.0..1.0)).collect();
        group.throughput(Throughput::Bytes((n * (n + 1) / 2 * 8) as u64));
        let mut sign = 1.0;
        group.bench_function(format!("triangle_rw_pass/n={n}"), |b| {
            b.iter(|| {
                // Alternate the sign so that the data stays bounded.
                sign = -sign;
                add_lower(black_box(&mut data), stride, n, sign * 1e-3);
            })
        });
        black_box(&data);
    }
    group.finish();
}

#[inline(always)]
fn add_lower_body(data: &mut [f64], stride: usize, n: usize, c: f64) {
    for i in 0..n {
        for v in &mut data[i * stride..i * stride + i + 1] {
            *v += c;
        }
    }
}

fn add_lower(data: &mut [f64], stride: usize, n: usize, c: f64) {
    #[cfg(target_arch = "x86_64")]
    {
        #[target_feature(enable = "avx512f,avx512vl,avx2,fma")]
        fn w512(data: &mut [f64], stride: usize, n: usize, c: f64) {
            add_lower_body(data, stride, n, c);
        }
        #[target_feature(enable = "avx2,fma")]
        fn w256(data: &mut [f64], stride: usize, n: usize, c: f64) {
            add_lower_body(data, stride, n, c);
        }
        if has_avx512() {
            // SAFETY: the CPU supports AVX-512 F and VL, checked just above.
            return unsafe { w512(data, stride, n, c) };
        }
        if rkhs::SimdLevel::Avx2.is_supported() {
            // SAFETY: the CPU supports AVX2 and FMA, checked just above.
            return unsafe { w256(data, stride, n, c) };
        }
    }
    add_lower_body(data, stride, n, c);
}

criterion_group!(
    benches,
    eval,
    eval_batch,
    append_and_prune,
    fma_peak,
    triangle_pass,
    triangle_rw_pass
);
criterion_main!(benches);
