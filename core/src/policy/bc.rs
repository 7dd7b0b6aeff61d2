//! Behaviour cloning of a diffusion policy on windowed chunks of a trajectory store, and
//! its evaluation in MuJoCo with receding-horizon execution of action chunks.
//!
//! Windows follow Chi et al.: for time s of an episode the condition is observations
//! s−To+1 … s and the target chunk is actions s−To+1 … s−To+H (indices clamped to the
//! episode, i.e. the first observation and the last action are repeated at the edges). At
//! run time the policy executes actions To−1 … To−2+Ta of each sampled chunk, then replans.
//! Observations and actions are min–max normalised to [−1, 1] per dimension.

use burn::config::Config;
use burn::module::Module;
use burn::optim::{AdamWConfig, GradientsParams};
use burn::tensor::{Device, Tensor, TensorData};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::diffusion::{ddpm_loss, sample_ddim};
use super::mlp::EpsMlpConfig;
use super::net::{EpsNet, EpsNetConfig, NetKind};
use super::schedule::Schedule;
use super::transformer::EpsTransformerConfig;
use crate::envs::locomotion::EnvError;
use crate::envs::rollout::EpisodeRows;
use crate::envs::EnvKind;
use crate::store::{Matrix, TrajectoryStore};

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

/// Settings of BC training (the quick preset by default).
#[derive(Config, Debug, PartialEq)]
pub struct BcConfig {
    /// Action chunk length H.
    #[config(default = 8)]
    pub horizon: usize,
    /// Observation steps To.
    #[config(default = 2)]
    pub obs_steps: usize,
    /// Executed action steps Ta.
    #[config(default = 4)]
    pub act_steps: usize,
    /// The ε-network: `mlp` (quick presets) or `transformer` (Chi et al.'s obs-as-cond).
    #[config(default = "NetKind::Mlp")]
    pub net: NetKind,
    /// Hidden width of the MLP ε-net.
    #[config(default = 256)]
    pub hidden: usize,
    /// Hidden layers of the MLP ε-net.
    #[config(default = 3)]
    pub layers: usize,
    /// Token width of the transformer ε-net.
    #[config(default = 256)]
    pub width: usize,
    /// Attention heads of the transformer.
    #[config(default = 4)]
    pub heads: usize,
    /// Decoder layers of the transformer (Chi et al.'s low-dim setting: 8).
    #[config(default = 8)]
    pub tf_layers: usize,
    /// Feed-forward width of the transformer (4 × width).
    #[config(default = 1024)]
    pub ff: usize,
    /// Training diffusion steps T.
    #[config(default = 100)]
    pub diffusion_steps: usize,
    /// DDIM steps at evaluation.
    #[config(default = 10)]
    pub ddim_steps: usize,
    /// Batch size.
    #[config(default = 256)]
    pub batch: usize,
    /// Optimiser steps.
    #[config(default = 2000)]
    pub steps: usize,
    /// Peak learning rate (AdamW).
    #[config(default = 1e-3)]
    pub lr: f64,
    /// Linear warm-up steps before the cosine decay.
    #[config(default = 100)]
    pub warmup: usize,
    /// AdamW weight decay.
    #[config(default = 1e-6)]
    pub weight_decay: f64,
    /// Seed of weights, batches and noise.
    #[config(default = 42)]
    pub seed: u64,
    /// Evaluate with EMA weights (Chi et al.'s default) instead of the last weights.
    #[config(default = true)]
    pub ema: bool,
}

impl BcConfig {
    /// The ε-network these settings describe, for observation width `obs_dim` and action
    /// width `act_dim`.
    pub fn net_config(&self, obs_dim: usize, act_dim: usize) -> EpsNetConfig {
        match self.net {
            NetKind::Mlp => EpsNetConfig::Mlp(
                EpsMlpConfig::new(act_dim, self.horizon, obs_dim, self.obs_steps)
                    .with_hidden(self.hidden)
                    .with_layers(self.layers),
            ),
            NetKind::Transformer => EpsNetConfig::Transformer(
                EpsTransformerConfig::new(act_dim, self.horizon, obs_dim, self.obs_steps)
                    .with_width(self.width)
                    .with_heads(self.heads)
                    .with_layers(self.tf_layers)
                    .with_ff(self.ff),
            ),
        }
    }
}

