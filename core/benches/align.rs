//! One alignment step (the bench-compare workloads `quick_step` and `medium_step`): Diff-UAPA
//! with θ and the frozen reference forward on every window of both segments of each pair,
//! the loss of Eq. 16, backward and AdamW, at HalfCheetah's sizes (see `workloads`).
//!
//! - `quick_step`: the quick MLP ε-net (3 × 256, Mish, 64-wide sinusoidal step embedding),
//!   32 pairs per step;
//! - `medium_step`: the transformer ε-net (width 256, 4 decoder layers, 4 heads, feed-forward
//!   1024), 8 pairs per step.
//!
//! The backend is `UAPA_BACKEND`'s (flex by default).

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use uapa_core::policy::net::NetKind;

mod workloads;

fn bench(c: &mut Criterion) {
    // As the `uapa` binary does.
    uapa_core::policy::backend::keep_freed_memory();
    let mut g = c.benchmark_group("align");
    g.sample_size(10);
    for (name, net, pairs) in [
        ("quick_step", NetKind::Mlp, 32),
        ("medium_step", NetKind::Transformer, 8),
    ] {
        let (mut al, triples) = workloads::aligner(net, pairs);
        g.bench_function(name, |b| {
            b.iter(|| black_box(al.train_step(black_box(&triples)).expect("finite")))
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
