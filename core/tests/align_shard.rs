//! The data-parallel alignment step (`align.shards`, issue 22): on a fixed batch the summed
//! gradient of the shards is the unsharded gradient up to float rounding, for every loss
//! term (likelihood with a loser weight, the prior through Ā in each estimation mode, BC) and
//! both learners; and a sharded run is deterministic for its shard count.

mod common;

use uapa_core::align::loss::AbarMode;
use uapa_core::align::method::{AlignConfig, Method, PriorKind};
use uapa_core::align::train::{Aligner, Reference};
use uapa_core::envs::datasets::DatasetKind;
use uapa_core::labels::annotators::{label, LabelSpec, Noise};
use uapa_core::policy::bc::train_bc;
use uapa_core::policy::config::BcConfig;
use uapa_core::policy::gmm::train_gmm;
use uapa_core::policy::segments::SegmentWindows;

struct Fixture {
    reference: Reference,
    theta: Reference,
    gmm_reference: Reference,
    gmm_theta: Reference,
    data: SegmentWindows,
    pairs: Vec<(usize, usize, f32)>,
    priors: Vec<(f64, f64)>,
}

/// θ ≠ the reference (two BC fits of different length), so every advantage is non-zero and
/// the prior's pull through Ā is not trivially 0.
fn fixture() -> Fixture {
    let store = common::hopper(DatasetKind::MediumReplay, 3000, 42);
    let ls = LabelSpec {
        groups: 2,
        rounds: 1,
        voters: 3,
        pairs: 40,
        segment_len: 24,
        noise: vec![Noise::None],
        scheme: Default::default(),
        unit: Default::default(),
        horizon: None,
        seed: 3,
    };
    let (set, _) = label(&store, &ls).unwrap();
    let bc = BcConfig::new()
        .with_steps(30)
        .with_warmup(3)
        .with_hidden(32);
    let reference = train_bc(&store, &bc, |_, _| {});
    let theta = train_bc(&store, &bc.clone().with_steps(60), |_, _| {});
    let gmm_reference = train_gmm(&store, &bc, 3, |_, _| {});
    let gmm_theta = train_gmm(&store, &bc.clone().with_steps(60), 3, |_, _| {});
    let data = SegmentWindows::build(
        &set,
        &store,
        &reference.obs_norm,
        &reference.act_norm,
        8,
        2,
        4,
    )
    .unwrap();
    // Soft labels of every kind: wins, losses and ties.
    let pairs = set
        .pairs
        .iter()
        .enumerate()
        .map(|(i, p)| (p.a as usize, p.b as usize, [1.0, 0.0, 0.5][i % 3]))
        .collect();
    let priors = (0..data.segments)
        .map(|s| (1.0 + (s % 7) as f64, 1.5 + (s % 3) as f64))
        .collect();
    Fixture {
        reference: Reference::Diffusion(reference),
        theta: Reference::Diffusion(theta),
        gmm_reference: Reference::Gmm(gmm_reference),
        gmm_theta: Reference::Gmm(gmm_theta),
        data,
        pairs,
        priors,
    }
}

fn aligner(f: &Fixture, cfg: &AlignConfig) -> Aligner {
    let (reference, theta) = if cfg.method.gaussian() {
        (&f.gmm_reference, &f.gmm_theta)
    } else {
        (&f.reference, &f.theta)
    };
    let mut al = Aligner::with_theta(reference.clone(), theta, f.data.clone(), cfg.clone());
    al.set_priors(&f.priors);
    al.grad_norms_every = 0;
    al.start_round(0);
    al
}

/// max |a − b| relative to max |a| (both non-empty and of one length).
fn rel_diff(a: &[f32], b: &[f32]) -> f64 {
    assert_eq!(a.len(), b.len());
    assert!(!a.is_empty());
    let scale = a.iter().map(|x| x.abs() as f64).fold(0.0, f64::max);
    assert!(scale > 0.0, "a zero gradient proves nothing");
    let diff = a
        .iter()
        .zip(b)
        .map(|(x, y)| (*x as f64 - *y as f64).abs())
        .fold(0.0, f64::max);
    diff / scale
}

