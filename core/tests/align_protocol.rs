//! The alignment protocol end to end on generated Hopper data with scripted labels: the
//! first step of any method sees A ≡ 0 (θ starts as the reference), training fits the votes,
//! runs are deterministic, and every method runs.

mod common;

use uapa_core::align::method::{AlignConfig, Method, PriorKind};
use uapa_core::align::protocol::{run_protocol, Event};
use uapa_core::align::train::{Aligner, Reference};
use uapa_core::data::prefs::PreferenceSet;
use uapa_core::envs::datasets::DatasetKind;
use uapa_core::labels::annotators::{label, LabelSpec, Noise};
use uapa_core::policy::bc::train_bc;
use uapa_core::policy::config::BcConfig;
use uapa_core::policy::gmm::train_gmm;
use uapa_core::policy::segments::SegmentWindows;
use uapa_core::TrajectoryStore;

fn fixture() -> (TrajectoryStore, PreferenceSet) {
    let g_store = common::hopper(DatasetKind::MediumReplay, 4000, 42);
    let ls = LabelSpec {
        groups: 2,
        rounds: 2,
        voters: 3,
        pairs: 120,
        segment_len: 24,
        noise: vec![Noise::None],
        scheme: Default::default(),
        unit: Default::default(),
        horizon: None,
        seed: 1,
    };
    let (set, _) = label(&g_store, &ls).unwrap();
    (g_store, set)
}

fn quick() -> AlignConfig {
    AlignConfig::new()
        .with_steps(40)
        .with_batch(16)
        .with_lr(3e-4)
        .with_prior(PriorKind::Counts)
}

#[test]
fn alignment_starts_at_zero_advantage_fits_votes_and_is_deterministic() {
    let (store, set) = fixture();
    let bc = BcConfig::new()
        .with_steps(150)
        .with_warmup(15)
        .with_hidden(64);
    let pol = train_bc(&store, &bc, |_, _| {});
    let data = SegmentWindows::build(&set, &store, &pol.obs_norm, &pol.act_norm, 8, 2, 4).unwrap();
    assert_eq!(data.windows, 6);
    // θ = reference at the first step: every A(τ) is 0, so the likelihood is ln 2.
    let mut al = Aligner::new(
        Reference::Diffusion(pol.clone()),
        data.clone(),
        quick().with_method(Method::DiffCpl),
    );
    let pairs: Vec<(usize, usize, f32)> = set
        .pairs
        .iter()
        .map(|p| (p.a as usize, p.b as usize, 1.0))
        .collect();
    let t = al.train_step(&pairs).unwrap();
    assert!(
        (t.mle - std::f64::consts::LN_2).abs() < 1e-6,
        "first MLE {}",
        t.mle
    );
    assert!(t.mean_abs_advantage < 1e-6);
    // Every gap is 0 at the first step: no pair is saturated.
    assert_eq!(t.saturated, 0.0);

    let run = |cfg: &AlignConfig| {
        let mut steps = Vec::new();
        let res = run_protocol(
            Reference::Diffusion(pol.clone()),
            &set,
            data.clone(),
            cfg,
            2,
            None,
            |e| {
                if let Event::Step { terms, .. } = e {
                    steps.push(terms.total);
                }
            },
        )
        .unwrap();
        (res, steps)
    };
    let cfg = quick();
    let (res, steps) = run(&cfg);
    assert_eq!(res.len(), 2);
    assert_eq!(steps.len(), 80);
    assert!(steps.iter().all(|x| x.is_finite()));
    let last = &res[1];
    let wrong = last.margins.iter().filter(|m| m.contradicts).count();
    assert!(
        wrong * 10 < last.margins.len() * 4,
        "{wrong} of {} pairs contradict the noise-free votes after alignment",
        last.margins.len()
    );
    assert!(
        last.terms.mle < std::f64::consts::LN_2,
        "MLE {}",
        last.terms.mle
    );
    assert_eq!(last.priors.len(), set.segments.len());
    assert!((0.0..=1.0).contains(&last.terms.saturated));
    let (again, steps2) = run(&cfg);
    assert_eq!(steps, steps2, "same seed, same loss curve");
    assert_eq!(again[1].advantages, last.advantages);
}

