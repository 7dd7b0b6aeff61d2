//! The Gaussian-mixture chunk policy (BET-* baselines): its log-likelihood against statrs,
//! its gradient against finite differences, two modes recovered, and BC on Hopper.

mod common;

use burn::optim::{AdamWConfig, GradientsParams};
use burn::tensor::{Device, Tensor, TensorData};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use statrs::distribution::{Continuous, Normal};
use uapa_core::policy::gmm::{logsumexp, GmmConfig, GmmNet};

fn vals<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().try_to_vec::<f32>().unwrap()
}

fn small(device: &Device) -> GmmNet {
    GmmConfig::new(2, 3, 4, 2)
        .with_components(3)
        .with_hidden(16)
        .with_layers(2)
        .init_seeded(device, 9)
}

fn inputs(device: &Device) -> (Tensor<3>, Tensor<3>) {
    let c: Vec<f32> = (0..2 * 2 * 4).map(|i| (i as f32 * 0.3).sin()).collect();
    let a: Vec<f32> = (0..2 * 3 * 2)
        .map(|i| (i as f32 * 0.7).cos() * 0.8)
        .collect();
    (
        Tensor::from_data(TensorData::new(c, [2, 2, 4]), device),
        Tensor::from_data(TensorData::new(a, [2, 3, 2]), device),
    )
}

#[test]
fn log_prob_matches_statrs_mixture_density() {
    let d = Device::flex();
    let net = small(&d);
    let (cond, chunk) = inputs(&d);
    let got = vals(net.log_prob(cond.clone(), chunk.clone()));
    let m = net.forward(cond);
    let (w, mu, ls) = (vals(m.log_w.exp()), vals(m.mean), vals(m.log_std));
    let a = vals(chunk);
    let (k, n) = (3, 6);
    for i in 0..2 {
        let dens: f64 = (0..k)
            .map(|c| {
                let lp: f64 = (0..n)
                    .map(|j| {
                        let idx = (i * k + c) * n + j;
                        Normal::new(mu[idx] as f64, (ls[idx] as f64).exp())
                            .unwrap()
                            .ln_pdf(a[i * n + j] as f64)
                    })
                    .sum();
                w[i * k + c] as f64 * lp.exp()
            })
            .sum();
        let want = dens.ln();
        assert!(
            (got[i] as f64 - want).abs() < 1e-4 * want.abs().max(1.0),
            "item {i}: {} vs {want}",
            got[i]
        );
    }
}

#[test]
fn logsumexp_is_exact_and_stable() {
    let d = Device::flex();
    let x = Tensor::from_data(
        TensorData::new(vec![0.1f32, -2.0, 1.5, 1000.0, 999.0, 998.0], [2, 3]),
        &d,
    );
    let got = vals(logsumexp(x));
    let naive = (0.1f64.exp() + (-2.0f64).exp() + 1.5f64.exp()).ln();
    assert!((got[0] as f64 - naive).abs() < 1e-6);
    let big = 1000.0 + (1.0 + (-1.0f64).exp() + (-2.0f64).exp()).ln();
    assert!((got[1] as f64 - big).abs() < 1e-3, "{} vs {big}", got[1]);
}

/// ∂ log π / ∂ action by autodiff equals a central difference.
#[test]
fn log_prob_gradient_passes_a_finite_difference_check() {
    let d = Device::flex().autodiff();
    let net = small(&d);
    let (cond, chunk) = inputs(&d);
    let chunk = chunk.require_grad();
    let lp = net.log_prob(cond.clone(), chunk.clone()).sum();
    let g = lp.backward();
    let grad = vals(chunk.grad(&g).unwrap());
    let base = vals(chunk.clone().inner());
    let h = 1e-2f32;
    let eval = |v: Vec<f32>| -> f64 {
        let t = Tensor::from_data(TensorData::new(v, [2, 3, 2]), &d);
        vals(net.log_prob(cond.clone(), t).sum())[0] as f64
    };
    for j in [0usize, 3, 7, 11] {
        let (mut up, mut dn) = (base.clone(), base.clone());
        up[j] += h;
        dn[j] -= h;
        let fd = (eval(up) - eval(dn)) / (2.0 * h as f64);
        assert!(
            (fd - grad[j] as f64).abs() < 2e-2 * fd.abs().max(1.0),
            "coordinate {j}: autodiff {} vs difference {fd}",
            grad[j]
        );
    }
}

#[test]
fn two_components_recover_two_modes() {
    let d = Device::flex().autodiff();
    let mut net = GmmConfig::new(1, 1, 1, 1)
        .with_components(2)
        .with_hidden(32)
        .with_layers(2)
        .init_seeded(&d, 3);
    let mut opt = AdamWConfig::new().with_weight_decay(0.0).init();
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let b = 256;
    for _ in 0..600 {
        let x = common::bimodal(&mut rng, b);
        let a = Tensor::from_data(TensorData::new(x, [b, 1, 1]), &d);
        let c = Tensor::zeros([b, 1, 1], &d);
        let nll = net.log_prob(c, a).mean().neg();
        let g = GradientsParams::from_grads(nll.backward(), &net);
        net = opt.step(3e-3, net, g);
    }
    use burn::module::Module;
    let net = net.valid();
    let n = 400;
    let x = vals(net.sample(Tensor::zeros([n, 1, 1], &Device::flex()), 11));
    let hi = x.iter().filter(|&&v| (v - 0.6).abs() < 0.15).count();
    let lo = x.iter().filter(|&&v| (v + 0.6).abs() < 0.15).count();
    assert!(
        hi > n / 4 && lo > n / 4,
        "{hi} near +0.6, {lo} near -0.6 of {n}"
    );
    assert!(
        hi + lo > n * 9 / 10,
        "{} samples between the modes",
        n - hi - lo
    );
}

/// BC of the mixture policy on generated Hopper data beats the random policy (≈ 18).
#[test]
fn gmm_bc_trains_and_evaluates_on_hopper() {
    use uapa_core::envs::datasets::DatasetKind;
    use uapa_core::envs::EnvKind;
    use uapa_core::policy::config::BcConfig;
    use uapa_core::policy::eval::evaluate;
    use uapa_core::policy::gmm::train_gmm;
    let g_store = common::hopper(DatasetKind::Medium, 5000, 42);
    let cfg = BcConfig::new().with_steps(300).with_warmup(30);
    let mut nll = Vec::new();
    let pol = train_gmm(&g_store, &cfg, 5, |_, l| nll.push(l));
    assert!(nll.iter().all(|l| l.is_finite()));
    assert!(nll[290..].iter().sum::<f32>() < nll[..10].iter().sum::<f32>());
    let e = evaluate(&pol, EnvKind::Hopper, 3, 7).unwrap();
    assert!(e.mean > 100.0, "GMM BC return {}", e.mean);
    assert_eq!(
        evaluate(&pol, EnvKind::Hopper, 3, 7).unwrap().returns,
        e.returns
    );
}