/// Learning rate at `step`: linear warm-up to `lr`, then cosine decay to 0.
pub fn lr_at(cfg: &BcConfig, step: usize) -> f64 {
    if step < cfg.warmup {
        cfg.lr * (step + 1) as f64 / cfg.warmup as f64
    } else {
        let p = (step - cfg.warmup) as f64 / (cfg.steps.saturating_sub(cfg.warmup)).max(1) as f64;
        cfg.lr * 0.5 * (1.0 + (std::f64::consts::PI * p.min(1.0)).cos())
    }
}

/// A trained diffusion policy with its normalisers.
#[derive(Debug, Clone)]
pub struct DiffusionPolicy {
    /// Settings it was trained with.
    pub config: BcConfig,
    /// The ε-net.
    pub model: EpsNet,
    /// Observation normaliser.
    pub obs_norm: Normalizer,
    /// Action normaliser.
    pub act_norm: Normalizer,
    /// Observation width.
    pub obs_dim: usize,
    /// Action width.
    pub act_dim: usize,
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

/// A BC training in progress: it can be checkpointed and resumed exactly.
///
/// Step k draws its batch and noise from its own ChaCha8 stream (seeded by the config seed
/// and k), so a resumed run needs no RNG state: the model, the optimiser state and the step
/// counter determine everything that follows.
pub struct Trainer {
    /// Settings.
    pub config: BcConfig,
    /// The ε-net being trained (on an autodiff device).
    pub model: EpsNet,
    /// Exponential moving average of the weights (plain device).
    pub ema: EpsNet,
    opt: burn::optim::ModuleOptimizer,
    /// Steps done.
    pub step: usize,
    data: Windows,
    schedule: Schedule,
    obs_norm: Normalizer,
    act_norm: Normalizer,
    obs_dim: usize,
    act_dim: usize,
}

/// What a resumable checkpoint stores beside the weights and optimiser state.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct TrainerMeta {
    step: usize,
    config: BcConfig,
}

/// Writes `path` through `write(tmp)` to a sibling temporary file, then renames it.
fn save_atomic<E: std::fmt::Display>(
    path: &std::path::Path,
    write: impl FnOnce(&std::path::Path) -> Result<(), E>,
) -> crate::io::ReadResult<()> {
    let tmp = crate::io::tmp_path(path);
    write(&tmp).map_err(|e| record_err(path, e))?;
    std::fs::rename(&tmp, path).map_err(|e| crate::io::ReadError::io(path, e))
}

fn record_err(path: &std::path::Path, e: impl std::fmt::Display) -> crate::io::ReadError {
    crate::io::ReadError::Value {
        path: path.to_path_buf(),
        key: "/".into(),
        detail: e.to_string(),
        hint: "the checkpoint is missing or corrupt".into(),
    }
}

impl Trainer {
    /// Starts training from freshly initialised weights.
    pub fn new(store: &TrajectoryStore, cfg: &BcConfig) -> Self {
        let device = crate::backend::train_device();
        let (od, ad) = (store.obs_dim(), store.act_dim());
        let on = Normalizer::fit(&store.observations);
        let an = Normalizer::fit(&store.actions);
        let data = windows(store, cfg, &on, &an);
        let net = cfg.net_config(od, ad);
        let model = net.init_seeded(&device, cfg.seed);
        // A plain-device module holding a copy of the weights (an update with decay 0 copies).
        let ema = super::ema::ema_update(
            net.init_seeded(&crate::backend::device(), cfg.seed),
            &model,
            0,
        );
        Trainer {
            config: cfg.clone(),
            ema,
            model,
            opt: AdamWConfig::new()
                .with_weight_decay(cfg.weight_decay as f32)
                .init(),
            step: 0,
            data,
            schedule: Schedule::squared_cosine(cfg.diffusion_steps),
            obs_norm: on,
            act_norm: an,
            obs_dim: od,
            act_dim: ad,
        }
    }

