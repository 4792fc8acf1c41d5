//! Composition at scale: `k` synthetic policies of `n` atoms each (5-D lidar-like states,
//! bandwidth 0.75; see `benches::synthetic_policies`) composed with the default blend.
//!
//! Up to 5,792 pooled atoms (the default memory limit of 1 GiB) the time grows as (k n)^3: the
//! blend's dense Cholesky solve of the pooled Gram matrix, then the composite's KOMP
//! compression. Beyond, the default solve is blocked (`compose::Solve::Blocked`): O(N^2)
//! kernel evaluations per sweep, about linear in k. `copies=30` composes 30 copies of one
//! policy, merged into one before the solve. criterion takes at least 10 samples, so `k=50`
//! runs for about a minute; filter with `cargo bench -p benches --bench compose -- k=4`. For
//! time and peak memory of one run, see `examples/compose_many.rs`.

use std::hint::black_box;
use std::time::Duration;

use compose::{ComposeOptions, compose};
use criterion::{Criterion, criterion_group, criterion_main};

fn blend(c: &mut Criterion) {
    let mut group = c.benchmark_group("compose/blend");
    group.sample_size(10);
    group.warm_up_time(Duration::from_secs(1));
    for k in [4, 8, 16, 50] {
        let n = 300;
        let policies = benches::synthetic_policies(k, n, 0);
        let refs: Vec<&knaf::Knaf> = policies.iter().collect();
        let opts = ComposeOptions::default();
        group.bench_function(format!("k={k}/n={n}"), |b| {
            b.iter(|| compose(black_box(&refs), &opts).expect("composes"))
        });
    }
    let one = benches::synthetic_policies(1, 300, 0);
    let copies: Vec<&knaf::Knaf> = vec![&one[0]; 30];
    group.bench_function("copies=30/n=300", |b| {
        b.iter(|| compose(black_box(&copies), &ComposeOptions::default()).expect("composes"))
    });
    group.finish();
}

criterion_group!(benches, blend);
criterion_main!(benches);
