//! The FiLM MLP ε-network (`net = "film-mlp"`): the small, fast net whose every block sees
//! the condition, where [`super::mlp`] sees it once at its input.
//!
//! The condition c is Chi et al.'s global condition: the diffusion-step encoder's output
//! ([`StepEncoder`], width `emb_dim`) concatenated with the flattened observation window
//! (To · O). The noisy chunk is flattened and embedded by a Linear to `hidden` units, then
//! passes `blocks` residual blocks, each the one-dimensional analogue of Chi et al.'s
//! `ConditionalResidualBlock1D` with a Linear for each convolution and LayerNorm for
//! GroupNorm:
//!
//! h = Mish(LN(W₁x)); h = scale(c) · h + bias(c); x ← x + Mish(LN(W₂h)),
//!
//! and a final Linear maps back to H · A. This design is ours (diffusion_policy has no MLP
//! ε-net); it keeps the U-Net's conditioning in a net that costs a few GEMMs a call.

use super::activation::mish;
use super::layers::{Film, StepEncoder};
use burn::config::Config;
use burn::module::Module;
use burn::nn::{LayerNorm, LayerNormConfig, Linear, LinearConfig};
use burn::tensor::{Device, Tensor};

/// Settings of [`EpsFilmMlp`].
#[derive(Config, Debug, PartialEq)]
pub struct EpsFilmMlpConfig {
    /// Action width A.
    pub act_dim: usize,
    /// Action chunk length H.
    pub horizon: usize,
    /// Observation width O.
    pub obs_dim: usize,
    /// Observation steps To used as conditioning.
    pub obs_steps: usize,
    /// Hidden width of the residual stream.
    #[config(default = 256)]
    pub hidden: usize,
    /// Residual blocks.
    #[config(default = 3)]
    pub blocks: usize,
    /// Width of the diffusion-step encoder.
    #[config(default = 128)]
    pub emb_dim: usize,
}

/// One FiLM-conditioned residual block.
#[derive(Module, Debug)]
pub struct FilmBlock {
    first: Linear,
    first_norm: LayerNorm,
    film: Film,
    second: Linear,
    second_norm: LayerNorm,
}

impl FilmBlock {
    fn new(width: usize, cond_dim: usize, device: &Device) -> Self {
        FilmBlock {
            first: LinearConfig::new(width, width).init(device),
            first_norm: LayerNormConfig::new(width).init(device),
            film: Film::new(cond_dim, width, device),
            second: LinearConfig::new(width, width).init(device),
            second_norm: LayerNormConfig::new(width).init(device),
        }
    }

    /// Shapes: `x` `[B, W]`, `cond` `[B, C]` → `[B, W]`.
    pub fn forward(&self, x: Tensor<2>, cond: Tensor<2>) -> Tensor<2> {
        let h = mish(self.first_norm.forward(self.first.forward(x.clone())));
        let (scale, bias) = self.film.scale_bias(cond);
        let h = h * scale + bias;
        x + mish(self.second_norm.forward(self.second.forward(h)))
    }
}

/// An ε-prediction residual MLP with FiLM conditioning in every block.
#[derive(Module, Debug)]
pub struct EpsFilmMlp {
    step: StepEncoder,
    input: Linear,
    blocks: Vec<FilmBlock>,
    out: Linear,
    horizon: usize,
    act_dim: usize,
}

impl EpsFilmMlpConfig {
    /// Builds the network on `device` from the backend's current RNG state (see
    /// [`super::net::EpsNetConfig::init_seeded`] for reproducible weights).
    pub fn init(&self, device: &Device) -> EpsFilmMlp {
        let cond_dim = self.emb_dim + self.obs_steps * self.obs_dim;
        let chunk = self.horizon * self.act_dim;
        EpsFilmMlp {
            step: StepEncoder::new(self.emb_dim, device),
            input: LinearConfig::new(chunk, self.hidden).init(device),
            blocks: (0..self.blocks)
                .map(|_| FilmBlock::new(self.hidden, cond_dim, device))
                .collect(),
            out: LinearConfig::new(self.hidden, chunk).init(device),
            horizon: self.horizon,
            act_dim: self.act_dim,
        }
    }
}

impl EpsFilmMlp {
    /// Predicts the noise (or x₀, with `prediction = "sample"`).
    ///
    /// Shapes: `noisy` `[B, H, A]`, `t` B diffusion steps, `cond` `[B, To, O]` → `[B, H, A]`.
    pub fn forward(&self, noisy: Tensor<3>, t: &[usize], cond: Tensor<3>) -> Tensor<3> {
        let [b, h, a] = noisy.dims();
        let c = self.step.global_cond(t, cond);
        let mut x = self.input.forward(noisy.reshape([b, h * a]));
        for block in &self.blocks {
            x = block.forward(x, c.clone());
        }
        self.out.forward(x).reshape([b, self.horizon, self.act_dim])
    }
}
