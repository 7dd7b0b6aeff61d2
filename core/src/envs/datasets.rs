//! Offline datasets generated in MuJoCo, in D4RL's layout and with D4RL's kinds.
//!
//! | kind | behaviour |
//! |---|---|
//! | `random` | uniform actions in [−1, 1] |
//! | `medium` | the ARS checkpoint whose evaluation return is closest to ⅓ of the best |
//! | `expert` | the best ARS checkpoint |
//! | `medium-replay` | every checkpoint up to `medium`, in training order, equal shares (a replay buffer of training) |
//! | `medium-expert` | `medium` and `expert` data, half each, concatenated |
//!
//! Behaviour policies collect data with Gaussian action noise σ = 0.1 (D4RL's policies were
//! stochastic SAC policies); evaluation returns in the checkpoints are noise-free. Hopper
//! data uses the v2 healthy-reward rule, as D4RL's did.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::data::store::TrajectoryStore;
use crate::envs::ars::{ArsConfig, Checkpoint, LinearPolicy};
use crate::envs::locomotion::EnvError;
use crate::envs::rollout::{collect_with, CollectSpec, Policy, RandomPolicy};
use crate::envs::{EnvKind, HopperRule, LocomotionConfig};
use crate::io::{ReadError, ReadResult};

/// Format tag of a behaviour-policy file.
pub const POLICIES_FORMAT: &str = "uapa.behaviour-policies";

/// Action noise used when behaviour policies collect data.
pub const COLLECT_NOISE: f64 = 0.1;

/// The D4RL dataset kinds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DatasetKind {
    /// Uniform random actions.
    Random,
    /// A policy at about a third of the best return.
    Medium,
    /// Training checkpoints up to medium.
    MediumReplay,
    /// The best policy.
    Expert,
    /// Half medium, half expert.
    MediumExpert,
}

impl DatasetKind {
    /// Parses `random`, `medium`, `medium-replay`, `expert`, `medium-expert`.
    pub fn parse(s: &str) -> Option<Self> {
        Some(match s {
            "random" => DatasetKind::Random,
            "medium" => DatasetKind::Medium,
            "medium-replay" => DatasetKind::MediumReplay,
            "expert" => DatasetKind::Expert,
            "medium-expert" => DatasetKind::MediumExpert,
            _ => return None,
        })
    }

    /// The kebab-case name.
    pub fn as_str(self) -> &'static str {
        match self {
            DatasetKind::Random => "random",
            DatasetKind::Medium => "medium",
            DatasetKind::MediumReplay => "medium-replay",
            DatasetKind::Expert => "expert",
            DatasetKind::MediumExpert => "medium-expert",
        }
    }
}

/// Behaviour policies of one task: the ARS checkpoints and how they were made.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PolicySet {
    /// Always [`POLICIES_FORMAT`].
    pub format: String,
    /// Version of this file format.
    pub version: u32,
    /// The training settings.
    pub config: ArsConfig,
    /// The command that reproduces this file.
    pub command: String,
    /// Checkpoints in training order (the first is the untrained zero policy).
    pub checkpoints: Vec<Checkpoint>,
}

impl PolicySet {
    /// Trains ARS with `cfg`.
    pub fn train(
        cfg: &ArsConfig,
        command: String,
        progress: impl FnMut(&crate::envs::ars::Progress),
    ) -> Result<Self, EnvError> {
        Ok(PolicySet {
            format: POLICIES_FORMAT.into(),
            version: 1,
            config: cfg.clone(),
            command,
            checkpoints: crate::envs::ars::train(cfg, progress)?,
        })
    }

    /// Writes the set as JSON, atomically.
    pub fn save(&self, path: &Path) -> ReadResult<()> {
        let b = serde_json::to_vec_pretty(self).expect("serialisable");
        crate::io::write_atomic(path, &b).map_err(|e| ReadError::io(path, e))
    }

    /// The committed behaviour policies of `env` (`datasets/policies/<env>.json`), built
    /// into the library so generation works from any directory; `None` for the
    /// manipulation tasks, whose data come from scripted experts ([`crate::envs::scripted`]).
    pub fn embedded(env: EnvKind) -> Option<Self> {
        let text = match env {
            EnvKind::HalfCheetah => include_str!("../../../datasets/policies/halfcheetah.json"),
            EnvKind::Hopper => include_str!("../../../datasets/policies/hopper.json"),
            _ => return None,
        };
        Some(serde_json::from_str(text).expect("the committed policy files parse"))
    }

