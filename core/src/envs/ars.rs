//! Behaviour policies: linear policies trained by Augmented Random Search (Mania et al.,
//! 2018, "V2-t": observation normalisation, top-b directions, reward-std step scaling).
//!
//! Each iteration draws `directions` Gaussian perturbations δ of the weights, runs the
//! policy with W ± ν·δ for one episode each, keeps the `top` directions by max(r+, r−) and
//! steps W += α / (b · σ_R) · Σ (r+ − r−) δ. Observation mean and variance are updated from
//! every state visited. For Hopper the survival bonus is removed during training (ARS's
//! "shift"), so the search rewards moving forward rather than standing still.
//!
//! Everything random comes from a ChaCha8 stream seeded by the config, and rollouts of an
//! iteration run on worker threads without sharing RNGs, so a seed gives the same weights
//! whatever the thread count.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use super::locomotion::EnvError;
use super::rollout::Policy;
use super::{Env, EnvKind, Locomotion, LocomotionConfig};

/// A linear policy on normalised observations: a = W · (o − μ) / σ.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LinearPolicy {
    /// Observation width.
    pub obs_dim: usize,
    /// Action width.
    pub act_dim: usize,
    /// Weights, `act_dim × obs_dim`, row-major.
    pub weights: Vec<f64>,
    /// Observation mean.
    pub obs_mean: Vec<f64>,
    /// Observation standard deviation (floored at 1e-8).
    pub obs_std: Vec<f64>,
    /// Gaussian action noise added when collecting data (0 = deterministic).
    #[serde(default)]
    pub action_noise: f64,
}

impl LinearPolicy {
    /// All-zero weights with identity normalisation.
    pub fn zeros(obs_dim: usize, act_dim: usize) -> Self {
        LinearPolicy {
            obs_dim,
            act_dim,
            weights: vec![0.0; obs_dim * act_dim],
            obs_mean: vec![0.0; obs_dim],
            obs_std: vec![1.0; obs_dim],
            action_noise: 0.0,
        }
    }

    fn act_with(&self, w: &[f64], obs: &[f64], out: &mut [f64]) {
        for (j, o) in out.iter_mut().enumerate() {
            let row = &w[j * self.obs_dim..(j + 1) * self.obs_dim];
            *o = row
                .iter()
                .zip(obs)
                .zip(self.obs_mean.iter().zip(&self.obs_std))
                .map(|((w, x), (m, s))| w * (x - m) / s)
                .sum();
        }
    }
}

impl Policy for LinearPolicy {
    fn act(&self, obs: &[f64], rng: &mut ChaCha8Rng, out: &mut [f64]) {
        self.act_with(&self.weights, obs, out);
        if self.action_noise > 0.0 {
            for a in out.iter_mut() {
                let z: f64 = StandardNormal.sample(rng);
                *a += self.action_noise * z;
            }
        }
    }

    fn name(&self) -> String {
        "ars-linear".into()
    }
}

struct Perturbed<'a> {
    base: &'a LinearPolicy,
    w: Vec<f64>,
}

impl Policy for Perturbed<'_> {
    fn act(&self, obs: &[f64], _rng: &mut ChaCha8Rng, out: &mut [f64]) {
        self.base.act_with(&self.w, obs, out);
    }
    fn name(&self) -> String {
        "ars-perturbed".into()
    }
}

/// ARS hyper-parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ArsConfig {
    /// Task.
    pub env: EnvKind,
    /// Iterations.
    pub iterations: usize,
    /// Directions per iteration (N).
    pub directions: usize,
    /// Directions used for the update (b).
    pub top: usize,
    /// Step size α.
    pub step_size: f64,
    /// Exploration noise ν.
    pub noise: f64,
    /// Episode horizon during training.
    pub horizon: usize,
    /// Worker threads.
    pub threads: usize,
    /// Seed.
    pub seed: u64,
    /// Evaluate (deterministically, without noise) every this many iterations.
    pub eval_every: usize,
    /// Episodes per evaluation.
    pub eval_episodes: usize,
}

