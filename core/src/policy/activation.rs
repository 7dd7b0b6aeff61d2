//! Mish with one exponential.
//!
//! burn's `activation::mish` is x·tanh(softplus(x)): exp, log1p and tanh per element (three
//! libm calls, each a scalar call on the CPU backend) plus a threshold mask, and autodiff
//! keeps every intermediate for the backward pass. With e = eˣ,
//!
//! tanh(ln(1 + e)) = ((1 + e)² − 1) / ((1 + e)² + 1) = n / (n + 2), n = e·(e + 2),
//!
//! so mish(x) = x·n / (n + 2): one exp and four cheap element-wise ops. x is clamped at 20
//! before the exp (n would overflow f32 near x = 44, giving ∞/∞); for x ≥ 20 the ratio is
//! 1 − 2/(n + 2) with n > e⁴⁰, which is 1 in f32, so the clamp changes no value. For very
//! negative x, n ≈ 2e and mish(x) ≈ x·e, with no cancellation. On the quick MLP ε-net this
//! halves an alignment step on 2 cores (the transcendental calls were 60 % of it).

use burn::tensor::Tensor;

/// mish(x) = x·tanh(softplus(x)), computed as x·n/(n + 2) with n = eˣ(eˣ + 2).
///
/// Shapes: any; element-wise.
pub fn mish<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    let e = x.clone().clamp_max(20.0).exp();
    let n = e.clone() * (e + 2.0);
    x * (n.clone() / (n + 2.0))
}
