//! Training data of a chunk policy: min–max normalisation to [−1, 1] and windows cut from a
//! trajectory store, as Chi et al. cut them.
//!
//! For time s of an episode the condition is observations s−To+1 … s and the target chunk is
//! actions s−To+1 … s−To+H (indices clamped to the episode, i.e. the first observation and
//! the last action are repeated at the edges).

use burn::tensor::{Device, Tensor, TensorData};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::config::BcConfig;
use crate::data::store::{Matrix, TrajectoryStore};

/// Per-dimension min–max normaliser to [−1, 1].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Normalizer {
    /// Minimum per dimension.
    pub lo: Vec<f32>,
    /// Maximum per dimension.
    pub hi: Vec<f32>,
}

impl Normalizer {
    /// Fits on the rows of `m`.
    pub fn fit(m: &Matrix<f32>) -> Self {
        let mut lo = vec![f32::INFINITY; m.cols];
        let mut hi = vec![f32::NEG_INFINITY; m.cols];
        for r in 0..m.rows {
            for (j, &x) in m.row(r).iter().enumerate() {
                lo[j] = lo[j].min(x);
                hi[j] = hi[j].max(x);
            }
        }
        Normalizer { lo, hi }
    }

    /// The range of dimension `j`, or `None` when it is (nearly) constant: such a dimension
    /// maps to 0 instead of dividing by zero.
    fn range(&self, j: usize) -> Option<f32> {
        let r = self.hi[j] - self.lo[j];
        (r > 1e-6).then_some(r)
    }

    /// Appends `x` mapped into [−1, 1] to `out`.
    pub fn normalize(&self, x: &[f32], out: &mut Vec<f32>) {
        out.extend(x.iter().enumerate().map(|(j, &v)| match self.range(j) {
            Some(r) => 2.0 * (v - self.lo[j]) / r - 1.0,
            None => 0.0,
        }));
    }

    /// Maps a normalised value of dimension `j` back.
    pub fn denormalize(&self, j: usize, v: f32) -> f32 {
        match self.range(j) {
            Some(r) => (v + 1.0) / 2.0 * r + self.lo[j],
            None => self.lo[j],
        }
    }
}

/// Windowed training data: (condition `[N, To, O]`, chunk `[N, H, A]`), normalised.
pub struct Windows {
    /// Normalised observations, `N · To · O`.
    pub obs: Vec<f32>,
    /// Normalised actions, `N · H · A`.
    pub act: Vec<f32>,
    /// Number of windows N.
    pub n: usize,
}

/// Cuts every episode of `store` into one window per time step.
pub fn windows(
    store: &TrajectoryStore,
    cfg: &BcConfig,
    on: &Normalizer,
    an: &Normalizer,
) -> Windows {
    let (to, h) = (cfg.obs_steps, cfg.horizon);
    let (mut obs, mut act, mut n) = (Vec::new(), Vec::new(), 0);
    for e in &store.episodes {
        for s in 0..e.len {
            let first = s as isize - to as isize + 1;
            for k in 0..to {
                let t = (first + k as isize).clamp(0, e.len as isize - 1) as usize;
                on.normalize(store.observations.row(e.start + t), &mut obs);
            }
            for k in 0..h {
                let t = (first + k as isize).clamp(0, e.len as isize - 1) as usize;
                an.normalize(store.actions.row(e.start + t), &mut act);
            }
            n += 1;
        }
    }
    Windows { obs, act, n }
}

/// Draws `cfg.batch` windows uniformly with replacement from `rng`.
///
/// Shapes: → (condition `[B, To, O]`, chunk `[B, H, A]`) with O = `od`, A = `ad`.
pub fn sample_batch(
    data: &Windows,
    cfg: &BcConfig,
    od: usize,
    ad: usize,
    rng: &mut ChaCha8Rng,
    device: &Device,
) -> (Tensor<3>, Tensor<3>) {
    let (oc, ac) = (cfg.obs_steps * od, cfg.horizon * ad);
    let (mut bo, mut ba) = (
        Vec::with_capacity(cfg.batch * oc),
        Vec::with_capacity(cfg.batch * ac),
    );
    for _ in 0..cfg.batch {
        let i = rng.random_range(0..data.n);
        bo.extend_from_slice(&data.obs[i * oc..(i + 1) * oc]);
        ba.extend_from_slice(&data.act[i * ac..(i + 1) * ac]);
    }
    let cond = Tensor::from_data(TensorData::new(bo, [cfg.batch, cfg.obs_steps, od]), device);
    let x0 = Tensor::from_data(TensorData::new(ba, [cfg.batch, cfg.horizon, ad]), device);
    (cond, x0)
}