    /// Runs one optimiser step and returns its loss.
    pub fn step(&mut self) -> f32 {
        let cfg = &self.config;
        let device = self.model_device();
        let mut rng = ChaCha8Rng::seed_from_u64(
            cfg.seed ^ 0xBC ^ (self.step as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15),
        );
        let (cond, x0) = sample_batch(
            &self.data,
            cfg,
            self.obs_dim,
            self.act_dim,
            &mut rng,
            &device,
        );
        let loss = ddpm_loss(&self.model, &self.schedule, x0, cond, &mut rng);
        let lv = loss.clone().into_scalar::<f32>();
        let g = GradientsParams::from_grads(loss.backward(), &self.model);
        let lr = lr_at(cfg, self.step);
        self.model = self.opt.step(lr, self.model.clone(), g);
        self.ema = super::ema::ema_update(self.ema.clone(), &self.model, self.step);
        self.step += 1;
        lv
    }

    fn model_device(&self) -> Device {
        crate::backend::train_device()
    }

    /// Writes `<stem>.bpk` (weights), `<stem>.ema.bpk` (averaged weights), `<stem>.optim.bpk`
    /// (optimiser) and `<stem>.json` (step, config), each atomically.
    pub fn save(&self, stem: &std::path::Path) -> crate::io::ReadResult<()> {
        let w = stem.with_extension("bpk");
        save_atomic(&w, |tmp| self.model.clone().save_file(tmp))?;
        let e = stem.with_extension("ema.bpk");
        save_atomic(&e, |tmp| self.ema.clone().save_file(tmp))?;
        let o = stem.with_extension("optim.bpk");
        save_atomic(&o, |tmp| self.opt.save(tmp))?;
        let j = stem.with_extension("json");
        let meta = TrainerMeta {
            step: self.step,
            config: self.config.clone(),
        };
        crate::io::write_atomic(&j, &serde_json::to_vec_pretty(&meta).expect("serialisable"))
            .map_err(|e| crate::io::ReadError::io(&j, e))
    }

    /// Resumes from a checkpoint written by [`Trainer::save`] on the same data.
    pub fn resume(store: &TrajectoryStore, stem: &std::path::Path) -> crate::io::ReadResult<Self> {
        let j = stem.with_extension("json");
        let b = std::fs::read(&j).map_err(|e| crate::io::ReadError::io(&j, e))?;
        let meta: TrainerMeta = serde_json::from_slice(&b).map_err(|e| record_err(&j, e))?;
        let mut t = Trainer::new(store, &meta.config);
        let w = stem.with_extension("bpk");
        t.model = t
            .model
            .clone()
            .try_load_file(&w)
            .map_err(|e| record_err(&w, e))?;
        let e = stem.with_extension("ema.bpk");
        t.ema = t
            .ema
            .clone()
            .try_load_file(&e)
            .map_err(|x| record_err(&e, x))?;
        let o = stem.with_extension("optim.bpk");
        t.opt = t.opt.load(&o).map_err(|e| record_err(&o, e))?;
        t.step = meta.step;
        Ok(t)
    }

    /// The trained policy: the EMA weights (or the last ones when `ema` is off), detached
    /// from autodiff.
    pub fn finish(self) -> DiffusionPolicy {
        let model = if self.config.ema {
            self.ema
        } else {
            self.model.valid()
        };
        DiffusionPolicy {
            config: self.config,
            model,
            obs_norm: self.obs_norm,
            act_norm: self.act_norm,
            obs_dim: self.obs_dim,
            act_dim: self.act_dim,
        }
    }
}

/// Trains a diffusion policy by behaviour cloning; `progress(step, loss)` after every step.
pub fn train_bc(
    store: &TrajectoryStore,
    cfg: &BcConfig,
    mut progress: impl FnMut(usize, f32),
) -> DiffusionPolicy {
    let mut t = Trainer::new(store, cfg);
    while t.step < cfg.steps {
        let s = t.step;
        let l = t.step();
        progress(s, l);
    }
    t.finish()
}

/// Evaluation result.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Evaluation {
    /// Episode returns.
    pub returns: Vec<f64>,
    /// Mean return.
    pub mean: f64,
    /// Standard deviation of the returns.
    pub std: f64,
    /// The paper's score: D4RL normalised score of the mean for locomotion, success rate
    /// in % for manipulation (Table 1).
    pub normalised: f64,
    /// Share of episodes that completed every sub-task (manipulation only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub success: Option<f64>,
    /// Most sub-tasks completed in each episode (manipulation only; Franka Kitchen's
    /// p1–p4 are the shares of episodes with at least 1–4).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub tasks_done: Vec<u32>,
    /// Sub-tasks a success needs (manipulation only: 1, or 4 for Franka Kitchen).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tasks: Option<u32>,
}

