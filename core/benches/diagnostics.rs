//! Diagnostics at scale: posteriors + vote entropy + Fleiss' κ over 1 M pairs × 4 groups
//! (goal: < 1 s on 2 cores), and the full `diagnose` on 100 k pairs.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use uapa_core::diagnostics::agreement::fleiss_kappa;
use uapa_core::diagnostics::pairs::{pair_stats, ByPair};
use uapa_core::diagnostics::posteriors::segment_posteriors;
use uapa_core::diagnostics::{diagnose, Options};

mod workloads;

fn synthetic(pairs: u64, groups: u16) -> uapa_core::data::prefs::PreferenceSet {
    workloads::vote_set(pairs, groups).0
}

fn bench(c: &mut Criterion) {
    let big = synthetic(1_000_000, 4);
    let v = Options::default().validate(&big).unwrap();
    let mut g = c.benchmark_group("diagnostics");
    g.sample_size(10);
    g.bench_function("posteriors_entropy_kappa_1M_pairs_x4_groups", |b| {
        b.iter(|| {
            let by = ByPair::new(&big);
            let seg = segment_posteriors(&big, &v);
            let pairs = pair_stats(&big, &v, &by);
            let k = fleiss_kappa(pairs.iter().map(|p| [p.first, p.second, p.tie]));
            black_box((seg.len(), pairs.len(), k))
        })
    });
    let mid = synthetic(100_000, 4);
    g.bench_function("diagnose_all_100k_pairs_x4_groups", |b| {
        b.iter(|| {
            black_box(
                diagnose(&mid, None, &Options::default())
                    .unwrap()
                    .set
                    .fleiss_kappa,
            )
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
