//! The benchmark workloads, shared by the criterion benches and `make bench-compare`'s
//! runner (`benches/compare.rs`), so both time exactly the same thing. Python's side is
//! `scripts/bench_python.py`, which builds the same shapes.
//!
//! Sizes are HalfCheetah's: noisy chunk H = 8 × A = 6, To = 2 × O = 17. Alignment data are
//! segments of 64 steps cut into windows of 8 with stride 4 (15 windows per segment). Data
//! are deterministic pseudo-random numbers from a 64-bit LCG; networks are untrained
//! (timing does not depend on the weights).
#![allow(dead_code)] // each bench binary uses part of this module

use std::path::Path;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use uapa_core::align::method::{AlignConfig, Method, PriorKind};
use uapa_core::align::train::{Aligner, Reference};
use uapa_core::data::prefs::{Group, GroupKind, IndexSpace, PreferenceSet, Segment, Vote};
use uapa_core::data::store::{Matrix, TrajectoryStore};
use uapa_core::policy::bc::Trainer;
use uapa_core::policy::config::BcConfig;
use uapa_core::policy::net::NetKind;
use uapa_core::policy::segments::SegmentWindows;

/// Observation width O.
pub const O: usize = 17;
/// Action width A.
pub const A: usize = 6;
/// Action chunk length H.
pub const H: usize = 8;
/// Observation steps To.
pub const TO: usize = 2;
/// Segment length of the alignment workloads.
pub const SEG: usize = 64;
/// Window stride inside a segment.
pub const STRIDE: usize = 4;
/// Windows per segment: (64 − 8) / 4 + 1.
pub const WINDOWS: usize = (SEG - H) / STRIDE + 1;

/// Deterministic values in [−1, 1) from a 64-bit LCG (no RNG crate needed).
pub fn lcg(n: usize, seed: u64) -> Vec<f32> {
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

/// The shard count of a workload: `default` (what a user gets) unless `BENCH_SHARDS` says
/// otherwise (to compare counts on one machine).
pub fn shards(default: usize) -> usize {
    std::env::var("BENCH_SHARDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(default)
}

/// One episode holding `2 · pairs` segments of [`SEG`] steps back to back, and a set that
/// pairs segment 2p with 2p + 1 (one vote for the first).
pub fn align_data(pairs: usize) -> (TrajectoryStore, PreferenceSet) {
    let n = 2 * pairs * SEG;
    let mut terminals = vec![false; n];
    terminals[n - 1] = true;
    let store = store(terminals, vec![false; n], [1, 2, 3]);
    let mut set = PreferenceSet::new(None, IndexSpace::Raw);
    set.add_group(group("g")).expect("group");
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

fn group(name: &str) -> Group {
    Group {
        name: name.into(),
        kind: GroupKind::Simulated,
        sources: vec![],
        note: String::new(),
    }
}

/// The ε-nets of the workloads: the quick MLP (3 × 256, Mish, 64-wide step embedding) and
/// the medium transformer (width 256, 4 decoder layers, 4 heads, feed-forward 1024).
pub fn bc_config(net: NetKind) -> BcConfig {
    BcConfig::new()
        .with_net(net)
        .with_hidden(256)
        .with_layers(3)
        .with_width(256)
        .with_heads(4)
        .with_tf_layers(4)
        .with_ff(1024)
}

/// An aligner ready for Diff-UAPA steps on `pairs` pairs (Beta(2, 1.5) count priors on every
/// segment), and the (first, second, y) triples a step draws its batch from.
pub fn aligner(net: NetKind, pairs: usize) -> (Aligner, Vec<(usize, usize, f32)>) {
    let (store, set) = align_data(pairs);
    let bc = bc_config(net);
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
    // The setting's default unless `BENCH_SHARDS` overrides it (to compare shard counts).
    let cfg = match std::env::var("BENCH_SHARDS")
        .ok()
        .and_then(|s| s.parse().ok())
    {
        Some(n) => cfg.with_shards(n),
        None => cfg,
    };
    let mut al = Aligner::new(Reference::Diffusion(policy), windows, cfg);
    al.set_priors(&vec![(2.0, 1.5); 2 * pairs]);
    al.start_round(0);
    let triples = (0..pairs).map(|p| (2 * p, 2 * p + 1, 1.0)).collect();
    (al, triples)
}

/// `pairs` pairs over 2·pairs segments, each labelled once by each of `groups` groups with
/// deterministic pseudo-random votes (60 % first, 30 % second, 10 % tie). The votes, pair
/// by pair and group by group, are also returned (0 first, 1 second, 2 tie) for the Python
/// side of the comparison.
pub fn vote_set(pairs: u64, groups: u16) -> (PreferenceSet, Vec<u8>) {
    let mut s = PreferenceSet::new(None, IndexSpace::Raw);
    for g in 0..groups {
        s.add_group(group(&format!("g{g}"))).expect("group");
    }
    let mut codes = Vec::with_capacity((pairs * groups as u64) as usize);
    let mut x: u64 = 42;
    for p in 0..pairs {
        let a = Segment {
            start: 2 * p * 50,
            len: 50,
        };
        let b = Segment {
            start: (2 * p + 1) * 50,
            len: 50,
        };
        for g in 0..groups {
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let (vote, code) = match (x >> 33) % 10 {
                0..=5 => (Vote::First, 0),
                6..=8 => (Vote::Second, 1),
                _ => (Vote::Tie, 2),
            };
            codes.push(code);
            s.add_vote(a, b, g, 0, vote, 1).expect("vote");
        }
    }
    (s, codes)
}

/// A D4RL-layout store of `n` transitions (episodes of 1000 steps ending in a time-out).
pub fn d4rl_store(n: usize) -> TrajectoryStore {
    let timeouts = (0..n).map(|i| i % 1000 == 999 || i == n - 1).collect();
    store(vec![false; n], timeouts, [5, 6, 7])
}

/// A store of `terminals.len()` rows with LCG observations, actions and rewards (seeds in
/// that order) and episodes from the flags.
fn store(terminals: Vec<bool>, timeouts: Vec<bool>, seeds: [u64; 3]) -> TrajectoryStore {
    let n = terminals.len();
    let rewards = lcg(n, seeds[2]);
    TrajectoryStore {
        observations: Matrix::new(n, O, lcg(n * O, seeds[0])).expect("shape"),
        actions: Matrix::new(n, A, lcg(n * A, seeds[1])).expect("shape"),
        episodes: TrajectoryStore::episodes_from_flags(&terminals, &timeouts, Some(&rewards)),
        rewards: Some(rewards),
        terminals,
        timeouts,
        ..Default::default()
    }
}

/// Writes the 1 M-transition D4RL file of the loading workload to `path` unless it exists.
pub fn ensure_d4rl_file(path: &Path) {
    if path.exists() {
        return;
    }
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).expect("bench data folder");
    }
    let tmp = path.with_extension("tmp");
    uapa_core::io::d4rl::write(&tmp, &d4rl_store(1_000_000), &Default::default())
        .expect("write the D4RL bench file");
    std::fs::rename(&tmp, path).expect("rename the D4RL bench file");
}

/// 1000 uniform random actions in [−1, 1] for an environment with `act_dim` actions.
pub fn random_actions(act_dim: usize, rng: &mut ChaCha8Rng) -> Vec<Vec<f64>> {
    (0..1000)
        .map(|_| (0..act_dim).map(|_| rng.random_range(-1.0..=1.0)).collect())
        .collect()
}

/// One repetition of the rollout workloads: reset, then the 1000 actions, resetting when the
/// episode terminates. Returns the summed reward.
pub fn rollout_1000(
    env: &mut uapa_core::envs::Locomotion,
    actions: &[Vec<f64>],
    rng: &mut ChaCha8Rng,
) -> f64 {
    env.reset(rng);
    let mut ret = 0.0;
    for a in actions {
        let s = env.step(a);
        ret += s.reward;
        if s.terminated {
            env.reset(rng);
        }
    }
    ret
}

/// The n × n operands of the GEMM-peak workloads (fixed, non-trivial values).
pub fn gemm_operands(n: usize) -> (Vec<f32>, Vec<f32>) {
    let a = (0..n * n)
        .map(|i| ((i % 97) as f32 - 48.0) / 97.0)
        .collect();
    let b = (0..n * n)
        .map(|i| ((i % 89) as f32 - 44.0) / 89.0)
        .collect();
    (a, b)
}

/// A seeded RNG for the rollout workloads.
pub fn rollout_rng() -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(42)
}

