//! Scripted demonstrations for the manipulation tasks, written as robomimic HDF5.
//!
//! Robomimic's datasets are human teleoperation; to work without downloading them, a scripted
//! expert ([`crate::envs::scripted`]: Lift, Can, Square, Kitchen) runs in the task's workers with Gaussian
//! noise on its translation actions (Kitchen: its arm joints) at several levels, so the demonstrations are of graded
//! quality (the spread of successes and failures that preference labels need). Each noise
//! level gets an equal share of the transition budget; episode `k` of level `l` is reset
//! with the stream `seed + 100 000·l + k`. Demonstrations end at their first success (a
//! `done`), as robomimic's do, or at the horizon.
//!
//! The file is a robomimic *dataset*: `data/demo_N` with `obs/` and `next_obs/` per key,
//! `actions`, `rewards` (robosuite's shaped reward), `dones`, `states` (MjSimState), masks
//! `train` / `valid` (90 % / 10 %, [`valid_split`]), and `data@env_args` as the worker built the task.
//! `data@uapa_demos` (JSON, version 1) says how uapa made them: `generator` (`uapa scripted`
//! or `uapa random`), `noise_levels` (σ per level, scripted only) and `recorded_actions`
//! (`executed` or `expert`, DART: [`crate::envs::scripted::Recorded`]; scripted only). Files
//! written before it have no such attribute.

use std::collections::BTreeMap;
use std::path::Path;

use crate::data::store::TrajectoryStore;
use crate::envs::reply::WorkerSpec;
use crate::envs::rollout::{collect_in, Episodes, RandomPolicy};
use crate::envs::scripted::{self, Noisy, Recorded};
use crate::envs::{Env, EnvError, EnvKind, WorkerEnv, WorkerOptions};
use crate::io::robomimic::{self, WriteOptions};
use crate::io::ReadResult;

/// The default noise levels: noiseless, then σ = 0.2, 0.5 and 1.0 on the translation actions.
pub const NOISE_LEVELS: [f64; 4] = [0.0, 0.2, 0.5, 1.0];

/// Franka Kitchen's default noise levels, on its seven arm joint velocities: they are more
/// sensitive than OSC translations (at σ = 0.5 about one sub-task of four is left, at 1.0
/// none; `datasets/README.md`).
pub const KITCHEN_NOISE_LEVELS: [f64; 4] = [0.0, 0.1, 0.2, 0.5];

/// The default noise levels of `env`'s scripted expert.
pub fn default_noise(env: EnvKind) -> Vec<f64> {
    match env {
        EnvKind::Kitchen => KITCHEN_NOISE_LEVELS.to_vec(),
        _ => NOISE_LEVELS.to_vec(),
    }
}

/// What [`generate`] makes.
#[derive(Debug, Clone, PartialEq)]
pub struct ScriptedSpec {
    /// The task (Lift, Can and Square have a scripted expert; any manipulation task has
    /// [`random`] data).
    pub env: EnvKind,
    /// Transitions in all (split equally over the noise levels); unused with `episodes`.
    pub steps: usize,
    /// Whole episodes per noise level instead of a transition budget (for measuring an
    /// expert's success rate: every episode runs to its success or the horizon).
    pub episodes: Option<usize>,
    /// Noise levels (standard deviations on the translation actions).
    pub noise: Vec<f64>,
    /// Seed.
    pub seed: u64,
    /// Workers stepped in parallel.
    pub workers: usize,
    /// Episode length (default: the task's horizon).
    pub horizon: Option<usize>,
    /// The action recorded per step: the executed, noisy one (graded demonstrations) or
    /// the expert's own (DART).
    pub recorded: Recorded,
}

/// Scripted demonstrations and what they achieved.
#[derive(Debug, Clone)]
pub struct Demos {
    /// The transitions, one episode per demonstration, keys as the worker sends them.
    pub store: TrajectoryStore,
    /// Per noise level: (σ, episodes, successes); σ is NaN for random actions. A success
    /// is every sub-task done.
    pub levels: Vec<(f64, usize, usize)>,
    /// Per noise level, the sub-tasks each episode completed (Kitchen's p1–p4 read from
    /// these; one sub-task for the robosuite tasks).
    pub sub_tasks: Vec<Vec<u32>>,
    /// Sub-tasks of a success, as the worker reports them (Kitchen 4, robosuite 1).
    pub tasks: u32,
    /// The workers' `env_args` (robomimic's form).
    pub env_args: serde_json::Value,
    /// The action each step recorded (scripted data); `None` for random actions.
    pub recorded: Option<Recorded>,
}

