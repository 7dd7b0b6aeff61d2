//! Diagnostics at scale: posteriors + vote entropy + Fleiss' κ over 1 M pairs × 4 groups
//! (goal: < 1 s on 2 cores), and the full `diagnose` on 100 k pairs.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use uapa_core::diagnostics::agreement::fleiss_kappa;
use uapa_core::diagnostics::pairs::{pair_stats, ByPair};
use uapa_core::diagnostics::posteriors::segment_posteriors;
use uapa_core::diagnostics::{diagnose, Options};
use uapa_core::prefs::{Group, GroupKind, IndexSpace, PreferenceSet, Segment, Vote};

/// `pairs` pairs over 2·pairs segments, each labelled once by each of `groups` groups with
/// deterministic pseudo-random votes (a 64-bit LCG; no RNG crate needed).
fn synthetic(pairs: u64, groups: u16) -> PreferenceSet {
    let mut s = PreferenceSet::new(None, IndexSpace::Raw);
    for g in 0..groups {
        s.add_group(Group {
            name: format!("g{g}"),
            kind: GroupKind::Simulated,
            sources: vec![],
            note: String::new(),
        })
        .unwrap();
    }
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
            let vote = match (x >> 33) % 10 {
                0..=5 => Vote::First,
                6..=8 => Vote::Second,
                _ => Vote::Tie,
            };
            s.add_vote(a, b, g, 0, vote, 1).unwrap();
        }
    }
    s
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
