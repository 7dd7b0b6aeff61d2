//! The transformer ε-network with observations as conditioning (Chi et al.'s
//! `TransformerForDiffusion`, "obs-as-cond"): the H noisy actions are the decoder's tokens,
//! and the diffusion step plus the To observations form its memory.
//!
//! - Action tokens: a linear embedding of each action plus a learned position embedding.
//! - Memory: the sinusoidal step embedding as the first token, then one linear embedding per
//!   observation, plus a learned position embedding, passed through a Mish MLP (Chi et al.'s
//!   encoder when it has no attention layers).
//! - `layers` pre-norm decoder layers (GELU feed-forward of width `ff`), causal
//!   self-attention over action tokens; action token t sees the step token and observations
//!   0 … t (Chi et al.'s memory mask); a final layer norm and a linear head.
//!
//! Dropout is 0 by default (`bc.dropout`; Chi et al. use 0.3 on attention for low-dim
//! tasks and 0.1 on embeddings): burn draws dropout masks from its global RNG, so with
//! dropout > 0 a run is reproducible only with `bc.shards = 1` (and `align.shards = 1` for
//! an alignment of such a reference, whose θ keeps the dropout), where the BC trainer and the
//! aligner seed that RNG from the step's seed before each step (several shards draw from it
//! in thread order).

use super::activation::mish;
use burn::config::Config;
use burn::module::{Module, Param};
use burn::nn::transformer::{
    TransformerDecoder, TransformerDecoderConfig, TransformerDecoderInput,
};
use burn::nn::{Initializer, LayerNorm, LayerNormConfig, Linear, LinearConfig};
use burn::tensor::{Bool, Device, Tensor, TensorData};

use super::layers::step_embedding;
use super::tensor_parallel::{DecoderMasks, SplitDecoder, SplitLinear};

/// Settings of [`EpsTransformer`].
#[derive(Config, Debug, PartialEq)]
pub struct EpsTransformerConfig {
    /// Action width A.
    pub act_dim: usize,
    /// Action chunk length H.
    pub horizon: usize,
    /// Observation width O.
    pub obs_dim: usize,
    /// Observation steps To.
    pub obs_steps: usize,
    /// Token width.
    #[config(default = 256)]
    pub width: usize,
    /// Attention heads.
    #[config(default = 4)]
    pub heads: usize,
    /// Decoder layers.
    #[config(default = 8)]
    pub layers: usize,
    /// Feed-forward width (Chi et al.: 4 × width).
    #[config(default = 1024)]
    pub ff: usize,
    /// Dropout of the decoder layers while training (Chi et al.'s low-dim setting: 0.3).
    #[config(default = 0.0)]
    pub dropout: f64,
}

/// An ε-prediction transformer (obs-as-cond).
#[derive(Module, Debug)]
pub struct EpsTransformer {
    act_emb: Linear,
    act_pos: Param<Tensor<3>>,
    obs_emb: Linear,
    cond_pos: Param<Tensor<3>>,
    cond_in: Linear,
    cond_out: Linear,
    decoder: TransformerDecoder,
    norm: LayerNorm,
    head: Linear,
    width: usize,
}

impl EpsTransformerConfig {
    /// Builds the network on `device` from the backend's current RNG state (see
    /// [`super::net::EpsNetConfig::init_seeded`] for reproducible weights).
    pub fn init(&self, device: &Device) -> EpsTransformer {
        let d = self.width;
        let pos = Initializer::Normal {
            mean: 0.0,
            std: 0.02,
        };
        EpsTransformer {
            act_emb: LinearConfig::new(self.act_dim, d).init(device),
            act_pos: pos.init([1, self.horizon, d], device),
            obs_emb: LinearConfig::new(self.obs_dim, d).init(device),
            cond_pos: pos.init([1, 1 + self.obs_steps, d], device),
            cond_in: LinearConfig::new(d, 4 * d).init(device),
            cond_out: LinearConfig::new(4 * d, d).init(device),
            decoder: TransformerDecoderConfig::new(d, self.ff, self.heads, self.layers)
                .with_dropout(self.dropout)
                .with_norm_first(true)
                .init(device),
            norm: LayerNormConfig::new(d).init(device),
            head: LinearConfig::new(d, self.act_dim).init(device),
            width: d,
        }
    }
}