/// Uniform random actions in [−1, 1] in any manipulation task (`spec.noise` is unused):
/// data for smoke tests and for tasks without a scripted expert.
pub fn random(spec: &ScriptedSpec, progress: &mut dyn FnMut(usize)) -> Result<Demos, EnvError> {
    let (mut envs, wspec) = workers(spec)?;
    let tasks = wspec.tasks.max(1);
    let (keys, env_args) = (wspec.obs_keys, wspec.env_args);
    let episodes = Episodes {
        episodes: spec.episodes.unwrap_or(spec.steps),
        max_steps: spec.episodes.is_none().then_some(spec.steps),
        seed: spec.seed,
        stop_on_success: true,
    };
    let c = collect_in(&RandomPolicy, &mut envs, &episodes, progress)?;
    Ok(finish(
        vec![c.store],
        vec![f64::NAN],
        vec![c.tasks_done],
        tasks,
        keys,
        env_args,
        "random",
    ))
}

type Workers = (Vec<Box<dyn Env>>, WorkerSpec);

fn workers(spec: &ScriptedSpec) -> Result<Workers, EnvError> {
    let mut opts = WorkerOptions::new(spec.env);
    if let Some(h) = spec.horizon {
        opts.horizon = h.max(1);
    }
    let workers = WorkerEnv::spawn_many(&opts, spec.workers.max(1))?;
    let wspec = workers[0].spec().clone();
    let envs = workers
        .into_iter()
        .map(|w| Box::new(w) as Box<dyn Env>)
        .collect();
    Ok((envs, wspec))
}

/// Joins the levels' episodes; a level's successes are its episodes with every sub-task
/// done.
fn finish(
    parts: Vec<TrajectoryStore>,
    sigmas: Vec<f64>,
    sub_tasks: Vec<Vec<u32>>,
    tasks: u32,
    keys: Vec<(String, usize)>,
    env_args: serde_json::Value,
    generator: &str,
) -> Demos {
    let mut store = concat(parts);
    store.obs_keys = keys;
    for (i, ep) in store.episodes.iter_mut().enumerate() {
        ep.name = Some(format!("demo_{i}"));
    }
    store
        .metadata
        .insert("generator".into(), format!("uapa {generator}"));
    let levels = sigmas
        .iter()
        .zip(&sub_tasks)
        .map(|(&s, done)| (s, done.len(), done.iter().filter(|&&d| d >= tasks).count()))
        .collect();
    Demos {
        store,
        levels,
        sub_tasks,
        tasks,
        env_args,
        recorded: None,
    }
}

/// Runs the scripted expert of `spec.env` at every noise level in `spec.workers` workers.
pub fn generate(spec: &ScriptedSpec, progress: &mut dyn FnMut(usize)) -> Result<Demos, EnvError> {
    // Checked before any worker starts; `scripted::expert` builds the expert itself.
    if !scripted::TASKS.contains(&spec.env) {
        return Err(EnvError::Unsupported(format!(
            "no scripted expert for {} (lift, can, square, transport and kitchen have one); read robomimic's own datasets instead (`uapa inspect FILE.hdf5`)",
            spec.env.d4rl_name()
        )));
    }
    if spec.noise.is_empty() || spec.steps == 0 || spec.episodes == Some(0) {
        return Err(EnvError::Unsupported(
            "scripted demonstrations need at least one noise level and one step".into(),
        ));
    }
    let (mut envs, wspec) = workers(spec)?;
    let expert = scripted::expert(spec.env, &wspec).map_err(EnvError::Unsupported)?;
    // A success is every sub-task done (Kitchen: all four; robosuite tasks have one).
    let tasks = wspec.tasks.max(1);
    let (keys, env_args) = (wspec.obs_keys, wspec.env_args);
    let share = spec.steps.div_ceil(spec.noise.len());
    let mut parts = Vec::new();
    let mut sub_tasks = Vec::new();
    let mut done_before = 0;
    for (l, &noise) in spec.noise.iter().enumerate() {
        let episodes = Episodes {
            episodes: spec.episodes.unwrap_or(share),
            max_steps: spec
                .episodes
                .is_none()
                .then(|| share.min(spec.steps.saturating_sub(done_before))),
            seed: spec.seed.wrapping_add(100_000 * l as u64),
            stop_on_success: true,
        };
        let policy = Noisy {
            expert: expert.as_ref(),
            noise,
            recorded: spec.recorded,
        };
        let c = collect_in(&policy, &mut envs, &episodes, &mut |n| {
            progress(done_before + n)
        })?;
        done_before += c.store.len();
        progress(done_before);
        sub_tasks.push(c.tasks_done);
        parts.push(c.store);
    }
    let mut demos = finish(
        parts,
        spec.noise.clone(),
        sub_tasks,
        tasks,
        keys,
        env_args,
        "scripted",
    );
    demos.store.metadata.insert(
        "noise_levels".into(),
        spec.noise
            .iter()
            .map(|n| n.to_string())
            .collect::<Vec<_>>()
            .join(","),
    );
    demos.recorded = Some(spec.recorded);
    Ok(demos)
}

