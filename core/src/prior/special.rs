//! Differentiable log-gamma and digamma on burn tensors (burn has neither).
//!
//! Both shift the argument up by 6 with the recurrences
//! lnΓ(x) = lnΓ(x + 6) − ln(x(x+1)…(x+5)) and ψ(x) = ψ(x + 6) − Σ_{k<6} 1/(x + k),
//! then use the asymptotic series at z = x + 6 ≥ 6:
//! lnΓ(z) ≈ (z − ½)ln z − z + ½ln 2π + 1/(12z) − 1/(360z³) + 1/(1260z⁵) − 1/(1680z⁷),
//! ψ(z) ≈ ln z − 1/(2z) − 1/(12z²) + 1/(120z⁴) − 1/(252z⁶) + 1/(240z⁸).
//! Built from elementary tensor operations, so autodiff differentiates them (ψ is the
//! derivative of lnΓ, and ψ′ comes out of autodiff on ψ). Valid for x > 0.

use burn::tensor::Tensor;

const SHIFT: usize = 6;

/// ln Γ(x), elementwise, for x > 0.
pub fn lgamma<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    let mut prod = x.clone();
    for k in 1..SHIFT {
        prod = prod * (x.clone() + k as f32);
    }
    let z = x + SHIFT as f32;
    let zi = z.clone().recip();
    let zi2 = zi.clone() * zi.clone();
    // 1/(12z) − 1/(360z³) + 1/(1260z⁵) − 1/(1680z⁷), by Horner in 1/z².
    let series = zi.clone()
        * ((((zi2.clone() * (-1.0 / 1680.0) + 1.0 / 1260.0) * zi2.clone()) - 1.0 / 360.0) * zi2
            + 1.0 / 12.0);
    let half_ln_2pi = 0.5 * (2.0 * std::f32::consts::PI).ln();
    (z.clone() - 0.5) * z.clone().log() - z + half_ln_2pi + series - prod.log()
}

/// ψ(x) = d ln Γ(x)/dx, elementwise, for x > 0.
pub fn digamma<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    let mut corr = x.clone().recip();
    for k in 1..SHIFT {
        corr = corr + (x.clone() + k as f32).recip();
    }
    let z = x + SHIFT as f32;
    let zi = z.clone().recip();
    let zi2 = zi.clone() * zi.clone();
    // 1/(12z²) − 1/(120z⁴) + 1/(252z⁶) − 1/(240z⁸), by Horner in 1/z².
    let tail = zi2.clone()
        * ((((zi2.clone() * (-1.0 / 240.0) + 1.0 / 252.0) * zi2.clone()) - 1.0 / 120.0) * zi2
            + 1.0 / 12.0);
    z.log() - zi * 0.5 - tail - corr
}