/// Chi et al.'s memory mask, `true` where attention is blocked: action token t may attend
/// to memory token s (0 = diffusion step, 1 … To = observations) only when s ≤ t + 1.
///
/// Shape: `[B, H, 1 + To]`.
pub fn memory_mask(b: usize, h: usize, to: usize, device: &Device) -> Tensor<3, Bool> {
    let s = 1 + to;
    let one: Vec<bool> = (0..h)
        .flat_map(|t| (0..s).map(move |j| j > t + 1))
        .collect();
    let v: Vec<bool> = (0..b).flat_map(|_| one.iter().copied()).collect();
    Tensor::from_data(TensorData::new(v, [b, h, s]), device)
}

impl EpsTransformer {
    /// Predicts the noise.
    ///
    /// Shapes: `noisy` `[B, H, A]`, `t` B diffusion steps, `cond` `[B, To, O]` → `[B, H, A]`.
    pub fn forward(&self, noisy: Tensor<3>, t: &[usize], cond: Tensor<3>) -> Tensor<3> {
        let mlp = |m: Tensor<3>| self.cond_out.forward(mish(self.cond_in.forward(m)));
        self.forward_with(noisy, t, cond, mlp, |x, memory, causal, mask| {
            let input = TransformerDecoderInput::new(x, memory)
                .target_mask_attn(causal)
                .memory_mask_attn(mask);
            self.decoder.forward(input)
        })
    }

    /// This network for inference with the decoder's work split into `parts` parts on
    /// threads ([`super::tensor_parallel`]): the same numbers, bit for bit on flex, in less
    /// wall time when the batch is too small to shard by rows. It copies the decoder's
    /// weights: build it once for many forwards (a sampler: once per call). Not for training.
    pub fn split(&self, parts: usize) -> SplitTransformer<'_> {
        SplitTransformer {
            net: self,
            cond_in: SplitLinear::new(&self.cond_in, parts),
            cond_out: SplitLinear::new(&self.cond_out, parts),
            decoder: SplitDecoder::new(&self.decoder, parts),
        }
    }

    /// The embeddings, the memory's MLP `mlp` (`[B, 1 + To, d]` → same), `decoder(tokens
    /// [B, H, d], memory [B, 1 + To, d], causal mask [B, H, H], memory mask [B, H, 1 + To])`,
    /// then the final norm and head.
    fn forward_with(
        &self,
        noisy: Tensor<3>,
        t: &[usize],
        cond: Tensor<3>,
        mlp: impl FnOnce(Tensor<3>) -> Tensor<3>,
        decoder: impl FnOnce(Tensor<3>, Tensor<3>, Tensor<3, Bool>, Tensor<3, Bool>) -> Tensor<3>,
    ) -> Tensor<3> {
        let [b, h, _] = noisy.dims();
        let [_, to, _] = cond.dims();
        let device = noisy.device();
        let d = self.width;
        // [B, H, d]
        let x = self.act_emb.forward(noisy) + self.act_pos.val();
        // [B, 1 + To, d]: step token, then observation tokens.
        let step = step_embedding(t, d, &device).reshape([b, 1, d]);
        let memory = Tensor::cat(vec![step, self.obs_emb.forward(cond)], 1) + self.cond_pos.val();
        let memory = mlp(memory);
        let causal = burn::nn::attention::generate_autoregressive_mask(b, h, &device);
        let y = decoder(x, memory, causal, memory_mask(b, h, to, &device));
        self.head.forward(self.norm.forward(y))
    }
}

/// An [`EpsTransformer`] whose decoder runs split over threads ([`EpsTransformer::split`]).
pub struct SplitTransformer<'a> {
    net: &'a EpsTransformer,
    /// The memory's MLP, by columns.
    cond_in: SplitLinear,
    cond_out: SplitLinear,
    decoder: SplitDecoder<'a>,
}

impl SplitTransformer<'_> {
    /// [`EpsTransformer::forward`], split.
    ///
    /// Shapes: `noisy` `[B, H, A]`, `t` B diffusion steps, `cond` `[B, To, O]` → `[B, H, A]`.
    pub fn forward(&self, noisy: Tensor<3>, t: &[usize], cond: Tensor<3>) -> Tensor<3> {
        let mlp = |m: Tensor<3>| self.cond_out.forward(&self.cond_in.forward_then(&m, mish));
        self.net
            .forward_with(noisy, t, cond, mlp, |x, memory, causal, mask| {
                let masks = DecoderMasks {
                    target: Some(&causal),
                    memory: Some(&mask),
                };
                self.decoder.forward(x, memory, masks)
            })
    }
}
