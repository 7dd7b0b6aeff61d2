//! Environments: MuJoCo locomotion with gymnasium's v5 semantics, the manipulation tasks
//! driven in Python worker processes ([`worker`]), the `Env` trait both implement, and the
//! data made by running them.
//!
//! | module | holds |
//! |---|---|
//! | [`sim`] | the MuJoCo link (mujoco-rs) |
//! | [`locomotion`], [`worker`] | HalfCheetah / Hopper in-process; robosuite and Franka Kitchen in worker processes |
//! | [`reply`] | the worker protocol's replies, parsed and checked (pure, fuzzed) |
//! | [`rollout`] | episodes collected into a trajectory store |
//! | [`ars`], [`scripted`] | behaviour policies: ARS checkpoints, scripted manipulation experts |
//! | [`datasets`] | generated D4RL-kind datasets (random … medium-expert) |
//! | [`demos`] | graded scripted demonstrations written as robomimic datasets |
//!
//! May import: [`crate::data`] and [`crate::io`].

pub mod ars;
pub mod datasets;
pub mod demos;
pub mod locomotion;
pub mod reply;
pub mod rollout;
pub mod scripted;
pub mod sim;
pub mod worker;

use std::path::PathBuf;

pub use locomotion::{HopperRule, Locomotion, LocomotionConfig};
pub use worker::{WorkerEnv, WorkerOptions};

/// Why an environment could not be made or stepped.
#[derive(Debug, thiserror::Error)]
pub enum EnvError {
    /// The model file is missing (set-up has not run) or does not compile.
    #[error("cannot load {path}: {reason}. Run `make` (it fetches gymnasium's model files) or set UAPA_ASSETS")]
    Model {
        /// The XML path.
        path: String,
        /// MuJoCo's message.
        reason: String,
    },
    /// The Python worker could not be started (no interpreter, packages missing).
    #[error("cannot start the {env} worker ({python}): {reason}. Run `make setup-manip` (it creates .deps/venv-manip) or set UAPA_MANIP_PYTHON")]
    WorkerStart {
        /// Task.
        env: String,
        /// Interpreter tried.
        python: String,
        /// What failed.
        reason: String,
    },
    /// The worker process ended or broke the protocol while working.
    #[error("the {env} worker failed in the episode with reset seed {seed}: {detail}")]
    Worker {
        /// Task.
        env: String,
        /// Reset seed of the episode it was running (`none` before the first reset).
        seed: String,
        /// Its pid, the request it was answering, what happened and the end of its stderr.
        detail: String,
    },
    /// The worker did not answer in time; it was killed.
    #[error("the {env} worker did not answer {what} within {secs} s (episode with reset seed {seed}); it was killed. Raise UAPA_WORKER_TIMEOUT if the machine is just slow")]
    Hang {
        /// Task.
        env: String,
        /// Reset seed of the episode it was running.
        seed: String,
        /// Its pid and the request.
        what: String,
        /// The time-out.
        secs: u64,
    },
    /// A task that this simulator does not provide.
    #[error("{0}")]
    Unsupported(String),
    /// A policy (or data) whose observation or action width is not the environment's.
    #[error("{what} has {found} {kind} dimensions but {env} has {expected}: it was trained on another task's data; pass the --env it was trained for")]
    Shape {
        /// What does not fit (e.g. `the policy`).
        what: String,
        /// `observation` or `action`.
        kind: &'static str,
        /// Task.
        env: String,
        /// The task's width.
        expected: usize,
        /// The other side's width.
        found: usize,
    },
}

/// Whether `what` (a policy, a dataset) of widths `obs` × `act` fits the environment `e` of
/// task `kind`; the error names both sides.
pub fn check_widths(
    e: &dyn Env,
    kind: EnvKind,
    what: &str,
    obs: usize,
    act: usize,
) -> Result<(), EnvError> {
    for (k, expected, found) in [
        ("observation", e.obs_dim(), obs),
        ("action", e.act_dim(), act),
    ] {
        if expected != found {
            return Err(EnvError::Shape {
                what: what.into(),
                kind: k,
                env: kind.d4rl_name().into(),
                expected,
                found,
            });
        }
    }
    Ok(())
}

