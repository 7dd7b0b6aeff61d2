//! One alignment run: a copy θ of the reference policy optimised on preference pairs, round
//! after round (Def. 3.1), the reference frozen.
//!
//! Every step draws its pairs, diffusion steps and noise from its own ChaCha8 stream
//! (seed, round, step), so a run is deterministic and a round can be repeated exactly.

use burn::module::Module;
use burn::optim::{AdamWConfig, GradientsParams, ModuleOptimizer};
use burn::tensor::{Device, Tensor};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::instruments::{grad_norm, GradNorms, GRAD_NORMS_EVERY};
use super::loss::AbarEstimator;
use super::method::AlignConfig;
use super::terms::{losses, scalar};
pub use super::terms::{NonFinite, Terms};
use crate::policy::bc::DiffusionPolicy;
use crate::policy::config::BcConfig;
use crate::policy::ema::ema_update;
use crate::policy::gmm::{GmmNet, GmmPolicy};
use crate::policy::net::EpsNet;
use crate::policy::segments::{Discount, SegmentWindows};
use crate::policy::Schedule;

/// A reference policy to align.
// One or two of these live per run; boxing would only add indirection.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
pub enum Reference {
    /// A diffusion policy (Diff-* methods).
    Diffusion(DiffusionPolicy),
    /// A Gaussian-mixture policy (BET-* methods).
    Gmm(GmmPolicy),
}

impl Reference {
    /// Rolls the policy out in MuJoCo (see [`crate::policy::eval::evaluate`]).
    pub fn evaluate(
        &self,
        env: crate::envs::EnvKind,
        episodes: usize,
        seed: u64,
    ) -> Result<crate::policy::eval::Evaluation, crate::envs::locomotion::EnvError> {
        self.evaluate_observed(env, episodes, seed, &mut |_| {})
    }

