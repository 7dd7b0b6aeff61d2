//! Policies and batched rollouts recorded into a [`TrajectoryStore`] in D4RL's layout.
//!
//! Rows are `(s_t, a_t, r_t, s_{t+1})`; `terminals` marks task terminations, `timeouts` the
//! time limit (never both); `states` holds MuJoCo's `qpos ++ qvel` at `s_t`, which the D4RL
//! writer splits into `infos/qpos` and `infos/qvel`.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::{Env, EnvError, Locomotion, LocomotionConfig};
use crate::data::store::TrajectoryStore;

/// What a policy remembers within one episode (a scripted expert's phase, say), made by
/// [`Policy::start_episode`] at every reset and handed back at every step of that episode.
pub type Memory = Box<dyn std::any::Any + Send>;

/// Maps observations to actions.
pub trait Policy {
    /// Writes the action for `obs` into `out` (length = action width).
    fn act(&self, obs: &[f64], rng: &mut ChaCha8Rng, out: &mut [f64]);
    /// Writes the action to execute into `out` and the one to record for this step into
    /// `recorded`. By default they are the same ([`Policy::act`]); a scripted expert with
    /// DART-style data executes a perturbed action and records its own
    /// ([`crate::envs::scripted::Recorded::Expert`]).
    fn act_recorded(
        &self,
        obs: &[f64],
        rng: &mut ChaCha8Rng,
        out: &mut [f64],
        recorded: &mut [f64],
    ) {
        self.act(obs, rng, out);
        recorded.copy_from_slice(out);
    }
    /// A fresh memory for a new episode: `None` (the default) for a policy that acts on the
    /// observation alone.
    fn start_episode(&self) -> Option<Memory> {
        None
    }
    /// [`Policy::act_recorded`] with the episode's memory (from [`Policy::start_episode`]),
    /// which a policy with memory reads and updates. By default the memory is ignored.
    fn act_remembering(
        &self,
        obs: &[f64],
        memory: &mut Option<Memory>,
        rng: &mut ChaCha8Rng,
        out: &mut [f64],
        recorded: &mut [f64],
    ) {
        let _ = memory;
        self.act_recorded(obs, rng, out, recorded);
    }
    /// A short name for metadata.
    fn name(&self) -> String;
}

/// Uniform actions in [−1, 1]: D4RL's `random` policy.
#[derive(Debug, Clone, Copy, Default)]
pub struct RandomPolicy;

impl Policy for RandomPolicy {
    fn act(&self, _obs: &[f64], rng: &mut ChaCha8Rng, out: &mut [f64]) {
        for a in out.iter_mut() {
            *a = rng.random_range(-1.0..=1.0);
        }
    }

    fn name(&self) -> String {
        "random".into()
    }
}

/// Episodes collected by [`collect`], with their returns.
#[derive(Debug, Clone)]
pub struct Collected {
    /// The transitions.
    pub store: TrajectoryStore,
    /// Return of every complete episode (not the one cut by `max_steps`), in order.
    pub returns: Vec<f64>,
    /// Most sub-tasks done at any step of each complete episode (0 for locomotion).
    pub tasks_done: Vec<u32>,
    /// Environment steps taken.
    pub steps: usize,
}

/// What [`collect`] should gather.
#[derive(Debug, Clone)]
pub struct CollectSpec {
    /// Environment settings.
    pub env: LocomotionConfig,
    /// Episodes to record (at least one), unless `max_steps` is reached first.
    pub episodes: usize,
    /// Keep this many transitions in total: episodes are taken in order and the last one is
    /// cut, ending as a time-out (as D4RL's fixed-size datasets do). Every episode kept is
    /// simulated in full first, so the data does not depend on `batch`.
    pub max_steps: Option<usize>,
    /// Environments stepped in lockstep.
    pub batch: usize,
    /// Seed of everything random (reset noise, stochastic policies).
    pub seed: u64,
}

struct Slot<'e> {
    env: &'e mut Box<dyn Env>,
    rng: ChaCha8Rng,
    obs: Vec<f64>,
    t: usize,
    ret: f64,
    best: u32,
    rows: EpisodeRows,
    memory: Option<Memory>,
}

/// The rows of one recorded episode, column by column (also used by policy evaluation's
/// rollout recording).
#[derive(Default)]
pub(crate) struct EpisodeRows {
    pub(crate) obs: Vec<f32>,
    pub(crate) next: Vec<f32>,
    pub(crate) act: Vec<f32>,
    pub(crate) rew: Vec<f32>,
    pub(crate) term: Vec<bool>,
    pub(crate) timeout: Vec<bool>,
    pub(crate) state: Vec<f64>,
}

