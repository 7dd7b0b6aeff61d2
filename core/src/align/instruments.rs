//! Instruments of an alignment step (issue 21): the gradient norm on θ of each loss term as
//! it enters the total (the likelihood, λ·prior, w·BC), to see which term drives the update.
//! Each needs its own backward pass, so [`Aligner::grad_norms_every`] sets how often they
//! are measured (the step's own update uses the total only and is unchanged).
//!
//! [`Aligner::grad_norms_every`]: super::train::Aligner::grad_norms_every

use burn::module::{Module, ModuleVisitor, Param};
use burn::optim::GradientsParams;
use burn::tensor::Tensor;

/// Steps between two measurements within a round: every fifth metrics row (rows are
/// written every 5 steps), at ~12 % more compute per round.
pub const GRAD_NORMS_EVERY: usize = 25;

/// Gradient norms ‖∇_θ term‖₂ of one step; 0 for a term the method does not use.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct GradNorms {
    /// The preference likelihood (Eq. 11).
    pub mle: f64,
    /// The prior terms times `prior_weight` (Eq. 15–16).
    pub prior: f64,
    /// The BC / forward-KL term times its weight.
    pub bc: f64,
}

impl GradNorms {
    /// ‖∇ prior‖ / ‖∇ MLE‖ (NaN when the likelihood's gradient is 0).
    pub fn prior_over_mle(&self) -> f64 {
        self.prior / self.mle
    }

    /// ‖∇ BC‖ / ‖∇ MLE‖ (NaN when the likelihood's gradient is 0).
    pub fn bc_over_mle(&self) -> f64 {
        self.bc / self.mle
    }
}

struct SquaredNorm<'a> {
    grads: &'a GradientsParams,
    sum: f64,
}

impl ModuleVisitor for SquaredNorm<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        if let Some(g) = self.grads.get::<D>(param.id) {
            self.sum += g.powf_scalar(2.0).sum().into_scalar::<f32>() as f64;
        }
    }
}

/// ‖g‖₂ over every float parameter of `module` that has a gradient in `grads`.
pub fn grad_norm<M: Module>(module: &M, grads: &GradientsParams) -> f64 {
    let mut v = SquaredNorm { grads, sum: 0.0 };
    module.visit(&mut v);
    v.sum.sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::nn::LinearConfig;
    use burn::tensor::TensorData;

    #[test]
    fn the_norm_of_a_known_gradient() {
        // y = w·x + b summed: ∂/∂w = x = (1, 2, 2), ∂/∂b = 1, so ‖∇‖ = √(1 + 4 + 4 + 1).
        let device = crate::policy::backend::train_device();
        let lin = LinearConfig::new(3, 1).init(&device);
        let x = Tensor::<2>::from_data(TensorData::new(vec![1.0f32, 2.0, 2.0], [1, 3]), &device);
        let loss = lin.forward(x).sum();
        let g = GradientsParams::from_grads(loss.backward(), &lin);
        assert!((grad_norm(&lin, &g) - 10f64.sqrt()).abs() < 1e-5);
        // Twice the loss, twice the norm; a ratio of the two terms.
        let x = Tensor::<2>::from_data(TensorData::new(vec![1.0f32, 2.0, 2.0], [1, 3]), &device);
        let loss2 = lin.forward(x).sum() * 2.0;
        let g2 = GradientsParams::from_grads(loss2.backward(), &lin);
        let n = GradNorms {
            mle: grad_norm(&lin, &g),
            prior: grad_norm(&lin, &g2),
            bc: 0.0,
        };
        assert!((n.prior_over_mle() - 2.0).abs() < 1e-6);
        assert_eq!(n.bc_over_mle(), 0.0);
    }
}