/// [`check_widths`] against a fresh environment of task `kind` (manipulation: one worker
/// started and stopped), for checking data before work that will evaluate in it.
pub fn check_task_widths(
    kind: EnvKind,
    what: &str,
    obs: usize,
    act: usize,
) -> Result<(), EnvError> {
    let envs = make_many(kind, 1)?;
    match envs.first() {
        Some(e) => check_widths(&**e, kind, what, obs, act),
        None => Ok(()),
    }
}

/// What one environment step returns.
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    /// Observation after the step.
    pub obs: Vec<f64>,
    /// Reward of the step.
    pub reward: f64,
    /// The episode ended for a reason inside the task (e.g. the hopper fell).
    pub terminated: bool,
    /// Sub-tasks completed so far in the episode (manipulation: 0 or 1 for robosuite, 0–4
    /// for Franka Kitchen); `None` for tasks without a success notion (locomotion).
    pub tasks_done: Option<u32>,
}

/// A simulator with continuous actions.
///
/// Stepping may fail (a worker process dies); simulators in this process never fail. Many
/// environments are stepped together with [`Env::step_start`] / [`Env::step_finish`], so
/// that out-of-process simulators run in parallel: start a step in all, then finish all.
pub trait Env {
    /// Observation width.
    fn obs_dim(&self) -> usize;
    /// Action width.
    fn act_dim(&self) -> usize;
    /// Time limit of an episode, in steps.
    fn max_episode_steps(&self) -> usize;
    /// Sub-tasks an episode must complete to count as a success; `None` when the task has
    /// no success notion (locomotion: returns only).
    fn tasks(&self) -> Option<u32> {
        None
    }
    /// Starts an episode from the environment's own seeded reset distribution.
    fn reset(&mut self, rng: &mut dyn rand::Rng) -> Result<Vec<f64>, EnvError>;
    /// Applies `action`.
    fn step(&mut self, action: &[f64]) -> Result<Step, EnvError>;
    /// Begins applying `action`; returns the step when it is already done (in-process
    /// simulators), else `None` and [`Env::step_finish`] returns it.
    fn step_start(&mut self, action: &[f64]) -> Result<Option<Step>, EnvError> {
        self.step(action).map(Some)
    }
    /// The step begun by [`Env::step_start`] when that returned `None`.
    fn step_finish(&mut self) -> Result<Step, EnvError> {
        Err(EnvError::Unsupported(
            "step_finish without a step in flight".into(),
        ))
    }
    /// The simulator state to store with the data (e.g. MuJoCo qpos ++ qvel).
    fn state(&self) -> Vec<f64>;
    /// The bodies and joints [`Env::pose`] reports on, for recordings; `None` when the
    /// simulator has no bodies to show.
    fn skeleton(&self) -> Option<Skeleton> {
        None
    }
    /// Where the bodies are now and the joints' positions, in [`Env::skeleton`]'s order.
    fn pose(&self) -> Option<Pose> {
        None
    }
}

/// The rigid bodies and joints of a simulator, named as in its model.
#[derive(Debug, Clone, PartialEq)]
pub struct Skeleton {
    /// Body names (the world body included, as MuJoCo numbers them).
    pub bodies: Vec<String>,
    /// Parent body of each body (the world body is its own parent).
    pub parents: Vec<usize>,
    /// Names of the one-degree-of-freedom joints (hinges, slides).
    pub joints: Vec<String>,
}

/// One instant of a [`Skeleton`].
#[derive(Debug, Clone, PartialEq)]
pub struct Pose {
    /// World position of every body frame (metres).
    pub bodies: Vec<[f64; 3]>,
    /// Position of every joint (radians for hinges, metres for slides).
    pub joints: Vec<f64>,
}

