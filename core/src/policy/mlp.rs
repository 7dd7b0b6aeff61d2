//! The small MLP ε-network for quick presets: the noisy action chunk, the observation
//! context and a sinusoidal diffusion-step embedding are concatenated and passed through
//! `layers` hidden layers of `hidden` units with Mish activations.

use super::activation::mish;
use super::layers::step_embedding;
use burn::config::Config;
use burn::module::Module;
use burn::nn::{Linear, LinearConfig};
use burn::tensor::{Device, Tensor};

/// Settings of [`EpsMlp`].
#[derive(Config, Debug, PartialEq)]
pub struct EpsMlpConfig {
    /// Action width A.
    pub act_dim: usize,
    /// Action chunk length H.
    pub horizon: usize,
    /// Observation width O.
    pub obs_dim: usize,
    /// Observation steps To used as conditioning.
    pub obs_steps: usize,
    /// Hidden width.
    #[config(default = 256)]
    pub hidden: usize,
    /// Hidden layers.
    #[config(default = 3)]
    pub layers: usize,
    /// Width of the diffusion-step embedding.
    #[config(default = 64)]
    pub emb_dim: usize,
}

/// An ε-prediction MLP.
#[derive(Module, Debug)]
pub struct EpsMlp {
    hidden: Vec<Linear>,
    out: Linear,
    emb_dim: usize,
    horizon: usize,
    act_dim: usize,
}

impl EpsMlpConfig {
    /// Builds the network with weights drawn from `seed`, reproducibly.
    pub fn init_seeded(&self, device: &Device, seed: u64) -> EpsMlp {
        super::layers::init_seeded(device, seed, || self.init(device))
    }

    /// Builds the network on `device` from the backend's current RNG state (see
    /// [`EpsMlpConfig::init_seeded`] for reproducible weights).
    pub fn init(&self, device: &Device) -> EpsMlp {
        let input =
            self.horizon * self.act_dim + self.obs_steps * self.obs_dim + 2 * (self.emb_dim / 2);
        let mut hidden = Vec::with_capacity(self.layers);
        let mut d = input;
        for _ in 0..self.layers {
            hidden.push(LinearConfig::new(d, self.hidden).init(device));
            d = self.hidden;
        }
        EpsMlp {
            hidden,
            out: LinearConfig::new(d, self.horizon * self.act_dim).init(device),
            emb_dim: self.emb_dim,
            horizon: self.horizon,
            act_dim: self.act_dim,
        }
    }
}

impl EpsMlp {
    /// Predicts the noise.
    ///
    /// Shapes: `noisy` `[B, H, A]`, `t` B diffusion steps, `cond` `[B, To, O]` → `[B, H, A]`.
    pub fn forward(&self, noisy: Tensor<3>, t: &[usize], cond: Tensor<3>) -> Tensor<3> {
        let [b, h, a] = noisy.dims();
        let device = noisy.device();
        let [_, to, o] = cond.dims();
        let emb = step_embedding(t, self.emb_dim, &device);
        let mut x = Tensor::cat(
            vec![noisy.reshape([b, h * a]), cond.reshape([b, to * o]), emb],
            1,
        );
        for l in &self.hidden {
            x = mish(l.forward(x));
        }
        self.out.forward(x).reshape([b, self.horizon, self.act_dim])
    }
}
