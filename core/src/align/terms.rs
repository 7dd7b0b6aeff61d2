//! The loss terms of an alignment step, assembled from a forward pass over a batch of segment
//! pairs (the likelihood, the prior, the BC term, each weighted as it enters the total), and
//! what one step reports. Used by [`super::train`]; imports only the loss functions.

use burn::tensor::{Device, Int, Tensor, TensorData};

use super::instruments::GradNorms;
use super::loss::{mle_loss_weighted, prior_loss, AbarEstimator};
use super::method::AlignConfig;

/// The loss terms of one step (means over the batch's pairs).
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct Terms {
    /// The optimised total.
    pub total: f64,
    /// The preference likelihood term (Eq. 11).
    pub mle: f64,
    /// The prior terms of winner and loser (Eq. 15), before the weight; 0 when unused.
    pub prior: f64,
    /// The BC / forward-KL term, before its weight; 0 when unused.
    pub bc: f64,
    /// The Ā estimate used.
    pub abar: f64,
    /// Mean |A| over the batch's segments.
    pub mean_abs_advantage: f64,
    /// Share of the batch's pairs the likelihood has saturated: σ(|A₁ − A₂|) > 0.95, where
    /// its gradient has all but vanished (an instrument of issue 21).
    #[serde(default)]
    pub saturated: f64,
    /// Gradient norm of each term on θ, on the steps they are measured
    /// ([`Aligner::grad_norms_every`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub grad_norms: Option<GradNorms>,
}

/// Training produced a non-finite number.
#[derive(Debug, thiserror::Error)]
#[error("alignment diverged in round {round} at step {step}: the {term} term is {value}; lower `lr` or `alpha`")]
pub struct NonFinite {
    /// Round.
    pub round: usize,
    /// Step in the round.
    pub step: usize,
    /// Which term.
    pub term: &'static str,
    /// Its value.
    pub value: f64,
}

/// What a forward pass over a batch of segments gives.
pub(super) struct Forward {
    /// A(τ) per segment `[N]`.
    pub(super) a: Tensor<1>,
    /// Mean ε-prediction error (or negative log-likelihood) of θ per element of the valid
    /// windows: the BC / forward-KL term `[1]`.
    pub(super) bc: Tensor<1>,
}

/// A step's loss terms as they enter the total: the likelihood, λ·prior, w·BC (`None` when
/// the method does not use the term).
pub(super) struct Parts {
    pub(super) mle: Tensor<1>,
    pub(super) prior: Option<Tensor<1>>,
    pub(super) bc: Option<Tensor<1>>,
}

impl Parts {
    /// The optimised total: likelihood + λ·prior + w·BC, in that order.
    pub(super) fn total(self) -> Tensor<1> {
        let mut total = self.mle;
        if let Some(p) = self.prior {
            total = total + p;
        }
        if let Some(bc) = self.bc {
            total = total + bc;
        }
        total
    }
}

/// The loss terms of a batch from its forward pass `f` (pairs `picked`, segments `segs`:
/// the firsts then the seconds), updating the running Ā; with their unweighted values.
pub(super) fn losses(
    cfg: &AlignConfig,
    abar_est: &mut AbarEstimator,
    priors: &[(f32, f32)],
    f: Forward,
    picked: &[(usize, usize, f32)],
    segs: &[usize],
    device: &Device,
) -> (Parts, Terms) {
    let b = picked.len();
    let first = index(0..b, device);
    let second = index(b..2 * b, device);
    let y: Vec<f32> = picked.iter().map(|p| p.2).collect();
    let y = Tensor::<1>::from_data(TensorData::new(y, [b]), device);
    let (a1, a2) = (f.a.clone().select(0, first), f.a.clone().select(0, second));
    let gaps: Vec<f32> = (a1.clone() - a2.clone())
        .into_data()
        .try_to_vec()
        .expect("f32 advantages");
    let mle = mle_loss_weighted(a1, a2, y, cfg.loser_weight as f32).mean();
    let mut terms = Terms {
        mle: scalar(&mle),
        mean_abs_advantage: scalar(&f.a.clone().abs().mean()),
        saturated: saturated_share(&gaps),
        ..Terms::default()
    };
    let mut parts = Parts {
        mle,
        prior: None,
        bc: None,
    };
    if cfg.method.uses_prior() {
        let abar = abar_est.estimate(f.a.clone());
        terms.abar = scalar(&abar);
        let (al, be): (Vec<f32>, Vec<f32>) = segs.iter().map(|&s| priors[s]).unzip();
        let n = segs.len();
        let al = Tensor::<1>::from_data(TensorData::new(al, [n]), device);
        let be = Tensor::<1>::from_data(TensorData::new(be, [n]), device);
        // Per pair: prior(first) + prior(second) = 2 × the mean over the 2B segments.
        let prior = prior_loss(f.a, abar, al, be).mean() * 2.0;
        terms.prior = scalar(&prior);
        parts.prior = Some(prior * cfg.prior_weight as f32);
    }
    let bc_w = if cfg.method == super::method::Method::Fkpd {
        cfg.fkpd_weight + cfg.bc_weight
    } else {
        cfg.bc_weight
    };
    if bc_w > 0.0 {
        terms.bc = scalar(&f.bc);
        parts.bc = Some(f.bc * bc_w as f32);
    }
    (parts, terms)
}

pub(super) fn index(r: std::ops::Range<usize>, device: &Device) -> Tensor<1, Int> {
    let v: Vec<i64> = r.map(|i| i as i64).collect();
    let n = v.len();
    Tensor::from_data(TensorData::new(v, [n]), device)
}

pub(super) fn scalar(t: &Tensor<1>) -> f64 {
    t.clone().into_scalar::<f32>() as f64
}

/// σ(x) > 0.95 exactly when x > ln 19.
const SATURATED_GAP: f64 = 2.944_438_979_166_440_5;

/// The share of advantage gaps `d` (A₁ − A₂ per pair) whose |d| exceeds ln 19, i.e. whose
/// preference probability σ(|d|) is above 0.95.
pub fn saturated_share(d: &[f32]) -> f64 {
    let n = d
        .iter()
        .filter(|x| (x.abs() as f64) > SATURATED_GAP)
        .count();
    n as f64 / d.len().max(1) as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn saturation_starts_at_ln_19() {
        // σ(ln 19) = 19 / 20 = 0.95 by hand; statrs-free check of the constant.
        assert!((1.0 / (1.0 + (-SATURATED_GAP).exp()) - 0.95).abs() < 1e-15);
        assert_eq!(saturated_share(&[0.0, 2.9, -3.0, 10.0]), 0.5);
        assert_eq!(saturated_share(&[]), 0.0);
    }
}