    /// [`Reference::evaluate`], showing every state to `on_frame`
    /// (see [`crate::policy::eval::evaluate_observed`]).
    pub fn evaluate_observed(
        &self,
        env: crate::envs::EnvKind,
        episodes: usize,
        seed: u64,
        on_frame: &mut dyn FnMut(crate::envs::Frame<'_>),
    ) -> Result<crate::policy::eval::Evaluation, crate::envs::locomotion::EnvError> {
        use crate::policy::eval::evaluate_observed;
        match self {
            Reference::Diffusion(p) => evaluate_observed(p, env, episodes, seed, on_frame),
            Reference::Gmm(p) => evaluate_observed(p, env, episodes, seed, on_frame),
        }
    }

    /// Recorded episodes of the policy, every state shown to `on_frame` (see
    /// [`crate::policy::eval::rollouts`]).
    pub fn rollouts(
        &self,
        env: crate::envs::EnvKind,
        episodes: usize,
        seed: u64,
        on_frame: &mut dyn FnMut(crate::envs::Frame<'_>),
    ) -> Result<
        (
            crate::policy::eval::Evaluation,
            crate::data::store::TrajectoryStore,
        ),
        crate::envs::EnvError,
    > {
        use crate::policy::eval::rollouts;
        match self {
            Reference::Diffusion(p) => rollouts(p, env, episodes, seed, on_frame),
            Reference::Gmm(p) => rollouts(p, env, episodes, seed, on_frame),
        }
    }

    /// The BC settings (windows) of the policy.
    pub fn bc_config(&self) -> &BcConfig {
        match self {
            Reference::Diffusion(p) => &p.config,
            Reference::Gmm(p) => &p.config,
        }
    }
}

#[allow(clippy::large_enum_variant)] // one per aligner
pub(super) enum Learner {
    Diffusion {
        theta: EpsNet,
        reference: EpsNet,
        schedule: Schedule,
        /// What both networks predict; the losses see them as ε-predictors
        /// ([`crate::policy::diffusion::AsEpsilon`]).
        prediction: crate::policy::config::Prediction,
    },
    Gmm {
        theta: GmmNet,
        reference: GmmNet,
    },
}

impl Learner {
    /// A copy whose θ has fresh autodiff leaves (same parameter ids and values), so a
    /// forward on it builds a graph of its own: what lets shards of a step run their forward
    /// and backward on separate threads without sharing (and locking) one graph.
    pub(super) fn fresh(&self) -> Learner {
        match self {
            Learner::Diffusion {
                theta,
                reference,
                schedule,
                prediction,
            } => Learner::Diffusion {
                theta: crate::policy::shard::fresh(theta),
                reference: reference.clone(),
                schedule: schedule.clone(),
                prediction: *prediction,
            },
            Learner::Gmm { theta, reference } => Learner::Gmm {
                theta: crate::policy::shard::fresh(theta),
                reference: reference.clone(),
            },
        }
    }

    /// θ's gradients as parameters.
    pub(super) fn params(&self, grads: burn::tensor::Gradients) -> GradientsParams {
        match self {
            Learner::Diffusion { theta, .. } => GradientsParams::from_grads(grads, theta),
            Learner::Gmm { theta, .. } => GradientsParams::from_grads(grads, theta),
        }
    }
}

/// A step's gradient before it is applied: the unsharded total, not yet backpropagated
/// (so a non-finite total is refused before any backward), or the shards' summed gradients.
#[allow(clippy::large_enum_variant)] // one per step, moved once
pub(super) enum Pending {
    Total(Tensor<1>),
    Grads(GradientsParams),
}

/// An alignment in progress.
pub struct Aligner {
    /// Settings.
    pub config: AlignConfig,
    pub(super) learner: Learner,
    base: Reference,
    pub(super) data: SegmentWindows,
    pub(super) weights: Vec<f32>,
    pub(super) priors: Vec<(f32, f32)>,
    pub(super) abar: AbarEstimator,
    opt: ModuleOptimizer,
    /// Current round.
    pub round: usize,
    /// Steps done in the current round.
    pub step: usize,
    /// Measure the terms' gradient norms every this many steps of a round (0: never;
    /// default [`GRAD_NORMS_EVERY`]). Each measurement costs three more forward and backward
    /// passes; the optimisation itself is unchanged.
    pub grad_norms_every: usize,
    /// The moving average of θ when `config.ema` (plain device), starting at the reference.
    ema: Option<Reference>,
}

impl Aligner {
    /// Continues from θ = `theta` (a policy of the same shape as the reference, e.g. the θ
    /// saved after an earlier round).
    pub fn with_theta(
        reference: Reference,
        theta: &Reference,
        data: SegmentWindows,
        config: AlignConfig,
    ) -> Self {
        let mut al = Aligner::new(reference, data, config);
        match (&mut al.learner, theta) {
            (Learner::Diffusion { theta: t, .. }, Reference::Diffusion(p)) => {
                *t = p.model.clone().train()
            }
            (Learner::Gmm { theta: t, .. }, Reference::Gmm(p)) => *t = p.model.clone().train(),
            _ => {}
        }
        al
    }

    /// Starts from θ = the reference.
    pub fn new(reference: Reference, data: SegmentWindows, config: AlignConfig) -> Self {
        let discount = if config.method.mean_windows() {
            Discount::Mean
        } else {
            Discount::Gamma(config.gamma as f32)
        };
        let weights = data.weights(discount);
        let learner = match &reference {
            Reference::Diffusion(p) => Learner::Diffusion {
                theta: p.model.clone().train(),
                reference: p.model.clone(),
                schedule: Schedule::squared_cosine(p.config.diffusion_steps),
                prediction: p.config.prediction,
            },
            Reference::Gmm(p) => Learner::Gmm {
                theta: p.model.clone().train(),
                reference: p.model.clone(),
            },
        };
        let priors = vec![(1.0, 1.0); data.segments];
        let ema = config.ema.then(|| reference.clone());
        Aligner {
            abar: AbarEstimator::new(config.abar, config.abar_rho),
            opt: AdamWConfig::new()
                .with_weight_decay(config.weight_decay as f32)
                .init(),
            config,
            learner,
            base: reference,
            data,
            weights,
            priors,
            round: 0,
            step: 0,
            grad_norms_every: GRAD_NORMS_EVERY,
            ema,
        }
    }

    /// The running Ā estimate (`abar = "ema"`; `None` before the round's first step).
    pub fn abar_running(&self) -> Option<f64> {
        self.abar.value()
    }

    /// The segment windows being aligned on.
    pub fn data(&self) -> &SegmentWindows {
        &self.data
    }

    /// Continues the moving average of θ from `ema` (the average saved after an earlier
    /// round); ignored unless `config.ema`.
    pub fn set_ema(&mut self, ema: &Reference) {
        if self.ema.is_some() {
            self.ema = Some(ema.clone());
        }
    }

    /// Sets the per-segment Beta prior parameters (α_τ, β_τ).
    pub fn set_priors(&mut self, priors: &[(f64, f64)]) {
        self.priors = priors.iter().map(|&(a, b)| (a as f32, b as f32)).collect();
    }

    /// Starts round `r`: a fresh optimiser (the learning rate schedule restarts) and a fresh
    /// Ā estimate; θ carries over.
    pub fn start_round(&mut self, r: usize) {
        self.round = r;
        self.step = 0;
        self.opt = AdamWConfig::new()
            .with_weight_decay(self.config.weight_decay as f32)
            .init();
        self.abar = AbarEstimator::new(self.config.abar, self.config.abar_rho);
    }

    fn rng(&self, salt: u64) -> ChaCha8Rng {
        ChaCha8Rng::seed_from_u64(
            self.config.seed
                ^ salt
                ^ ((self.round as u64) << 40)
                ^ (self.step as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15),
        )
    }

    /// One optimiser step on a batch drawn from `pairs` ((first segment, second segment,
    /// y = share of votes for the first)).
    pub fn train_step(&mut self, pairs: &[(usize, usize, f32)]) -> Result<Terms, NonFinite> {
        let (grads, terms) = self.step_gradient(pairs)?;
        self.apply(grads);
        Ok(terms)
    }

    /// The gradient the next [`Aligner::train_step`] would apply, flattened in θ's parameter
    /// order, and its terms; θ and the optimiser are left as they are (the running Ā
    /// advances as a step's would). To compare, e.g., sharded with unsharded steps.
    pub fn gradient(
        &mut self,
        pairs: &[(usize, usize, f32)],
    ) -> Result<(Vec<f32>, Terms), NonFinite> {
        let (grads, terms) = self.step_gradient(pairs)?;
        let flat = match &self.learner {
            Learner::Diffusion { theta, .. } => crate::policy::shard::flat_grads(theta, &grads),
            Learner::Gmm { theta, .. } => crate::policy::shard::flat_grads(theta, &grads),
        };
        Ok((flat, terms))
    }

    /// The step's batch, gradient and terms (the gradient norms measured when due).
    fn step_gradient(
        &mut self,
        pairs: &[(usize, usize, f32)],
    ) -> Result<(GradientsParams, Terms), NonFinite> {
        if self.base.bc_config().dropout > 0.0 {
            // θ keeps the reference's transformer dropout; its masks come from burn's global
            // RNG, seeded per step and held for the step as BC does (reproducible with one
            // shard).
            use rand::Rng;
            let seed = self.rng(0xD209).next_u64();
            let device = crate::policy::backend::train_device();
            return crate::policy::layers::with_seeded_rng(&device, seed, || {
                self.step_gradient_unlocked(pairs)
            });
        }
        self.step_gradient_unlocked(pairs)
    }

    fn step_gradient_unlocked(
        &mut self,
        pairs: &[(usize, usize, f32)],
    ) -> Result<(GradientsParams, Terms), NonFinite> {
        let cfg = self.config.clone();
        let device = crate::policy::backend::train_device();
        let plain = crate::policy::backend::device();
        let mut rng = self.rng(0xA11);
        let b = cfg.batch.min(pairs.len()).max(1);
        let picked: Vec<(usize, usize, f32)> = (0..b)
            .map(|_| pairs[rng.random_range(0..pairs.len())])
            .collect();
        let segs: Vec<usize> = picked
            .iter()
            .map(|p| p.0)
            .chain(picked.iter().map(|p| p.1))
            .collect();
        // The instruments replay this step's forward with the same noise and Ā state.
        let every = self.grad_norms_every;
        let replay = (every > 0 && self.step.is_multiple_of(every))
            .then(|| (rng.clone(), self.abar.clone()));
        let shards = cfg.shards.min(b);
        let (pending, mut terms, used) = if shards > 1 {
            let mut abar = self.abar.clone();
            let out = self.sharded_grads(
                &picked, &segs, &mut rng, shards, &mut abar, None, &device, &plain,
            );
            self.abar = abar;
            out
        } else {
            let f = self.forward(&segs, &mut rng, &device, &plain);
            let (parts, mut terms) = losses(
                &cfg,
                &mut self.abar,
                &self.priors,
                f,
                &picked,
                &segs,
                &device,
            );
            let used = [parts.prior.is_some(), parts.bc.is_some()];
            let total = parts.total();
            terms.total = scalar(&total);
            (Pending::Total(total), terms, used)
        };
        for (name, v) in [
            ("total", terms.total),
            ("mle", terms.mle),
            ("prior", terms.prior),
            ("bc", terms.bc),
        ] {
            if !v.is_finite() {
                return Err(NonFinite {
                    round: self.round,
                    step: self.step,
                    term: name,
                    value: v,
                });
            }
        }
        if let Some((rng0, abar0)) = replay {
            terms.grad_norms =
                Some(self.grad_norms(&segs, &picked, &rng0, &abar0, used, &device, &plain));
        }
        let grads = match pending {
            Pending::Total(total) => self.learner.params(total.backward()),
            Pending::Grads(g) => g,
        };
        Ok((grads, terms))
    }

    /// One optimiser step with `grads` (and the moving average of θ when `config.ema`).
    fn apply(&mut self, grads: GradientsParams) {
        let cfg = &self.config;
        let lr = cfg.lr_at(self.step);
        let opt = &mut self.opt;
        // The average's schedule runs over the run's global step, so it carries across
        // rounds and a resumed run continues it exactly.
        let global = self.round * cfg.steps + self.step;
        match (&mut self.learner, &mut self.ema) {
            (Learner::Diffusion { theta, .. }, ema) => {
                *theta = opt.step(lr, theta.clone(), grads);
                if let Some(Reference::Diffusion(p)) = ema {
                    p.model = ema_update(p.model.clone(), &*theta, global);
                }
            }
            (Learner::Gmm { theta, .. }, ema) => {
                *theta = opt.step(lr, theta.clone(), grads);
                if let Some(Reference::Gmm(p)) = ema {
                    p.model = ema_update(p.model.clone(), &*theta, global);
                }
            }
        }
        self.step += 1;
    }

    /// ‖∇_θ‖ of each weighted term the step used (`used`: prior, BC; the likelihood always),
    /// replaying the step's forward from `rng` and `abar` once per term, since a backward
    /// consumes its graph; θ, the optimiser and the running Ā are left as they were.
    #[allow(clippy::too_many_arguments)]
    fn grad_norms(
        &self,
        segs: &[usize],
        picked: &[(usize, usize, f32)],
        rng: &ChaCha8Rng,
        abar: &AbarEstimator,
        used: [bool; 2],
        device: &Device,
        plain: &Device,
    ) -> GradNorms {
        let shards = self.config.shards.min(picked.len());
        let norm_of = |k: usize| {
            if shards > 1 {
                let (g, _, _) = self.sharded_grads(
                    picked,
                    segs,
                    &mut rng.clone(),
                    shards,
                    &mut abar.clone(),
                    Some(k),
                    device,
                    plain,
                );
                let Pending::Grads(g) = g else {
                    unreachable!("the sharded step returns gradients")
                };
                return match &self.learner {
                    Learner::Diffusion { theta, .. } => grad_norm(theta, &g),
                    Learner::Gmm { theta, .. } => grad_norm(theta, &g),
                };
            }
            let f = self.forward(segs, &mut rng.clone(), device, plain);
            let (p, _) = losses(
                &self.config,
                &mut abar.clone(),
                &self.priors,
                f,
                picked,
                segs,
                device,
            );
            let Some(term) = [Some(p.mle), p.prior, p.bc].into_iter().nth(k).flatten() else {
                return 0.0;
            };
            let grads = term.backward();
            match &self.learner {
                Learner::Diffusion { theta, .. } => {
                    grad_norm(theta, &GradientsParams::from_grads(grads, theta))
                }
                Learner::Gmm { theta, .. } => {
                    grad_norm(theta, &GradientsParams::from_grads(grads, theta))
                }
            }
        };
        let [prior, bc] = used;
        GradNorms {
            mle: norm_of(0),
            prior: if prior { norm_of(1) } else { 0.0 },
            bc: if bc { norm_of(2) } else { 0.0 },
        }
    }

    /// A(τ) of every segment under the current θ (no gradient), one noise draw per window
    /// from `seed`, averaged over `draws` draws.
    pub fn advantages(&self, seed: u64, draws: usize) -> Vec<f64> {
        let plain = crate::policy::backend::device();
        let mut out = vec![0.0; self.data.segments];
        let ids: Vec<usize> = (0..self.data.segments).collect();
        let frozen = self.frozen();
        for k in 0..draws.max(1) {
            let mut rng = ChaCha8Rng::seed_from_u64(seed ^ (k as u64) << 32);
            for chunk in ids.chunks(64) {
                let f = frozen.forward(chunk, &mut rng, &plain, &plain);
                let a: Vec<f32> = f.a.into_data().try_to_vec().expect("f32");
                for (&s, &v) in chunk.iter().zip(&a) {
                    out[s] += v as f64 / draws.max(1) as f64;
                }
            }
        }
        out
    }

    /// A copy whose θ lives on the plain device (for evaluation passes).
    fn frozen(&self) -> Aligner {
        let learner = match &self.learner {
            Learner::Diffusion {
                theta,
                reference,
                schedule,
                prediction,
            } => Learner::Diffusion {
                theta: theta.valid(),
                reference: reference.clone(),
                schedule: schedule.clone(),
                prediction: *prediction,
            },
            Learner::Gmm { theta, reference } => Learner::Gmm {
                theta: theta.valid(),
                reference: reference.clone(),
            },
        };
        Aligner {
            config: self.config.clone(),
            learner,
            base: self.base.clone(),
            data: self.data.clone(),
            weights: self.weights.clone(),
            priors: self.priors.clone(),
            abar: self.abar.clone(),
            opt: AdamWConfig::new().init(),
            round: self.round,
            step: self.step,
            grad_norms_every: 0,
            ema: None,
        }
    }

    /// The policy to evaluate: the moving average of θ when `config.ema`, else θ's live
    /// weights ([`Aligner::live`]).
    pub fn policy(&self) -> Reference {
        match &self.ema {
            Some(e) => e.clone(),
            None => self.live(),
        }
    }

    /// The moving average of θ, when `config.ema`.
    pub fn ema(&self) -> Option<&Reference> {
        self.ema.as_ref()
    }

    /// θ's live weights as a policy (plain device), with the reference's normalisers: what
    /// the optimiser continues from.
    pub fn live(&self) -> Reference {
        match (&self.learner, &self.base) {
            (Learner::Diffusion { theta, .. }, Reference::Diffusion(p)) => {
                let mut p = p.clone();
                p.model = theta.valid();
                Reference::Diffusion(p)
            }
            (Learner::Gmm { theta, .. }, Reference::Gmm(p)) => {
                let mut p = p.clone();
                p.model = theta.valid();
                Reference::Gmm(p)
            }
            _ => unreachable!("learner and reference are built together"),
        }
    }
}
