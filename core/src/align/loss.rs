//! The alignment losses of the paper, on per-window quantities of a batch of segment pairs.
//!
//! A segment τ is cut into W windows (positions s_w, discount γ^{s_w}; padded windows have
//! weight 0). Its implicit advantage (Eq. 12, with the Eq. 11 approximation) is
//!
//! - diffusion policies: A(τ) = −α·I·Σ_w γ^{s_w} (‖ε_w − ε_θ(a^i_w, s_w, i_w)‖² −
//!   ‖ε_w − ε_ref(a^i_w, s_w, i_w)‖²), θ and the reference sharing noise ε_w and step i_w;
//! - likelihood policies (the Gaussian-mixture BET-* baselines, CPL's form):
//!   A(τ) = α·Σ_w γ^{s_w} (log π_θ(a_w | s_w) − log π_ref(a_w | s_w)).
//!
//! On advantages, with y the share of votes for the first segment (ties ½ or dropped):
//!
//! - MLE (Eq. 11, Diff-CPL; with γ = 1 and per-window means, Diffusion-DPO):
//!   −[y·log σ(A₁ − A₂) + (1 − y)·log σ(A₂ − A₁)];
//! - prior (Eq. 15, Prop. 4.1): −log Beta(σ(A(τ) − Ā); α_τ + 1, β_τ + 1) per segment, with
//!   the Beta normaliser included, so the value is exactly a negative log density.

use burn::tensor::activation::softplus;
use burn::tensor::Tensor;

use crate::prior::elbo::ln_beta;

/// log σ(x), stable: −softplus(−x).
pub fn log_sigmoid<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    softplus(x.neg(), 1.0).neg()
}

/// A(τ) of diffusion policies: −`scale`·Σ_w weight_w · d_w with d the per-window error
/// difference (θ minus reference) and `scale` = α·I.
///
/// Shapes: `d`, `weights` `[N, W]` → `[N]`.
pub fn diffusion_advantage(d: Tensor<2>, weights: Tensor<2>, scale: f32) -> Tensor<1> {
    let [n, _] = d.dims();
    (d * weights).sum_dim(1).reshape([n]) * (-scale)
}

/// A(τ) of likelihood policies: `alpha`·Σ_w weight_w · (log π_θ − log π_ref)_w.
///
/// Shapes: `log_ratio`, `weights` `[N, W]` → `[N]`.
pub fn likelihood_advantage(log_ratio: Tensor<2>, weights: Tensor<2>, alpha: f32) -> Tensor<1> {
    let [n, _] = log_ratio.dims();
    (log_ratio * weights).sum_dim(1).reshape([n]) * alpha
}

/// The preference likelihood loss per pair (Eq. 11 with soft labels).
///
/// Shapes: `a_first`, `a_second`, `y` `[P]` → `[P]`.
pub fn mle_loss(a_first: Tensor<1>, a_second: Tensor<1>, y: Tensor<1>) -> Tensor<1> {
    let delta = a_first - a_second;
    let not_y = y.clone().neg() + 1.0;
    (y * log_sigmoid(delta.clone()) + not_y * log_sigmoid(delta.neg())).neg()
}

/// The preference likelihood with the loser's advantage weighted by κ = `loser` (a
/// stability option, not the paper's): −[y·log σ(A₁ − κA₂) + (1 − y)·log σ(A₂ − κA₁)].
/// With κ = 1 it is [`mle_loss`] exactly; with κ = 0 a pair only raises its winner.
///
/// Shapes: `a_first`, `a_second`, `y` `[P]` → `[P]`.
pub fn mle_loss_weighted(
    a_first: Tensor<1>,
    a_second: Tensor<1>,
    y: Tensor<1>,
    loser: f32,
) -> Tensor<1> {
    if loser == 1.0 {
        return mle_loss(a_first, a_second, y);
    }
    let not_y = y.clone().neg() + 1.0;
    let first_wins = a_first.clone() - a_second.clone() * loser;
    let second_wins = a_second - a_first * loser;
    (y * log_sigmoid(first_wins) + not_y * log_sigmoid(second_wins)).neg()
}