/// Stores one after the other (episodes renumbered).
fn concat(parts: Vec<TrajectoryStore>) -> TrajectoryStore {
    let mut it = parts.into_iter();
    let mut out = it.next().unwrap_or_default();
    for p in it {
        out.append(p);
    }
    out
}

/// Which of `n` demonstrations go to the `valid` split: every tenth counted back from the
/// last (the last, the 11th from last, …), so any set of 2 or more has at least one
/// demonstration in each split and about 10 % in `valid` (robomimic's datasets hold a 10 %
/// validation split). A single demonstration is all `train`.
pub fn valid_split(n: usize) -> Vec<bool> {
    (0..n)
        .map(|i| n >= 2 && (n - 1 - i).is_multiple_of(10))
        .collect()
}

/// `data@uapa_demos`: how the demonstrations were made (noise levels and recorded actions
/// for scripted data only).
fn provenance(demos: &Demos) -> serde_json::Value {
    let mut out = serde_json::json!({ "version": 1 });
    if let Some(g) = demos.store.metadata.get("generator") {
        out["generator"] = g.as_str().into();
    }
    if let Some(r) = demos.recorded {
        let sigmas: Vec<f64> = demos.levels.iter().map(|l| l.0).collect();
        out["noise_levels"] = sigmas.into();
        out["recorded_actions"] = r.name().into();
    }
    out
}

/// Writes demonstrations as a robomimic dataset with `train` / `valid` masks
/// ([`valid_split`]).
pub fn write(path: &Path, demos: &Demos) -> ReadResult<()> {
    let names: Vec<String> = demos
        .store
        .episodes
        .iter()
        .enumerate()
        .map(|(i, e)| e.name.clone().unwrap_or_else(|| format!("demo_{i}")))
        .collect();
    let mut masks = BTreeMap::new();
    let split = valid_split(names.len());
    let (valid, train): (Vec<_>, Vec<_>) = names.iter().enumerate().partition(|(i, _)| split[*i]);
    masks.insert(
        "train".to_string(),
        train.into_iter().map(|x| x.1.clone()).collect(),
    );
    masks.insert(
        "valid".to_string(),
        valid.into_iter().map(|x| x.1.clone()).collect(),
    );
    robomimic::write(
        path,
        &demos.store,
        &WriteOptions {
            obs: true,
            masks,
            env_args: Some(demos.env_args.clone()),
            uapa_demos: Some(provenance(demos)),
        },
    )
}

#[cfg(test)]
mod tests {
    use super::valid_split;

    #[test]
    fn the_valid_split_is_a_tenth_and_never_empty_from_two_demos() {
        assert_eq!(valid_split(1), [false]);
        assert_eq!(valid_split(2), [false, true]);
        for n in 2..60 {
            let s = valid_split(n);
            let v = s.iter().filter(|&&b| b).count();
            assert!(v >= 1 && v < n, "{n} demos: {v} valid");
            assert_eq!(v, n.div_ceil(10), "{n} demos");
            assert!(s[n - 1], "the last demo is valid");
        }
    }
}