/// Steps every environment with its action, in parallel where they run out of process.
/// Results are in the order of `envs`; the first failure is returned after every started
/// step was collected (so no worker is left with an unread reply).
pub fn step_all<E: Env + ?Sized>(
    envs: &mut [&mut E],
    actions: &[&[f64]],
) -> Result<Vec<Step>, EnvError> {
    let mut started = Vec::with_capacity(envs.len());
    for (e, a) in envs.iter_mut().zip(actions) {
        started.push(e.step_start(a));
    }
    let mut out = Vec::with_capacity(envs.len());
    let mut first_err = None;
    for (e, s) in envs.iter_mut().zip(started) {
        let r = match s {
            Ok(Some(step)) => Ok(step),
            Ok(None) => e.step_finish(),
            Err(err) => Err(err),
        };
        match r {
            Ok(step) => out.push(step),
            Err(err) => {
                first_err.get_or_insert(err);
            }
        }
    }
    match first_err {
        Some(e) => Err(e),
        None => Ok(out),
    }
}

/// One step of an evaluation rollout, as reported to observers (recordings).
pub struct Frame<'a> {
    /// Episode within the evaluation.
    pub episode: usize,
    /// Step within the episode (0 is the state after reset, before any action).
    pub t: usize,
    /// Reward of the step that led here (0 at `t = 0`).
    pub reward: f64,
    /// The environment after the step; ask it for [`Env::pose`] only when needed.
    pub env: &'a dyn Env,
}

/// The tasks: MuJoCo locomotion (in process) and manipulation (Python workers).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum EnvKind {
    /// HalfCheetah (17-D observation, 6-D action).
    HalfCheetah,
    /// Hopper (11-D observation, 3-D action).
    Hopper,
    /// robosuite Lift, one Panda (19-D robomimic low-dim observation, 7-D OSC_POSE action).
    Lift,
    /// robosuite PickPlaceCan (robomimic "Can").
    Can,
    /// robosuite NutAssemblySquare (robomimic "Square").
    Square,
    /// robosuite TwoArmTransport, two Pandas (14-D action).
    Transport,
    /// gymnasium-robotics FrankaKitchen-v1 with microwave, kettle, light switch and slide
    /// cabinet (59-D observation, 9-D action).
    Kitchen,
}

impl EnvKind {
    /// Every task, locomotion first.
    pub const ALL: [EnvKind; 7] = [
        EnvKind::HalfCheetah,
        EnvKind::Hopper,
        EnvKind::Lift,
        EnvKind::Can,
        EnvKind::Square,
        EnvKind::Transport,
        EnvKind::Kitchen,
    ];

    /// Parses `halfcheetah`, `hopper`, `lift`, `can`, `square`, `transport`, `kitchen` and
    /// the simulators' own names (`HalfCheetah`, `PickPlaceCan`, `NutAssemblySquare`,
    /// `TwoArmTransport`, `FrankaKitchen-v1`), case-insensitive.
    pub fn parse(s: &str) -> Option<EnvKind> {
        match s.to_ascii_lowercase().replace(['-', '_', ' '], "").as_str() {
            "halfcheetah" => Some(EnvKind::HalfCheetah),
            "hopper" => Some(EnvKind::Hopper),
            "lift" => Some(EnvKind::Lift),
            "can" | "pickplacecan" => Some(EnvKind::Can),
            "square" | "nutassemblysquare" => Some(EnvKind::Square),
            "transport" | "twoarmtransport" => Some(EnvKind::Transport),
            "kitchen" | "frankakitchen" | "frankakitchenv1" => Some(EnvKind::Kitchen),
            _ => None,
        }
    }