#[test]
fn gradient_norms_of_each_term_are_measured_without_changing_the_step() {
    let (store, set) = fixture();
    let bc = BcConfig::new()
        .with_steps(60)
        .with_warmup(6)
        .with_hidden(32);
    let pol = train_bc(&store, &bc, |_, _| {});
    let data = SegmentWindows::build(&set, &store, &pol.obs_norm, &pol.act_norm, 8, 2, 4).unwrap();
    let cfg = quick().with_method(Method::DiffUapa).with_bc_weight(0.5);
    let priors: Vec<(f64, f64)> = (0..data.segments)
        .map(|s| (1.0 + (s % 5) as f64, 2.0))
        .collect();
    let pairs: Vec<(usize, usize, f32)> = set
        .pairs
        .iter()
        .map(|p| (p.a as usize, p.b as usize, 1.0))
        .collect();
    let make = |every: usize| {
        let mut al = Aligner::new(Reference::Diffusion(pol.clone()), data.clone(), cfg.clone());
        al.set_priors(&priors);
        al.grad_norms_every = every;
        al
    };
    let (mut measured, mut plain) = (make(1), make(0));
    for step in 0..3 {
        let a = measured.train_step(&pairs).unwrap();
        let b = plain.train_step(&pairs).unwrap();
        // The replays leave θ, the optimiser and Ā as they were: the same losses follow.
        assert_eq!(a.total, b.total, "step {step}");
        assert_eq!(a.abar, b.abar, "step {step}");
        assert!(b.grad_norms.is_none());
        let g = a.grad_norms.expect("measured every step");
        assert!(
            g.mle > 0.0 && g.prior > 0.0 && g.bc > 0.0,
            "step {step}: {g:?}"
        );
        assert!(g.prior_over_mle().is_finite());
    }
    // A method without a prior or BC term has zero norms for them.
    let mut cpl = Aligner::new(
        Reference::Diffusion(pol.clone()),
        data.clone(),
        quick().with_method(Method::DiffCpl),
    );
    cpl.grad_norms_every = 1;
    let g = cpl.train_step(&pairs).unwrap().grad_norms.unwrap();
    assert!(g.mle > 0.0 && g.prior == 0.0 && g.bc == 0.0, "{g:?}");
}

#[test]
fn every_method_and_prior_runs_one_round() {
    let (store, set) = fixture();
    let bc = BcConfig::new()
        .with_steps(60)
        .with_warmup(6)
        .with_hidden(32)
        .with_layers(2);
    let pol = train_bc(&store, &bc, |_, _| {});
    let gmm = train_gmm(&store, &bc, 3, |_, _| {});
    let data = SegmentWindows::build(&set, &store, &pol.obs_norm, &pol.act_norm, 8, 2, 4).unwrap();
    for m in Method::ALL {
        let reference = if m.gaussian() {
            Reference::Gmm(gmm.clone())
        } else {
            Reference::Diffusion(pol.clone())
        };
        let priors: &[PriorKind] = if m.uses_prior() {
            &[
                PriorKind::Elbo,
                PriorKind::Counts,
                PriorKind::Uniform,
                PriorKind::Comparator,
            ]
        } else {
            &[PriorKind::Counts]
        };
        for &p in priors {
            let cfg = quick()
                .with_method(m)
                .with_steps(5)
                .with_prior(p)
                .with_prior_steps(20)
                .with_prior_width(16)
                .with_prior_heads(2);
            let res = run_protocol(reference.clone(), &set, data.clone(), &cfg, 1, None, |_| {})
                .unwrap_or_else(|e| panic!("{m:?} / {p:?}: {e}"));
            assert!(res[0].terms.total.is_finite(), "{m:?} / {p:?}");
            if m.uses_prior() {
                assert!(res[0].terms.prior != 0.0, "{m:?} / {p:?}: no prior term");
                assert!(res[0].priors.iter().all(|&(a, b)| a > 0.0 && b > 0.0));
            }
        }
    }
}

