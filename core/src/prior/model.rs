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
    /// Tokens a segment gets at most (0: one per step): longer segments are read at every
    /// k-th step, k = ⌈len / max_tokens⌉, as [`predict_prior`] must read them too.
    #[config(default = 0)]
    pub max_tokens: usize,
    /// Shards a step's batch is split into, each forward and backward on its own thread,
    /// gradients summed (`policy/shard.rs`; the alignment's `align.shards`). 1: one thread,
    /// the numbers of fits made before the setting existed.
    #[config(default = 1)]
    pub shards: usize,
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
        let (lv, g) = if cfg.shards.min(ids.len()) > 1 {
            sharded_grads(&model, data, &ids, won, lost, cfg, &device)
        } else {
            let (x, lens) = steps_batch(data, &ids, cfg.max_tokens, &device);
            let (a, b) = model.forward(x, &lens);
            let w = vec_tensor(ids.iter().map(|&s| won[s] as f32).collect(), &device);
            let l = vec_tensor(ids.iter().map(|&s| lost[s] as f32).collect(), &device);
            let loss = elbo(a, b, w, l, cfg.a0 as f32, cfg.b0 as f32).mean().neg();
            let lv = loss.clone().into_scalar::<f32>();
            (lv, GradientsParams::from_grads(loss.backward(), &model))
        };
        losses.push(lv);
        model = opt.step(cfg.lr, model, g);
    }
    (model.valid(), losses)
}

/// The −ELBO (mean over `ids`) and its gradient from `cfg.shards` shards of `ids`: each
/// shard's segments forward and backward on a thread of its own with its own autodiff graph,
/// its −ELBO summed and divided by the whole batch's size, so the shards add up to the
/// unsharded loss (every segment's ELBO is its own; a shard pads to its own longest segment,
/// which the mask makes irrelevant up to float rounding). Tested in
/// `core/tests/prior_model.rs`.
fn sharded_grads(
    model: &BetaPriorNet,
    data: &SegmentWindows,
    ids: &[usize],
    won: &[f64],
    lost: &[f64],
    cfg: &PriorTrainConfig,
    device: &Device,
) -> (f32, GradientsParams) {
    use crate::policy::shard::{fresh, on_threads, shard_ranges, sum_grads};
    let n = ids.len() as f32;
    let jobs: Vec<_> = shard_ranges(ids.len(), cfg.shards)
        .into_iter()
        .map(|r| (fresh(model), &ids[r]))
        .collect();
    let out = on_threads(jobs, |(model, ids)| {
        let (x, lens) = steps_batch(data, ids, cfg.max_tokens, device);
        let (a, b) = model.forward(x, &lens);
        let w = vec_tensor(ids.iter().map(|&s| won[s] as f32).collect(), device);
        let l = vec_tensor(ids.iter().map(|&s| lost[s] as f32).collect(), device);
        let loss = elbo(a, b, w, l, cfg.a0 as f32, cfg.b0 as f32).sum().neg() / n;
        let lv = loss.clone().into_scalar::<f32>();
        (lv, GradientsParams::from_grads(loss.backward(), &model))
    });
    let (lvs, grads): (Vec<f32>, Vec<GradientsParams>) = out.into_iter().unzip();
    (lvs.iter().sum(), sum_grads(model, grads))
}

/// (α, β) of every segment, in batches, each read with at most `max_tokens` tokens (0: one
/// per step; the value the net was trained with).
pub fn predict_prior(
    net: &BetaPriorNet,
    data: &SegmentWindows,
    max_tokens: usize,
) -> Vec<(f64, f64)> {
    let device = crate::policy::backend::device();
    let mut out = Vec::with_capacity(data.segments);
    let ids: Vec<usize> = (0..data.segments).collect();
    for chunk in ids.chunks(256) {
        let (x, lens) = steps_batch(data, chunk, max_tokens, &device);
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

/// Every how many steps a segment of `len` steps is read to fit `max_tokens` (0: all).
pub fn token_stride(len: usize, max_tokens: usize) -> usize {
    if max_tokens == 0 || len <= max_tokens {
        1
    } else {
        len.div_ceil(max_tokens)
    }
}

/// The step features of segments `ids` (each read at its [`token_stride`]), zero-padded to
/// the longest; a segment's tokens never depend on the batch it is in.
///
/// Shapes: → (`[B, L, O + A]`, B token counts).
fn steps_batch(
    data: &SegmentWindows,
    ids: &[usize],
    max_tokens: usize,
    device: &Device,
) -> (Tensor<3>, Vec<usize>) {
    let f = data.obs_dim + data.act_dim;
    let strides: Vec<usize> = ids
        .iter()
        .map(|&s| token_stride(data.lens[s], max_tokens))
        .collect();
    let lens: Vec<usize> = ids
        .iter()
        .zip(&strides)
        .map(|(&s, &k)| data.lens[s].div_ceil(k))
        .collect();
    let l = lens.iter().copied().max().unwrap_or(1);
    let mut v = vec![0.0; ids.len() * l * f];
    for (i, (&s, &k)) in ids.iter().zip(&strides).enumerate() {
        let base = s * data.max_len * f;
        for t in 0..lens[i] {
            let src = base + t * k * f;
            v[(i * l + t) * f..(i * l + t + 1) * f].copy_from_slice(&data.steps[src..src + f]);
        }
    }
    (
        Tensor::from_data(TensorData::new(v, [ids.len(), l, f]), device),
        lens,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_token_budget_reads_every_kth_step_whatever_the_batch() {
        assert_eq!(token_stride(100, 0), 1);
        assert_eq!(token_stride(32, 32), 1);
        assert_eq!(token_stride(100, 32), 4); // 25 tokens
        assert_eq!(token_stride(1000, 64), 16); // 63 tokens
                                                // Two segments of 10 and 4 steps, one feature each, the value = the step index.
        let mut steps: Vec<f32> = (0..10).map(|t| t as f32).collect();
        steps.extend((0..10).map(|t| if t < 4 { 100.0 + t as f32 } else { 0.0 }));
        let data = SegmentWindows {
            steps,
            lens: vec![10, 4],
            max_len: 10,
            obs_dim: 1,
            act_dim: 0,
            segments: 2,
            ..SegmentWindows::default()
        };
        let device = crate::policy::backend::device();
        let vals = |ids: &[usize]| -> (Vec<f32>, Vec<usize>) {
            let (x, lens) = steps_batch(&data, ids, 4, &device);
            (x.into_data().try_to_vec().unwrap(), lens)
        };
        // Segment 0 at stride 3: steps 0, 3, 6, 9; segment 1 fits the budget.
        assert_eq!(vals(&[0]), (vec![0.0, 3.0, 6.0, 9.0], vec![4]));
        assert_eq!(
            vals(&[1, 0]),
            (
                vec![100.0, 101.0, 102.0, 103.0, 0.0, 3.0, 6.0, 9.0],
                vec![4, 4]
            )
        );
    }
}