    /// Reads a set written by [`PolicySet::save`].
    pub fn load(path: &Path) -> ReadResult<Self> {
        let b = std::fs::read(path).map_err(|e| ReadError::io(path, e))?;
        let s: PolicySet = serde_json::from_slice(&b).map_err(|e| ReadError::Value {
            path: path.to_path_buf(),
            key: "/".into(),
            detail: format!("not a behaviour-policy file ({e})"),
            hint: "create one with `uapa policies train`".into(),
        })?;
        if s.format != POLICIES_FORMAT || s.checkpoints.is_empty() {
            return Err(ReadError::Value {
                path: path.to_path_buf(),
                key: "format".into(),
                detail: format!(
                    "expected {POLICIES_FORMAT:?} with checkpoints, found {:?}",
                    s.format
                ),
                hint: "create one with `uapa policies train`".into(),
            });
        }
        Ok(s)
    }

    /// Index of the best checkpoint.
    pub fn expert(&self) -> usize {
        (0..self.checkpoints.len())
            .max_by(|&a, &b| {
                self.checkpoints[a]
                    .eval_return
                    .total_cmp(&self.checkpoints[b].eval_return)
                    .then(b.cmp(&a))
            })
            .expect("non-empty")
    }

    /// Index of the checkpoint closest to a third of the best return (from below or above).
    pub fn medium(&self) -> usize {
        let best = self.checkpoints[self.expert()].eval_return;
        let target = best / 3.0;
        (0..self.checkpoints.len())
            .min_by(|&a, &b| {
                let da = (self.checkpoints[a].eval_return - target).abs();
                let db = (self.checkpoints[b].eval_return - target).abs();
                da.total_cmp(&db).then(a.cmp(&b))
            })
            .expect("non-empty")
    }
}

/// What to generate.
#[derive(Debug, Clone)]
pub struct GenerateSpec {
    /// Task.
    pub env: EnvKind,
    /// Dataset kind.
    pub kind: DatasetKind,
    /// How much to collect.
    pub budget: Budget,
    /// Seed.
    pub seed: u64,
    /// Environments stepped in lockstep.
    pub batch: usize,
}

/// How much data [`generate`] collects.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Budget {
    /// Exactly this many transitions (D4RL: 1 M; the quick preset a few thousand); the last
    /// episode is cut and ends as a time-out.
    Steps(usize),
    /// This many whole episodes.
    Episodes(usize),
}

impl Budget {
    /// Splits the budget into `n` nearly equal shares (the last takes the remainder).
    fn split(self, n: usize) -> Vec<Budget> {
        let (total, make): (usize, fn(usize) -> Budget) = match self {
            Budget::Steps(t) => (t, Budget::Steps),
            Budget::Episodes(t) => (t, Budget::Episodes),
        };
        let share = total / n;
        (0..n)
            .map(|i| {
                make(if i + 1 == n {
                    total - share * (n - 1)
                } else {
                    share
                })
            })
            .collect()
    }
}

/// A generated dataset and what went into it.
#[derive(Debug, Clone)]
pub struct Generated {
    /// The data, D4RL layout.
    pub store: TrajectoryStore,
    /// Episode returns.
    pub returns: Vec<f64>,
    /// Which checkpoints were used (empty for random).
    pub checkpoints: Vec<usize>,
}

fn env_config(env: EnvKind) -> LocomotionConfig {
    let mut c = LocomotionConfig::new(env);
    c.hopper_rule = HopperRule::V2;
    c
}

fn noisy(p: &LinearPolicy) -> LinearPolicy {
    let mut p = p.clone();
    p.action_noise = COLLECT_NOISE;
    p
}

type Part = (TrajectoryStore, Vec<f64>);

struct Runner<'a> {
    env: EnvKind,
    batch: usize,
    done: usize,
    progress: &'a mut dyn FnMut(usize),
}

impl Runner<'_> {
    fn run(&mut self, policy: &dyn Policy, budget: Budget, seed: u64) -> Result<Part, EnvError> {
        let (episodes, max_steps) = match budget {
            Budget::Steps(n) => (usize::MAX / 2, Some(n)),
            Budget::Episodes(n) => (n.max(1), None),
        };
        let base = self.done;
        let progress = &mut *self.progress;
        let c = collect_with(
            policy,
            &CollectSpec {
                env: env_config(self.env),
                episodes,
                max_steps,
                batch: self.batch,
                seed,
            },
            &mut |n| progress(base + n),
        )?;
        self.done += c.steps;
        (self.progress)(self.done);
        Ok((c.store, c.returns))
    }
}

