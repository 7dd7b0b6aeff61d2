//! The Beta prior model f_ξ (paper §4.3): a transformer encoder over a segment's steps
//! producing (α_τ, β_τ) > 0, trained by the ELBO of Eq. 17 (see [`super::elbo`]).
//!
//! Tokens: a linear embedding of each step's normalised (observation, action) plus a learned
//! position embedding; `layers` pre-norm encoder layers (dropout 0, for exact resumes);
//! a masked mean over the segment's tokens; a linear head; softplus plus `floor`.

use burn::config::Config;
use burn::module::{Module, Param};
use burn::nn::transformer::{
    TransformerEncoder, TransformerEncoderConfig, TransformerEncoderInput,
};
use burn::nn::{Initializer, LayerNorm, LayerNormConfig, Linear, LinearConfig};
use burn::optim::{AdamWConfig, GradientsParams};
use burn::tensor::activation::softplus;
use burn::tensor::{Bool, Device, Tensor, TensorData};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::elbo::elbo;
use crate::policy::segments::SegmentWindows;

/// Settings of [`BetaPriorNet`] (Table 7, D4RL column: width 256, 4 heads, 1 layer).
#[derive(Config, Debug, PartialEq)]
pub struct BetaPriorConfig {
    /// Step feature width (O + A).
    pub input: usize,
    /// Longest segment the position embedding covers.
    pub max_len: usize,
    /// Token width.
    #[config(default = 256)]
    pub width: usize,
    /// Attention heads.
    #[config(default = 4)]
    pub heads: usize,
    /// Encoder layers.
    #[config(default = 1)]
    pub layers: usize,
    /// Smallest α or β the head can output.
    #[config(default = 0.01)]
    pub floor: f64,
}

/// f_ξ: segment → (α_τ, β_τ).
#[derive(Module, Debug)]
pub struct BetaPriorNet {
    embed: Linear,
    pos: Param<Tensor<3>>,
    encoder: TransformerEncoder,
    norm: LayerNorm,
    head: Linear,
    floor: f64,
}

impl BetaPriorConfig {
    /// Builds the network on `device` from the backend's current RNG state.
    pub fn init(&self, device: &Device) -> BetaPriorNet {
        let d = self.width;
        BetaPriorNet {
            embed: LinearConfig::new(self.input, d).init(device),
            pos: Initializer::Normal {
                mean: 0.0,
                std: 0.02,
            }
            .init([1, self.max_len, d], device),
            encoder: TransformerEncoderConfig::new(d, 4 * d, self.heads, self.layers)
                .with_dropout(0.0)
                .with_norm_first(true)
                .init(device),
            norm: LayerNormConfig::new(d).init(device),
            head: LinearConfig::new(d, 2).init(device),
            floor: self.floor,
        }
    }

    /// Builds the network with weights drawn from `seed`, reproducibly.
    pub fn init_seeded(&self, device: &Device, seed: u64) -> BetaPriorNet {
        crate::policy::layers::init_seeded(device, seed, || self.init(device))
    }
}

impl BetaPriorNet {
    /// (α, β) per segment.
    ///
    /// Shapes: `steps` `[B, L, O + A]` (zero-padded), `lens` B lengths (1 ≤ len ≤ L ≤
    /// `max_len`) → (`[B]`, `[B]`).
    pub fn forward(&self, steps: Tensor<3>, lens: &[usize]) -> (Tensor<1>, Tensor<1>) {
        let [b, l, _] = steps.dims();
        let device = steps.device();
        let pos = self.pos.val().slice([0..1, 0..l]);
        let x = self.embed.forward(steps) + pos;
        let pad: Vec<bool> = lens
            .iter()
            .flat_map(|&n| (0..l).map(move |t| t >= n))
            .collect();
        let pad = Tensor::<2, Bool>::from_data(TensorData::new(pad, [b, l]), &device);
        let y = self
            .encoder
            .forward(TransformerEncoderInput::new(x).mask_pad(pad.clone()));
        let y = self.norm.forward(y);
        // Masked mean over tokens: [B, d].
        let keep = pad.bool_not().float().reshape([b, l, 1]);
        let n: Vec<f32> = lens.iter().map(|&n| n as f32).collect();
        let n = Tensor::<2>::from_data(TensorData::new(n, [b, 1]), &device);
        let pooled = (y * keep)
            .sum_dim(1)
            .reshape([b, self.embed.weight.dims()[1]])
            / n;
        let out = softplus(self.head.forward(pooled), 1.0) + self.floor as f32;
        let alpha = out.clone().slice([0..b, 0..1]).reshape([b]);
        let beta = out.slice([0..b, 1..2]).reshape([b]);
        (alpha, beta)
    }
}

