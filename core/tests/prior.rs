//! The Beta prior's special functions and ELBO against statrs, finite differences, numerical
//! integration and the conjugate posterior.

use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::{Device, Tensor, TensorData};
use statrs::distribution::{Beta, Continuous};
use statrs::function::gamma::{digamma as sdigamma, ln_gamma};
use uapa_core::prior::elbo::{elbo, kl_beta};
use uapa_core::prior::special::{digamma, lgamma};

const XS: [f64; 10] = [0.05, 0.3, 0.5, 1.0, 1.5, 2.0, 3.7, 10.0, 55.5, 300.0];

fn t(v: &[f64], device: &Device) -> Tensor<1> {
    let f: Vec<f32> = v.iter().map(|&x| x as f32).collect();
    Tensor::from_data(TensorData::new(f, [v.len()]), device)
}

fn vals(x: Tensor<1>) -> Vec<f64> {
    x.into_data()
        .try_to_vec::<f32>()
        .unwrap()
        .into_iter()
        .map(f64::from)
        .collect()
}

fn close_rel(a: f64, b: f64, rel: f64, what: &str) {
    assert!(
        (a - b).abs() <= rel * b.abs().max(1.0),
        "{what}: {a} vs {b}"
    );
}

#[test]
fn lgamma_and_digamma_match_statrs() {
    let d = Device::flex();
    for (x, (lg, dg)) in XS.iter().zip(
        vals(lgamma(t(&XS, &d)))
            .into_iter()
            .zip(vals(digamma(t(&XS, &d)))),
    ) {
        close_rel(lg, ln_gamma(*x), 2e-6, &format!("lgamma({x})"));
        close_rel(dg, sdigamma(*x), 2e-6, &format!("digamma({x})"));
    }
}

#[test]
fn derivatives_match_digamma_and_trigamma() {
    let d = Device::flex().autodiff();
    // d lnΓ/dx = ψ (statrs); dψ/dx = ψ′, by a central difference of statrs' ψ in f64.
    let x = t(&XS, &d).require_grad();
    let g = lgamma(x.clone()).sum().backward();
    for (xi, gi) in XS.iter().zip(vals(x.grad(&g).unwrap())) {
        close_rel(gi, sdigamma(*xi), 2e-5, &format!("lgamma'({xi})"));
    }
    let x = t(&XS, &d).require_grad();
    let g = digamma(x.clone()).sum().backward();
    for (xi, gi) in XS.iter().zip(vals(x.grad(&g).unwrap())) {
        let h = 1e-5 * xi.max(1.0);
        let fd = (sdigamma(xi + h) - sdigamma(xi - h)) / (2.0 * h);
        close_rel(gi, fd, 1e-4, &format!("digamma'({xi})"));
    }
}

#[test]
fn kl_matches_numerical_integration() {
    let d = Device::flex();
    for &(a, b, a0, b0) in &[
        (2.0, 3.0, 1.0, 1.0),
        (10.0, 2.0, 1.0, 1.0),
        (6.0, 6.0, 2.0, 5.0),
        (1.0, 1.0, 1.0, 1.0),
    ] {
        let got = vals(kl_beta(t(&[a], &d), t(&[b], &d), a0 as f32, b0 as f32))[0];
        let (q, p) = (Beta::new(a, b).unwrap(), Beta::new(a0, b0).unwrap());
        // Simpson on [ε, 1 − ε] (both densities are bounded for parameters ≥ 1).
        let n = 20_000;
        let (lo, hi) = (1e-9, 1.0 - 1e-9);
        let hstep = (hi - lo) / n as f64;
        let f = |x: f64| {
            let qx = q.pdf(x);
            if qx > 0.0 {
                qx * (qx.ln() - p.pdf(x).ln())
            } else {
                0.0
            }
        };
        let mut s = f(lo) + f(hi);
        for i in 1..n {
            s += if i % 2 == 1 { 4.0 } else { 2.0 } * f(lo + i as f64 * hstep);
        }
        let want = s * hstep / 3.0;
        assert!(
            (got - want).abs() < 2e-4,
            "KL(Beta({a},{b}) || Beta({a0},{b0})) = {got}, numeric {want}"
        );
    }
}

#[test]
fn elbo_gradient_matches_finite_differences() {
    // The ELBO in f64 from statrs, for the finite difference.
    let f64_elbo = |a: f64, b: f64, w: f64, l: f64| {
        let s = sdigamma(a + b);
        let kl = (ln_gamma(1.0) * 2.0 - ln_gamma(2.0))
            - (ln_gamma(a) + ln_gamma(b) - ln_gamma(a + b))
            + (a - 1.0) * sdigamma(a)
            + (b - 1.0) * sdigamma(b)
            + (2.0 - a - b) * s;
        w * (sdigamma(a) - s) + l * (sdigamma(b) - s) - kl
    };
    let d = Device::flex().autodiff();
    let (a, b, w, l) = (3.5, 1.7, 4.0, 2.0);
    let at = t(&[a], &d).require_grad();
    let bt = t(&[b], &d).require_grad();
    let e = elbo(at.clone(), bt.clone(), t(&[w], &d), t(&[l], &d), 1.0, 1.0);
    close_rel(vals(e.clone())[0], f64_elbo(a, b, w, l), 1e-5, "elbo value");
    let g = e.sum().backward();
    let h = 1e-5;
    let fa = (f64_elbo(a + h, b, w, l) - f64_elbo(a - h, b, w, l)) / (2.0 * h);
    let fb = (f64_elbo(a, b + h, w, l) - f64_elbo(a, b - h, w, l)) / (2.0 * h);
    close_rel(vals(at.grad(&g).unwrap())[0], fa, 1e-3, "dELBO/dα");
    close_rel(vals(bt.grad(&g).unwrap())[0], fb, 1e-3, "dELBO/dβ");
}

/// A free-parameter fit of the ELBO reaches the conjugate posterior Beta(α0 + w, β0 + l),
/// the same posterior the diagnostics compute by counting.
#[test]
fn free_parameter_fit_reaches_the_conjugate_posterior() {
    use burn::module::{Module, Param};
    #[derive(Module, Debug)]
    struct Free {
        log_a: Param<Tensor<1>>,
        log_b: Param<Tensor<1>>,
    }
    let d = Device::flex().autodiff();
    let votes = [(9.0, 1.0), (5.0, 5.0), (0.0, 3.0), (20.0, 0.0)];
    let w = t(&votes.map(|v| v.0), &d);
    let l = t(&votes.map(|v| v.1), &d);
    let mut m = Free {
        log_a: Param::from_tensor(Tensor::zeros([4], &d)),
        log_b: Param::from_tensor(Tensor::zeros([4], &d)),
    };
    let mut opt = AdamConfig::new().init();
    for _ in 0..3000 {
        let (a, b) = (m.log_a.val().exp(), m.log_b.val().exp());
        let loss = elbo(a, b, w.clone(), l.clone(), 1.0, 1.0).sum() * -1.0;
        let g = GradientsParams::from_grads(loss.backward(), &m);
        m = opt.step(0.02, m, g);
    }
    let (a, b) = (vals(m.log_a.val().exp()), vals(m.log_b.val().exp()));
    for (k, &(won, lost)) in votes.iter().enumerate() {
        let want = uapa_core::diagnostics::BetaPosterior::new(1.0 + won, 1.0 + lost).unwrap();
        close_rel(a[k], want.alpha, 1e-2, &format!("α for {won}:{lost}"));
        close_rel(b[k], want.beta, 1e-2, &format!("β for {won}:{lost}"));
    }
}
