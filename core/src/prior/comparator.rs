//! The public Diff-UAPA code's prior (documented as that code's choice, not the paper's):
//! a pairwise comparator network g(τ_a, τ_b) ∈ (0, 1) trained with a squared error against
//! each pair's vote share, whose predictions on the labelled pairs are pooled into
//! pseudo-counts α_τ = α0 + Σ n·g, β_τ = β0 + Σ n·(1 − g) (n: the pair's votes).
//!
//! Segments enter as the mean of their normalised (observation, action) steps; the network
//! is an MLP over the two means side by side.

use burn::config::Config;
use burn::module::Module;
use burn::nn::{Linear, LinearConfig};
use burn::optim::{AdamWConfig, GradientsParams};
use burn::tensor::activation::sigmoid;
use burn::tensor::{Device, Tensor, TensorData};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::data::prefs::PreferenceSet;
use crate::policy::activation::mish;
use crate::policy::segments::SegmentWindows;

/// Settings of the comparator.
#[derive(Config, Debug, PartialEq)]
pub struct ComparatorConfig {
    /// Hidden width.
    #[config(default = 64)]
    pub hidden: usize,
    /// Optimiser steps.
    #[config(default = 300)]
    pub steps: usize,
    /// Pairs per batch.
    #[config(default = 64)]
    pub batch: usize,
    /// Learning rate.
    #[config(default = 1e-3)]
    pub lr: f64,
    /// Prior pseudo-counts.
    #[config(default = 1.0)]
    pub a0: f64,
    /// See `a0`.
    #[config(default = 1.0)]
    pub b0: f64,
    /// Seed.
    #[config(default = 42)]
    pub seed: u64,
}

#[derive(Module, Debug)]
struct Comparator {
    l1: Linear,
    l2: Linear,
    out: Linear,
}

impl Comparator {
    /// Shapes: `x` `[B, 2F]` → `[B]` probabilities that the first segment wins.
    fn forward(&self, x: Tensor<2>) -> Tensor<1> {
        let [b, _] = x.dims();
        let h = mish(self.l2.forward(mish(self.l1.forward(x))));
        sigmoid(self.out.forward(h)).reshape([b])
    }
}

/// Mean step features per segment, `S · F`.
fn segment_means(data: &SegmentWindows) -> Vec<f32> {
    let f = data.obs_dim + data.act_dim;
    let mut m = vec![0.0; data.segments * f];
    for s in 0..data.segments {
        let n = data.lens[s].max(1);
        for t in 0..data.lens[s] {
            for j in 0..f {
                m[s * f + j] += data.steps[(s * data.max_len + t) * f + j] / n as f32;
            }
        }
    }
    m
}

/// Fits the comparator on the votes of `rounds` and returns per-segment (α, β) and the
/// loss curve.
pub fn fit_comparator(
    set: &PreferenceSet,
    data: &SegmentWindows,
    rounds: &[u16],
    cfg: &ComparatorConfig,
) -> (Vec<(f64, f64)>, Vec<f32>) {
    let f = data.obs_dim + data.act_dim;
    let means = segment_means(data);
    // (first, second, y, votes)
    let mut pairs: Vec<(usize, usize, f32, f64)> = Vec::new();
    for v in set.votes.iter().filter(|v| rounds.contains(&v.round)) {
        let n = (v.first + v.second + v.tie) as f64;
        if n == 0.0 {
            continue;
        }
        let p = set.pairs[v.pair as usize];
        let y = (v.first as f64 + 0.5 * v.tie as f64) / n;
        pairs.push((p.a as usize, p.b as usize, y as f32, n));
    }
    let mut priors = vec![(cfg.a0, cfg.b0); data.segments];
    if pairs.is_empty() {
        return (priors, vec![]);
    }
    let device = crate::policy::backend::train_device();
    let mut net = crate::policy::layers::init_seeded(&device, cfg.seed, || Comparator {
        l1: LinearConfig::new(2 * f, cfg.hidden).init(&device),
        l2: LinearConfig::new(cfg.hidden, cfg.hidden).init(&device),
        out: LinearConfig::new(cfg.hidden, 1).init(&device),
    });
    let mut opt = AdamWConfig::new().with_weight_decay(0.0).init();
    let input = |ids: &[(usize, usize, f32, f64)], device: &Device| {
        let mut x = Vec::with_capacity(ids.len() * 2 * f);
        for &(a, b, _, _) in ids {
            x.extend_from_slice(&means[a * f..(a + 1) * f]);
            x.extend_from_slice(&means[b * f..(b + 1) * f]);
        }
        Tensor::<2>::from_data(TensorData::new(x, [ids.len(), 2 * f]), device)
    };
    let mut losses = Vec::with_capacity(cfg.steps);
    for step in 0..cfg.steps {
        let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed ^ (step as u64) << 16);
        let batch: Vec<_> = (0..cfg.batch.min(pairs.len()))
            .map(|_| pairs[rng.random_range(0..pairs.len())])
            .collect();
        let y: Vec<f32> = batch.iter().map(|p| p.2).collect();
        let y = Tensor::<1>::from_data(TensorData::new(y, [batch.len()]), &device);
        let loss = (net.forward(input(&batch, &device)) - y)
            .powf_scalar(2.0)
            .mean();
        losses.push(loss.clone().into_scalar::<f32>());
        let g = GradientsParams::from_grads(loss.backward(), &net);
        net = opt.step(cfg.lr, net, g);
    }
    let net = net.valid();
    let plain = crate::policy::backend::device();
    for chunk in pairs.chunks(256) {
        let g: Vec<f32> = net
            .forward(input(chunk, &plain))
            .into_data()
            .try_to_vec()
            .expect("f32");
        for (&(a, b, _, n), &p) in chunk.iter().zip(&g) {
            let p = p as f64;
            priors[a].0 += n * p;
            priors[a].1 += n * (1.0 - p);
            priors[b].0 += n * (1.0 - p);
            priors[b].1 += n * p;
        }
    }
    (priors, losses)
}
