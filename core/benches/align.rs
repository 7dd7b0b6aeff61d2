//! One alignment step (the bench-compare workloads `quick_step` and `medium_step`): Diff-UAPA
//! with θ and the frozen reference forward on every window of both segments of each pair,
//! the loss of Eq. 16, backward and AdamW, at HalfCheetah's sizes (noisy chunk H = 8 × A = 6,
//! To = 2 × O = 17), segments of 64 steps cut into windows of 8 with stride 4.
//!
//! - `quick_step`: the quick MLP ε-net (3 × 256, Mish, 64-wide sinusoidal step embedding),
//!   32 pairs per step;
//! - `medium_step`: the transformer ε-net (width 256, 4 decoder layers, 4 heads, feed-forward
//!   1024), 8 pairs per step.
//!
//! The networks are untrained (timing does not depend on the weights); data are
//! deterministic pseudo-random numbers. The backend is `UAPA_BACKEND`'s (flex by default).

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use uapa_core::align::data::SegmentWindows;
use uapa_core::align::method::{AlignConfig, Method, PriorKind};
use uapa_core::align::train::{Aligner, Reference};
use uapa_core::policy::bc::{BcConfig, Trainer};
use uapa_core::policy::net::NetKind;
use uapa_core::prefs::{Group, GroupKind, IndexSpace, PreferenceSet, Segment, Vote};
use uapa_core::store::{Matrix, TrajectoryStore};

const O: usize = 17;
const A: usize = 6;
const SEG: usize = 64;
const STRIDE: usize = 4;

/// Deterministic values in [−1, 1) from a 64-bit LCG (no RNG crate needed).
fn lcg(n: usize, seed: u64) -> Vec<f32> {
    let mut x = seed;
    (0..n)
        .map(|_| {
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((x >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
        })
        .collect()
}

/// One episode holding `2 · pairs` segments of [`SEG`] steps back to back, and a set that
/// pairs segment 2p with 2p + 1 (one vote for the first).
fn data(pairs: usize) -> (TrajectoryStore, PreferenceSet) {
    let n = 2 * pairs * SEG;
    let mut terminals = vec![false; n];
    terminals[n - 1] = true;
    let timeouts = vec![false; n];
    let rewards = lcg(n, 3);
    let store = TrajectoryStore {
        observations: Matrix::new(n, O, lcg(n * O, 1)).expect("shape"),
        actions: Matrix::new(n, A, lcg(n * A, 2)).expect("shape"),
        episodes: TrajectoryStore::episodes_from_flags(&terminals, &timeouts, Some(&rewards)),
        rewards: Some(rewards),
        terminals,
        timeouts,
        ..Default::default()
    };
    let mut set = PreferenceSet::new(None, IndexSpace::Raw);
    set.add_group(Group {
        name: "g".into(),
        kind: GroupKind::Simulated,
        sources: vec![],
        note: String::new(),
    })
    .expect("group");
    let seg = |k: usize| Segment {
        start: (k * SEG) as u64,
        len: SEG as u32,
    };
    for p in 0..pairs {
        set.add_vote(seg(2 * p), seg(2 * p + 1), 0, 0, Vote::First, 1)
            .expect("vote");
    }
    (store, set)
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("align");
    g.sample_size(10);
    for (name, net, pairs) in [
        ("quick_step", NetKind::Mlp, 32),
        ("medium_step", NetKind::Transformer, 8),
    ] {
        let (store, set) = data(pairs);
        let bc = BcConfig::new()
            .with_net(net)
            .with_hidden(256)
            .with_layers(3)
            .with_width(256)
            .with_heads(4)
            .with_tf_layers(4)
            .with_ff(1024);
        let policy = Trainer::new(&store, &bc).finish();
        let windows = SegmentWindows::build(
            &set,
            &store,
            &policy.obs_norm,
            &policy.act_norm,
            bc.horizon,
            bc.obs_steps,
            STRIDE,
        )
        .expect("segments inside the store");
        let cfg = AlignConfig::new()
            .with_method(Method::DiffUapa)
            .with_prior(PriorKind::Counts)
            .with_batch(pairs)
            .with_steps(1_000_000);
        let mut al = Aligner::new(Reference::Diffusion(policy), windows, cfg);
        al.set_priors(&vec![(2.0, 1.5); 2 * pairs]);
        al.start_round(0);
        let triples: Vec<(usize, usize, f32)> =
            (0..pairs).map(|p| (2 * p, 2 * p + 1, 1.0)).collect();
        g.bench_function(name, |b| {
            b.iter(|| black_box(al.train_step(black_box(&triples)).expect("finite")))
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
