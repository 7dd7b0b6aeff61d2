//! The Beta prior's evidence lower bound (paper Eq. 17), in closed form.
//!
//! For a trajectory with w votes won and l lost, q(φ) = Beta(α, β) and prior
//! p(φ) = Beta(α0, β0):
//!
//! ELBO = w·E_q[ln φ] + l·E_q[ln(1 − φ)] − KL(q ‖ p), with
//! E_q[ln φ] = ψ(α) − ψ(α+β), E_q[ln(1 − φ)] = ψ(β) − ψ(α+β) (the loser's Bernoulli
//! likelihood — our reading of the paper's "−E log φ(τ^l)" term), and
//! KL = ln B(α0, β0) − ln B(α, β) + (α − α0)ψ(α) + (β − β0)ψ(β) + (α0 − α + β0 − β)ψ(α+β).
//!
//! Its maximum over (α, β) is exactly the conjugate posterior Beta(α0 + w, β0 + l).

use burn::tensor::Tensor;

use super::special::{digamma, lgamma};

/// ln B(a, b) = lnΓ(a) + lnΓ(b) − lnΓ(a + b), elementwise.
pub fn ln_beta<const D: usize>(a: Tensor<D>, b: Tensor<D>) -> Tensor<D> {
    lgamma(a.clone()) + lgamma(b.clone()) - lgamma(a + b)
}

/// KL(Beta(α, β) ‖ Beta(α0, β0)), elementwise.
pub fn kl_beta<const D: usize>(alpha: Tensor<D>, beta: Tensor<D>, a0: f32, b0: f32) -> Tensor<D> {
    let s = alpha.clone() + beta.clone();
    let lb0 = statrs::function::beta::ln_beta(a0 as f64, b0 as f64) as f32;
    let da = alpha.clone() - a0;
    let db = beta.clone() - b0;
    (ln_beta(alpha.clone(), beta.clone()) * -1.0 + lb0)
        + da.clone() * digamma(alpha)
        + db.clone() * digamma(beta)
        - (da + db) * digamma(s)
}

/// The ELBO per item: w·E[ln φ] + l·E[ln(1 − φ)] − KL, elementwise over items.
pub fn elbo<const D: usize>(
    alpha: Tensor<D>,
    beta: Tensor<D>,
    won: Tensor<D>,
    lost: Tensor<D>,
    a0: f32,
    b0: f32,
) -> Tensor<D> {
    let ds = digamma(alpha.clone() + beta.clone());
    let e_ln_phi = digamma(alpha.clone()) - ds.clone();
    let e_ln_1m = digamma(beta.clone()) - ds;
    won * e_ln_phi + lost * e_ln_1m - kl_beta(alpha, beta, a0, b0)
}