impl Evaluation {
    /// Share of episodes that completed at least `k` sub-tasks (Franka Kitchen's p_k).
    pub fn at_least(&self, k: u32) -> Option<f64> {
        (!self.tasks_done.is_empty()).then(|| {
            self.tasks_done.iter().filter(|&&d| d >= k).count() as f64
                / self.tasks_done.len() as f64
        })
    }
}

/// A policy that samples normalised action chunks from normalised observation windows.
pub trait ChunkPolicy {
    /// The window settings (H, To, Ta) it was trained with.
    fn config(&self) -> &BcConfig;
    /// Observation normaliser (its width is O).
    fn obs_norm(&self) -> &Normalizer;
    /// Action normaliser (its width is A).
    fn act_norm(&self) -> &Normalizer;
    /// Samples one chunk per condition, deterministically given `seed`.
    ///
    /// Shapes: `cond` `[B, To, O]` → `[B, H, A]`.
    fn sample_chunk(&self, cond: Tensor<3>, seed: u64) -> Tensor<3>;
}

impl ChunkPolicy for DiffusionPolicy {
    fn config(&self) -> &BcConfig {
        &self.config
    }
    fn obs_norm(&self) -> &Normalizer {
        &self.obs_norm
    }
    fn act_norm(&self) -> &Normalizer {
        &self.act_norm
    }
    fn sample_chunk(&self, cond: Tensor<3>, seed: u64) -> Tensor<3> {
        let s = Schedule::squared_cosine(self.config.diffusion_steps);
        let shape = (self.config.horizon, self.act_dim);
        sample_ddim(&self.model, &s, cond, shape, self.config.ddim_steps, seed)
    }
}

impl ChunkPolicy for super::gmm::GmmPolicy {
    fn config(&self) -> &BcConfig {
        &self.config
    }
    fn obs_norm(&self) -> &Normalizer {
        &self.obs_norm
    }
    fn act_norm(&self) -> &Normalizer {
        &self.act_norm
    }
    fn sample_chunk(&self, cond: Tensor<3>, seed: u64) -> Tensor<3> {
        self.model.sample(cond, seed)
    }
}

/// Rolls the policy out for `episodes` episodes in `batch` environments in lockstep,
/// replanning every Ta steps (DDIM for diffusion policies).
pub fn evaluate(
    policy: &impl ChunkPolicy,
    env: EnvKind,
    episodes: usize,
    seed: u64,
) -> Result<Evaluation, EnvError> {
    evaluate_observed(policy, env, episodes, seed, &mut |_| {})
}

/// Manipulation episodes run at most this many at once by default (one worker process
/// each, ~440 MB for Lift); locomotion episodes all at once. Episode `k` always resets with
/// the stream `seed + k`, but the diffusion noise is drawn per batch, so results depend on
/// the batch size: change it (`UAPA_EVAL_WORKERS`) only together with the seeds you compare.
pub const WORKER_BATCH: usize = 20;

/// `$UAPA_EVAL_WORKERS`, else [`WORKER_BATCH`].
pub fn worker_batch() -> usize {
    std::env::var("UAPA_EVAL_WORKERS")
        .ok()
        .and_then(|s| s.parse::<usize>().ok())
        .filter(|&n| n > 0)
        .unwrap_or(WORKER_BATCH)
}

