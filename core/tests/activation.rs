//! The one-exponential Mish against x·tanh(ln(1 + eˣ)) evaluated in f64 by the standard
//! library (a different formula: the tanh of the softplus, not the ratio), and its gradient
//! against central differences.

use burn::tensor::{DType, Device, Tensor, TensorData};
use uapa_core::policy::activation::mish;

const XS: [f64; 13] = [
    -60.0, -30.0, -12.0, -3.5, -1.0, -0.25, 0.0, 0.3, 1.0, 4.0, 19.5, 25.0, 80.0,
];

fn reference(x: f64) -> f64 {
    // ln(1 + eˣ) without overflow: max(x, 0) + ln(1 + e^−|x|).
    let softplus = x.max(0.0) + (-x.abs()).exp().ln_1p();
    x * softplus.tanh()
}

fn values(t: Tensor<1>) -> Vec<f64> {
    t.into_data().convert::<f64>().try_to_vec::<f64>().unwrap()
}

#[test]
fn mish_matches_tanh_of_softplus_in_f32_and_f64() {
    let d = Device::flex();
    for dtype in [DType::F32, DType::F64] {
        let x = Tensor::<1>::from_data(TensorData::new(XS.to_vec(), [XS.len()]), (&d, dtype));
        let got = values(mish(x));
        // Relative: f32 rounding (a few ulps), f64 to the formulas' agreement.
        let tol = if dtype == DType::F32 { 1e-6 } else { 1e-13 };
        for (i, (&x, g)) in XS.iter().zip(&got).enumerate() {
            let want = reference(x);
            assert!(
                (g - want).abs() <= tol * want.abs() + 1e-30,
                "{dtype:?} mish({x}) = {g}, want {want} (case {i})"
            );
            assert!(g.is_finite(), "mish({x}) not finite");
        }
    }
    // Large inputs are the identity, very negative ones vanish like x·eˣ.
    assert_eq!(reference(80.0), 80.0);
    assert!((reference(-30.0) / (-30.0 * (-30.0f64).exp()) - 1.0).abs() < 1e-12);
}

#[test]
fn mish_gradient_passes_a_finite_difference_check() {
    let d = Device::flex().autodiff();
    let x = Tensor::<1>::from_data(TensorData::new(XS.to_vec(), [XS.len()]), (&d, DType::F64))
        .require_grad();
    let g = mish(x.clone()).sum().backward();
    let grad = values(x.grad(&g).unwrap());
    let h = 1e-6;
    for (i, &x) in XS.iter().enumerate() {
        let fd = (reference(x + h) - reference(x - h)) / (2.0 * h);
        assert!(
            (fd - grad[i]).abs() < 1e-7 * fd.abs().max(1.0),
            "mish'({x}): autodiff {} vs difference {fd}",
            grad[i]
        );
    }
    // mish'(0) = tanh(ln 2) = 0.6 exactly.
    assert!((grad[6] - 0.6).abs() < 1e-12);
}
