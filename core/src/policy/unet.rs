//! The 1-D temporal U-Net ε-network (`net = "unet"`): Chi et al.'s `ConditionalUnet1D`, the
//! low-dim default of `real-stanford/diffusion_policy`, with observations as global
//! conditioning and FiLM scale and bias (`cond_predict_scale = True`, as its low-dim
//! configs set it).
//!
//! The action chunk is a sequence of H steps with A channels. The global condition c is the
//! diffusion-step encoder's output ([`StepEncoder`], width `emb_dim`) concatenated with the
//! flattened observation window (To · O). With widths d₀ … d_{L−1} (`unet_dims`):
//!
//! - down: level i has two residual blocks (d_{i−1} → dᵢ → dᵢ; d₋₁ = A), then a stride-2
//!   convolution (kernel 3, padding 1) halving the length, except after the last level;
//! - middle: two residual blocks at d_{L−1};
//! - up: for i = L−2 … 0, the skip connection of level i + 1 concatenated on channels, two
//!   residual blocks (2·d_{i+1} → dᵢ → dᵢ) and a transposed convolution (kernel 4, stride 2,
//!   padding 1) doubling the length;
//! - a final convolution block at d₀ and a 1 × 1 convolution to A channels.
//!
//! Each residual block is conv(k) → GroupNorm → Mish, FiLM (`scale · h + bias` from c),
//! conv(k) → GroupNorm → Mish, plus the input through a 1 × 1 convolution where the widths
//! differ. The length goes H → H/2 → … → H/2^{L−1} and back, so H must be divisible by
//! 2^{L−1} (checked with the settings). Where we differ: the final block uses `groups`
//! groups (diffusion_policy hard-codes 8 there; the same with the default of 8).

use super::activation::mish;
use super::layers::{Film, StepEncoder};
use burn::config::Config;
use burn::module::Module;
use burn::nn::conv::{Conv1d, Conv1dConfig, ConvTranspose1d, ConvTranspose1dConfig};
use burn::nn::{GroupNorm, GroupNormConfig, PaddingConfig1d};
use burn::tensor::{Device, Tensor};

/// Settings of [`EpsUnet`].
#[derive(Config, Debug, PartialEq)]
pub struct EpsUnetConfig {
    /// Action width A.
    pub act_dim: usize,
    /// Action chunk length H.
    pub horizon: usize,
    /// Observation width O.
    pub obs_dim: usize,
    /// Observation steps To used as conditioning.
    pub obs_steps: usize,
    /// Channel widths of the levels, d₀ … d_{L−1} (diffusion_policy: 256, 512, 1024).
    pub dims: Vec<usize>,
    /// Convolution kernel size (odd; diffusion_policy: 5).
    #[config(default = 5)]
    pub kernel: usize,
    /// GroupNorm groups (each width must be divisible; diffusion_policy: 8).
    #[config(default = 8)]
    pub groups: usize,
    /// Width of the diffusion-step encoder (diffusion_policy's low-dim setting: 256).
    #[config(default = 128)]
    pub emb_dim: usize,
}

/// Convolution (same length), GroupNorm and Mish: diffusion_policy's `Conv1dBlock`.
#[derive(Module, Debug)]
pub struct ConvBlock {
    conv: Conv1d,
    norm: GroupNorm,
}

impl ConvBlock {
    fn new(c_in: usize, c_out: usize, kernel: usize, groups: usize, device: &Device) -> Self {
        ConvBlock {
            conv: Conv1dConfig::new(c_in, c_out, kernel)
                .with_padding(PaddingConfig1d::Explicit(kernel / 2, kernel / 2))
                .init(device),
            norm: GroupNormConfig::new(groups, c_out).init(device),
        }
    }

    /// Shapes: `x` `[B, C_in, L]` → `[B, C_out, L]`.
    pub fn forward(&self, x: Tensor<3>) -> Tensor<3> {
        mish(self.norm.forward(self.conv.forward(x)))
    }
}