impl EpisodeRows {
    /// Episodes one after the other as a store.
    pub(crate) fn into_store(
        episodes: impl IntoIterator<Item = EpisodeRows>,
        obs_dim: usize,
        act_dim: usize,
    ) -> TrajectoryStore {
        let mut all = EpisodeRows::default();
        for r in episodes {
            all.obs.extend(r.obs);
            all.next.extend(r.next);
            all.act.extend(r.act);
            all.rew.extend(r.rew);
            all.term.extend(r.term);
            all.timeout.extend(r.timeout);
            all.state.extend(r.state);
        }
        TrajectoryStore::from_columns(
            obs_dim,
            act_dim,
            all.obs,
            all.next,
            all.act,
            all.rew,
            all.term,
            all.timeout,
            all.state,
        )
    }
}

/// Rolls `policy` out in `spec.batch` environments in lockstep. Episode `k` always uses
/// the RNG stream `seed + k`, so the data does not depend on the batch size.
pub fn collect(policy: &dyn Policy, spec: &CollectSpec) -> Result<Collected, EnvError> {
    collect_with(policy, spec, &mut |_| {})
}

/// [`collect`], calling `progress(steps so far)` every 1000 steps.
pub fn collect_with(
    policy: &dyn Policy,
    spec: &CollectSpec,
    progress: &mut dyn FnMut(usize),
) -> Result<Collected, EnvError> {
    let batch = spec.batch.max(1).min(spec.episodes.max(1));
    let mut envs = (0..batch)
        .map(|_| Locomotion::new(spec.env.clone()).map(|e| Box::new(e) as Box<dyn Env>))
        .collect::<Result<Vec<_>, _>>()?;
    let episodes = Episodes {
        episodes: spec.episodes,
        max_steps: spec.max_steps,
        seed: spec.seed,
        stop_on_success: false,
    };
    collect_in(policy, &mut envs, &episodes, progress)
}

/// Which episodes [`collect_in`] records.
#[derive(Debug, Clone, PartialEq)]
pub struct Episodes {
    /// Episodes to record (at least one), unless `max_steps` is reached first.
    pub episodes: usize,
    /// Keep this many transitions in total (see [`CollectSpec::max_steps`]).
    pub max_steps: Option<usize>,
    /// Episode `k` uses the RNG stream `seed + k`.
    pub seed: u64,
    /// End an episode (as a termination) at the step its task succeeds, as robomimic's
    /// demonstrations do.
    pub stop_on_success: bool,
}

