//! Diffusion policies (Chi et al.'s settings, which the paper keeps) and the GMM policy of
//! the BET baselines: where tensors live, the ε-networks in burn, noise schedules, the DDPM
//! loss and DDPM / DDIM samplers, BC training and evaluation in the environments.
//!
//! | module | holds |
//! |---|---|
//! | [`backend`] | the compute backend (`UAPA_BACKEND`, cargo features) every model asks for its device |
//! | [`activation`], [`layers`] | Mish; the step embedding and seeded initialisation the networks share |
//! | [`mlp`], [`film_mlp`], [`unet`], [`transformer`], [`net`] | the ε-networks and the enum over them |
//! | [`schedule`], [`diffusion`], [`ema`] | DDPM schedule and coefficients, loss and samplers, weight averaging |
//! | [`config`] | [`BcConfig`](config::BcConfig): windows, network, schedule, optimiser |
//! | [`windows`] | normalisation and the training windows of a trajectory store |
//! | [`segments`] | the segments of a preference set as policy windows |
//! | [`bc`] | the resumable BC trainer and the trained diffusion policy |
//! | [`gmm`] | the Gaussian-mixture policy (BET baselines) |
//! | [`eval`] | the chunk-policy trait, evaluation and recorded rollouts |
//! | [`curve`] | learning curves: points, the loss windows, training CPU time |
//! | [`shard`], [`tensor_parallel`] | a step's or a sampling call's work on every core: batch shards, a decoder split by heads and columns |
//!
//! ## Each choice: what the field does, and where we differ
//!
//! "The field" is `real-stanford/diffusion_policy` (Chi et al. 2023), low-dim settings.
//!
//! | `[bc]` key | here (default) | the field |
//! |---|---|---|
//! | `net` | `mlp`: 3 × 256 Mish MLP, observations concatenated at its input | `unet` (`ConditionalUnet1D`); `transformer` for some tasks. `film-mlp` is ours: the U-Net's FiLM conditioning in a residual MLP |
//! | `unet_dims`, `kernel`, `groups`, `step_emb` | `[32, 64, 128]`, 5, 8, 128 (sized for 2 cores: ~160 ms a step of 256 windows on Hopper, where 64/128/256 takes ~580 ms and the MLP ~5 ms) | `"field"` = 256/512/1024, kernel 5, 8 groups, step embedding 256 |
//! | `prediction` | `epsilon` | `epsilon` (`sample` is diffusers' x₀ option, with `clip_sample`) |
//! | `sampler`, `ddim_steps` | `ddim`, 10 steps (η = 0) | DDPM, all 100 steps (`sampler = "ddpm"`) |
//! | `diffusion_steps` | 100, squared-cosine schedule | 100, `squaredcos_cap_v2` |
//! | `horizon`, `obs_steps`, `act_steps` | 8 / 2 / 4 | 16 / 2 / 8 |
//! | `lr`, `warmup`, schedule | 1e-3, 100 steps, cosine | 1e-4, 500 steps, cosine; AdamW β = (0.95, 0.999), ours (0.9, 0.999) |
//! | `weight_decay`, `decay` | 1e-6 on `all` parameters | U-Net: 1e-6 on all; transformer: 1e-3 on `linear-weights` only |
//! | `dropout` | 0 | transformer: 0.3 (attention), 0.1 (embeddings; not modelled here) |
//! | `ema` | on, power ¾, max 0.9999 | the same |
//! | `steps`, `batch` | 2 000, 256 | 5 000 epochs at batch 256 (~0.2–2 M steps) |
//!
//! Alignment compares networks in ε-space whatever they predict ([`diffusion::AsEpsilon`]).
//!
//! May import: [`crate::data`], [`crate::io`], [`crate::diagnostics`] and [`crate::envs`]
//! (evaluation runs policies in them).

pub mod activation;
pub mod backend;
pub mod bc;
pub mod config;
pub mod curve;
pub mod diffusion;
pub mod ema;
pub mod eval;
pub mod film_mlp;
pub mod gmm;
pub mod layers;
pub mod mlp;
pub mod net;
pub mod schedule;
pub mod segments;
pub mod shard;
pub mod tensor_parallel;
pub mod transformer;
pub mod unet;
pub mod windows;

pub use schedule::Schedule;
