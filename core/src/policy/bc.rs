//! Behaviour cloning of a diffusion policy on windowed chunks of a trajectory store
//! ([`super::windows`]): the resumable trainer and the trained [`DiffusionPolicy`]. Its
//! evaluation is [`super::eval`]'s.

use burn::module::Module;
use burn::optim::{AdamWConfig, GradientsParams};
use burn::tensor::Device;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::config::{lr_at, BcConfig, DecayScope};
use super::diffusion::ddpm_grads;
use super::net::EpsNet;
use super::schedule::Schedule;
use super::windows::{sample_batch, windows, Normalizer, Windows};
use crate::data::store::TrajectoryStore;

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
    #[serde(deserialize_with = "super::config::deserialize_lenient")]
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
        let device = crate::policy::backend::train_device();
        let (od, ad) = (store.obs_dim(), store.act_dim());
        let on = Normalizer::fit(&store.observations);
        let an = Normalizer::fit(&store.actions);
        let data = windows(store, cfg, &on, &an);
        let net = cfg.net_config(od, ad);
        let model = net.init_seeded(&device, cfg.seed);
        // A plain-device module holding a copy of the weights (an update with decay 0 copies).
        let ema = super::ema::ema_update(
            net.init_seeded(&crate::policy::backend::device(), cfg.seed),
            &model,
            0,
        );
        Trainer {
            config: cfg.clone(),
            ema,
            model,
            // With decay on Linear weights only, AdamW decays nothing and `step` decays those
            // weights itself, in the same place AdamW would (before the update).
            opt: AdamWConfig::new()
                .with_weight_decay(match cfg.decay {
                    DecayScope::All => cfg.weight_decay as f32,
                    DecayScope::LinearWeights => 0.0,
                })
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
        let (lv, g) = self.step_gradient();
        let lr = lr_at(&self.config, self.step);
        if self.config.decay == DecayScope::LinearWeights && self.config.weight_decay > 0.0 {
            self.model = decay_linear_weights(
                self.model.clone(),
                (1.0 - lr * self.config.weight_decay) as f32,
            );
        }
        self.model = self.opt.step(lr, self.model.clone(), g);
        self.ema = super::ema::ema_update(self.ema.clone(), &self.model, self.step);
        self.step += 1;
        lv
    }

    /// The loss and gradient the next [`Trainer::step`] would apply, the gradient flattened
    /// in the model's parameter order; nothing changes. To compare, e.g., shard counts.
    pub fn gradient(&self) -> (f32, Vec<f32>) {
        let (lv, g) = self.step_gradient();
        (lv, super::shard::flat_grads(&self.model, &g))
    }

    fn step_gradient(&self) -> (f32, GradientsParams) {
        let cfg = &self.config;
        let device = self.model_device();
        let step_seed = cfg.seed ^ 0xBC ^ (self.step as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
        let mut rng = ChaCha8Rng::seed_from_u64(step_seed);
        let (cond, x0) = sample_batch(
            &self.data,
            cfg,
            self.obs_dim,
            self.act_dim,
            &mut rng,
            &device,
        );
        let run = || {
            ddpm_grads(
                &self.model,
                &self.schedule,
                x0,
                cond,
                &mut rng,
                cfg.shards,
                cfg.prediction,
            )
        };
        if cfg.dropout > 0.0 {
            // Dropout masks come from burn's global RNG: seeded per step and held for the
            // step, a run with one shard is reproducible and resumable (several shards
            // draw in thread order).
            super::layers::with_seeded_rng(&device, step_seed ^ 0xD209, run)
        } else {
            run()
        }
    }

    fn model_device(&self) -> Device {
        crate::policy::backend::train_device()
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
        self.policy()
    }

    /// The policy [`Trainer::finish`] would return now, leaving the training as it is (for
    /// a learning curve's evaluations).
    pub fn policy(&self) -> DiffusionPolicy {
        let model = if self.config.ema {
            self.ema.clone()
        } else {
            self.model.valid()
        };
        DiffusionPolicy {
            config: self.config.clone(),
            model,
            obs_norm: self.obs_norm.clone(),
            act_norm: self.act_norm.clone(),
            obs_dim: self.obs_dim,
            act_dim: self.act_dim,
        }
    }
}

/// Multiplies every rank-2 parameter (the weight matrices of Linear layers, attention's
/// projections included; burn stores no other rank-2 parameter in these nets) by `factor`,
/// keeping ids and autodiff leaves: decoupled weight decay on Linear weights only.
fn decay_linear_weights(model: EpsNet, factor: f32) -> EpsNet {
    struct Decay(f32);
    impl burn::module::ModuleMapper for Decay {
        fn map_float<const D: usize>(
            &mut self,
            param: burn::module::Param<burn::tensor::Tensor<D>>,
        ) -> burn::module::Param<burn::tensor::Tensor<D>> {
            if D != 2 {
                return param;
            }
            let f = self.0;
            // Scaled outside autodiff, then a leaf again as the optimiser leaves it.
            param.map(|t| {
                let grad = t.is_require_grad();
                burn::tensor::Tensor::from_inner(t.inner() * f).set_require_grad(grad)
            })
        }
    }
    model.map(&mut Decay(factor))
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
