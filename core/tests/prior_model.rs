//! The Beta prior network f_ξ: trained by the ELBO on segments whose content tells their
//! vote record apart, it reaches each record's conjugate posterior Beta(1 + w, 1 + l).

use uapa_core::data::prefs::{Group, GroupKind, IndexSpace, PreferenceSet, Segment, Vote};
use uapa_core::data::store::Matrix;
use uapa_core::policy::segments::SegmentWindows;
use uapa_core::policy::windows::Normalizer;
use uapa_core::prior::model::{predict_prior, train_prior, BetaPriorConfig, PriorTrainConfig};
use uapa_core::TrajectoryStore;

/// 8 episodes of 10 steps; episode k's observations are constant at its class value.
fn fixture() -> (SegmentWindows, Vec<usize>) {
    fixture_with(|_| 10)
}

/// [`fixture`] with segment k `seg_len(k)` steps long (at most 10).
fn fixture_with(seg_len: impl Fn(usize) -> usize) -> (SegmentWindows, Vec<usize>) {
    let (eps, len) = (8usize, 10usize);
    let class = |k: usize| k % 4;
    let n = eps * len;
    let obs: Vec<f32> = (0..n)
        .flat_map(|i| {
            let c = class(i / len) as f32 / 1.5 - 1.0;
            [c, 0.5 * c]
        })
        .collect();
    let act: Vec<f32> = (0..n).map(|i| ((i * 7) % 5) as f32 / 4.0 - 0.5).collect();
    let mut term = vec![false; n];
    for k in 0..eps {
        term[k * len + len - 1] = true;
    }
    let tim = vec![false; n];
    let store = TrajectoryStore {
        observations: Matrix::new(n, 2, obs).unwrap(),
        actions: Matrix::new(n, 1, act).unwrap(),
        episodes: TrajectoryStore::episodes_from_flags(&term, &tim, None),
        terminals: term,
        timeouts: tim,
        ..Default::default()
    };
    let mut set = PreferenceSet::new(None, IndexSpace::Raw);
    set.add_group(Group {
        name: "g".into(),
        kind: GroupKind::Scripted,
        sources: vec![],
        note: String::new(),
    })
    .unwrap();
    let seg = |k: usize| Segment {
        start: (k * len) as u64,
        len: seg_len(k) as u32,
    };
    for k in 0..eps {
        set.add_vote(seg(k), seg((k + 1) % eps), 0, 0, Vote::First, 1)
            .unwrap();
    }
    let (on, an) = (
        Normalizer::fit(&store.observations),
        Normalizer::fit(&store.actions),
    );
    let w = SegmentWindows::build(&set, &store, &on, &an, 8, 2, 4).unwrap();
    let classes = set
        .segments
        .iter()
        .map(|s| class(s.start as usize / len))
        .collect();
    (w, classes)
}

#[test]
fn elbo_training_reaches_the_conjugate_posteriors() {
    let (data, classes) = fixture();
    assert_eq!((data.segments, data.windows, data.max_len), (8, 3, 10));
    let record = [(9.0, 1.0), (5.0, 5.0), (0.0, 3.0), (20.0, 0.0)];
    let won: Vec<f64> = classes.iter().map(|&c| record[c].0).collect();
    let lost: Vec<f64> = classes.iter().map(|&c| record[c].1).collect();
    let cfg = BetaPriorConfig::new(3, 16).with_width(32).with_heads(2);
    let net = cfg.init_seeded(&burn::tensor::Device::flex(), 1);
    // 3000 steps: at 1500 the fit was still approaching the targets (class (0, 3) at mean
    // 0.23 vs 0.20 once burn's SIMD kernels changed the rounding); at 3000 every segment
    // sits on its conjugate posterior to 4 decimals.
    let tc = PriorTrainConfig::new()
        .with_steps(3000)
        .with_batch(8)
        .with_lr(1e-2);
    let (net, losses) = train_prior(net, &data, &won, &lost, &tc);
    assert!(losses.iter().all(|l| l.is_finite()));
    assert!(losses[2900..].iter().sum::<f32>() < losses[..100].iter().sum::<f32>());
    for (s, (a, b)) in predict_prior(&net, &data, 0).into_iter().enumerate() {
        let (w, l) = record[classes[s]];
        let (ta, tb) = (1.0 + w, 1.0 + l);
        let (mean, tmean) = (a / (a + b), ta / (ta + tb));
        assert!(
            (mean - tmean).abs() < 0.03,
            "segment {s}: mean {mean} vs {tmean}"
        );
        assert!(
            ((a + b) - (ta + tb)).abs() < 0.15 * (ta + tb),
            "segment {s}: ({a}, {b}) vs ({ta}, {tb})"
        );
    }
}

/// `shards` (issue 22): the sharded fit follows the unsharded one, its loss the same mean
/// −ELBO, on segments of different lengths (each shard pads to its own longest).
#[test]
fn a_sharded_fit_is_the_unsharded_fit() {
    let (data, classes) = fixture_with(|k| 8 + k % 3);
    let won: Vec<f64> = classes.iter().map(|&c| c as f64 * 2.0).collect();
    let lost: Vec<f64> = classes.iter().map(|&c| 3.0 - c as f64).collect();
    let cfg = BetaPriorConfig::new(3, 16).with_width(32).with_heads(2);
    let fit = |shards: usize| {
        let net = cfg.init_seeded(&burn::tensor::Device::flex(), 1);
        let tc = PriorTrainConfig::new()
            .with_steps(30)
            .with_batch(7)
            .with_lr(1e-2)
            .with_shards(shards);
        let (net, losses) = train_prior(net, &data, &won, &lost, &tc);
        (losses, predict_prior(&net, &data, 0))
    };
    let (l1, p1) = fit(1);
    for shards in [2, 3] {
        let (ls, ps) = fit(shards);
        assert!(
            (l1[0] - ls[0]).abs() <= 1e-5 * l1[0].abs(),
            "{shards}: {} vs {}",
            l1[0],
            ls[0]
        );
        for (k, (a, b)) in l1.iter().zip(&ls).enumerate() {
            assert!(
                (a - b).abs() <= 1e-3 * a.abs(),
                "{shards} shards, step {k}: {a} vs {b}"
            );
        }
        for ((a1, b1), (a2, b2)) in p1.iter().zip(&ps) {
            assert!((a1 - a2).abs() < 1e-3 * a1 && (b1 - b2).abs() < 1e-3 * b1);
        }
    }
    // The fit moved: the check above compares trajectories, not two untrained nets.
    assert!(l1[29] < l1[0]);
}