/// The prior loss per segment (Eq. 15): −log Beta(σ(A − Ā); α + 1, β + 1).
///
/// Shapes: `a` `[N]`, `abar` `[1]` (broadcast), `alpha`, `beta` `[N]` → `[N]`.
pub fn prior_loss(a: Tensor<1>, abar: Tensor<1>, alpha: Tensor<1>, beta: Tensor<1>) -> Tensor<1> {
    let x = a - abar;
    let log_phi = log_sigmoid(x.clone());
    let log_1m = log_sigmoid(x.neg());
    let norm = ln_beta(alpha.clone() + 1.0, beta.clone() + 1.0);
    (alpha * log_phi + beta * log_1m - norm).neg()
}

/// How Ā, the mean implicit advantage over the preference set (Eq. 13), is estimated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum AbarMode {
    /// An exponential moving average of batch means (detached), blended with the current
    /// batch mean (with gradient): the paper's mean at the cost of one batch.
    #[default]
    Ema,
    /// The current batch mean only.
    Batch,
    /// The public code's choice: the batch *sum*.
    Sum,
}

/// The running estimate of Ā.
///
/// `Ema`: Ā_k = ρ·mean(A_batch) + (1 − ρ)·sg(m_{k−1}), then m_k = ρ·mean(A_batch) +
/// (1 − ρ)·m_{k−1} (values only). The first batch initialises m. Reset at the start of
/// each round (the policy, hence every A(τ), changes between rounds).
#[derive(Debug, Clone)]
pub struct AbarEstimator {
    /// Estimation mode.
    pub mode: AbarMode,
    /// Weight of the newest batch, ρ.
    pub rho: f64,
    mean: Option<f64>,
}

impl AbarEstimator {
    /// A fresh estimator.
    pub fn new(mode: AbarMode, rho: f64) -> Self {
        AbarEstimator {
            mode,
            rho,
            mean: None,
        }
    }

    /// The current value of the running mean, if any batch was seen.
    pub fn value(&self) -> Option<f64> {
        self.mean
    }

    /// [`AbarEstimator::estimate`] on values: Ā for the batch advantages `a` (all segments
    /// of the batch, in any order), updating the average as `estimate` does, and
    /// ∂Ā/∂A_j, the same for every segment j (`sum`: 1; `batch`: 1/N; `ema`: 1/N on a
    /// round's first batch, ρ/N after). The sharded step ([`super::shard`]) needs both
    /// to give each shard the gradient that flows through Ā from the other shards.
    pub fn estimate_values(&mut self, a: &[f32]) -> (f32, f64) {
        let n = a.len().max(1) as f64;
        let sum: f64 = a.iter().map(|&x| x as f64).sum();
        match self.mode {
            AbarMode::Sum => (sum as f32, 1.0),
            AbarMode::Batch => ((sum / n) as f32, 1.0 / n),
            AbarMode::Ema => {
                let m = sum / n;
                let (out, coef) = match self.mean {
                    None => (m as f32, 1.0 / n),
                    Some(prev) => (
                        (m as f32) * self.rho as f32 + ((1.0 - self.rho) * prev) as f32,
                        self.rho / n,
                    ),
                };
                self.mean = Some(match self.mean {
                    None => m,
                    Some(prev) => self.rho * m + (1.0 - self.rho) * prev,
                });
                (out, coef)
            }
        }
    }

    /// Ā for this batch of advantages (all segments of the batch), updating the average.
    ///
    /// Shapes: `a` `[N]` → `[1]`.
    pub fn estimate(&mut self, a: Tensor<1>) -> Tensor<1> {
        match self.mode {
            AbarMode::Sum => a.sum(),
            AbarMode::Batch => a.mean(),
            AbarMode::Ema => {
                let m = a.mean();
                let v = m.clone().into_scalar::<f32>() as f64;
                let out = match self.mean {
                    None => m,
                    Some(prev) => m * self.rho as f32 + ((1.0 - self.rho) * prev) as f32,
                };
                self.mean = Some(match self.mean {
                    None => v,
                    Some(prev) => self.rho * v + (1.0 - self.rho) * prev,
                });
                out
            }
        }
    }
}
