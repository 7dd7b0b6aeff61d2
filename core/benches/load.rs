//! Loading a 1 M-transition D4RL-layout HDF5 file (observations 17, actions 6, rewards,
//! terminals, time-outs; 98 MB) into a `TrajectoryStore`, episodes included: the workload
//! `make bench-compare` sets against h5py. The file is written once to
//! target/bench-data/d4rl-1m.hdf5; it stays in the page cache, so this times decoding and
//! copying, not the disk. `_isolated` is the same through `inspect::load_unchecked`, which
//! reads it first in a child process (`io::isolate`).

use std::hint::black_box;
use std::path::Path;

use criterion::{criterion_group, criterion_main, Criterion};

mod workloads;

fn bench(c: &mut Criterion) {
    let target = std::env::var("CARGO_TARGET_DIR")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|_| Path::new(env!("CARGO_MANIFEST_DIR")).join("../target"));
    let path = target.join("bench-data/d4rl-1m.hdf5");
    workloads::ensure_d4rl_file(&path);
    let mut g = c.benchmark_group("load");
    g.sample_size(20);
    g.bench_function("d4rl_1m_transitions", |b| {
        b.iter(|| {
            let s = uapa_core::io::d4rl::read(&path, &Default::default()).expect("read");
            black_box(s.len())
        })
    });
    // What commands pay: `inspect::load` reads an HDF5 file once in a child process first
    // (io::isolate), then here; the difference to the above is the isolation's cost.
    g.bench_function("d4rl_1m_transitions_isolated", |b| {
        b.iter(|| {
            let l = uapa_core::io::inspect::load_unchecked(&path).expect("load");
            black_box(matches!(l, uapa_core::io::inspect::Loaded::Store { .. }))
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
