//! DDPM training loss and DDPM / DDIM samplers over an ε-network.
//!
//! All randomness (diffusion steps, noise) comes from a ChaCha8 stream on the host, so a
//! seed gives the same numbers on every backend.

use burn::tensor::{Device, Tensor, TensorData};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use burn::optim::GradientsParams;

use super::net::{EpsModel, EpsNet};
use super::schedule::Schedule;
use super::shard::{fresh, on_threads, shard_ranges, sum_grads};

/// Standard-normal noise of `shape` from `rng`.
pub fn normal(rng: &mut ChaCha8Rng, shape: [usize; 3], device: &Device) -> Tensor<3> {
    let n = shape.iter().product();
    let v: Vec<f32> = (0..n).map(|_| StandardNormal.sample(rng)).collect();
    Tensor::from_data(TensorData::new(v, shape), device)
}

fn per_item(v: Vec<f32>, device: &Device) -> Tensor<3> {
    let b = v.len();
    Tensor::from_data(TensorData::new(v, [b, 1, 1]), device)
}

/// Draws x_t ~ q(x_t | x_0) = N(√ᾱ_t x_0, (1 − ᾱ_t) I) with the given noise, per item.
///
/// Shapes: `x0`, `eps` `[B, H, A]`, `t` B steps → `[B, H, A]`.
pub fn q_sample(s: &Schedule, x0: Tensor<3>, t: &[usize], eps: Tensor<3>) -> Tensor<3> {
    let device = x0.device();
    let (ca, cb): (Vec<f32>, Vec<f32>) = t
        .iter()
        .map(|&ti| {
            let (x, y) = s.q_coefficients(ti);
            (x as f32, y as f32)
        })
        .unzip();
    x0 * per_item(ca, &device) + eps * per_item(cb, &device)
}

/// The ε-prediction loss ‖ε − ε_θ(√ᾱ_t x_0 + √(1 − ᾱ_t) ε, t)‖² averaged over elements, with
/// t uniform in 0 … T−1 per item.
///
/// Shapes: `x0` `[B, H, A]` (normalised to [−1, 1]), `cond` `[B, To, O]` → scalar `[1]`.
pub fn ddpm_loss(
    model: &impl EpsModel,
    s: &Schedule,
    x0: Tensor<3>,
    cond: Tensor<3>,
    rng: &mut ChaCha8Rng,
) -> Tensor<1> {
    let [b, h, a] = x0.dims();
    let device = x0.device();
    let t: Vec<usize> = (0..b).map(|_| rng.random_range(0..s.len())).collect();
    let eps = normal(rng, [b, h, a], &device);
    let xt = q_sample(s, x0, &t, eps.clone());
    let pred = model.predict(xt, &t, cond);
    (pred - eps).powf_scalar(2.0).mean()
}

/// [`ddpm_loss`]'s value and its gradient on `model`, from `shards` shards of the batch: the
/// steps and noise drawn from `rng` exactly as `ddpm_loss` draws them, then each shard's rows
/// forward and backward on a thread of its own with its own autodiff graph, its squared error
/// summed and divided by the whole batch's element count, so the shards' gradients add up to
/// the unsharded one (to float rounding; tested in `core/tests/diffusion.rs`). One shard is
/// `ddpm_loss` itself.
///
/// Shapes: `x0` `[B, H, A]`, `cond` `[B, To, O]` (autodiff device).
pub fn ddpm_grads(
    model: &EpsNet,
    s: &Schedule,
    x0: Tensor<3>,
    cond: Tensor<3>,
    rng: &mut ChaCha8Rng,
    shards: usize,
) -> (f32, GradientsParams) {
    let [b, h, a] = x0.dims();
    if shards.min(b) <= 1 {
        let loss = ddpm_loss(model, s, x0, cond, rng);
        let lv = loss.clone().into_scalar::<f32>();
        return (lv, GradientsParams::from_grads(loss.backward(), model));
    }
    let [_, to, o] = cond.dims();
    let device = x0.device();
    let t: Vec<usize> = (0..b).map(|_| rng.random_range(0..s.len())).collect();
    let eps: Vec<f32> = (0..b * h * a).map(|_| StandardNormal.sample(rng)).collect();
    let x0: Vec<f32> = x0.into_data().try_to_vec().expect("f32 chunks");
    let cond: Vec<f32> = cond.into_data().try_to_vec().expect("f32 observations");
    let elems = (b * h * a) as f32;
    let jobs: Vec<_> = shard_ranges(b, shards)
        .into_iter()
        .map(|r| (fresh(model), r))
        .collect();
    let out = on_threads(jobs, |(model, r)| {
        let n = r.len();
        let rows = |v: &[f32], width: usize, shape: [usize; 3]| {
            let v = v[r.start * width..r.end * width].to_vec();
            Tensor::<3>::from_data(TensorData::new(v, shape), &device)
        };
        let x0 = rows(&x0, h * a, [n, h, a]);
        let eps = rows(&eps, h * a, [n, h, a]);
        let cond = rows(&cond, to * o, [n, to, o]);
        let xt = q_sample(s, x0, &t[r.clone()], eps.clone());
        let loss = (model.predict(xt, &t[r], cond) - eps)
            .powf_scalar(2.0)
            .sum()
            / elems;
        let lv = loss.clone().into_scalar::<f32>();
        (lv, GradientsParams::from_grads(loss.backward(), &model))
    });
    let (lvs, grads): (Vec<f32>, Vec<GradientsParams>) = out.into_iter().unzip();
    (lvs.iter().sum(), sum_grads(model, grads))
}

