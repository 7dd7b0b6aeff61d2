//! DDPM training loss and DDPM / DDIM samplers over an ε-network.
//!
//! All randomness (diffusion steps, noise) comes from a ChaCha8 stream on the host, so a
//! seed gives the same numbers on every backend.
//!
//! A network trained with `prediction = "sample"` outputs x̂₀; its loss is ‖x₀ − x̂₀‖² and
//! everything downstream (samplers, the alignment losses' ε-errors) sees it through
//! [`AsEpsilon`], as ε̂ = (x_t − √ᾱ_t x̂₀)/√(1 − ᾱ_t), so one code path serves both.

use burn::tensor::{Device, Tensor, TensorData};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use burn::optim::GradientsParams;

use super::config::Prediction;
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
/// t uniform in 0 … T−1 per item; with [`Prediction::Sample`] the network's output is
/// compared with x_0 instead (‖x_0 − x̂_0‖², diffusers' `prediction_type = "sample"`).
///
/// Shapes: `x0` `[B, H, A]` (normalised to [−1, 1]), `cond` `[B, To, O]` → scalar `[1]`.
pub fn ddpm_loss(
    model: &impl EpsModel,
    s: &Schedule,
    x0: Tensor<3>,
    cond: Tensor<3>,
    rng: &mut ChaCha8Rng,
    prediction: Prediction,
) -> Tensor<1> {
    let [b, h, a] = x0.dims();
    let device = x0.device();
    let t: Vec<usize> = (0..b).map(|_| rng.random_range(0..s.len())).collect();
    let eps = normal(rng, [b, h, a], &device);
    let xt = q_sample(s, x0.clone(), &t, eps.clone());
    let pred = model.predict(xt, &t, cond);
    let target = match prediction {
        Prediction::Epsilon => eps,
        Prediction::Sample => x0,
    };
    (pred - target).powf_scalar(2.0).mean()
}

/// ε̂ from a predicted x̂₀: (x_t − √ᾱ_t x̂₀)/√(1 − ᾱ_t), per item.
///
/// Shapes: `xt`, `x0` `[B, H, A]`, `t` B steps → `[B, H, A]`.
pub fn eps_from_x0(s: &Schedule, xt: Tensor<3>, t: &[usize], x0: Tensor<3>) -> Tensor<3> {
    let device = xt.device();
    let (ca, cb): (Vec<f32>, Vec<f32>) = t
        .iter()
        .map(|&ti| {
            let ab = s.alphas_cumprod[ti];
            (ab.sqrt() as f32, (1.0 / (1.0 - ab).sqrt()) as f32)
        })
        .unzip();
    (xt - x0 * per_item(ca, &device)) * per_item(cb, &device)
}

enum Inner<'a> {
    Borrowed(&'a (dyn EpsModel + Sync + 'a)),
    Owned(Box<dyn EpsModel + Sync + 'a>),
}

/// A network seen as an ε-predictor whatever it was trained to predict: its own output for
/// [`Prediction::Epsilon`], [`eps_from_x0`] of it for [`Prediction::Sample`]. Samplers and
/// the alignment losses take it, so they need no case of their own.
pub struct AsEpsilon<'a> {
    inner: Inner<'a>,
    schedule: &'a Schedule,
    prediction: Prediction,
}

impl<'a> AsEpsilon<'a> {
    /// `model`, predicting `prediction` under `schedule`.
    pub fn new(
        model: &'a (dyn EpsModel + Sync + 'a),
        schedule: &'a Schedule,
        prediction: Prediction,
    ) -> Self {
        AsEpsilon {
            inner: Inner::Borrowed(model),
            schedule,
            prediction,
        }
    }

    fn model(&self) -> &(dyn EpsModel + Sync + 'a) {
        match &self.inner {
            Inner::Borrowed(m) => *m,
            Inner::Owned(m) => &**m,
        }
    }
}

impl EpsModel for AsEpsilon<'_> {
    fn predict(&self, noisy: Tensor<3>, t: &[usize], cond: Tensor<3>) -> Tensor<3> {
        match self.prediction {
            Prediction::Epsilon => self.model().predict(noisy, t, cond),
            Prediction::Sample => {
                let x0 = self.model().predict(noisy.clone(), t, cond);
                eps_from_x0(self.schedule, noisy, t, x0)
            }
        }
    }

    fn split(&self, parts: usize) -> Option<Box<dyn EpsModel + Sync + '_>> {
        let split = self.model().split(parts)?;
        Some(Box::new(AsEpsilon {
            inner: Inner::Owned(split),
            schedule: self.schedule,
            prediction: self.prediction,
        }))
    }
}