impl ArsConfig {
    /// Settings from the ARS paper's ranges that train in minutes on two cores.
    pub fn new(env: EnvKind, iterations: usize, seed: u64) -> Self {
        let (directions, top, step_size, noise) = match env {
            EnvKind::HalfCheetah => (16, 8, 0.02, 0.03),
            _ => (8, 4, 0.01, 0.025),
        };
        ArsConfig {
            env,
            iterations,
            directions,
            top,
            step_size,
            noise,
            horizon: 1000,
            threads: std::thread::available_parallelism()
                .map_or(1, |n| n.get())
                .min(8),
            seed,
            eval_every: 10,
            eval_episodes: 3,
        }
    }
}

/// A snapshot taken during training.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Checkpoint {
    /// Iteration after which it was taken (0 = the initial zero policy).
    pub iteration: usize,
    /// Environment steps used so far.
    pub steps: u64,
    /// Mean evaluation return.
    pub eval_return: f64,
    /// The policy.
    pub policy: LinearPolicy,
}

/// Running mean / variance (Welford), mergeable.
#[derive(Debug, Clone)]
struct Stats {
    n: f64,
    mean: Vec<f64>,
    m2: Vec<f64>,
}

impl Stats {
    fn new(d: usize) -> Self {
        Stats {
            n: 0.0,
            mean: vec![0.0; d],
            m2: vec![0.0; d],
        }
    }
    fn push(&mut self, x: &[f64]) {
        self.n += 1.0;
        for ((xi, m), m2) in x.iter().zip(self.mean.iter_mut()).zip(self.m2.iter_mut()) {
            let d = xi - *m;
            *m += d / self.n;
            *m2 += d * (xi - *m);
        }
    }
    fn merge(&mut self, o: &Stats) {
        if o.n == 0.0 {
            return;
        }
        let n = self.n + o.n;
        for i in 0..self.mean.len() {
            let d = o.mean[i] - self.mean[i];
            self.mean[i] += d * o.n / n;
            self.m2[i] += o.m2[i] + d * d * self.n * o.n / n;
        }
        self.n = n;
    }
    fn std(&self) -> Vec<f64> {
        self.m2
            .iter()
            .map(|m| {
                if self.n > 1.0 {
                    (m / self.n).sqrt().max(1e-8)
                } else {
                    1.0
                }
            })
            .collect()
    }
}

/// Runs one episode with fixed normalisation, recording visited observations.
fn run(
    env: &mut Locomotion,
    p: &dyn Policy,
    seed: u64,
    horizon: usize,
    shift: f64,
    stats: &mut Stats,
) -> (f64, u64) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut obs = env.reset(&mut rng);
    let mut a = vec![0.0; env.act_dim()];
    let mut ret = 0.0;
    let mut steps = 0;
    for _ in 0..horizon {
        stats.push(&obs);
        p.act(&obs, &mut rng, &mut a);
        let s = env.step(&a);
        ret += s.reward - shift;
        steps += 1;
        obs = s.obs;
        if s.terminated {
            break;
        }
    }
    (ret, steps)
}

/// Progress of [`train`], reported after every iteration.
#[derive(Debug, Clone)]
pub struct Progress {
    /// Iterations done.
    pub iteration: usize,
    /// Environment steps so far.
    pub steps: u64,
    /// Latest evaluation return, if an evaluation ran.
    pub eval_return: Option<f64>,
}

