//! The data-parallel alignment step (issue 22): a batch of pairs split into shards, each
//! shard's forward and backward on its own thread with its own autodiff graph, the shards'
//! gradients summed before one optimiser step. Used by [`super::train`]; imports the loss
//! functions and the aligner's internals only.
//!
//! # Why the sum is the unsharded gradient
//!
//! Every term of Eq. 16 is a mean over the batch's pairs (or segments, or valid windows), so
//! a shard's share is its sum divided by the *whole batch's* count. The one coupling across
//! shards is Ā (Eq. 13): it is estimated from all segments' advantages, with gradient
//! (`AbarMode`), so ∂L/∂A_j holds Σ_i ∂prior_i/∂Ā · ∂Ā/∂A_j over segments i of every shard.
//! The shards therefore exchange their advantages (values) after the forward; the caller
//! computes Ā, the prior's total ∂/∂Ā, g = λ·(2/N)·Σ_i [α_i − (α_i + β_i)·σ(A_i − Ā)], and
//! ∂Ā/∂A_j = c (the same for every j); each shard then backpropagates
//!
//!   L_s = Σ_{p∈s} mle_p / B + λ·(2/N)·Σ_{i∈s} prior_i(A_i, sg(Ā)) + g·c·Σ_{i∈s} A_i + w·bc_s,
//!
//! whose gradient on shard s's advantages is exactly the unsharded loss's. The noise of every
//! window is drawn once, in the unsharded order, and sliced, so the shards see the numbers
//! one thread would: sharded and unsharded gradients agree to float rounding
//! (`core/tests/align_shard.rs`). The summation order is fixed (shard 0 first), so a run is
//! deterministic for a given shard count.

use burn::optim::GradientsParams;
use burn::tensor::{Device, Tensor, TensorData};
use rand_chacha::ChaCha8Rng;

use super::forward::Noise;
use super::loss::{mle_loss_weighted, prior_loss, AbarEstimator};
use super::method::Method;
use super::terms::{index, saturated_share, Forward, Terms};
use super::train::{Aligner, Learner, Pending};
use crate::policy::shard::{on_threads, shard_ranges, sum_grads};

/// Shard `range`'s segment positions in a batch of `b` pairs laid out firsts then seconds.
fn positions(range: &std::ops::Range<usize>, b: usize) -> Vec<usize> {
    range
        .clone()
        .chain(range.start + b..range.end + b)
        .collect()
}

/// The noise rows of segment positions `pos` (`w` windows each, `elems` ε values a window).
fn slice_noise(noise: &Noise, pos: &[usize], w: usize, elems: usize) -> Noise {
    if noise.t.is_empty() {
        return Noise {
            t: Vec::new(),
            eps: Vec::new(),
        };
    }
    let mut t = Vec::with_capacity(pos.len() * w);
    let mut eps = Vec::with_capacity(pos.len() * w * elems);
    for &k in pos {
        t.extend_from_slice(&noise.t[k * w..(k + 1) * w]);
        eps.extend_from_slice(&noise.eps[k * w * elems..(k + 1) * w * elems]);
    }
    Noise { t, eps }
}

/// What the caller hands every shard after the exchange: Ā's value and g·c, the gradient
/// every advantage gets through Ā (see the module doc).
#[derive(Clone, Copy)]
struct AbarShare {
    value: f32,
    through: f32,
}

/// A shard's loss values (as they enter [`Terms`], before weights).
#[derive(Default, Clone, Copy)]
struct ShardValues {
    mle: f64,
    prior: f64,
    bc: f64,
}

