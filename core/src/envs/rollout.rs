//! Policies and batched rollouts recorded into a [`TrajectoryStore`] in D4RL's layout.
//!
//! Rows are `(s_t, a_t, r_t, s_{t+1})`; `terminals` marks task terminations, `timeouts` the
//! time limit (never both); `states` holds MuJoCo's `qpos ++ qvel` at `s_t`, which the D4RL
//! writer splits into `infos/qpos` and `infos/qvel`.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::{Env, Locomotion, LocomotionConfig};
use crate::store::{Matrix, TrajectoryStore};

/// Maps observations to actions.
pub trait Policy {
    /// Writes the action for `obs` into `out` (length = action width).
    fn act(&self, obs: &[f64], rng: &mut ChaCha8Rng, out: &mut [f64]);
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

struct Slot {
    env: Locomotion,
    rng: ChaCha8Rng,
    obs: Vec<f64>,
    t: usize,
    ret: f64,
    rows: EpisodeRows,
}

#[derive(Default)]
struct EpisodeRows {
    obs: Vec<f32>,
    next: Vec<f32>,
    act: Vec<f32>,
    rew: Vec<f32>,
    term: Vec<bool>,
    timeout: Vec<bool>,
    state: Vec<f64>,
}

/// Rolls `policy` out in `spec.batch` environments in lockstep. Episode `k` always uses
/// the RNG stream `seed + k`, so the data does not depend on the batch size.
pub fn collect(
    policy: &dyn Policy,
    spec: &CollectSpec,
) -> Result<Collected, super::locomotion::EnvError> {
    collect_with(policy, spec, &mut |_| {})
}

/// [`collect`], calling `progress(steps so far)` every 1000 steps.
pub fn collect_with(
    policy: &dyn Policy,
    spec: &CollectSpec,
    progress: &mut dyn FnMut(usize),
) -> Result<Collected, super::locomotion::EnvError> {
    let batch = spec.batch.max(1).min(spec.episodes.max(1));
    let mut slots = Vec::with_capacity(batch);
    let mut next_episode = 0u64;
    for _ in 0..batch {
        let mut env = Locomotion::new(spec.env.clone())?;
        let mut rng = ChaCha8Rng::seed_from_u64(spec.seed.wrapping_add(next_episode));
        next_episode += 1;
        let obs = env.reset(&mut rng);
        slots.push(Some(Slot {
            env,
            rng,
            obs,
            t: 0,
            ret: 0.0,
            rows: EpisodeRows::default(),
        }));
    }
    let (obs_dim, act_dim) = {
        let s = slots[0].as_ref().expect("slot");
        (s.env.obs_dim(), s.env.act_dim())
    };
    // Finished episodes, keyed by episode number so the output order is fixed.
    let mut done: Vec<(u64, EpisodeRows, f64)> = Vec::new();
    let mut started: Vec<u64> = (0..batch as u64).collect();
    let mut total = 0usize;
    let mut action = vec![0.0; act_dim];
    let limit = spec.max_steps.unwrap_or(usize::MAX);
    while slots.iter().any(Option::is_some) {
        for (i, slot) in slots.iter_mut().enumerate() {
            let Some(s) = slot.as_mut() else { continue };
            policy.act(&s.obs, &mut s.rng, &mut action);
            let clipped: Vec<f64> = action.iter().map(|a| a.clamp(-1.0, 1.0)).collect();
            let state = s.env.state();
            let step = s.env.step(&clipped);
            s.t += 1;
            total += 1;
            if total.is_multiple_of(1000) {
                progress(total);
            }
            s.ret += step.reward;
            let time_up = s.t >= s.env.max_episode_steps();
            let r = &mut s.rows;
            r.obs.extend(s.obs.iter().map(|&x| x as f32));
            r.next.extend(step.obs.iter().map(|&x| x as f32));
            r.act.extend(clipped.iter().map(|&x| x as f32));
            r.rew.push(step.reward as f32);
            r.term.push(step.terminated);
            r.timeout.push(time_up && !step.terminated);
            r.state.extend_from_slice(&state);
            s.obs = step.obs;
            if step.terminated || time_up {
                let rows = std::mem::take(&mut s.rows);
                done.push((started[i], rows, s.ret));
                if next_episode < spec.episodes as u64 && total < limit {
                    s.rng = ChaCha8Rng::seed_from_u64(spec.seed.wrapping_add(next_episode));
                    started[i] = next_episode;
                    next_episode += 1;
                    s.obs = s.env.reset(&mut s.rng);
                    s.t = 0;
                    s.ret = 0.0;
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
    for (k, mut r, ret) in done {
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
            cut.push((k, r, ret));
        }
    }
    let done = cut;
    let mut store = TrajectoryStore::default();
    let (mut o, mut n, mut a, mut rw, mut te, mut to, mut st) =
        (vec![], vec![], vec![], vec![], vec![], vec![], vec![]);
    let mut returns = Vec::new();
    for (_, r, ret) in done {
        o.extend(r.obs);
        n.extend(r.next);
        a.extend(r.act);
        rw.extend(r.rew);
        te.extend(r.term);
        to.extend(r.timeout);
        st.extend(r.state);
        if !ret.is_nan() {
            returns.push(ret);
        }
    }
    let rows = rw.len();
    let state_dim = st.len().checked_div(rows).unwrap_or(0);
    store.observations = Matrix::new(rows, obs_dim, o).expect("rows");
    store.next_observations = Some(Matrix::new(rows, obs_dim, n).expect("rows"));
    store.actions = Matrix::new(rows, act_dim, a).expect("rows");
    store.episodes = TrajectoryStore::episodes_from_flags(&te, &to, Some(&rw));
    store.rewards = Some(rw);
    store.terminals = te;
    store.timeouts = to;
    store.states = Some(Matrix::new(rows, state_dim, st).expect("rows"));
    Ok(Collected {
        store,
        returns,
        steps: total,
    })
}

/// Mean return of `episodes` evaluation episodes (seeded).
pub fn evaluate(
    policy: &dyn Policy,
    env: &LocomotionConfig,
    episodes: usize,
    seed: u64,
) -> Result<(f64, f64), super::locomotion::EnvError> {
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
