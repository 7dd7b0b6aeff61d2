//! Diffusion policies (Chi et al.'s settings, which the paper keeps) and the GMM policy of
//! the BET baselines: where tensors live, the ε-networks in burn, noise schedules, the DDPM
//! loss and DDPM / DDIM samplers, BC training and evaluation in the environments.
//!
//! | module | holds |
//! |---|---|
//! | [`backend`] | the compute backend (`UAPA_BACKEND`, cargo features) every model asks for its device |
//! | [`activation`], [`layers`] | Mish; the step embedding and seeded initialisation the networks share |
//! | [`mlp`], [`transformer`], [`net`] | the ε-networks and the enum over them |
//! | [`schedule`], [`diffusion`], [`ema`] | DDPM schedule and coefficients, loss and samplers, weight averaging |
//! | [`config`] | [`BcConfig`](config::BcConfig): windows, network, schedule, optimiser |
//! | [`windows`] | normalisation and the training windows of a trajectory store |
//! | [`segments`] | the segments of a preference set as policy windows |
//! | [`bc`] | the resumable BC trainer and the trained diffusion policy |
//! | [`gmm`] | the Gaussian-mixture policy (BET baselines) |
//! | [`eval`] | the chunk-policy trait, evaluation and recorded rollouts |
//! | [`shard`], [`tensor_parallel`] | a step's or a sampling call's work on every core: batch shards, a decoder split by heads and columns |
//!
//! May import: [`crate::data`], [`crate::io`], [`crate::diagnostics`] and [`crate::envs`]
//! (evaluation runs policies in them).

pub mod activation;
pub mod backend;
pub mod bc;
pub mod config;
pub mod diffusion;
pub mod ema;
pub mod eval;
pub mod gmm;
pub mod layers;
pub mod mlp;
pub mod net;
pub mod schedule;
pub mod segments;
pub mod shard;
pub mod tensor_parallel;
pub mod transformer;
pub mod windows;

pub use schedule::Schedule;