fn concat(parts: Vec<Part>) -> Part {
    let mut it = parts.into_iter();
    let (mut s, mut r) = it.next().expect("at least one part");
    for (t, rr) in it {
        s.append(t);
        r.extend(rr);
    }
    (s, r)
}

/// Generates a dataset; `policies` is needed for every kind but `random`. `progress` gets
/// the number of transitions collected so far.
pub fn generate(
    spec: &GenerateSpec,
    policies: Option<&PolicySet>,
    progress: &mut dyn FnMut(usize),
) -> Result<Generated, DatasetError> {
    let need = || policies.ok_or(DatasetError::NoPolicies(spec.kind.as_str()));
    let mut r = Runner {
        env: spec.env,
        batch: spec.batch,
        done: 0,
        progress,
    };
    let (parts, used): (Vec<Part>, Vec<usize>) = match spec.kind {
        DatasetKind::Random => (vec![r.run(&RandomPolicy, spec.budget, spec.seed)?], vec![]),
        DatasetKind::Medium | DatasetKind::Expert => {
            let p = need()?;
            let k = if spec.kind == DatasetKind::Medium {
                p.medium()
            } else {
                p.expert()
            };
            (
                vec![r.run(&noisy(&p.checkpoints[k].policy), spec.budget, spec.seed)?],
                vec![k],
            )
        }
        DatasetKind::MediumReplay => {
            let p = need()?;
            let upto = p.medium().max(1);
            let ks: Vec<usize> = (0..=upto).collect();
            let mut parts = Vec::new();
            for (i, (&k, b)) in ks.iter().zip(spec.budget.split(ks.len())).enumerate() {
                let seed = spec.seed.wrapping_add(1_000_000 * i as u64);
                parts.push(r.run(&noisy(&p.checkpoints[k].policy), b, seed)?);
            }
            (parts, ks)
        }
        DatasetKind::MediumExpert => {
            let p = need()?;
            let (m, e) = (p.medium(), p.expert());
            let b = spec.budget.split(2);
            (
                vec![
                    r.run(&noisy(&p.checkpoints[m].policy), b[0], spec.seed)?,
                    r.run(
                        &noisy(&p.checkpoints[e].policy),
                        b[1],
                        spec.seed.wrapping_add(1_000_000),
                    )?,
                ],
                vec![m, e],
            )
        }
    };
    let (mut store, returns) = concat(parts);
    let mut md = BTreeMap::new();
    md.insert(
        "name".to_string(),
        format!("{}-{}-uapa", spec.env.d4rl_name(), spec.kind.as_str()),
    );
    md.insert(
        "env".to_string(),
        format!("{:?}-v5 (MuJoCo 3.17, gymnasium semantics)", spec.env),
    );
    md.insert(
        "algorithm".to_string(),
        if used.is_empty() {
            "random".into()
        } else {
            "ARS-V2t linear".into()
        },
    );
    md.insert("seed".to_string(), spec.seed.to_string());
    md.insert(
        "collect_action_noise".to_string(),
        if used.is_empty() {
            "0".into()
        } else {
            COLLECT_NOISE.to_string()
        },
    );
    if let Some(p) = policies {
        let its: Vec<String> = used
            .iter()
            .map(|&k| p.checkpoints[k].iteration.to_string())
            .collect();
        md.insert("policy/checkpoint_iterations".to_string(), its.join(","));
    }
    md.insert(
        "generator".to_string(),
        format!("uapa {}", env!("CARGO_PKG_VERSION")),
    );
    store.metadata = md;
    Ok(Generated {
        store,
        returns,
        checkpoints: used,
    })
}

/// Why a dataset could not be generated.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    /// The environment could not be made.
    #[error(transparent)]
    Env(#[from] EnvError),
    /// A kind that needs behaviour policies was asked for without them.
    #[error("dataset kind `{0}` needs behaviour policies: pass --policies FILE (made by `uapa policies train`)")]
    NoPolicies(&'static str),
}

/// Writes a generated store as a D4RL-layout HDF5 file (with `next_observations` and the
/// environment's `infos/qpos` width), as `uapa datasets generate` does.
pub fn write_d4rl(
    path: &std::path::Path,
    store: &TrajectoryStore,
    env: EnvKind,
) -> crate::io::ReadResult<()> {
    // Manipulation states are robosuite's flattened MjSimState (time, qpos, qvel): kept whole.
    let nq = match env {
        EnvKind::HalfCheetah => Some(9),
        EnvKind::Hopper => Some(6),
        _ => None,
    };
    crate::io::d4rl::write(
        path,
        store,
        &crate::io::d4rl::WriteOptions {
            next_observations: true,
            qpos_dim: nq,
            ..Default::default()
        },
    )
}