    /// The documented names of the observation's dimensions (gymnasium's tables, the
    /// joints named as in the MuJoCo XML: `qpos` without the root's x, then `qvel`), for
    /// the locomotion tasks; manipulation files name theirs by robomimic keys instead.
    pub fn obs_names(self) -> Option<&'static [&'static str]> {
        const HOPPER: [&str; 11] = [
            "rootz", "rooty", "thigh", "leg", "foot", "v_rootx", "v_rootz", "v_rooty", "v_thigh",
            "v_leg", "v_foot",
        ];
        const HALFCHEETAH: [&str; 17] = [
            "rootz", "rooty", "bthigh", "bshin", "bfoot", "fthigh", "fshin", "ffoot", "v_rootx",
            "v_rootz", "v_rooty", "v_bthigh", "v_bshin", "v_bfoot", "v_fthigh", "v_fshin",
            "v_ffoot",
        ];
        match self {
            EnvKind::Hopper => Some(&HOPPER),
            EnvKind::HalfCheetah => Some(&HALFCHEETAH),
            _ => None,
        }
    }

    /// The task a dataset name starts with (`hopper-medium-replay-v2`, `halfcheetah-…`).
    pub fn from_dataset_name(name: &str) -> Option<EnvKind> {
        EnvKind::parse(name.split(['-', '_', '.']).next()?)
    }

    /// The documented name of observation column `d` of a locomotion dataset (`thigh`,
    /// `v_rootx`), the task read from the store's `name` metadata or else from `file` (the
    /// dataset's file name, e.g. `hopper-medium-v2.hdf5`); `None` for manipulation data
    /// (their columns are named by robomimic keys, [`TrajectoryStore::obs_name`]), an
    /// unknown task, or a store whose width is not the task's.
    ///
    /// [`TrajectoryStore::obs_name`]: crate::data::store::TrajectoryStore::obs_name
    pub fn documented_obs_name(
        store: &crate::data::store::TrajectoryStore,
        d: usize,
        file: Option<&str>,
    ) -> Option<&'static str> {
        let env = store
            .metadata
            .get("name")
            .map(String::as_str)
            .into_iter()
            .chain(file)
            .find_map(EnvKind::from_dataset_name)?;
        let names = env.obs_names().filter(|n| n.len() == store.obs_dim())?;
        names.get(d).copied()
    }

    /// The names [`EnvKind::parse`] takes, for messages.
    pub const NAMES: &'static str = "halfcheetah, hopper, lift, can, square, transport or kitchen";

    /// Short name, as in dataset names (`halfcheetah`, `hopper`, `lift`, …, `kitchen`).
    pub fn d4rl_name(self) -> &'static str {
        match self {
            EnvKind::HalfCheetah => "halfcheetah",
            EnvKind::Hopper => "hopper",
            EnvKind::Lift => "lift",
            EnvKind::Can => "can",
            EnvKind::Square => "square",
            EnvKind::Transport => "transport",
            EnvKind::Kitchen => "kitchen",
        }
    }

    /// Whether the task runs in a Python worker (manipulation) rather than in process.
    pub fn is_manipulation(self) -> bool {
        !matches!(self, EnvKind::HalfCheetah | EnvKind::Hopper)
    }

    /// gymnasium's model file (locomotion only).
    pub fn xml_file(self) -> Option<&'static str> {
        match self {
            EnvKind::HalfCheetah => Some("half_cheetah.xml"),
            EnvKind::Hopper => Some("hopper.xml"),
            _ => None,
        }
    }

    /// Episode length: gymnasium's 1000 for locomotion; robomimic's rollout horizons
    /// (400 for Lift, Can and Square, 700 for Transport) and 280 for Franka Kitchen (the
    /// horizon of D4RL's kitchen datasets).
    pub fn horizon(self) -> usize {
        match self {
            EnvKind::HalfCheetah | EnvKind::Hopper => 1000,
            EnvKind::Lift | EnvKind::Can | EnvKind::Square => 400,
            EnvKind::Transport => 700,
            EnvKind::Kitchen => 280,
        }
    }

    /// D4RL's reference returns (random, expert) for the normalised score (locomotion).
    pub fn d4rl_reference(self) -> Option<(f64, f64)> {
        match self {
            EnvKind::HalfCheetah => Some((-280.178953, 12135.0)),
            EnvKind::Hopper => Some((-20.272305, 3234.3)),
            _ => None,
        }
    }

    /// D4RL normalised score: 100 · (R − R_random) / (R_expert − R_random); NaN for tasks
    /// without reference returns (manipulation reports success rates instead).
    pub fn normalised_score(self, ret: f64) -> f64 {
        match self.d4rl_reference() {
            Some((lo, hi)) => 100.0 * (ret - lo) / (hi - lo),
            None => f64::NAN,
        }
    }
}

