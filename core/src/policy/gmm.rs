//! A Gaussian-mixture chunk policy for the paper's BET-* baselines.
//!
//! Behaviour Transformers (Shafiullah et al.) discretise actions into k-means bins and
//! predict a bin plus a continuous offset, which makes them multimodal. We use an MLP that
//! outputs a K-component Gaussian mixture over the whole normalised action chunk (the same
//! H-step windows and receding-horizon execution as the diffusion policy): it keeps
//! multimodality, and unlike bins-plus-offsets it has an exact log-likelihood, which the
//! preference losses of the BET-CPL / BET-DPO / BET-UAPA baselines need in place of the
//! diffusion policy's ε-errors. K = 1 is the plain Gaussian policy.

use burn::config::Config;
use burn::module::Module;
use burn::nn::{Linear, LinearConfig};
use burn::optim::{AdamWConfig, GradientsParams};
use burn::tensor::activation::log_softmax;
use burn::tensor::{Device, Tensor, TensorData};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use super::activation::mish;
use super::config::{lr_at, BcConfig};
use super::layers::init_seeded;
use super::windows::{sample_batch, windows, Normalizer, Windows};
use crate::data::store::TrajectoryStore;

/// Settings of [`GmmNet`].
#[derive(Config, Debug, PartialEq)]
pub struct GmmConfig {
    /// Action width A.
    pub act_dim: usize,
    /// Action chunk length H.
    pub horizon: usize,
    /// Observation width O.
    pub obs_dim: usize,
    /// Observation steps To.
    pub obs_steps: usize,
    /// Mixture components K (1: a Gaussian policy).
    #[config(default = 5)]
    pub components: usize,
    /// Hidden width.
    #[config(default = 256)]
    pub hidden: usize,
    /// Hidden layers.
    #[config(default = 3)]
    pub layers: usize,
}

/// The mixture network: observations → (mixture logits, means, log standard deviations).
#[derive(Module, Debug)]
pub struct GmmNet {
    hidden: Vec<Linear>,
    logits: Linear,
    means: Linear,
    log_stds: Linear,
    components: usize,
    horizon: usize,
    act_dim: usize,
}

/// Log standard deviations are squashed into [`LOG_STD_MIN`, `LOG_STD_MAX`] with tanh, so the
/// likelihood stays finite on nearly deterministic data.
pub const LOG_STD_MIN: f32 = -5.0;
/// See [`LOG_STD_MIN`].
pub const LOG_STD_MAX: f32 = 1.0;

/// The mixture of one batch. Shapes: `log_w` `[B, K]`, `mean` and `log_std` `[B, K, H·A]`.
pub struct Mixture {
    /// Log mixture weights.
    pub log_w: Tensor<2>,
    /// Component means (normalised action space).
    pub mean: Tensor<3>,
    /// Component log standard deviations.
    pub log_std: Tensor<3>,
}

impl GmmConfig {
    /// Builds the network on `device` from the backend's current RNG state.
    pub fn init(&self, device: &Device) -> GmmNet {
        let input = self.obs_steps * self.obs_dim;
        let out = self.horizon * self.act_dim;
        let mut hidden = Vec::with_capacity(self.layers);
        let mut d = input;
        for _ in 0..self.layers {
            hidden.push(LinearConfig::new(d, self.hidden).init(device));
            d = self.hidden;
        }
        GmmNet {
            hidden,
            logits: LinearConfig::new(d, self.components).init(device),
            means: LinearConfig::new(d, self.components * out).init(device),
            log_stds: LinearConfig::new(d, self.components * out).init(device),
            components: self.components,
            horizon: self.horizon,
            act_dim: self.act_dim,
        }
    }

    /// Builds the network with weights drawn from `seed`, reproducibly.
    pub fn init_seeded(&self, device: &Device, seed: u64) -> GmmNet {
        init_seeded(device, seed, || self.init(device))
    }
}

impl GmmNet {
    /// The mixture for each condition. Shapes: `cond` `[B, To, O]` → see [`Mixture`].
    pub fn forward(&self, cond: Tensor<3>) -> Mixture {
        let [b, to, o] = cond.dims();
        let (k, n) = (self.components, self.horizon * self.act_dim);
        let mut x = cond.reshape([b, to * o]);
        for l in &self.hidden {
            x = mish(l.forward(x));
        }
        let half = (LOG_STD_MAX - LOG_STD_MIN) / 2.0;
        let log_std = self.log_stds.forward(x.clone()).tanh() * half + (LOG_STD_MIN + half);
        Mixture {
            log_w: log_softmax(self.logits.forward(x.clone()), 1),
            mean: self.means.forward(x).reshape([b, k, n]),
            log_std: log_std.reshape([b, k, n]),
        }
    }

