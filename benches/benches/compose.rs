//! Composition at scale: `k` synthetic policies of `n` atoms each (5-D lidar-like states,
//! bandwidth 0.75; see `benches::synthetic_policies`) composed with the default blend.
//!
//! The time grows as (k n)^3: the blend's dense Cholesky solve of the pooled Gram matrix, then
//! the composite's KOMP compression (a fresh inverse of that Gram matrix, then one O(N^2)
//! downdate per removed atom) and the same for the summed densities. criterion takes at least
//! 10 samples, so `k=16` runs for several minutes; filter with
//! `cargo bench -p benches --bench compose -- k=4`. For time and peak memory of one run, see
//! `examples/compose_many.rs`.

use std::hint::black_box;
use std::time::Duration;

use compose::{ComposeOptions, compose};
use criterion::{Criterion, criterion_group, criterion_main};

fn blend(c: &mut Criterion) {
    let mut group = c.benchmark_group("compose/blend");
    group.sample_size(10);
    group.warm_up_time(Duration::from_secs(1));
    for k in [4, 8, 16] {
        let n = 300;
        let policies = benches::synthetic_policies(k, n, 0);
        let refs: Vec<&knaf::Knaf> = policies.iter().collect();
        let opts = ComposeOptions::default();
        group.bench_function(format!("k={k}/n={n}"), |b| {
            b.iter(|| compose(black_box(&refs), &opts).expect("composes"))
        });
    }
    group.finish();
}

criterion_group!(benches, blend);
criterion_main!(benches);