/// Settings of ELBO training (Table 7, D4RL: lr 3e-5, batch 64; α0 = β0 = 1).
#[derive(Config, Debug, PartialEq)]
pub struct PriorTrainConfig {
    /// Optimiser steps.
    #[config(default = 300)]
    pub steps: usize,
    /// Segments per batch.
    #[config(default = 64)]
    pub batch: usize,
    /// Learning rate (AdamW, constant).
    #[config(default = 1e-3)]
    pub lr: f64,
    /// Prior Beta(α0, β0).
    #[config(default = 1.0)]
    pub a0: f64,
    /// See `a0`.
    #[config(default = 1.0)]
    pub b0: f64,
    /// Seed of weights and batches.
    #[config(default = 42)]
    pub seed: u64,
}

/// Trains f_ξ to maximise the mean ELBO of the segments with votes (won, lost per segment),
/// starting from `net` (fresh, or the previous round's for the -I variant). Returns the
/// trained net (plain device) and the loss (−ELBO) per step.
pub fn train_prior(
    net: BetaPriorNet,
    data: &SegmentWindows,
    won: &[f64],
    lost: &[f64],
    cfg: &PriorTrainConfig,
) -> (BetaPriorNet, Vec<f32>) {
    let device = crate::policy::backend::train_device();
    let mut model = net.train();
    let voted: Vec<usize> = (0..data.segments)
        .filter(|&s| won[s] + lost[s] > 0.0)
        .collect();
    let mut losses = Vec::with_capacity(cfg.steps);
    if voted.is_empty() {
        return (model.valid(), losses);
    }
    let mut opt = AdamWConfig::new().with_weight_decay(0.0).init();
    for step in 0..cfg.steps {
        let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed ^ 0xE1B0 ^ (step as u64) << 20);
        let ids: Vec<usize> = (0..cfg.batch.min(voted.len()))
            .map(|_| voted[rng.random_range(0..voted.len())])
            .collect();
        let (x, lens) = steps_batch(data, &ids, &device);
        let (a, b) = model.forward(x, &lens);
        let w = vec_tensor(ids.iter().map(|&s| won[s] as f32).collect(), &device);
        let l = vec_tensor(ids.iter().map(|&s| lost[s] as f32).collect(), &device);
        let loss = elbo(a, b, w, l, cfg.a0 as f32, cfg.b0 as f32).mean().neg();
        losses.push(loss.clone().into_scalar::<f32>());
        let g = GradientsParams::from_grads(loss.backward(), &model);
        model = opt.step(cfg.lr, model, g);
    }
    (model.valid(), losses)
}

/// (α, β) of every segment, in batches.
pub fn predict_prior(net: &BetaPriorNet, data: &SegmentWindows) -> Vec<(f64, f64)> {
    let device = crate::policy::backend::device();
    let mut out = Vec::with_capacity(data.segments);
    let ids: Vec<usize> = (0..data.segments).collect();
    for chunk in ids.chunks(256) {
        let (x, lens) = steps_batch(data, chunk, &device);
        let (a, b) = net.forward(x, &lens);
        let a: Vec<f32> = a.into_data().try_to_vec().expect("f32");
        let b: Vec<f32> = b.into_data().try_to_vec().expect("f32");
        out.extend(a.iter().zip(&b).map(|(&x, &y)| (x as f64, y as f64)));
    }
    out
}

fn vec_tensor(v: Vec<f32>, device: &Device) -> Tensor<1> {
    let n = v.len();
    Tensor::from_data(TensorData::new(v, [n]), device)
}

/// The step features of segments `ids`, cut to their longest length.
///
/// Shapes: → (`[B, L, O + A]`, B lengths).
fn steps_batch(data: &SegmentWindows, ids: &[usize], device: &Device) -> (Tensor<3>, Vec<usize>) {
    let f = data.obs_dim + data.act_dim;
    let lens: Vec<usize> = ids.iter().map(|&s| data.lens[s]).collect();
    let l = lens.iter().copied().max().unwrap_or(1);
    let mut v = Vec::with_capacity(ids.len() * l * f);
    for &s in ids {
        let base = s * data.max_len * f;
        v.extend_from_slice(&data.steps[base..base + l * f]);
    }
    (
        Tensor::from_data(TensorData::new(v, [ids.len(), l, f]), device),
        lens,
    )
}
