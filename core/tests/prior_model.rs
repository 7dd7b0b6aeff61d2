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
        len: len as u32,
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