/// C = A·B for n × n row-major matrices through the `gemm` crate burn's CPU backend calls.
pub fn matmul(n: usize, a: &[f32], b: &[f32], c: &mut [f32], par: gemm::Parallelism) {
    assert!(a.len() >= n * n && b.len() >= n * n && c.len() >= n * n);
    // SAFETY: a, b and c hold n × n values (checked above), row-major (row stride n, column
    // stride 1), and c does not alias a or b (it is a unique borrow).
    unsafe {
        gemm::gemm(
            n,
            n,
            n,
            c.as_mut_ptr(),
            1,
            n as isize,
            false,
            a.as_ptr(),
            1,
            n as isize,
            b.as_ptr(),
            1,
            n as isize,
            0.0,
            1.0,
            false,
            false,
            false,
            par,
        );
    }
}

/// Multiply-adds counted as 2 FLOPs; matmuls and attention products only (element-wise
/// work, norms and softmax are left out, as is usual for a FLOP count).
pub mod flops {
    use super::{A, H, O, TO};

    /// Forward FLOPs of the quick MLP ε-net for one window: input 146 (48 + 34 + 64) →
    /// 256 → 256 → 256 → 48.
    pub fn mlp_forward() -> f64 {
        let input = H * A + TO * O + 64;
        let dims = [input, 256, 256, 256, H * A];
        dims.windows(2).map(|w| 2.0 * (w[0] * w[1]) as f64).sum()
    }

    /// Forward FLOPs of the medium transformer ε-net for one window: embeddings, the memory
    /// MLP, 4 pre-norm decoder layers (self-attention over H tokens, cross-attention to
    /// 1 + To memory tokens, feed-forward 1024) and the head.
    pub fn transformer_forward() -> f64 {
        let (d, ff, layers) = (256.0, 1024.0, 4.0);
        let (h, m) = (H as f64, (1 + TO) as f64);
        let lin = |rows: f64, i: f64, o: f64| 2.0 * rows * i * o;
        let embed = lin(h, A as f64, d) + lin(TO as f64, O as f64, d);
        let memory = lin(m, d, 4.0 * d) + lin(m, 4.0 * d, d);
        let self_attn = lin(h, d, 3.0 * d) + 2.0 * (2.0 * h * h * d) + lin(h, d, d);
        let cross = lin(h, d, d) + lin(m, d, 2.0 * d) + 2.0 * (2.0 * h * m * d) + lin(h, d, d);
        let feed = lin(h, d, ff) + lin(h, ff, d);
        let head = lin(h, d, A as f64);
        embed + memory + layers * (self_attn + cross + feed) + head
    }

    /// A training step: θ forward + backward (≈ 2 × forward) = 3 × forward per window, plus
    /// one frozen reference forward when `with_reference`.
    pub fn step(forward: f64, windows: usize, with_reference: bool) -> f64 {
        let per = if with_reference { 4.0 } else { 3.0 };
        per * forward * windows as f64
    }
}
