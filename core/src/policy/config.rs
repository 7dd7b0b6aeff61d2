//! Settings of a diffusion policy and its BC training: windows (H, To, Ta), the ε-network,
//! the diffusion schedule, the optimiser and its learning-rate schedule.

use burn::config::Config;

use super::mlp::EpsMlpConfig;
use super::net::{EpsNetConfig, NetKind};
use super::transformer::EpsTransformerConfig;

/// Settings of BC training (the quick preset by default).
#[derive(Config, Debug, PartialEq)]
pub struct BcConfig {
    /// Action chunk length H.
    #[config(default = 8)]
    pub horizon: usize,
    /// Observation steps To.
    #[config(default = 2)]
    pub obs_steps: usize,
    /// Executed action steps Ta.
    #[config(default = 4)]
    pub act_steps: usize,
    /// The ε-network: `mlp` (quick presets) or `transformer` (Chi et al.'s obs-as-cond).
    #[config(default = "NetKind::Mlp")]
    pub net: NetKind,
    /// Hidden width of the MLP ε-net.
    #[config(default = 256)]
    pub hidden: usize,
    /// Hidden layers of the MLP ε-net.
    #[config(default = 3)]
    pub layers: usize,
    /// Token width of the transformer ε-net.
    #[config(default = 256)]
    pub width: usize,
    /// Attention heads of the transformer.
    #[config(default = 4)]
    pub heads: usize,
    /// Decoder layers of the transformer (Chi et al.'s low-dim setting: 8).
    #[config(default = 8)]
    pub tf_layers: usize,
    /// Feed-forward width of the transformer (4 × width).
    #[config(default = 1024)]
    pub ff: usize,
    /// Training diffusion steps T.
    #[config(default = 100)]
    pub diffusion_steps: usize,
    /// DDIM steps at evaluation.
    #[config(default = 10)]
    pub ddim_steps: usize,
    /// Batch size.
    #[config(default = 256)]
    pub batch: usize,
    /// Optimiser steps.
    #[config(default = 2000)]
    pub steps: usize,
    /// Peak learning rate (AdamW).
    #[config(default = 1e-3)]
    pub lr: f64,
    /// Linear warm-up steps before the cosine decay.
    #[config(default = 100)]
    pub warmup: usize,
    /// AdamW weight decay.
    #[config(default = 1e-6)]
    pub weight_decay: f64,
    /// Seed of weights, batches and noise.
    #[config(default = 42)]
    pub seed: u64,
    /// Evaluate with EMA weights (Chi et al.'s default) instead of the last weights.
    #[config(default = true)]
    pub ema: bool,
    /// Shards a step's batch of windows is split into, each run forward and backward on
    /// its own thread, the gradients summed (`policy/shard.rs`); the loss is the unsharded
    /// one up to float rounding, so a result depends on this count, not on the machine.
    /// 2 fits a 2-core machine (see `align.shards`); 1: one thread, the numbers of runs made
    /// before the setting existed.
    #[config(default = 2)]
    pub shards: usize,
}

impl BcConfig {
    /// The ε-network these settings describe, for observation width `obs_dim` and action
    /// width `act_dim`.
    pub fn net_config(&self, obs_dim: usize, act_dim: usize) -> EpsNetConfig {
        match self.net {
            NetKind::Mlp => EpsNetConfig::Mlp(
                EpsMlpConfig::new(act_dim, self.horizon, obs_dim, self.obs_steps)
                    .with_hidden(self.hidden)
                    .with_layers(self.layers),
            ),
            NetKind::Transformer => EpsNetConfig::Transformer(
                EpsTransformerConfig::new(act_dim, self.horizon, obs_dim, self.obs_steps)
                    .with_width(self.width)
                    .with_heads(self.heads)
                    .with_layers(self.tf_layers)
                    .with_ff(self.ff),
            ),
        }
    }
}

/// Learning rate at `step`: linear warm-up to `lr`, then cosine decay to 0.
pub fn lr_at(cfg: &BcConfig, step: usize) -> f64 {
    if step < cfg.warmup {
        cfg.lr * (step + 1) as f64 / cfg.warmup as f64
    } else {
        let p = (step - cfg.warmup) as f64 / (cfg.steps.saturating_sub(cfg.warmup)).max(1) as f64;
        cfg.lr * 0.5 * (1.0 + (std::f64::consts::PI * p.min(1.0)).cos())
    }
}