/// Two convolution blocks with FiLM between them and a residual connection:
/// diffusion_policy's `ConditionalResidualBlock1D`.
#[derive(Module, Debug)]
pub struct ResBlock {
    first: ConvBlock,
    second: ConvBlock,
    film: Film,
    residual: Option<Conv1d>,
}

impl ResBlock {
    fn new(c_in: usize, c_out: usize, cond: usize, cfg: &EpsUnetConfig, device: &Device) -> Self {
        ResBlock {
            first: ConvBlock::new(c_in, c_out, cfg.kernel, cfg.groups, device),
            second: ConvBlock::new(c_out, c_out, cfg.kernel, cfg.groups, device),
            film: Film::new(cond, c_out, device),
            residual: (c_in != c_out).then(|| Conv1dConfig::new(c_in, c_out, 1).init(device)),
        }
    }

    /// Shapes: `x` `[B, C_in, L]`, `cond` `[B, C]` → `[B, C_out, L]`.
    pub fn forward(&self, x: Tensor<3>, cond: Tensor<2>) -> Tensor<3> {
        let h = self.first.forward(x.clone());
        let (scale, bias) = self.film.scale_bias(cond);
        let h = h * scale.unsqueeze_dim(2) + bias.unsqueeze_dim(2);
        let h = self.second.forward(h);
        let skip = match &self.residual {
            Some(c) => c.forward(x),
            None => x,
        };
        h + skip
    }
}

/// A level of the contracting path: two residual blocks, then (except at the last level)
/// a stride-2 convolution.
#[derive(Module, Debug)]
pub struct DownLevel {
    first: ResBlock,
    second: ResBlock,
    downsample: Option<Conv1d>,
}

/// A level of the expanding path: two residual blocks over the concatenated skip
/// connection, then a transposed convolution doubling the length.
#[derive(Module, Debug)]
pub struct UpLevel {
    first: ResBlock,
    second: ResBlock,
    upsample: ConvTranspose1d,
}

/// The conditional 1-D U-Net ε-network.
#[derive(Module, Debug)]
pub struct EpsUnet {
    step: StepEncoder,
    down: Vec<DownLevel>,
    mid: Vec<ResBlock>,
    up: Vec<UpLevel>,
    final_block: ConvBlock,
    final_conv: Conv1d,
}

impl EpsUnetConfig {
    /// The global condition's width: step embedding plus the observation window.
    pub fn cond_dim(&self) -> usize {
        self.emb_dim + self.obs_steps * self.obs_dim
    }

    /// What makes these settings unbuildable, or `None`: one message per problem, naming
    /// the `bc` key. Checked before training starts (and by the config's own check).
    pub fn problems(&self) -> Vec<String> {
        let mut out = Vec::new();
        if self.dims.is_empty() || self.dims.contains(&0) {
            out.push(format!(
                "`bc.unet_dims` = {:?}: needs one or more positive widths, e.g. [64, 128, 256] or \"field\"",
                self.dims
            ));
        }
        if self.groups == 0 {
            out.push("`bc.groups` = 0: GroupNorm needs at least 1 group (the field: 8)".into());
        } else if let Some(d) = self.dims.iter().find(|&&d| !d.is_multiple_of(self.groups)) {
            out.push(format!(
                "`bc.groups` = {} does not divide the width {d} of `bc.unet_dims` = {:?}: use a divisor of every width (the field: 8)",
                self.groups, self.dims
            ));
        }
        if self.kernel == 0 || self.kernel.is_multiple_of(2) {
            out.push(format!(
                "`bc.kernel` = {}: the U-Net's convolutions keep the length only with an odd kernel (3, 5, 7; the field: 5)",
                self.kernel
            ));
        }
        if self.emb_dim < 4 || !self.emb_dim.is_multiple_of(2) {
            out.push(format!(
                "`bc.step_emb` = {}: the sinusoidal step embedding needs an even width ≥ 4 (the field: 256)",
                self.emb_dim
            ));
        }
        let levels = self.dims.len().max(1);
        let factor = 1usize << (levels - 1).min(20);
        if self.horizon == 0 || !self.horizon.is_multiple_of(factor) {
            out.push(format!(
                "`bc.horizon` = {}: a U-Net of {levels} levels (`bc.unet_dims` = {:?}) halves the chunk {} times, so the horizon must be a positive multiple of {factor}; use horizon {} or fewer levels",
                self.horizon,
                self.dims,
                levels - 1,
                (self.horizon.max(1)).div_ceil(factor) * factor
            ));
        }
        out
    }

