//! The alignment losses against independent float64 numbers (scripts/align_vectors.py,
//! output committed in tests/data/align_vectors.json), and their gradients against finite
//! differences.

use burn::tensor::{DType, Device, Tensor, TensorData};
use serde_json::Value;
use uapa_core::align::loss::{
    diffusion_advantage, likelihood_advantage, mle_loss, mle_loss_weighted, prior_loss,
    AbarEstimator, AbarMode,
};
use uapa_core::align::scaling::PriorScaling;

fn vectors() -> Value {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/align_vectors.json");
    serde_json::from_slice(&std::fs::read(p).unwrap()).unwrap()
}

fn flat(v: &Value) -> Vec<f64> {
    match v {
        Value::Array(a) => a.iter().flat_map(flat).collect(),
        Value::Number(n) => vec![n.as_f64().unwrap()],
        _ => panic!("not numeric: {v}"),
    }
}

/// Inputs in float64: the losses are written dtype-generically, so comparing in f64 checks
/// the formulas themselves to 1e-6 (training runs them in f32).
fn t1(v: &[f64], d: &Device) -> Tensor<1> {
    Tensor::<1>::from_data(TensorData::new(v.to_vec(), [v.len()]), (d, DType::F64))
}

fn t2(v: &Value, d: &Device) -> Tensor<2> {
    let rows = v.as_array().unwrap().len();
    let x = flat(v);
    let cols = x.len() / rows;
    Tensor::<2>::from_data(TensorData::new(x, [rows, cols]), (d, DType::F64))
}

fn out(t: Tensor<1>) -> Vec<f64> {
    t.into_data().convert::<f64>().try_to_vec::<f64>().unwrap()
}

fn assert_close(got: &[f64], want: &[f64], tol: f64, what: &str) {
    assert_eq!(got.len(), want.len(), "{what}: lengths");
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        assert!(
            (g - w).abs() <= tol * w.abs().max(1.0),
            "{what}[{i}]: {g} vs {w} (diff {:e})",
            (g - w).abs()
        );
    }
}

struct Case {
    a_diff: Tensor<1>,
    a_lik: Tensor<1>,
}

fn advantages(v: &Value, d: &Device) -> Case {
    let w = t2(&v["weights"], d);
    Case {
        a_diff: diffusion_advantage(
            t2(&v["d"], d),
            w.clone(),
            v["scale"].as_f64().unwrap() as f32,
        ),
        a_lik: likelihood_advantage(
            t2(&v["log_ratio"], d),
            w,
            v["alpha_lik"].as_f64().unwrap() as f32,
        ),
    }
}