/// x̂₀ = (x_t − √(1 − ᾱ_t) ε_θ(x_t, t)) / √ᾱ_t, clipped to [−1, 1].
///
/// Shapes: `x` `[B, H, A]`, `cond` `[B, To, O]` → `[B, H, A]`.
fn clipped_x0(
    model: &(impl EpsModel + ?Sized),
    s: &Schedule,
    x: Tensor<3>,
    t: usize,
    cond: Tensor<3>,
) -> Tensor<3> {
    let [b, _, _] = x.dims();
    let eps = model.predict(x.clone(), &vec![t; b], cond);
    let ab = s.alphas_cumprod[t];
    ((x - eps * (1.0 - ab).sqrt() as f32) / ab.sqrt() as f32).clamp(-1.0, 1.0)
}

/// The seeded RNG of a sampler and its starting noise `[B, H, A]` (B from `cond`).
fn start_noise(cond: &Tensor<3>, shape: (usize, usize), seed: u64) -> (ChaCha8Rng, Tensor<3>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let x = normal(&mut rng, [cond.dims()[0], shape.0, shape.1], &cond.device());
    (rng, x)
}

/// [`sample_ddim`] with its work split over `shards` threads: the batch into at most
/// `shards` shards of rows, each on its own thread, and when there are fewer rows than
/// threads (a policy acting in one environment) each shard's network calls split further
/// over the threads left ([`EpsModel::split`]: the transformer's decoder by heads and
/// columns, built once per call). The starting noise of all rows is drawn first, as
/// `sample_ddim` draws it, DDIM (η = 0) treats every row on its own, and a split network call
/// computes the same numbers, so the result is `sample_ddim`'s (tested to be identical in
/// `core/tests/diffusion.rs`) whatever the shard count.
///
/// Shapes: `cond` `[B, To, O]` → `[B, H, A]`.
pub fn sample_ddim_sharded(
    model: &(impl EpsModel + Sync),
    s: &Schedule,
    cond: Tensor<3>,
    shape: (usize, usize),
    steps: usize,
    seed: u64,
    shards: usize,
) -> Tensor<3> {
    let [b, _, _] = cond.dims();
    let rows = shards.min(b).max(1);
    let split = (shards / rows > 1)
        .then(|| model.split(shards / rows))
        .flatten();
    if rows == 1 {
        return match &split {
            Some(m) => super::shard::in_pool(|| sample_ddim(&**m, s, cond, shape, steps, seed)),
            None => sample_ddim(model, s, cond, shape, steps, seed),
        };
    }
    let (_, x) = start_noise(&cond, shape, seed);
    let ts = s.ddim_timesteps(steps);
    let jobs: Vec<_> = super::shard::shard_ranges(b, rows)
        .into_iter()
        .map(|r| (x.clone().slice(r.clone()), cond.clone().slice(r)))
        .collect();
    let chunks = super::shard::on_threads(jobs, |(x, cond)| match &split {
        Some(m) => ddim_chain(&**m, s, &ts, x, cond),
        None => ddim_chain(model, s, &ts, x, cond),
    });
    Tensor::cat(chunks, 0)
}

/// The DDIM updates of [`sample_ddim`] from the noise `x` over steps `ts`.
fn ddim_chain(
    model: &(impl EpsModel + ?Sized),
    s: &Schedule,
    ts: &[usize],
    mut x: Tensor<3>,
    cond: Tensor<3>,
) -> Tensor<3> {
    for (i, &t) in ts.iter().enumerate() {
        let ab = s.alphas_cumprod[t];
        let x0 = clipped_x0(model, s, x.clone(), t, cond.clone());
        let eps = (x - x0.clone() * ab.sqrt() as f32) / (1.0 - ab).sqrt() as f32;
        let ab_prev = ts.get(i + 1).map_or(1.0, |&tp| s.alphas_cumprod[tp]);
        x = x0 * ab_prev.sqrt() as f32 + eps * (1.0 - ab_prev).sqrt() as f32;
    }
    x
}

/// Samples action chunks with the full DDPM chain (T steps, fixed-small variance, x̂_0
/// clipped to [−1, 1]).
///
/// Shapes: `cond` `[B, To, O]` → `[B, H, A]` with (H, A) = `shape`.
pub fn sample_ddpm(
    model: &impl EpsModel,
    s: &Schedule,
    cond: Tensor<3>,
    shape: (usize, usize),
    seed: u64,
) -> Tensor<3> {
    let (mut rng, mut x) = start_noise(&cond, shape, seed);
    let (b, device) = (x.dims()[0], x.device());
    for t in (0..s.len()).rev() {
        let x0 = clipped_x0(model, s, x.clone(), t, cond.clone());
        let (c0, ct, sigma) = s.ddpm_coefficients(t);
        x = x0 * c0 as f32 + x * ct as f32;
        if sigma > 0.0 {
            x = x + normal(&mut rng, [b, shape.0, shape.1], &device) * sigma as f32;
        }
    }
    x
}

/// Samples action chunks with deterministic DDIM (η = 0) over `steps` steps. x̂_0 is clipped
/// to [−1, 1] and ε re-derived from the clipped x̂_0, so the update stays consistent.
///
/// Shapes: `cond` `[B, To, O]` → `[B, H, A]`.
pub fn sample_ddim(
    model: &(impl EpsModel + ?Sized),
    s: &Schedule,
    cond: Tensor<3>,
    shape: (usize, usize),
    steps: usize,
    seed: u64,
) -> Tensor<3> {
    let (_, x) = start_noise(&cond, shape, seed);
    ddim_chain(model, s, &s.ddim_timesteps(steps), x, cond)
}