/// Trains a linear policy; returns the checkpoints taken every `eval_every` iterations (the
/// first is the zero policy before training).
pub fn train(
    cfg: &ArsConfig,
    mut progress: impl FnMut(&Progress),
) -> Result<Vec<Checkpoint>, EnvError> {
    let env_cfg = LocomotionConfig::new(cfg.env);
    let probe = Locomotion::new(env_cfg.clone())?;
    let (od, ad) = (probe.obs_dim(), probe.act_dim());
    drop(probe);
    let mut policy = LinearPolicy::zeros(od, ad);
    let mut stats = Stats::new(od);
    let shift = if cfg.env == EnvKind::Hopper { 1.0 } else { 0.0 };
    let mut master = ChaCha8Rng::seed_from_u64(cfg.seed);
    let threads = cfg.threads.max(1);
    let mut envs: Vec<Locomotion> = (0..threads)
        .map(|_| Locomotion::new(env_cfg.clone()))
        .collect::<Result<_, _>>()?;
    let mut steps = 0u64;
    let mut checkpoints = Vec::new();
    let eval = |p: &LinearPolicy, env: &mut Locomotion, it: usize| {
        let mut tot = 0.0;
        for k in 0..cfg.eval_episodes {
            let mut dummy = Stats::new(od);
            tot += run(
                env,
                p,
                cfg.seed ^ 0xE7A1 ^ ((it * 1000 + k) as u64),
                1000,
                0.0,
                &mut dummy,
            )
            .0;
        }
        tot / cfg.eval_episodes as f64
    };
    let r0 = eval(&policy, &mut envs[0], 0);
    checkpoints.push(Checkpoint {
        iteration: 0,
        steps: 0,
        eval_return: r0,
        policy: policy.clone(),
    });
    for it in 1..=cfg.iterations {
        let deltas: Vec<Vec<f64>> = (0..cfg.directions)
            .map(|_| {
                (0..od * ad)
                    .map(|_| StandardNormal.sample(&mut master))
                    .collect()
            })
            .collect();
        let seeds: Vec<u64> = (0..cfg.directions)
            .map(|k| cfg.seed.wrapping_mul(1_000_003) ^ ((it * 10_000 + k) as u64))
            .collect();
        // results[k] = (r+, r−, steps, stats)
        let mut results: Vec<Option<(f64, f64, u64, Stats)>> = vec![None; cfg.directions];
        std::thread::scope(|sc| {
            let chunk = cfg.directions.div_ceil(threads);
            let mut rest: &mut [Option<(f64, f64, u64, Stats)>] = &mut results;
            let mut start = 0;
            for env in envs.iter_mut() {
                let n = chunk.min(rest.len());
                if n == 0 {
                    break;
                }
                let (mine, tail) = rest.split_at_mut(n);
                rest = tail;
                let (deltas, seeds, policy) = (&deltas, &seeds, &policy);
                let first = start;
                start += n;
                sc.spawn(move || {
                    for (i, slot) in mine.iter_mut().enumerate() {
                        let k = first + i;
                        let mut st = Stats::new(od);
                        let mut out = [0.0; 2];
                        let mut used = 0;
                        for (s, sign) in [1.0, -1.0].iter().enumerate() {
                            let w: Vec<f64> = policy
                                .weights
                                .iter()
                                .zip(&deltas[k])
                                .map(|(w, d)| w + sign * cfg.noise * d)
                                .collect();
                            let p = Perturbed { base: policy, w };
                            let (r, n) = run(env, &p, seeds[k], cfg.horizon, shift, &mut st);
                            out[s] = r;
                            used += n;
                        }
                        *slot = Some((out[0], out[1], used, st));
                    }
                });
            }
        });
        let results: Vec<(f64, f64, u64, Stats)> = results
            .into_iter()
            .map(|r| r.expect("every direction ran"))
            .collect();
        let mut order: Vec<usize> = (0..cfg.directions).collect();
        order.sort_by(|&a, &b| {
            let (ra, rb) = (
                results[a].0.max(results[a].1),
                results[b].0.max(results[b].1),
            );
            rb.total_cmp(&ra).then(a.cmp(&b))
        });
        let top = &order[..cfg.top.min(cfg.directions)];
        let rs: Vec<f64> = top
            .iter()
            .flat_map(|&k| [results[k].0, results[k].1])
            .collect();
        let m = rs.iter().sum::<f64>() / rs.len() as f64;
        let sd = (rs.iter().map(|r| (r - m) * (r - m)).sum::<f64>() / rs.len() as f64)
            .sqrt()
            .max(1e-8);
        let scale = cfg.step_size / (top.len() as f64 * sd);
        for &k in top {
            let diff = results[k].0 - results[k].1;
            for (w, d) in policy.weights.iter_mut().zip(&deltas[k]) {
                *w += scale * diff * d;
            }
        }
        for r in &results {
            stats.merge(&r.3);
            steps += r.2;
        }
        policy.obs_mean = stats.mean.clone();
        policy.obs_std = stats.std();
        let mut eval_return = None;
        if it % cfg.eval_every.max(1) == 0 || it == cfg.iterations {
            let r = eval(&policy, &mut envs[0], it);
            eval_return = Some(r);
            checkpoints.push(Checkpoint {
                iteration: it,
                steps,
                eval_return: r,
                policy: policy.clone(),
            });
        }
        progress(&Progress {
            iteration: it,
            steps,
            eval_return,
        });
    }
    Ok(checkpoints)
}
