//! Diagnostics at scale: posteriors + vote entropy + Fleiss' κ over 1 M pairs × 4 groups
//! (goal: < 1 s on 2 cores), and the full `diagnose` on 100 k pairs. Also the cost of one
//! hand-labelled vote on the 1 M-pair set: rewriting the whole set (how a vote was saved
//! before the journal) against appending it to the set's journal (fsynced).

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
    // A vote on a set of 1 M pairs × 4 groups.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("big.json");
    big.save(&path).unwrap();
    g.bench_function("vote_rewrite_whole_set_1M_pairs", |b| {
        b.iter(|| big.save(&path).unwrap())
    });
    // Votes on pairs this group has not voted on (each a new tally), one per iteration.
    let queue = (0..big.pairs.len() as u32).collect();
    let mut ls =
        uapa_core::labels::session::LabelSession::open(&path, big.clone(), "bench", 0, queue)
            .unwrap();
    g.bench_function("vote_journal_1M_pairs", |b| {
        b.iter(|| ls.vote(uapa_core::data::prefs::Vote::First).unwrap())
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