/// A learning rate far too large makes the loss non-finite: the run stops with a named error
/// (round, step, term) instead of writing NaN weights.
#[test]
fn divergence_is_a_named_error() {
    let store = common::hopper(DatasetKind::MediumReplay, 1500, 3);
    let ls = LabelSpec {
        groups: 1,
        rounds: 1,
        voters: 1,
        pairs: 40,
        segment_len: 16,
        noise: vec![Noise::None],
        scheme: Default::default(),
        unit: Default::default(),
        horizon: None,
        seed: 1,
    };
    let (set, _) = label(&store, &ls).unwrap();
    let bc = BcConfig::new()
        .with_steps(20)
        .with_warmup(2)
        .with_hidden(32)
        .with_layers(1);
    let pol = train_bc(&store, &bc, |_, _| {});
    let data = SegmentWindows::build(&set, &store, &pol.obs_norm, &pol.act_norm, 8, 2, 4).unwrap();
    let cfg = quick()
        .with_method(Method::DiffCpl)
        .with_lr(1e12)
        .with_warmup(1)
        .with_steps(60);
    let err = run_protocol(Reference::Diffusion(pol), &set, data, &cfg, 1, None, |_| {})
        .expect_err("lr 1e12 must diverge");
    let msg = err.to_string();
    assert!(
        msg.contains("diverged in round 0 at step") && msg.contains("lower `lr`"),
        "{msg}"
    );
}

/// The comparator prior (the public code's choice) turns consistent votes into pseudo-counts
/// that rank the segments the way the votes do.
#[test]
fn comparator_prior_ranks_segments_like_the_votes() {
    use uapa_core::align::method::PriorVariant;
    use uapa_core::align::protocol::estimate_prior;
    let (store, set) = fixture();
    let bc = BcConfig::new()
        .with_steps(10)
        .with_warmup(1)
        .with_hidden(16)
        .with_layers(1);
    let pol = train_bc(&store, &bc, |_, _| {});
    let data = SegmentWindows::build(&set, &store, &pol.obs_norm, &pol.act_norm, 8, 2, 4).unwrap();
    let cfg = quick()
        .with_prior(PriorKind::Comparator)
        .with_variant(PriorVariant::Once)
        .with_prior_steps(400)
        .with_prior_lr(3e-3);
    let (priors, _, losses) = estimate_prior(&cfg, &set, &data, 0, None);
    assert!(
        losses.last().unwrap() < &losses[0],
        "MSE {} -> {}",
        losses[0],
        losses.last().unwrap()
    );
    let (won, lost) = uapa_core::align::data::counts_in_rounds(&set, |_| true, 0.5);
    // Segments the votes favour get higher prior means than those they disfavour.
    let mean = |i: usize| priors[i].0 / (priors[i].0 + priors[i].1);
    let (mut hi, mut lo) = (Vec::new(), Vec::new());
    for i in 0..won.len() {
        let share = won[i] / (won[i] + lost[i]).max(1.0);
        if won[i] + lost[i] >= 3.0 && share >= 0.8 {
            hi.push(mean(i));
        } else if won[i] + lost[i] >= 3.0 && share <= 0.2 {
            lo.push(mean(i));
        }
    }
    let avg = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    assert!(!hi.is_empty() && !lo.is_empty());
    assert!(
        avg(&hi) > avg(&lo) + 0.1,
        "favoured {} vs disfavoured {}",
        avg(&hi),
        avg(&lo)
    );
}

/// Every float parameter of a policy, flattened in visiting order.
fn params(p: &Reference) -> Vec<f32> {
    use burn::module::{Module, ModuleVisitor, Param};
    struct Flat(Vec<f32>);
    impl ModuleVisitor for Flat {
        fn visit_float<const D: usize>(&mut self, p: &Param<burn::tensor::Tensor<D>>) {
            self.0
                .extend(p.val().into_data().convert::<f32>().iter::<f32>());
        }
    }
    let mut f = Flat(Vec::new());
    match p {
        Reference::Diffusion(p) => p.model.visit(&mut f),
        Reference::Gmm(p) => p.model.visit(&mut f),
    }
    f.0
}

/// A small aligned-on setting: the fixture, a 40-step BC reference, its segment windows and
/// every pair labelled for its first segment.
struct Small {
    store: TrajectoryStore,
    set: PreferenceSet,
    pol: uapa_core::policy::bc::DiffusionPolicy,
    data: SegmentWindows,
    pairs: Vec<(usize, usize, f32)>,
}