#[test]
fn sharded_gradients_are_the_unsharded_gradient() {
    let f = fixture();
    let base = AlignConfig::new()
        .with_batch(13) // not a multiple of the shard counts: shards of unequal size
        .with_prior(PriorKind::Counts);
    let cases = [
        ("uapa ema", base.clone().with_method(Method::DiffUapa)),
        (
            "uapa batch + bc + loser",
            base.clone()
                .with_method(Method::DiffUapa)
                .with_abar(AbarMode::Batch)
                .with_bc_weight(0.5)
                .with_loser_weight(0.5)
                .with_prior_weight(0.7),
        ),
        (
            "uapa sum",
            base.clone()
                .with_method(Method::DiffUapa)
                .with_abar(AbarMode::Sum),
        ),
        ("cpl", base.clone().with_method(Method::DiffCpl)),
        ("fkpd", base.clone().with_method(Method::Fkpd)),
        ("bet-uapa", base.clone().with_method(Method::BetUapa)),
    ];
    for (name, cfg) in cases {
        let mut one = aligner(&f, &cfg.clone().with_shards(1));
        for shards in [2, 3] {
            let mut many = aligner(&f, &cfg.clone().with_shards(shards));
            let mut one_again = aligner(&f, &cfg.clone().with_shards(1));
            // Two calls: the second sees the running Ā of the first (`ema`'s other branch).
            for call in 0..2 {
                let (g1, t1) = one_again.gradient(&f.pairs).unwrap();
                let (gs, ts) = many.gradient(&f.pairs).unwrap();
                let d = rel_diff(&g1, &gs);
                assert!(
                    d < 1e-4,
                    "{name}, {shards} shards, call {call}: rel diff {d}"
                );
                for (term, x, y) in [
                    ("total", t1.total, ts.total),
                    ("mle", t1.mle, ts.mle),
                    ("prior", t1.prior, ts.prior),
                    ("bc", t1.bc, ts.bc),
                    ("abar", t1.abar, ts.abar),
                    ("mean |A|", t1.mean_abs_advantage, ts.mean_abs_advantage),
                ] {
                    assert!(
                        (x - y).abs() <= 1e-4 * x.abs().max(1e-3),
                        "{name}, {shards} shards, call {call}: {term} {x} vs {y}"
                    );
                }
                assert_eq!(t1.saturated, ts.saturated, "{name}");
            }
        }
        // The prior and BC terms are really in play where configured.
        let (_, t) = one.gradient(&f.pairs).unwrap();
        if cfg.method.uses_prior() {
            assert!(t.prior != 0.0 && t.abar != 0.0, "{name}: {t:?}");
        }
        if cfg.bc_weight > 0.0 || cfg.method == Method::Fkpd {
            assert!(t.bc > 0.0, "{name}: {t:?}");
        }
    }
}

#[test]
fn a_sharded_run_is_deterministic_for_its_shard_count() {
    let f = fixture();
    let cfg = AlignConfig::new()
        .with_batch(12)
        .with_lr(3e-4)
        .with_bc_weight(0.2)
        .with_prior(PriorKind::Counts)
        .with_shards(3);
    let run = || {
        let mut al = aligner(&f, &cfg);
        (0..4)
            .map(|_| al.train_step(&f.pairs).unwrap())
            .collect::<Vec<_>>()
    };
    let (a, b) = (run(), run());
    assert_eq!(a, b);
    // And it trains: the loss moves.
    assert_ne!(a[0].total, a[3].total);
}

/// The gradient-norm instrument replays the step sharded too: its norms are the unsharded
/// ones (to float rounding), for every term.
#[test]
fn sharded_gradient_norms_are_the_unsharded_norms() {
    let f = fixture();
    let cfg = AlignConfig::new()
        .with_batch(11)
        .with_bc_weight(0.3)
        .with_prior(PriorKind::Counts);
    let norms = |shards: usize| {
        let mut al = aligner(&f, &cfg.clone().with_shards(shards));
        al.grad_norms_every = 1;
        (0..2)
            .map(|_| al.train_step(&f.pairs).unwrap().grad_norms.unwrap())
            .collect::<Vec<_>>()
    };
    let (one, three) = (norms(1), norms(3));
    for (step, (a, b)) in one.iter().zip(&three).enumerate() {
        for (term, x, y) in [
            ("mle", a.mle, b.mle),
            ("prior", a.prior, b.prior),
            ("bc", a.bc, b.bc),
        ] {
            assert!(x > 0.0, "step {step}: {term} norm is 0");
            assert!(
                (x - y).abs() <= 1e-3 * x,
                "step {step}: {term} {x} (1 shard) vs {y} (3 shards)"
            );
        }
    }
}