/// Makes `n` environments of `kind` (manipulation workers start in parallel).
pub fn make_many(kind: EnvKind, n: usize) -> Result<Vec<Box<dyn Env>>, EnvError> {
    if kind.is_manipulation() {
        let opts = WorkerOptions::new(kind);
        Ok(WorkerEnv::spawn_many(&opts, n)?
            .into_iter()
            .map(|w| Box::new(w) as Box<dyn Env>)
            .collect())
    } else {
        (0..n)
            .map(|_| {
                Locomotion::new(LocomotionConfig::new(kind)).map(|e| Box::new(e) as Box<dyn Env>)
            })
            .collect()
    }
}

/// Folder with gymnasium's MJCF files: `$UAPA_ASSETS`, else `.deps/gymnasium/assets` in
/// this checkout (put there by `make`, from the gymnasium wheel).
pub fn assets_dir() -> PathBuf {
    std::env::var_os("UAPA_ASSETS")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../.deps/gymnasium/assets")
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normalised_scores_use_d4rl_references() {
        assert_eq!(EnvKind::Hopper.normalised_score(-20.272305), 0.0);
        assert!((EnvKind::HalfCheetah.normalised_score(12135.0) - 100.0).abs() < 1e-12);
        assert_eq!(EnvKind::parse("Half-Cheetah"), Some(EnvKind::HalfCheetah));
        assert_eq!(EnvKind::parse("walker"), None);
        assert!(EnvKind::Lift.normalised_score(10.0).is_nan());
        for k in EnvKind::ALL {
            assert_eq!(EnvKind::parse(k.d4rl_name()), Some(k));
        }
        assert_eq!(EnvKind::parse("FrankaKitchen-v1"), Some(EnvKind::Kitchen));
        assert_eq!(EnvKind::parse("NutAssemblySquare"), Some(EnvKind::Square));
    }

    #[test]
    fn locomotion_observations_have_a_documented_name_per_dimension() {
        // gymnasium's tables: Hopper 11 (qpos 5 + qvel 6), HalfCheetah 17 (8 + 9).
        assert_eq!(EnvKind::Hopper.obs_names().unwrap().len(), 11);
        assert_eq!(EnvKind::HalfCheetah.obs_names().unwrap().len(), 17);
        assert_eq!(EnvKind::HalfCheetah.obs_names().unwrap()[8], "v_rootx");
        assert!(EnvKind::Lift.obs_names().is_none());
        assert_eq!(
            EnvKind::from_dataset_name("hopper-medium-replay-v2.hdf5"),
            Some(EnvKind::Hopper)
        );
        assert_eq!(
            EnvKind::from_dataset_name("halfcheetah-medium-expert-20000-s42.hdf5"),
            Some(EnvKind::HalfCheetah)
        );
        assert_eq!(EnvKind::from_dataset_name("walker2d-medium-v2"), None);
    }

    #[test]
    fn a_stores_columns_get_the_documented_names_of_its_task() {
        use crate::data::store::{Matrix, TrajectoryStore};
        let store = |name: Option<&str>, width: usize| TrajectoryStore {
            observations: Matrix::new(1, width, vec![0.0; width]).unwrap(),
            metadata: name
                .map(|n| [("name".to_string(), n.to_string())].into())
                .unwrap_or_default(),
            ..TrajectoryStore::default()
        };
        let named = |s: &TrajectoryStore, d, file| EnvKind::documented_obs_name(s, d, file);
        let hopper = store(Some("hopper-medium-uapa"), 11);
        assert_eq!(named(&hopper, 2, None), Some("thigh"));
        assert_eq!(named(&hopper, 10, None), Some("v_foot"));
        assert_eq!(named(&hopper, 11, None), None);
        // The metadata wins over the file name; without it the file name tells the task.
        assert_eq!(
            named(&hopper, 8, Some("halfcheetah-x.hdf5")),
            Some("v_thigh")
        );
        let anon = store(None, 17);
        assert_eq!(named(&anon, 8, None), None);
        assert_eq!(named(&anon, 8, Some("halfcheetah-x.hdf5")), Some("v_rootx"));
        // A width that is not the task's, and manipulation data, get none.
        assert_eq!(named(&store(Some("hopper-random"), 12), 0, None), None);
        assert_eq!(named(&store(Some("lift-scripted"), 19), 0, None), None);
    }
}
