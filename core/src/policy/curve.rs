//! Learning curves of BC (`uapa bc --eval-every N`): every N steps the policy being trained
//! (its EMA weights, as the finished policy would be) is evaluated in its environment and
//! its diffusion loss measured on a fixed sample of windows, one [`CurvePoint`] per line of
//! the run's `curve.jsonl`.
//!
//! The windows are the held-out episodes' when the run holds some out
//! (`--holdout-episodes`), else a fixed sample of the training windows (`loss_on` says
//! which); their diffusion steps and noise are drawn once, so two points differ only by the
//! weights. Time is counted for training alone (evaluations excluded): wall seconds and this
//! process's CPU seconds (user + system, all threads), so a curve reads "success after so
//! much compute" on the machine that ran it.

use burn::tensor::{Device, Tensor, TensorData};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::bc::DiffusionPolicy;
use super::diffusion::ddpm_loss;
use super::eval::Evaluation;
use super::schedule::Schedule;
use super::windows::{sample_batch, windows};
use crate::data::store::TrajectoryStore;

/// Windows the curve's loss is measured on.
const LOSS_WINDOWS: usize = 512;

/// One point of a learning curve.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CurvePoint {
    /// Optimiser steps done.
    pub step: usize,
    /// Wall seconds spent training up to here (evaluations excluded).
    pub train_wall_s: f64,
    /// CPU seconds of this process spent training up to here (all threads).
    pub train_cpu_s: f64,
    /// Evaluation episodes.
    pub episodes: usize,
    /// Success rate (manipulation).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub success: Option<f64>,
    /// Shares of episodes with at least 1, 2, … sub-tasks done (Franka Kitchen's p1–p4).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub at_least: Vec<f64>,
    /// Mean return.
    pub mean_return: f64,
    /// Standard deviation of the returns.
    pub std_return: f64,
    /// The paper's score (D4RL normalised, or success in %).
    pub normalised: f64,
    /// Diffusion loss of the policy on the fixed windows: the ε-loss, or with
    /// `prediction = "sample"` the x₀-loss (the two are on different scales).
    pub loss: f64,
    /// `held-out` or `train`: which windows `loss` is on.
    pub loss_on: String,
}

impl CurvePoint {
    /// The point of `eval` at `step` with the given times and loss.
    pub fn new(
        step: usize,
        (train_wall_s, train_cpu_s): (f64, f64),
        eval: &Evaluation,
        (loss, loss_on): (f64, &str),
    ) -> Self {
        let at_least = match eval.tasks {
            Some(k) if k > 1 => (1..=k).filter_map(|j| eval.at_least(j)).collect(),
            _ => Vec::new(),
        };
        CurvePoint {
            step,
            train_wall_s,
            train_cpu_s,
            episodes: eval.returns.len(),
            success: eval.success,
            at_least,
            mean_return: eval.mean,
            std_return: eval.std,
            normalised: eval.normalised,
            loss,
            loss_on: loss_on.into(),
        }
    }
}

/// A fixed sample of windows with fixed diffusion steps and noise.
pub struct LossWindows {
    cond: Vec<f32>,
    x0: Vec<f32>,
    n: usize,
    dims: (usize, usize),
    /// `held-out` or `train`.
    pub on: &'static str,
}

impl LossWindows {
    /// Up to 512 windows of `store`, cut with `policy`'s settings and normalisers and drawn
    /// with `seed`; `held_out` names what they are.
    pub fn new(
        store: &TrajectoryStore,
        policy: &DiffusionPolicy,
        held_out: bool,
        seed: u64,
    ) -> Self {
        let w = windows(store, &policy.config, &policy.obs_norm, &policy.act_norm);
        let n = w.n.min(LOSS_WINDOWS);
        let cfg = policy.config.clone().with_batch(n);
        let (od, ad) = (policy.obs_dim, policy.act_dim);
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xC0_4E);
        let (cond, x0) = if n == 0 {
            (Vec::new(), Vec::new())
        } else {
            let (c, x) = sample_batch(&w, &cfg, od, ad, &mut rng, &Device::flex());
            (
                c.into_data().try_to_vec().unwrap_or_default(),
                x.into_data().try_to_vec().unwrap_or_default(),
            )
        };
        LossWindows {
            cond,
            x0,
            n,
            dims: (od, ad),
            on: if held_out { "held-out" } else { "train" },
        }
    }

    /// The policy's diffusion loss on these windows (mean over elements; NaN when there are
    /// none), with the same steps and noise at every call.
    pub fn loss(&self, policy: &DiffusionPolicy, seed: u64) -> f64 {
        if self.n == 0 {
            return f64::NAN;
        }
        let device = crate::policy::backend::device();
        let c = &policy.config;
        let cond = Tensor::<3>::from_data(
            TensorData::new(self.cond.clone(), [self.n, c.obs_steps, self.dims.0]),
            &device,
        );
        let x0 = Tensor::<3>::from_data(
            TensorData::new(self.x0.clone(), [self.n, c.horizon, self.dims.1]),
            &device,
        );
        let s = Schedule::squared_cosine(c.diffusion_steps);
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x1055);
        ddpm_loss(&policy.model, &s, x0, cond, &mut rng, c.prediction).into_scalar::<f32>() as f64
    }
}

/// CPU seconds (user + system) this process has used, all threads; 0 where the platform
/// does not tell.
pub fn cpu_seconds() -> f64 {
    // SAFETY: getrusage writes into the struct we own; RUSAGE_SELF is always valid.
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut u) } != 0 {
        return 0.0;
    }
    let t = |v: libc::timeval| v.tv_sec as f64 + v.tv_usec as f64 * 1e-6;
    t(u.ru_utime) + t(u.ru_stime)
}

/// Reads a curve file's points, keeping those at steps ≤ `up_to` (a resumed run drops the
/// points after its checkpoint and measures them again); a missing file is an empty curve.
/// Lines that do not parse (a write cut by a kill) are dropped.
pub fn read_curve(path: &std::path::Path, up_to: usize) -> Vec<CurvePoint> {
    std::fs::read_to_string(path)
        .unwrap_or_default()
        .lines()
        .filter_map(|l| serde_json::from_str::<CurvePoint>(l).ok())
        .filter(|p| p.step <= up_to)
        .collect()
}