    /// Builds the network on `device` from the backend's current RNG state (see
    /// [`super::net::EpsNetConfig::init_seeded`] for reproducible weights). The settings
    /// must have no [`EpsUnetConfig::problems`].
    pub fn init(&self, device: &Device) -> EpsUnet {
        let cond = self.cond_dim();
        let mut all = vec![self.act_dim];
        all.extend(&self.dims);
        let pairs: Vec<(usize, usize)> = all.windows(2).map(|w| (w[0], w[1])).collect();
        let last = pairs.len() - 1;
        let down = pairs
            .iter()
            .enumerate()
            .map(|(i, &(a, b))| DownLevel {
                first: ResBlock::new(a, b, cond, self, device),
                second: ResBlock::new(b, b, cond, self, device),
                downsample: (i < last).then(|| {
                    Conv1dConfig::new(b, b, 3)
                        .with_stride(2)
                        .with_padding(PaddingConfig1d::Explicit(1, 1))
                        .init(device)
                }),
            })
            .collect();
        let mid_dim = *all.last().expect("at least one width");
        let mid = (0..2)
            .map(|_| ResBlock::new(mid_dim, mid_dim, cond, self, device))
            .collect();
        let up = pairs[1..]
            .iter()
            .rev()
            .map(|&(a, b)| UpLevel {
                first: ResBlock::new(2 * b, a, cond, self, device),
                second: ResBlock::new(a, a, cond, self, device),
                upsample: ConvTranspose1dConfig::new([a, a], 4)
                    .with_stride(2)
                    .with_padding(1)
                    .init(device),
            })
            .collect();
        let d0 = self.dims[0];
        EpsUnet {
            step: StepEncoder::new(self.emb_dim, device),
            down,
            mid,
            up,
            final_block: ConvBlock::new(d0, d0, self.kernel, self.groups, device),
            final_conv: Conv1dConfig::new(d0, self.act_dim, 1).init(device),
        }
    }
}

impl EpsUnet {
    /// Predicts the noise (or x₀, with `prediction = "sample"`).
    ///
    /// Shapes: `noisy` `[B, H, A]`, `t` B diffusion steps, `cond` `[B, To, O]` → `[B, H, A]`.
    /// Inside, the chunk runs as `[B, A, H]` (channels first), `[B, dᵢ, H/2ⁱ]` at level i.
    pub fn forward(&self, noisy: Tensor<3>, t: &[usize], cond: Tensor<3>) -> Tensor<3> {
        let c = self.step.global_cond(t, cond);
        let mut x = noisy.swap_dims(1, 2);
        let mut skips = Vec::with_capacity(self.down.len());
        for level in &self.down {
            x = level.first.forward(x, c.clone());
            x = level.second.forward(x, c.clone());
            skips.push(x.clone());
            if let Some(d) = &level.downsample {
                x = d.forward(x);
            }
        }
        for block in &self.mid {
            x = block.forward(x, c.clone());
        }
        for level in &self.up {
            let skip = skips.pop().expect("one skip per level");
            x = Tensor::cat(vec![x, skip], 1);
            x = level.first.forward(x, c.clone());
            x = level.second.forward(x, c.clone());
            x = level.upsample.forward(x);
        }
        let x = self.final_conv.forward(self.final_block.forward(x));
        x.swap_dims(1, 2)
    }
}