fn small() -> Small {
    let (store, set) = fixture();
    let bc = BcConfig::new()
        .with_steps(40)
        .with_warmup(4)
        .with_hidden(32);
    let pol = train_bc(&store, &bc, |_, _| {});
    let data = SegmentWindows::build(&set, &store, &pol.obs_norm, &pol.act_norm, 8, 2, 4).unwrap();
    let pairs = set
        .pairs
        .iter()
        .map(|p| (p.a as usize, p.b as usize, 1.0))
        .collect();
    Small {
        store,
        set,
        pol,
        data,
        pairs,
    }
}

/// `align.ema`: the optimisation is untouched (θ's live weights are the same with and
/// without it), the evaluated policy is the average ema ← d·ema + (1 − d)·θ with BC's
/// schedule d(k) (d(0) = 0: after one step it is θ itself), and it differs from θ after
/// more steps.
#[test]
fn ema_of_theta_averages_the_live_weights_without_changing_them() {
    use uapa_core::policy::ema::ema_decay;
    let Small {
        pol, data, pairs, ..
    } = small();
    let cfg = quick().with_method(Method::DiffCpl);
    let mut plain = Aligner::new(Reference::Diffusion(pol.clone()), data.clone(), cfg.clone());
    let mut avg = Aligner::new(
        Reference::Diffusion(pol.clone()),
        data.clone(),
        cfg.with_ema(true),
    );
    assert!(plain.ema().is_none());
    assert_eq!(
        params(avg.ema().unwrap()),
        params(&Reference::Diffusion(pol))
    );
    let mut want: Vec<f32> = Vec::new();
    for k in 0..4 {
        let a = plain.train_step(&pairs).unwrap();
        let b = avg.train_step(&pairs).unwrap();
        assert_eq!(a.total, b.total, "step {k}");
        let live = params(&avg.live());
        assert_eq!(live, params(&plain.live()), "step {k}");
        let d = ema_decay(k) as f32;
        want = if k == 0 {
            live.clone()
        } else {
            want.iter()
                .zip(&live)
                .map(|(e, t)| e * d + t * (1.0 - d))
                .collect()
        };
        let got = params(&avg.policy());
        let worst = got
            .iter()
            .zip(&want)
            .map(|(g, w)| (g - w).abs())
            .fold(0.0f32, f32::max);
        assert!(worst < 1e-6, "step {k}: ema off by {worst}");
        if k == 0 {
            assert_eq!(got, live);
        }
    }
    assert_ne!(params(&avg.policy()), params(&avg.live()));
}

/// Drift: the reference against itself has no drift, exactly; after alignment steps the
/// policy's held-out BC loss differs from the reference's; the sample avoids labelled rows
/// and says so, falling back to all windows (and saying that) when every row is labelled.
#[test]
fn drift_compares_bc_losses_on_held_out_windows() {
    use uapa_core::align::drift::{bc_losses, covered_rows, held_out};
    let Small {
        store,
        set,
        pol,
        data,
        pairs,
    } = small();
    let reference = Reference::Diffusion(pol.clone());
    let covered = covered_rows(&set, &store);
    let share = covered.iter().filter(|&&c| c).count() as f64 / covered.len() as f64;
    assert!(share > 0.0 && share < 1.0, "labelled share {share}");
    let h = held_out(&store, &reference, Some(&covered), 64, 3);
    assert!(h.held_out);
    let (a, b) = bc_losses(&reference, &reference, &h, 5);
    assert_eq!(a, b);
    assert!(a.is_finite() && a > 0.0);
    let all = vec![true; store.len()];
    assert!(!held_out(&store, &reference, Some(&all), 64, 3).held_out);
    let mut al = Aligner::new(
        reference.clone(),
        data,
        quick().with_method(Method::DiffCpl),
    );
    for _ in 0..10 {
        al.train_step(&pairs).unwrap();
    }
    let (p, r) = bc_losses(&al.policy(), &reference, &h, 5);
    assert_eq!(
        r, a,
        "the reference's loss is the same sample, steps and noise"
    );
    assert!(p.is_finite() && p != r, "policy {p} vs reference {r}");
    // Same seeds, same numbers.
    assert_eq!(bc_losses(&al.policy(), &reference, &h, 5), (p, r));
}