impl Aligner {
    /// The step's gradient from `shards` shards of the batch `picked` (segments `segs`:
    /// firsts then seconds), its terms and which optional terms it used (prior, BC). Draws
    /// the noise from `rng` as the unsharded step does and updates `abar_est` once. With
    /// `only` = Some(k) the gradient is that of one weighted term (0 likelihood, 1 prior,
    /// 2 BC): the gradient-norm instrument's replays.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn sharded_grads(
        &self,
        picked: &[(usize, usize, f32)],
        segs: &[usize],
        rng: &mut ChaCha8Rng,
        shards: usize,
        abar_est: &mut AbarEstimator,
        only: Option<usize>,
        device: &Device,
        plain: &Device,
    ) -> (Pending, Terms, [bool; 2]) {
        let cfg = self.config.clone();
        let b = picked.len();
        let w = self.data.windows;
        let elems = self.data.horizon * self.data.act_dim;
        let noise = self.draw(segs.len() * w, rng);
        let valid: f32 = segs
            .iter()
            .map(|&s| {
                self.data.valid[s * w..(s + 1) * w]
                    .iter()
                    .filter(|&&v| v)
                    .count()
            })
            .sum::<usize>() as f32;
        let valid = valid.max(1.0);
        let ranges = shard_ranges(b, shards);
        let work: Vec<(Learner, Vec<usize>, Noise)> = ranges
            .iter()
            .map(|r| {
                let pos = positions(r, b);
                let shard_segs = pos.iter().map(|&k| segs[k]).collect();
                (
                    self.learner.fresh(),
                    shard_segs,
                    slice_noise(&noise, &pos, w, elems),
                )
            })
            .collect();

        // Phase 1: every shard's forward; the advantages come back as values.
        let this = self;
        let forwards: Vec<(Forward, Vec<f32>)> =
            on_threads(work.iter().collect(), |(learner, shard_segs, noise)| {
                let f = this.forward_on(
                    learner,
                    shard_segs,
                    noise,
                    Some(valid),
                    false,
                    device,
                    plain,
                );
                let a =
                    f.a.clone()
                        .into_data()
                        .try_to_vec()
                        .expect("f32 advantages");
                (f, a)
            });
        let mut a_all = vec![0f32; 2 * b];
        for (r, (_, a)) in ranges.iter().zip(&forwards) {
            let n = r.len();
            a_all[r.clone()].copy_from_slice(&a[..n]);
            a_all[b + r.start..b + r.end].copy_from_slice(&a[n..]);
        }

        let mut terms = Terms {
            mean_abs_advantage: a_all.iter().map(|x| x.abs() as f64).sum::<f64>()
                / a_all.len().max(1) as f64,
            saturated: saturated_share(
                &(0..b).map(|p| a_all[p] - a_all[b + p]).collect::<Vec<_>>(),
            ),
            ..Terms::default()
        };
        let abar = cfg.method.uses_prior().then(|| {
            let (value, coef) = abar_est.estimate_values(&a_all);
            let n = segs.len() as f64;
            let lambda = cfg.prior_weight;
            let g: f64 = segs
                .iter()
                .zip(&a_all)
                .map(|(&s, &a)| {
                    let (al, be) = self.priors[s];
                    let sig = 1.0 / (1.0 + (-(a as f64 - value as f64)).exp());
                    al as f64 - (al as f64 + be as f64) * sig
                })
                .sum::<f64>()
                * lambda
                * 2.0
                / n;
            terms.abar = value as f64;
            AbarShare {
                value,
                through: (g * coef) as f32,
            }
        });
        let bc_w = if cfg.method == Method::Fkpd {
            cfg.fkpd_weight + cfg.bc_weight
        } else {
            cfg.bc_weight
        };

        // Phase 2: every shard's loss and backward.
        let this = self;
        let jobs: Vec<_> = work
            .iter()
            .zip(forwards)
            .zip(&ranges)
            .map(|(((learner, shard_segs, _), (f, _)), r)| (learner, shard_segs, f, r.clone()))
            .collect();
        let results: Vec<(GradientsParams, ShardValues)> =
            on_threads(jobs, |(learner, shard_segs, f, r)| {
                let (total, v) =
                    this.shard_loss(f, &picked[r], shard_segs, b, abar, bc_w, only, device);
                (learner.params(total.backward()), v)
            });

        let (grads, values): (Vec<GradientsParams>, Vec<ShardValues>) = results.into_iter().unzip();
        let grads = match &self.learner {
            Learner::Diffusion { theta, .. } => sum_grads(theta, grads),
            Learner::Gmm { theta, .. } => sum_grads(theta, grads),
        };
        for v in values {
            terms.mle += v.mle;
            terms.prior += v.prior;
            terms.bc += v.bc;
        }
        terms.total = terms.mle + cfg.prior_weight * terms.prior + bc_w * terms.bc;
        if !cfg.method.uses_prior() {
            terms.prior = 0.0;
        }
        if bc_w <= 0.0 {
            terms.bc = 0.0;
        }
        let used = [cfg.method.uses_prior(), bc_w > 0.0];
        (Pending::Grads(grads), terms, used)
    }

    /// Shard `picked`'s loss L_s (module doc) from its forward `f` (segments `segs`: its
    /// firsts then its seconds) in a batch of `b` pairs, and its values.
    #[allow(clippy::too_many_arguments)]
    fn shard_loss(
        &self,
        f: Forward,
        picked: &[(usize, usize, f32)],
        segs: &[usize],
        b: usize,
        abar: Option<AbarShare>,
        bc_w: f64,
        only: Option<usize>,
        device: &Device,
    ) -> (Tensor<1>, ShardValues) {
        let wanted = |k: usize| only.is_none_or(|o| o == k);
        let cfg = &self.config;
        let n = picked.len();
        let y: Vec<f32> = picked.iter().map(|p| p.2).collect();
        let y = Tensor::<1>::from_data(TensorData::new(y, [n]), device);
        let a1 = f.a.clone().select(0, index(0..n, device));
        let a2 = f.a.clone().select(0, index(n..2 * n, device));
        let mle = mle_loss_weighted(a1, a2, y, cfg.loser_weight as f32).sum() / b as f32;
        let mut values = ShardValues {
            mle: scalar(&mle),
            ..ShardValues::default()
        };
        let mut total = wanted(0).then_some(mle);
        let mut add = |t: Tensor<1>| {
            total = Some(match total.take() {
                Some(x) => x + t,
                None => t,
            })
        };
        if let Some(share) = abar {
            let (al, be): (Vec<f32>, Vec<f32>) = segs.iter().map(|&s| self.priors[s]).unzip();
            let al = Tensor::<1>::from_data(TensorData::new(al, [2 * n]), device);
            let be = Tensor::<1>::from_data(TensorData::new(be, [2 * n]), device);
            let abar_t = Tensor::<1>::from_data(TensorData::new(vec![share.value], [1]), device);
            // Per pair: prior(first) + prior(second) = 2 × the mean over the 2B segments.
            let prior = prior_loss(f.a.clone(), abar_t, al, be).sum() * (1.0 / b as f32);
            values.prior = scalar(&prior);
            if wanted(1) {
                add(prior * cfg.prior_weight as f32 + f.a.clone().sum() * share.through);
            }
        }
        if bc_w > 0.0 {
            values.bc = scalar(&f.bc);
            if wanted(2) {
                add(f.bc * bc_w as f32);
            }
        }
        // A term the method does not use has no gradient (only asked for used terms).
        let total = total.unwrap_or_else(|| f.a.sum() * 0.0);
        (total, values)
    }
}

fn scalar(t: &Tensor<1>) -> f64 {
    t.clone().into_scalar::<f32>() as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_shards_segments_are_its_firsts_then_its_seconds() {
        assert_eq!(positions(&(1..3), 4), vec![1, 2, 5, 6]);
    }
}