fn pair_sides(v: &Value, a: Tensor<1>, d: &Device) -> (Tensor<1>, Tensor<1>) {
    let pairs: Vec<(i64, i64)> = v["pairs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| (p[0].as_i64().unwrap(), p[1].as_i64().unwrap()))
        .collect();
    let idx = |f: fn(&(i64, i64)) -> i64| {
        let ix: Vec<i64> = pairs.iter().map(f).collect();
        Tensor::<1, burn::tensor::Int>::from_data(TensorData::new(ix.clone(), [ix.len()]), d)
    };
    (a.clone().select(0, idx(|p| p.0)), a.select(0, idx(|p| p.1)))
}

#[test]
fn losses_equal_the_independent_float64_numbers() {
    let v = vectors();
    let d = Device::flex();
    let c = advantages(&v, &d);
    assert_close(
        &out(c.a_diff.clone()),
        &flat(&v["a_diffusion"]),
        1e-8,
        "A diffusion",
    );
    assert_close(
        &out(c.a_lik.clone()),
        &flat(&v["a_likelihood"]),
        1e-8,
        "A likelihood",
    );
    let y = t1(&flat(&v["y"]), &d);
    let (f, s) = pair_sides(&v, c.a_diff.clone(), &d);
    let mle = mle_loss(f, s, y.clone());
    assert_close(
        &out(mle.clone()),
        &flat(&v["mle_diffusion"]),
        1e-8,
        "MLE diffusion",
    );
    let (f, s) = pair_sides(&v, c.a_lik, &d);
    assert_close(
        &out(mle_loss(f, s, y)),
        &flat(&v["mle_likelihood"]),
        1e-8,
        "MLE likelihood",
    );
    let abar = c.a_diff.clone().mean();
    assert_close(
        &out(abar.clone()),
        &[v["abar"].as_f64().unwrap()],
        1e-8,
        "Abar",
    );
    let prior = prior_loss(
        c.a_diff,
        abar,
        t1(&flat(&v["alpha_tau"]), &d),
        t1(&flat(&v["beta_tau"]), &d),
    );
    assert_close(&out(prior.clone()), &flat(&v["prior"]), 1e-6, "prior");
    let (pf, ps) = pair_sides(&v, prior, &d);
    assert_close(&out(mle + pf + ps), &flat(&v["uapa"]), 1e-6, "Diff-UAPA");
}

/// The loser-weighted likelihood equals the independent numbers at κ = 0.5, is the plain
/// likelihood exactly at κ = 1, and its gradient on the advantages passes a central
/// difference; at κ = 0 a pair with y = 1 puts no gradient on its loser.
#[test]
fn loser_weighted_likelihood_matches_its_definition_and_its_gradient() {
    let v = vectors();
    let d = Device::flex();
    let c = advantages(&v, &d);
    let y = t1(&flat(&v["y"]), &d);
    let kappa = v["kappa"].as_f64().unwrap() as f32;
    let (f, s) = pair_sides(&v, c.a_diff.clone(), &d);
    assert_close(
        &out(mle_loss_weighted(f.clone(), s.clone(), y.clone(), kappa)),
        &flat(&v["mle_kappa_diffusion"]),
        1e-8,
        "MLE κ = 0.5",
    );
    assert_eq!(
        out(mle_loss_weighted(f.clone(), s.clone(), y.clone(), 1.0)),
        out(mle_loss(f, s, y))
    );
    let ad = Device::flex().autodiff();
    let total = |a1: Vec<f64>, a2: Vec<f64>, k: f32, dev: &Device| {
        let yv = vec![1.0, 0.5, 0.25];
        mle_loss_weighted(t1(&a1, dev), t1(&a2, dev), t1(&yv, dev), k).sum()
    };
    let (a1, a2) = (vec![0.3, -1.2, 2.0], vec![1.1, 0.4, -0.7]);
    for k in [0.5f32, 0.0] {
        let x1 = t1(&a1, &ad).require_grad();
        let x2 = t1(&a2, &ad).require_grad();
        let yv = vec![1.0, 0.5, 0.25];
        let g = mle_loss_weighted(x1.clone(), x2.clone(), t1(&yv, &ad), k)
            .sum()
            .backward();
        let grad = |x: &Tensor<1>| out(x.grad(&g).unwrap().into_data().into());
        let (g1, g2) = (grad(&x1), grad(&x2));
        let h = 1e-6;
        for j in 0..3 {
            for (side, got) in [(0, g1[j]), (1, g2[j])] {
                let (mut up, mut dn) = ((a1.clone(), a2.clone()), (a1.clone(), a2.clone()));
                if side == 0 {
                    up.0[j] += h;
                    dn.0[j] -= h;
                } else {
                    up.1[j] += h;
                    dn.1[j] -= h;
                }
                let fd = (out(total(up.0, up.1, k, &d))[0] - out(total(dn.0, dn.1, k, &d))[0])
                    / (2.0 * h);
                assert!(
                    (fd - got).abs() < 1e-6 * fd.abs().max(1.0),
                    "κ {k} side {side} pair {j}: autodiff {got} vs difference {fd}"
                );
            }
        }
        if k == 0.0 {
            // Pair 0 has y = 1: its loser (the second) gets no push.
            assert_eq!(g2[0], 0.0);
            assert!(g1[0] < 0.0);
        }
    }
}

/// Both prior scalings equal the independent numbers (the clamp at mean + 3 sd included).
#[test]
fn prior_scalings_match_their_definitions() {
    let v = vectors();
    let pairs = |x: &Value| -> Vec<(f64, f64)> {
        x.as_array()
            .unwrap()
            .iter()
            .map(|p| (p[0].as_f64().unwrap(), p[1].as_f64().unwrap()))
            .collect()
    };
    let fitted = pairs(&v["fitted_priors"]);
    let r = flat(&v["range"]);
    let flat_pairs =
        |p: Vec<(f64, f64)>| -> Vec<f64> { p.into_iter().flat_map(|(a, b)| [a, b]).collect() };
    let got = PriorScaling::Range { lo: r[0], hi: r[1] }.apply(&fitted);
    assert_close(
        &flat_pairs(got),
        &flat_pairs(pairs(&v["scaled_range"])),
        1e-12,
        "range",
    );
    let got = PriorScaling::Total(v["total"].as_f64().unwrap()).apply(&fitted);
    assert_close(
        &flat_pairs(got),
        &flat_pairs(pairs(&v["scaled_total"])),
        1e-12,
        "total",
    );
    assert_eq!(PriorScaling::None.apply(&fitted), fitted);
}

/// The Diff-UAPA objective summed over the pairs, from per-window differences `d`.
fn uapa_total(v: &Value, dd: Tensor<2>, d: &Device) -> Tensor<1> {
    let w = t2(&v["weights"], d);
    let a = diffusion_advantage(dd, w, v["scale"].as_f64().unwrap() as f32);
    let y = t1(&flat(&v["y"]), d);
    let (f, s) = pair_sides(v, a.clone(), d);
    let mle = mle_loss(f, s, y);
    let prior = prior_loss(
        a.clone(),
        a.mean(),
        t1(&flat(&v["alpha_tau"]), d),
        t1(&flat(&v["beta_tau"]), d),
    );
    let (pf, ps) = pair_sides(v, prior, d);
    (mle + pf + ps).sum()
}

/// ∂(Diff-UAPA)/∂d by autodiff (through Ā = mean A, whose own dependence on d counts) equals
/// a central difference in float64.
#[test]
fn diff_uapa_gradient_passes_a_finite_difference_check() {
    let v = vectors();
    let d = Device::flex().autodiff();
    let x = t2(&v["d"], &d).require_grad();
    let g = uapa_total(&v, x.clone(), &d).backward();
    let grad = x
        .grad(&g)
        .unwrap()
        .into_data()
        .convert::<f64>()
        .try_to_vec::<f64>()
        .unwrap();
    let base = flat(&v["d"]);
    let plain = Device::flex();
    let eval = |vals: Vec<f64>| {
        let t = Tensor::<2>::from_data(TensorData::new(vals, [4, 5]), (&plain, DType::F64));
        out(uapa_total(&v, t, &plain))[0]
    };
    let h = 1e-5;
    let mut nonzero = 0;
    for j in 0..base.len() {
        let (mut up, mut dn) = (base.clone(), base.clone());
        up[j] += h;
        dn[j] -= h;
        let fd = (eval(up) - eval(dn)) / (2.0 * h);
        assert!(
            (fd - grad[j]).abs() < 1e-5 * fd.abs().max(1.0),
            "d[{j}]: autodiff {} vs difference {fd}",
            grad[j]
        );
        nonzero += (fd.abs() > 1e-8) as usize;
    }
    // Padded windows (segment 3, windows 3 and 4) carry no gradient; all others do.
    assert_eq!(nonzero, base.len() - 2);
    assert_eq!((grad[18], grad[19]), (0.0, 0.0));
}

/// Ā by the moving average: the first batch initialises it, later ones blend with ρ, and
/// on a stream of random batches it lands near the set's mean with less spread than one
/// batch mean.
#[test]
fn abar_estimator_tracks_the_set_mean() {
    use rand::{RngExt, SeedableRng};
    let d = Device::flex();
    let mut e = AbarEstimator::new(AbarMode::Ema, 0.25);
    let b = |v: &[f64]| t1(v, &d);
    assert_close(
        &out(e.estimate(b(&[1.0, 3.0]))),
        &[2.0],
        1e-12,
        "first batch",
    );
    // 0.25·mean(4, 8) + 0.75·2 = 3.0; the stored mean becomes 3.0 too.
    assert_close(
        &out(e.estimate(b(&[4.0, 8.0]))),
        &[3.0],
        1e-12,
        "second batch",
    );
    assert_eq!(e.value(), Some(3.0));
    assert_close(
        &out(AbarEstimator::new(AbarMode::Sum, 0.1).estimate(b(&[1.0, 2.0]))),
        &[3.0],
        1e-12,
        "sum",
    );
    // A fixed "preference set" of 1000 advantages, batches of 16 drawn at random.
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let set: Vec<f64> = (0..1000)
        .map(|i| (i as f64 * 0.37).sin() * 3.0 + 1.0)
        .collect();
    let truth = set.iter().sum::<f64>() / set.len() as f64;
    let mut e = AbarEstimator::new(AbarMode::Ema, 0.05);
    let (mut ema_err, mut batch_err, mut k) = (0.0, 0.0, 0);
    for step in 0..2000 {
        let batch: Vec<f64> = (0..16)
            .map(|_| set[rng.random_range(0..set.len())])
            .collect();
        let bm = batch.iter().sum::<f64>() / 16.0;
        let est = out(e.estimate(b(&batch)))[0];
        if step >= 200 {
            ema_err += (est - truth).powi(2);
            batch_err += (bm - truth).powi(2);
            k += 1;
        }
    }
    let (ema_rmse, batch_rmse) = ((ema_err / k as f64).sqrt(), (batch_err / k as f64).sqrt());
    assert!(
        ema_rmse < 0.4 * batch_rmse,
        "EMA rmse {ema_rmse} vs batch {batch_rmse}"
    );
    assert!(
        (e.value().unwrap() - truth).abs() < 0.25,
        "{:?} vs {truth}",
        e.value()
    );
}