/// [`evaluate`], showing `on_frame` every state of every episode (after reset and after each
/// step, in step order), e.g. for recordings. The observer cannot change the rollout.
pub fn evaluate_observed(
    policy: &impl ChunkPolicy,
    env: EnvKind,
    episodes: usize,
    seed: u64,
    on_frame: &mut dyn FnMut(crate::envs::Frame<'_>),
) -> Result<Evaluation, EnvError> {
    run_episodes(policy, env, episodes, seed, on_frame, None)
}

/// Rolls the policy out as [`evaluate`] does and records every episode: the transitions
/// (observations, executed actions, rewards, simulator states; an episode that succeeds
/// ends there as a termination, one that reaches the horizon as a time-out) and the
/// evaluation of the same episodes. The paper's protocol labels such rollouts of the BC
/// reference for the manipulation tasks.
pub fn rollouts(
    policy: &impl ChunkPolicy,
    env: EnvKind,
    episodes: usize,
    seed: u64,
) -> Result<(Evaluation, TrajectoryStore), EnvError> {
    let mut rows = Vec::new();
    let e = run_episodes(policy, env, episodes, seed, &mut |_| {}, Some(&mut rows))?;
    let (obs_dim, act_dim) = (policy.obs_norm().lo.len(), policy.act_norm().lo.len());
    Ok((e, EpisodeRows::into_store(rows, obs_dim, act_dim)))
}

fn run_episodes(
    policy: &impl ChunkPolicy,
    env: EnvKind,
    episodes: usize,
    seed: u64,
    on_frame: &mut dyn FnMut(crate::envs::Frame<'_>),
    mut record: Option<&mut Vec<EpisodeRows>>,
) -> Result<Evaluation, EnvError> {
    let batch = if env.is_manipulation() {
        worker_batch()
    } else {
        episodes.max(1)
    };
    let mut returns = Vec::with_capacity(episodes);
    let mut best = Vec::with_capacity(episodes);
    let mut tasks = None;
    let mut start = 0;
    while start < episodes {
        let n = batch.min(episodes - start);
        let (r, b, t) = run_chunk(policy, env, start, n, seed, on_frame, record.as_deref_mut())?;
        returns.extend(r);
        best.extend(b);
        tasks = t;
        start += n;
    }
    let (mean, std) = crate::envs::rollout::mean_std(&returns);
    let success =
        tasks.map(|n| best.iter().filter(|&&b| b >= n).count() as f64 / episodes.max(1) as f64);
    Ok(Evaluation {
        normalised: match success {
            Some(s) => 100.0 * s,
            None => env.normalised_score(mean),
        },
        returns,
        mean,
        std,
        success,
        tasks_done: if tasks.is_some() { best } else { Vec::new() },
        tasks,
    })
}

/// Episodes `first .. first + episodes` in lockstep: their returns, most sub-tasks done, and
/// the sub-tasks of a success.
#[allow(clippy::type_complexity)]
fn run_chunk(
    policy: &impl ChunkPolicy,
    env: EnvKind,
    first: usize,
    episodes: usize,
    seed: u64,
    on_frame: &mut dyn FnMut(crate::envs::Frame<'_>),
    record: Option<&mut Vec<EpisodeRows>>,
) -> Result<(Vec<f64>, Vec<u32>, Option<u32>), EnvError> {
    let cfg = policy.config();
    let (obs_norm, act_norm) = (policy.obs_norm(), policy.act_norm());
    let (obs_dim, act_dim) = (obs_norm.lo.len(), act_norm.lo.len());
    let device = crate::backend::device();
    // The first chunk samples with `seed` itself, so a single chunk (locomotion) is what
    // evaluation always was.
    let sample_seed = if first == 0 {
        seed
    } else {
        seed ^ (first as u64).wrapping_mul(0x0100_0000_01B3)
    };
    let mut envs = crate::envs::make_many(env, episodes)?;
    let mut recs: Vec<EpisodeRows> = (0..episodes).map(|_| EpisodeRows::default()).collect();
    let mut hist: Vec<Vec<Vec<f64>>> = Vec::new();
    for (i, e) in envs.iter_mut().enumerate() {
        let k = first + i;
        let mut rng = ChaCha8Rng::seed_from_u64(seed.wrapping_add(k as u64));
        let o = e.reset(&mut rng)?;
        hist.push(vec![o; cfg.obs_steps]);
        on_frame(crate::envs::Frame {
            episode: k,
            t: 0,
            reward: 0.0,
            env: &**e,
        });
    }
    let tasks = envs.first().and_then(|e| e.tasks());
    let mut done = vec![false; episodes];
    let mut returns = vec![0.0; episodes];
    let mut best = vec![0u32; episodes];
    let mut t = 0;
    let mut round = 0u64;
    let max = envs.first().map_or(0, |e| e.max_episode_steps());
    while t < max && done.iter().any(|d| !d) {
        let active: Vec<usize> = (0..episodes).filter(|&k| !done[k]).collect();
        let mut cond = Vec::new();
        for &k in &active {
            for o in &hist[k] {
                let of: Vec<f32> = o.iter().map(|&x| x as f32).collect();
                obs_norm.normalize(&of, &mut cond);
            }
        }
        let cond = Tensor::from_data(
            TensorData::new(cond, [active.len(), cfg.obs_steps, obs_dim]),
            &device,
        );
        let chunk = policy.sample_chunk(cond, sample_seed ^ round.wrapping_mul(0x9E37));
        round += 1;
        let chunk: Vec<f32> = chunk.into_data().try_to_vec::<f32>().expect("f32 tensor");
        let per = cfg.horizon * act_dim;
        for j in 0..cfg.act_steps {
            let row = cfg.obs_steps - 1 + j;
            // (row of the sampled chunk, episode) of the episodes still running.
            let running: Vec<(usize, usize)> = active
                .iter()
                .enumerate()
                .filter(|&(_, &k)| !done[k])
                .map(|(i, &k)| (i, k))
                .collect();
            let mut actions = Vec::with_capacity(running.len());
            for &(i, k) in &running {
                let a: Vec<f64> = (0..act_dim)
                    .map(|d| {
                        act_norm
                            .denormalize(d, chunk[i * per + row.min(cfg.horizon - 1) * act_dim + d])
                            as f64
                    })
                    .collect();
                if record.is_some() {
                    let r = &mut recs[k];
                    r.obs
                        .extend(hist[k].last().expect("history").iter().map(|&x| x as f32));
                    r.act.extend(a.iter().map(|&x| x as f32));
                    r.state.extend(envs[k].state());
                }
                actions.push(a);
            }
            // Every running episode steps at once (workers in parallel); frames are reported
            // in episode order afterwards.
            let steps = {
                let mut refs: Vec<_> = envs
                    .iter_mut()
                    .enumerate()
                    .filter(|(k, _)| running.iter().any(|r| r.1 == *k))
                    .map(|(_, e)| e.as_mut())
                    .collect();
                let acts: Vec<&[f64]> = actions.iter().map(Vec::as_slice).collect();
                crate::envs::step_all(&mut refs, &acts)?
            };
            for ((_, k), st) in running.into_iter().zip(steps) {
                returns[k] += st.reward;
                on_frame(crate::envs::Frame {
                    episode: first + k,
                    t: t + 1,
                    reward: st.reward,
                    env: &*envs[k],
                });
                best[k] = best[k].max(st.tasks_done.unwrap_or(0));
                // robomimic's rollouts stop at the first success.
                let succeeded = tasks.is_some_and(|n| best[k] >= n);
                if record.is_some() {
                    let r = &mut recs[k];
                    let end = st.terminated || succeeded;
                    r.next.extend(st.obs.iter().map(|&x| x as f32));
                    r.rew.push(st.reward as f32);
                    r.term.push(end);
                    r.timeout.push(!end && t + 1 >= max);
                }
                hist[k].remove(0);
                hist[k].push(st.obs);
                if st.terminated || succeeded {
                    done[k] = true;
                }
            }
            t += 1;
            if t >= max {
                break;
            }
        }
    }
    if let Some(out) = record {
        out.extend(recs);
    }
    Ok((returns, best, tasks))
}

#[cfg(test)]
mod evaluation_tests {
    use super::Evaluation;

    #[test]
    fn at_least_counts_episodes_with_k_subtasks() {
        let e = Evaluation {
            returns: vec![0.0; 5],
            mean: 0.0,
            std: 0.0,
            normalised: 20.0,
            success: Some(0.2),
            tasks_done: vec![0, 1, 2, 4, 2],
            tasks: Some(4),
        };
        let p: Vec<f64> = (1..=4).map(|k| e.at_least(k).unwrap()).collect();
        assert_eq!(p, [0.8, 0.6, 0.2, 0.2]);
        let loco = Evaluation {
            tasks_done: vec![],
            success: None,
            tasks: None,
            ..e
        };
        assert_eq!(loco.at_least(1), None);
    }
}