    /// log π(chunk | cond) under the mixture, per item.
    ///
    /// Shapes: `cond` `[B, To, O]`, `chunk` `[B, H, A]` (normalised) → `[B]`.
    pub fn log_prob(&self, cond: Tensor<3>, chunk: Tensor<3>) -> Tensor<1> {
        let m = self.forward(cond);
        let [b, k, n] = m.mean.dims();
        let a = chunk.reshape([b, 1, n]);
        let z = (a - m.mean) / m.log_std.clone().exp();
        let half_ln_2pi = 0.5 * (2.0 * std::f64::consts::PI).ln() as f32;
        // Σ over dimensions of log N(a | μ, σ): [B, K]
        let comp = (z.powf_scalar(2.0) * -0.5 - m.log_std - half_ln_2pi)
            .sum_dim(2)
            .reshape([b, k]);
        logsumexp(m.log_w + comp)
    }

    /// Samples one chunk per condition: a component from the weights, then its Gaussian.
    /// All randomness comes from `seed` on the host.
    ///
    /// Shapes: `cond` `[B, To, O]` → `[B, H, A]` (normalised, clipped to [−1, 1]).
    pub fn sample(&self, cond: Tensor<3>, seed: u64) -> Tensor<3> {
        let device = cond.device();
        let m = self.forward(cond);
        let [b, k, n] = m.mean.dims();
        let w: Vec<f32> = m.log_w.exp().into_data().try_to_vec().expect("f32");
        let mean: Vec<f32> = m.mean.into_data().try_to_vec().expect("f32");
        let ls: Vec<f32> = m.log_std.into_data().try_to_vec().expect("f32");
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut out = Vec::with_capacity(b * n);
        for i in 0..b {
            let u: f32 = rng.random();
            let mut c = k - 1;
            let mut acc = 0.0;
            for (j, &wj) in w[i * k..(i + 1) * k].iter().enumerate() {
                acc += wj;
                if u < acc {
                    c = j;
                    break;
                }
            }
            let base = (i * k + c) * n;
            for d in 0..n {
                let z: f32 = StandardNormal.sample(&mut rng);
                out.push((mean[base + d] + ls[base + d].exp() * z).clamp(-1.0, 1.0));
            }
        }
        Tensor::from_data(
            TensorData::new(out, [b, self.horizon, self.act_dim]),
            &device,
        )
    }
}

/// log Σ_k exp(x_k) over the last dimension, stable (the maximum is subtracted first).
///
/// Shapes: `[B, K]` → `[B]`.
pub fn logsumexp(x: Tensor<2>) -> Tensor<1> {
    let [b, _] = x.dims();
    let m = x.clone().max_dim(1).detach();
    ((x - m.clone()).exp().sum_dim(1).log() + m).reshape([b])
}

/// A trained mixture policy with its normalisers.
#[derive(Debug, Clone)]
pub struct GmmPolicy {
    /// Window and optimiser settings it was trained with.
    pub config: BcConfig,
    /// Mixture components.
    pub components: usize,
    /// The network (plain device).
    pub model: GmmNet,
    /// Observation normaliser.
    pub obs_norm: Normalizer,
    /// Action normaliser.
    pub act_norm: Normalizer,
}

/// Trains a mixture policy by maximum likelihood on the same windows as diffusion BC
/// (`cfg` gives windows, batch, steps, learning-rate schedule and seed; `hidden`/`layers`
/// the MLP); `progress(step, negative log-likelihood)` after every step.
pub fn train_gmm(
    store: &TrajectoryStore,
    cfg: &BcConfig,
    components: usize,
    mut progress: impl FnMut(usize, f32),
) -> GmmPolicy {
    let device = crate::policy::backend::train_device();
    let (od, ad) = (store.obs_dim(), store.act_dim());
    let on = Normalizer::fit(&store.observations);
    let an = Normalizer::fit(&store.actions);
    let data: Windows = windows(store, cfg, &on, &an);
    let net = GmmConfig::new(ad, cfg.horizon, od, cfg.obs_steps)
        .with_components(components)
        .with_hidden(cfg.hidden)
        .with_layers(cfg.layers);
    let mut model = net.init_seeded(&device, cfg.seed);
    let mut opt = AdamWConfig::new()
        .with_weight_decay(cfg.weight_decay as f32)
        .init();
    for step in 0..cfg.steps {
        let mut rng = ChaCha8Rng::seed_from_u64(
            cfg.seed ^ 0x6A ^ (step as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15),
        );
        let (cond, x0) = sample_batch(&data, cfg, od, ad, &mut rng, &device);
        let nll = model.log_prob(cond, x0).mean().neg();
        progress(step, nll.clone().into_scalar::<f32>());
        let g = GradientsParams::from_grads(nll.backward(), &model);
        model = opt.step(lr_at(cfg, step), model, g);
    }
    GmmPolicy {
        config: cfg.clone(),
        components,
        model: model.valid(),
        obs_norm: on,
        act_norm: an,
    }
}