/// Rolls `policy` out in the given environments in lockstep (any [`Env`]: locomotion in
/// process, manipulation in workers stepped in parallel). Episode `k` uses the RNG stream
/// `seed + k` (its reset and the policy's noise), so the data does not depend on how many
/// environments there are.
pub fn collect_in(
    policy: &dyn Policy,
    envs: &mut [Box<dyn Env>],
    spec: &Episodes,
    progress: &mut dyn FnMut(usize),
) -> Result<Collected, EnvError> {
    let Some(first) = envs.first() else {
        return Err(EnvError::Unsupported("collect_in: no environments".into()));
    };
    let (obs_dim, act_dim) = (first.obs_dim(), first.act_dim());
    let mut slots = Vec::with_capacity(envs.len());
    let mut next_episode = 0u64;
    let mut started: Vec<u64> = Vec::new();
    for env in envs.iter_mut().take(spec.episodes.max(1)) {
        let mut rng = ChaCha8Rng::seed_from_u64(spec.seed.wrapping_add(next_episode));
        started.push(next_episode);
        next_episode += 1;
        let obs = env.reset(&mut rng)?;
        slots.push(Some(Slot {
            env,
            rng,
            obs,
            t: 0,
            ret: 0.0,
            best: 0,
            rows: EpisodeRows::default(),
            memory: policy.start_episode(),
        }));
    }
    // Finished episodes, keyed by episode number so the output order is fixed.
    let mut done: Vec<(u64, EpisodeRows, f64, u32)> = Vec::new();
    let mut total = 0usize;
    let limit = spec.max_steps.unwrap_or(usize::MAX);
    let mut actions: Vec<Vec<f64>> = vec![vec![0.0; act_dim]; slots.len()];
    let mut recorded: Vec<Vec<f64>> = vec![vec![0.0; act_dim]; slots.len()];
    let mut states: Vec<Vec<f64>> = vec![Vec::new(); slots.len()];
    while slots.iter().any(Option::is_some) {
        for (i, slot) in slots.iter_mut().enumerate() {
            let Some(s) = slot.as_mut() else { continue };
            policy.act_remembering(
                &s.obs,
                &mut s.memory,
                &mut s.rng,
                &mut actions[i],
                &mut recorded[i],
            );
            for a in actions[i].iter_mut().chain(recorded[i].iter_mut()) {
                *a = a.clamp(-1.0, 1.0);
            }
            states[i] = s.env.state();
        }
        // Every running slot steps at once: workers simulate in parallel.
        let mut steps = {
            let (mut refs, mut acts) = (Vec::new(), Vec::new());
            for (i, slot) in slots.iter_mut().enumerate() {
                if let Some(s) = slot.as_mut() {
                    refs.push(s.env.as_mut());
                    acts.push(actions[i].as_slice());
                }
            }
            super::step_all(&mut refs, &acts)?.into_iter()
        };
        for (i, slot) in slots.iter_mut().enumerate() {
            let Some(s) = slot.as_mut() else { continue };
            let step = steps.next().expect("one step per running slot");
            s.t += 1;
            total += 1;
            if total.is_multiple_of(1000) {
                progress(total);
            }
            s.ret += step.reward;
            s.best = s.best.max(step.tasks_done.unwrap_or(0));
            let success = spec.stop_on_success
                && s.env
                    .tasks()
                    .is_some_and(|n| step.tasks_done.unwrap_or(0) >= n);
            let terminated = step.terminated || success;
            let time_up = s.t >= s.env.max_episode_steps();
            let r = &mut s.rows;
            r.obs.extend(s.obs.iter().map(|&x| x as f32));
            r.next.extend(step.obs.iter().map(|&x| x as f32));
            r.act.extend(recorded[i].iter().map(|&x| x as f32));
            r.rew.push(step.reward as f32);
            r.term.push(terminated);
            r.timeout.push(time_up && !terminated);
            r.state.extend_from_slice(&states[i]);
            s.obs = step.obs;
            if terminated || time_up {
                let rows = std::mem::take(&mut s.rows);
                done.push((started[i], rows, s.ret, s.best));
                if next_episode < spec.episodes as u64 && total < limit {
                    s.rng = ChaCha8Rng::seed_from_u64(spec.seed.wrapping_add(next_episode));
                    started[i] = next_episode;
                    next_episode += 1;
                    s.obs = s.env.reset(&mut s.rng)?;
                    s.memory = policy.start_episode();
                    s.t = 0;
                    s.ret = 0.0;
                    s.best = 0;
                } else {
                    *slot = None;
                }
            }
        }
    }
    done.sort_by_key(|d| d.0);
    // Keep episodes in order up to the step budget, cutting the last one.
    let mut kept = 0usize;
    let mut cut = Vec::new();
    let mut tasks_done = Vec::new();
    for (k, mut r, ret, best) in done {
        if kept >= limit {
            break;
        }
        let n = r.rew.len();
        if kept + n > limit {
            let m = limit - kept;
            r.obs.truncate(m * obs_dim);
            r.next.truncate(m * obs_dim);
            r.act.truncate(m * act_dim);
            r.rew.truncate(m);
            r.term.truncate(m);
            r.timeout.truncate(m);
            let sd = r.state.len() / n;
            r.state.truncate(m * sd);
            if let (Some(t), Some(o)) = (r.term.last().copied(), r.timeout.last_mut()) {
                *o = !t;
            }
            kept += m;
            // A cut episode's return is not comparable: leave it out of `returns`.
            cut.push((k, r, f64::NAN));
        } else {
            kept += n;
            tasks_done.push(best);
            cut.push((k, r, ret));
        }
    }
    let returns: Vec<f64> = cut.iter().map(|c| c.2).filter(|r| !r.is_nan()).collect();
    let store = EpisodeRows::into_store(cut.into_iter().map(|c| c.1), obs_dim, act_dim);
    Ok(Collected {
        store,
        returns,
        tasks_done,
        steps: total,
    })
}

/// Mean return of `episodes` evaluation episodes (seeded).
pub fn evaluate(
    policy: &dyn Policy,
    env: &LocomotionConfig,
    episodes: usize,
    seed: u64,
) -> Result<(f64, f64), EnvError> {
    let c = collect(
        policy,
        &CollectSpec {
            env: env.clone(),
            episodes,
            max_steps: None,
            batch: 1,
            seed,
        },
    )?;
    Ok(mean_std(&c.returns))
}

/// Mean and (population) standard deviation.
pub fn mean_std(x: &[f64]) -> (f64, f64) {
    if x.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let m = x.iter().sum::<f64>() / x.len() as f64;
    let v = x.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / x.len() as f64;
    (m, v.sqrt())
}

/// A generic rollout helper for callers with their own RNG: runs one episode and returns
/// its return (used by trainers that need many short evaluations).
pub fn episode_return(
    env: &mut Locomotion,
    policy: &dyn Policy,
    rng: &mut ChaCha8Rng,
    horizon: usize,
) -> (f64, usize) {
    let mut obs = env.reset(rng);
    let mut act = vec![0.0; env.act_dim()];
    let mut ret = 0.0;
    for t in 0..horizon.min(env.max_episode_steps()) {
        policy.act(&obs, rng, &mut act);
        let s = env.step(&act);
        ret += s.reward;
        obs = s.obs;
        if s.terminated {
            return (ret, t + 1);
        }
    }
    (ret, horizon.min(env.max_episode_steps()))
}
