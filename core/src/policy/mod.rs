//! Diffusion policies (Chi et al.'s settings, which the paper keeps): noise schedules,
//! ε-networks in burn, the DDPM loss and DDPM / DDIM samplers.

pub mod activation;
pub mod bc;
pub mod diffusion;
pub mod ema;
pub mod gmm;
pub mod mlp;
pub mod net;
pub mod schedule;
pub mod transformer;

pub use schedule::Schedule;