/// [`ddpm_loss`]'s value and its gradient on `model` (predicting `prediction`), from `shards`
/// shards of the batch: the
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
    prediction: Prediction,
) -> (f32, GradientsParams) {
    let [b, h, a] = x0.dims();
    if shards.min(b) <= 1 {
        let loss = ddpm_loss(model, s, x0, cond, rng, prediction);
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
        let xt = q_sample(s, x0.clone(), &t[r.clone()], eps.clone());
        let target = match prediction {
            Prediction::Epsilon => eps,
            Prediction::Sample => x0,
        };
        let loss = (model.predict(xt, &t[r], cond) - target)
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

/// How a sampler splits `b` rows over `shards` threads: the number of row shards, and the
/// network split for the threads each shard has left ([`EpsModel::split`]), if it can.
type SplitPlan<'m> = (usize, Option<Box<dyn EpsModel + Sync + 'm>>);

fn split_plan<M: EpsModel + Sync>(model: &M, b: usize, shards: usize) -> SplitPlan<'_> {
    let rows = shards.min(b).max(1);
    let split = (shards / rows > 1)
        .then(|| model.split(shards / rows))
        .flatten();
    (rows, split)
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
    let b = cond.dims()[0];
    let (rows, split) = split_plan(model, b, shards);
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

/// [`sample_ddpm`] with its work split over `shards` threads as [`sample_ddim_sharded`]
/// splits DDIM's: the starting noise and every step's noise of all rows are drawn first,
/// in `sample_ddpm`'s order, and each shard of rows runs the chain on its slice of them, so
/// the result is `sample_ddpm`'s whatever the shard count (tested in
/// `core/tests/diffusion.rs`).
///
/// Shapes: `cond` `[B, To, O]` → `[B, H, A]`.
pub fn sample_ddpm_sharded(
    model: &(impl EpsModel + Sync),
    s: &Schedule,
    cond: Tensor<3>,
    shape: (usize, usize),
    seed: u64,
    shards: usize,
) -> Tensor<3> {
    let b = cond.dims()[0];
    let (rows, split) = split_plan(model, b, shards);
    let (x, noise) = ddpm_noise(s, &cond, shape, seed);
    let jobs: Vec<_> = super::shard::shard_ranges(b, rows)
        .into_iter()
        .map(|r| {
            let n: Vec<Option<Tensor<3>>> = noise
                .iter()
                .map(|z| z.as_ref().map(|z| z.clone().slice(r.clone())))
                .collect();
            (x.clone().slice(r.clone()), cond.clone().slice(r), n)
        })
        .collect();
    let run = |(x, cond, n): (Tensor<3>, Tensor<3>, Vec<Option<Tensor<3>>>)| match &split {
        Some(m) => ddpm_chain(&**m, s, x, cond, n),
        None => ddpm_chain(model, s, x, cond, n),
    };
    if jobs.len() == 1 {
        let job = jobs.into_iter().next().expect("one job");
        return match &split {
            Some(_) => super::shard::in_pool(|| run(job)),
            None => run(job),
        };
    }
    Tensor::cat(super::shard::on_threads(jobs, run), 0)
}

/// The starting noise `[B, H, A]` and every step's noise of a DDPM chain (t = T−1 … 0,
/// `None` where the step adds none), drawn from `seed` in the chain's order.
fn ddpm_noise(
    s: &Schedule,
    cond: &Tensor<3>,
    shape: (usize, usize),
    seed: u64,
) -> (Tensor<3>, Vec<Option<Tensor<3>>>) {
    let (mut rng, x) = start_noise(cond, shape, seed);
    let (b, device) = (x.dims()[0], x.device());
    let noise = (0..s.len())
        .rev()
        .map(|t| {
            (s.ddpm_coefficients(t).2 > 0.0)
                .then(|| normal(&mut rng, [b, shape.0, shape.1], &device))
        })
        .collect();
    (x, noise)
}

/// The DDPM updates from `x` with the given step noise (one entry per step, t = T−1 … 0).
fn ddpm_chain(
    model: &(impl EpsModel + ?Sized),
    s: &Schedule,
    mut x: Tensor<3>,
    cond: Tensor<3>,
    noise: Vec<Option<Tensor<3>>>,
) -> Tensor<3> {
    for (t, z) in (0..s.len()).rev().zip(noise) {
        let x0 = clipped_x0(model, s, x.clone(), t, cond.clone());
        let (c0, ct, sigma) = s.ddpm_coefficients(t);
        x = x0 * c0 as f32 + x * ct as f32;
        if let Some(z) = z {
            x = x + z * sigma as f32;
        }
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
    let (x, noise) = ddpm_noise(s, &cond, shape, seed);
    ddpm_chain(model, s, x, cond, noise)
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
