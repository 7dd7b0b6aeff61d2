//! Algorithm 1 end to end, as `uapa train` runs it: data (a D4RL-layout file or generated),
//! preference labels (label files / a preference set, or scripted annotators), the BC
//! reference, the Beta prior and the alignment rounds, evaluated in MuJoCo, written as a run
//! directory.
//!
//! Shared inputs (generated data, labels, BC references) are cached in a work folder keyed
//! by their settings, so the cells of an experiment reuse them and a rerun recomputes
//! nothing that exists.
//!
//! Alignment run directories (version 1, beside the BC layout of [`crate::run::dir`]):
//!
//! | file | content |
//! |---|---|
//! | `config.toml` | the resolved [`TrainConfig`] plus `[run]` (version, dataset, labels, their sha256) |
//! | `metrics.jsonl` | one line per step: global `step`, `round`, `loss` (total), `lr`, `steps_per_s`, `terms` |
//! | `status.json` | `phase` (`prior`/`align`/`eval`/`done`), `step`, `of`, `finished` |
//! | `rounds/r<k>/segments.csv` | per segment: `segment,start,len,alpha,beta,advantage` |
//! | `rounds/r<k>/pairs.csv` | per pair of the round: `pair,first,second,y,margin,contradicts` |
//! | `rounds/r<k>/eval.json` | evaluation after round k |
//! | `results.json` | [`TrainResult`]: per-round returns and the final one |

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::align::method::AlignConfig;
use crate::align::protocol::{run_protocol_from, Event, Resume, RoundResult};
use crate::align::train::Reference;
use crate::data::prefs::PreferenceSet;
use crate::data::store::TrajectoryStore;
use crate::envs::datasets::{generate, Budget, DatasetKind, GenerateSpec, PolicySet};
use crate::envs::EnvKind;
use crate::io::inspect::{self, Loaded};
use crate::io::{sha256_file, write_atomic};
use crate::labels::annotators::{label, LabelSpec, Noise};
use crate::policy::bc::Trainer;
use crate::policy::config::BcConfig;
use crate::policy::gmm::train_gmm;
use crate::policy::segments::SegmentWindows;
use crate::run::dir::{Metric, RunDir, Status};

/// Where the data comes from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DataSpec {
    /// Environment: `halfcheetah`, `hopper`, or a manipulation task (`lift`; `can`,
    /// `square`, `transport`, `kitchen` with a `dataset`).
    pub env: String,
    /// A D4RL-layout HDF5 file; when absent the data is generated (`generate`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dataset: Option<PathBuf>,
    /// Generation settings when no dataset is given.
    #[serde(default)]
    pub generate: GenerateSettings,
    /// Label files (Uni-RLHF / Preference-Transformer pickles or folders, preference sets);
    /// when absent scripted annotators label the data (`label`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub labels: Vec<PathBuf>,
    /// Scripted-annotator settings when no labels are given.
    #[serde(default)]
    pub label: LabelSettings,
    /// The paper's protocol for the manipulation tasks: roll the BC reference (trained on
    /// the data above) out for this many episodes and label and align on those rollouts
    /// instead of on the data. 0 (the default): label the data itself.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub rollouts: usize,
}

fn is_zero(n: &usize) -> bool {
    *n == 0
}

/// Dataset generation settings (see `uapa datasets generate`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GenerateSettings {
    /// `random`, `medium`, `medium-replay`, `expert` or `medium-expert` (locomotion);
    /// `scripted` (manipulation: graded scripted demonstrations, [`crate::envs::demos`]).
    pub kind: String,
    /// Transitions.
    pub steps: usize,
    /// Seed.
    pub seed: u64,
}

impl Default for GenerateSettings {
    fn default() -> Self {
        GenerateSettings {
            kind: "medium-replay".into(),
            steps: 20_000,
            seed: 42,
        }
    }
}

/// Scripted labelling settings (see `uapa label`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LabelSettings {
    /// Annotator groups.
    pub groups: usize,
    /// Rounds.
    pub rounds: usize,
    /// Voters per group.
    pub voters: u32,
    /// Pairs drawn.
    pub pairs: usize,
    /// Segment length.
    pub segment_len: usize,
    /// Noise model(s), comma-separated (e.g. `reversal:0.2:0.5`).
    pub noise: String,
    /// Seed.
    pub seed: u64,
}

impl Default for LabelSettings {
    fn default() -> Self {
        LabelSettings {
            groups: 4,
            rounds: 4,
            voters: 1,
            pairs: 500,
            segment_len: 64,
            noise: "reversal:0.2:0.5".into(),
            seed: 42,
        }
    }
}

/// Evaluation settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EvalSettings {
    /// Episodes after every round (0: no evaluation).
    pub episodes: usize,
    /// Seed of the evaluation episodes.
    pub seed: u64,
}

impl Default for EvalSettings {
    fn default() -> Self {
        EvalSettings {
            episodes: 5,
            seed: 42,
        }
    }
}

/// Everything `uapa train` needs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    /// Data and labels.
    pub data: DataSpec,
    /// Rounds to run (at most the labels' rounds).
    #[serde(default = "default_rounds")]
    pub rounds: usize,
    /// BC reference settings (windows, network, steps); its seed is replaced by the
    /// alignment seed so each seed has its own reference.
    #[serde(
        default = "BcConfig::new",
        deserialize_with = "crate::run::config::deserialize_defaulted"
    )]
    pub bc: BcConfig,
    /// Mixture components of the Gaussian (BET-like) reference.
    #[serde(default = "default_components")]
    pub gmm_components: usize,
    /// Alignment settings.
    #[serde(
        default = "AlignConfig::new",
        deserialize_with = "crate::run::config::deserialize_defaulted"
    )]
    pub align: AlignConfig,
    /// Evaluation.
    #[serde(default)]
    pub eval: EvalSettings,
}

impl TrainConfig {
    /// Reads a train config (or an experiment config, whose grid keys `methods`, `seeds`,
    /// `noise` and `slurm` are left out) from a TOML file.
    pub fn from_file(path: &Path) -> Result<Self, PipelineError> {
        let text = std::fs::read_to_string(path).map_err(|e| crate::io::ReadError::io(path, e))?;
        let bad = |e: String| PipelineError::Config(format!("{}: {e}", path.display()));
        let mut table: toml::Table =
            toml::from_str(&text).map_err(|e| bad(format!("not TOML: {e}")))?;
        for k in ["methods", "seeds", "noise", "slurm"] {
            table.remove(k);
        }
        toml::Value::Table(table)
            .try_into()
            .map_err(|e| bad(format!("not a train config: {e}")))
    }
}

fn default_rounds() -> usize {
    4
}

fn default_components() -> usize {
    5
}

/// What a finished `uapa train` reports (`results.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainResult {
    /// Method name.
    pub method: String,
    /// Seed.
    pub seed: u64,
    /// Environment.
    pub env: String,
    /// Mean return after each round.
    pub returns: Vec<f64>,
    /// Std of the returns after each round.
    pub return_std: Vec<f64>,
    /// The paper's score after each round: D4RL normalised score (locomotion) or success
    /// rate in % (manipulation).
    pub normalised: Vec<f64>,
    /// Mean return of the reference before alignment.
    pub reference_return: Option<f64>,
    /// Success share after each round (manipulation only).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub success: Vec<f64>,
    /// Success share of the reference before alignment (manipulation only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference_success: Option<f64>,
    /// Share of pairs whose margin contradicts the votes, per round.
    pub contradicting: Vec<f64>,
}

/// Why the pipeline stopped.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// Reading or writing a file.
    #[error(transparent)]
    Read(#[from] crate::io::ReadError),
    /// Preference set problems.
    #[error(transparent)]
    Prefs(#[from] crate::data::prefs::PrefError),
    /// Dataset generation.
    #[error(transparent)]
    Dataset(#[from] crate::envs::datasets::DatasetError),
    /// Labelling.
    #[error(transparent)]
    Label(#[from] crate::labels::annotators::LabelError),
    /// The protocol.
    #[error(transparent)]
    Protocol(#[from] crate::align::protocol::ProtocolError),
    /// Evaluation.
    #[error(transparent)]
    Env(#[from] crate::envs::locomotion::EnvError),
    /// A setting is wrong.
    #[error("{0}")]
    Config(String),
}

/// Progress of the long steps, for progress bars.
pub enum Progress<'a> {
    /// A phase begins with `of` units of work.
    Phase {
        /// Name.
        name: &'a str,
        /// Units.
        of: usize,
    },
    /// `done` units of the current phase are finished; `msg` summarises.
    Tick {
        /// Done.
        done: usize,
        /// Short message.
        msg: String,
    },
    /// A line worth printing.
    Line(String),
    /// An alignment step finished (for recordings; progress bars use `Tick`).
    Step {
        /// Round.
        round: usize,
        /// Step over all rounds.
        step: usize,
        /// Its loss terms.
        terms: &'a crate::align::train::Terms,
        /// Its learning rate.
        lr: f64,
    },
    /// A round finished and was written to the run directory.
    Round {
        /// Its results (advantages, margins, evaluation).
        result: &'a RoundResult,
        /// Step over all rounds at its end.
        step: usize,
    },
    /// A state of an evaluation rollout: after round `round`, or of the reference policy
    /// before alignment when `None`.
    Frame {
        /// Round.
        round: Option<usize>,
        /// The state.
        frame: crate::envs::Frame<'a>,
    },
    /// An event of one cell of an experiment (forwarded by [`crate::run::experiment`]).
    Cell {
        /// The cell's name (its folder under `cells/`).
        name: &'a str,
        /// What happened in it.
        event: &'a Progress<'a>,
    },
}

impl Progress<'_> {
    /// Whether this is a structured event for recordings (`Step`, `Round`, `Frame`), which an
    /// experiment forwards inside [`Progress::Cell`].
    pub fn is_structured(&self) -> bool {
        matches!(
            self,
            Progress::Step { .. } | Progress::Round { .. } | Progress::Frame { .. }
        )
    }
}

/// The environment of a config.
pub fn env_of(cfg: &TrainConfig) -> Result<EnvKind, PipelineError> {
    EnvKind::parse(&cfg.data.env).ok_or_else(|| {
        PipelineError::Config(format!(
            "unknown environment `{}`: use {}",
            cfg.data.env,
            EnvKind::NAMES
        ))
    })
}

/// The dataset: the given file, or generated into `work` (reused when it exists).
pub fn dataset(
    cfg: &TrainConfig,
    work: &Path,
    progress: &mut dyn FnMut(Progress<'_>),
) -> Result<(TrajectoryStore, PathBuf), PipelineError> {
    let env = env_of(cfg)?;
    let path = match &cfg.data.dataset {
        Some(p) => p.clone(),
        None => {
            let g = &cfg.data.generate;
            let p = work.join(format!(
                "{}-{}-{}-s{}.hdf5",
                env.d4rl_name(),
                g.kind,
                g.steps,
                g.seed
            ));
            if !p.exists() && env.is_manipulation() {
                scripted_dataset(env, g, &p, work, progress)?;
            } else if !p.exists() {
                let kind = DatasetKind::parse(&g.kind).ok_or_else(|| {
                    PipelineError::Config(format!("unknown dataset kind `{}`", g.kind))
                })?;
                let policies = match kind {
                    DatasetKind::Random => None,
                    _ => PolicySet::embedded(env),
                };
                let spec = GenerateSpec {
                    env,
                    kind,
                    budget: Budget::Steps(g.steps),
                    seed: g.seed,
                    batch: 8,
                };
                progress(Progress::Phase {
                    name: "data",
                    of: g.steps,
                });
                let gen = generate(&spec, policies.as_ref(), &mut |n| {
                    progress(Progress::Tick {
                        done: n,
                        msg: String::new(),
                    })
                })?;
                std::fs::create_dir_all(work).map_err(|e| crate::io::ReadError::io(work, e))?;
                crate::envs::datasets::write_d4rl(&p, &gen.store, env)?;
            }
            p
        }
    };
    let Loaded::Store { store, .. } = inspect::load(&path)? else {
        return Err(PipelineError::Config(format!(
            "{} holds labels, not a dataset",
            path.display()
        )));
    };
    Ok((*store, path))
}

/// Graded scripted demonstrations of a manipulation task, written to `p` (robomimic).
fn scripted_dataset(
    env: EnvKind,
    g: &GenerateSettings,
    p: &Path,
    work: &Path,
    progress: &mut dyn FnMut(Progress<'_>),
) -> Result<(), PipelineError> {
    if g.kind != "scripted" {
        return Err(PipelineError::Config(format!(
            "{} data are generated by a scripted expert: set data.generate.kind = \"scripted\" (got `{}`), or give data.dataset",
            env.d4rl_name(),
            g.kind
        )));
    }
    progress(Progress::Phase {
        name: "demos",
        of: g.steps,
    });
    let spec = crate::envs::demos::ScriptedSpec {
        env,
        steps: g.steps,
        noise: crate::envs::demos::NOISE_LEVELS.to_vec(),
        seed: g.seed,
        workers: std::thread::available_parallelism().map_or(2, |n| n.get()),
        horizon: None,
    };
    let demos = crate::envs::demos::generate(&spec, &mut |n| {
        progress(Progress::Tick {
            done: n,
            msg: String::new(),
        })
    })?;
    for (sigma, n, ok) in &demos.levels {
        progress(Progress::Line(format!(
            "demos: noise {sigma}: {ok} of {n} successful"
        )));
    }
    std::fs::create_dir_all(work).map_err(|e| crate::io::ReadError::io(work, e))?;
    crate::envs::demos::write(p, &demos)?;
    Ok(())
}

/// The preference set: from the label files, or scripted labels cached in `work`.
pub fn preferences(
    cfg: &TrainConfig,
    store: &TrajectoryStore,
    work: &Path,
) -> Result<(PreferenceSet, Vec<PathBuf>), PipelineError> {
    preferences_of(cfg, store, None, work)
}

/// [`preferences`] of a store that is not the configured dataset (rollouts): `store_sha`
/// joins the cache key, so each set of rollouts has its own labels.
fn preferences_of(
    cfg: &TrainConfig,
    store: &TrajectoryStore,
    store_sha: Option<&str>,
    work: &Path,
) -> Result<(PreferenceSet, Vec<PathBuf>), PipelineError> {
    if !cfg.data.labels.is_empty() {
        let opts = crate::io::labels::ImportOptions::default();
        let (set, _) = inspect::load_preferences(&cfg.data.labels, &opts)?;
        return Ok((set, cfg.data.labels.clone()));
    }
    let l = &cfg.data.label;
    let mut key = serde_json::to_vec(l).expect("serialisable");
    if let Some(sha) = store_sha {
        key.extend_from_slice(sha.as_bytes());
    }
    let tag = sha_of(&key);
    let p = work.join(format!("labels-{}.json", &tag[..12]));
    if p.exists() {
        return Ok((PreferenceSet::load(&p)?, vec![p]));
    }
    let noise = l
        .noise
        .split(',')
        .map(|s| Noise::parse(s.trim()))
        .collect::<Result<Vec<_>, _>>()
        .map_err(PipelineError::Config)?;
    let spec = LabelSpec {
        groups: l.groups,
        rounds: l.rounds,
        voters: l.voters,
        pairs: l.pairs,
        segment_len: l.segment_len,
        noise,
        seed: l.seed,
    };
    let (set, _) = label(store, &spec)?;
    std::fs::create_dir_all(work).map_err(|e| crate::io::ReadError::io(work, e))?;
    set.save(&p)?;
    Ok((set, vec![p]))
}

fn sha_of(b: &[u8]) -> String {
    use sha2::{Digest, Sha256};
    let mut h = Sha256::new();
    h.update(b);
    h.finalize().iter().map(|x| format!("{x:02x}")).collect()
}

/// What identifies a BC reference: the data, the BC settings with the seed, the policy class.
fn reference_key(cfg: &TrainConfig, dataset_sha: &str, gaussian: bool, seed: u64) -> String {
    let bc = cfg.bc.clone().with_seed(seed);
    format!(
        "{}{}{}",
        dataset_sha,
        serde_json::to_string(&bc).expect("serialisable"),
        if gaussian {
            format!("gmm{}", cfg.gmm_components)
        } else {
            String::new()
        }
    )
}

/// The BC reference for `cfg` and `seed`, trained once into `work/bc-<hash>` and reused.
pub fn reference(
    cfg: &TrainConfig,
    store: &TrajectoryStore,
    dataset_sha: &str,
    gaussian: bool,
    seed: u64,
    work: &Path,
    progress: &mut dyn FnMut(Progress<'_>),
) -> Result<Reference, PipelineError> {
    let bc = cfg.bc.clone().with_seed(seed);
    let key = reference_key(cfg, dataset_sha, gaussian, seed);
    let dir = work.join(format!(
        "{}-{}",
        if gaussian { "bc-gmm" } else { "bc" },
        &sha_of(key.as_bytes())[..12]
    ));
    let run = RunDir::create(&dir)?;
    if gaussian {
        if let Some(p) = run.load_gmm()? {
            return Ok(Reference::Gmm(p));
        }
        progress(Progress::Phase {
            name: "bc (gmm)",
            of: bc.steps,
        });
        let p = train_gmm(store, &bc, cfg.gmm_components, |s, l| {
            if s % 20 == 0 {
                progress(Progress::Tick {
                    done: s + 1,
                    msg: format!("nll {l:.3}"),
                })
            }
        });
        run.save_gmm(&p)?;
        return Ok(Reference::Gmm(p));
    }
    if dir.join("checkpoints/final.json").exists() {
        return Ok(Reference::Diffusion(run.load_policy()?));
    }
    progress(Progress::Phase {
        name: "bc",
        of: bc.steps,
    });
    let mut t = Trainer::new(store, &bc);
    while t.step < bc.steps {
        let l = t.step();
        if t.step.is_multiple_of(20) {
            progress(Progress::Tick {
                done: t.step,
                msg: format!("loss {l:.4}"),
            });
        }
        if !l.is_finite() {
            return Err(PipelineError::Config(format!(
                "BC diverged (loss {l}) at step {}; lower bc.lr",
                t.step
            )));
        }
    }
    let p = t.finish();
    run.save_policy(&p)?;
    Ok(Reference::Diffusion(p))
}

/// Rollouts of `reference` (`cfg.data.rollouts` episodes, reset streams from
/// `cfg.eval.seed + 1 000 000`, apart from the evaluation episodes), cached in `work` as a
/// D4RL-layout file keyed by the reference and the count. Returns the store, its path and
/// its sha256.
pub fn reference_rollouts(
    cfg: &TrainConfig,
    env: EnvKind,
    reference: &Reference,
    reference_key: &str,
    work: &Path,
    progress: &mut dyn FnMut(Progress<'_>),
) -> Result<(TrajectoryStore, PathBuf, String), PipelineError> {
    let n = cfg.data.rollouts;
    let seed = cfg.eval.seed.wrapping_add(1_000_000);
    let tag = sha_of(format!("{reference_key}rollouts{n}seed{seed}").as_bytes());
    let p = work.join(format!(
        "rollouts-{}-{n}-{}.hdf5",
        env.d4rl_name(),
        &tag[..12]
    ));
    if !p.exists() {
        progress(Progress::Phase {
            name: "rollouts",
            of: n,
        });
        let (e, store) = reference.rollouts(env, n, seed)?;
        progress(Progress::Line(match e.success {
            Some(s) => format!(
                "rollouts of the reference: {n} episodes, {} transitions, success {:.0} %",
                store.len(),
                100.0 * s
            ),
            None => format!(
                "rollouts of the reference: {n} episodes, {} transitions, return {:.1} ± {:.1}",
                store.len(),
                e.mean,
                e.std
            ),
        }));
        std::fs::create_dir_all(work).map_err(|e| crate::io::ReadError::io(work, e))?;
        crate::envs::datasets::write_d4rl(&p, &store, env)?;
    }
    // Read back even when just written, so a fresh and a cached run align on the same data.
    let Loaded::Store { store, .. } = inspect::load(&p)? else {
        return Err(PipelineError::Config(format!(
            "{} is not a dataset",
            p.display()
        )));
    };
    let sha = sha256_file(&p).map_err(|e| crate::io::ReadError::io(&p, e))?;
    Ok((*store, p, sha))
}

/// Fills the cache in `work` with what [`train`] of `cfg` needs: the dataset, the labels and
/// the BC reference of its seed and policy class. Cells run in parallel afterwards find them.
pub fn prepare(
    cfg: &TrainConfig,
    work: &Path,
    progress: &mut dyn FnMut(Progress<'_>),
) -> Result<(), PipelineError> {
    let (store, data_path) = dataset(cfg, work, progress)?;
    let sha = sha256_file(&data_path).map_err(|e| crate::io::ReadError::io(&data_path, e))?;
    let r = reference(
        cfg,
        &store,
        &sha,
        cfg.align.method.gaussian(),
        cfg.align.seed,
        work,
        progress,
    )?;
    if cfg.data.rollouts > 0 {
        let env = env_of(cfg)?;
        let key = reference_key(cfg, &sha, cfg.align.method.gaussian(), cfg.align.seed);
        let (ro, _, ro_sha) = reference_rollouts(cfg, env, &r, &key, work, progress)?;
        preferences_of(cfg, &ro, Some(&ro_sha), work)?;
    } else {
        preferences(cfg, &store, work)?;
    }
    Ok(())
}

/// Runs one alignment (`cfg.align.method`, `cfg.align.seed`) into `out`, with shared
/// inputs cached in `work`.
///
/// A run directory with the same `config.toml` and finished rounds continues after its last
/// finished round (θ, and the ELBO prior network for -I, are checkpointed per round), giving
/// the same results as an uninterrupted run.
pub fn train(
    cfg: &TrainConfig,
    out: &Path,
    work: &Path,
    progress: &mut dyn FnMut(Progress<'_>),
) -> Result<TrainResult, PipelineError> {
    train_rounds(cfg, out, work, None, progress).map(|r| r.expect("all rounds run"))
}

/// [`train`], stopping after `stop_after` more rounds when given (for time-sliced jobs);
/// `None` is returned when rounds remain.
pub fn train_rounds(
    cfg: &TrainConfig,
    out: &Path,
    work: &Path,
    stop_after: Option<usize>,
    progress: &mut dyn FnMut(Progress<'_>),
) -> Result<Option<TrainResult>, PipelineError> {
    let env = env_of(cfg)?;
    if cfg.data.rollouts > 0 && !cfg.data.labels.is_empty() {
        return Err(PipelineError::Config(
            "data.rollouts labels new rollouts with scripted annotators; it cannot be combined with data.labels (label files index the dataset)".into(),
        ));
    }
    let (store, data_path) = dataset(cfg, work, progress)?;
    // Labels of the data itself are checked before the (slow) reference is trained.
    let own_labels = if cfg.data.rollouts == 0 {
        let (set, paths) = preferences(cfg, &store, work)?;
        set.check_range(store_rows(&set, &store), &data_path)?;
        Some((set, paths))
    } else {
        None
    };
    let data_sha = sha256_file(&data_path).map_err(|e| crate::io::ReadError::io(&data_path, e))?;
    let method = cfg.align.method;
    let seed = cfg.align.seed;
    let reference = reference(
        cfg,
        &store,
        &data_sha,
        method.gaussian(),
        seed,
        work,
        progress,
    )?;
    // The trajectories that are labelled and aligned on: the data, or (the paper's protocol
    // for manipulation) rollouts of the reference trained on it.
    let (store, data_path, data_sha, set, label_paths) = match own_labels {
        Some((set, paths)) => (store, data_path, data_sha, set, paths),
        None => {
            let key = reference_key(cfg, &data_sha, method.gaussian(), seed);
            let (ro, ro_path, ro_sha) =
                reference_rollouts(cfg, env, &reference, &key, work, progress)?;
            let (set, paths) = preferences_of(cfg, &ro, Some(&ro_sha), work)?;
            set.check_range(store_rows(&set, &ro), &ro_path)?;
            (ro, ro_path, ro_sha, set, paths)
        }
    };
    let bcc = reference.bc_config().clone();
    let (on, an) = match &reference {
        Reference::Diffusion(p) => (p.obs_norm.clone(), p.act_norm.clone()),
        Reference::Gmm(p) => (p.obs_norm.clone(), p.act_norm.clone()),
    };
    let windows = SegmentWindows::build(
        &set,
        &store,
        &on,
        &an,
        bcc.horizon,
        bcc.obs_steps,
        cfg.align.stride,
    )
    .map_err(|s| {
        PipelineError::Config(format!(
            "segment {s} of the labels lies outside {}: labels and dataset do not match",
            data_path.display()
        ))
    })?;
    let old_config = std::fs::read_to_string(out.join("config.toml")).ok();
    let run = RunDir::create(out)?;
    write_config(&run, cfg, &data_path, &data_sha, &label_paths)?;
    let same = old_config
        .is_some_and(|o| std::fs::read_to_string(out.join("config.toml")).is_ok_and(|n| n == o));
    let resume = if same {
        resume_state(&run, cfg, &reference, &windows)?
    } else {
        None
    };
    let first = resume.as_ref().map_or(0, |r| r.done.len());
    if first > 0 {
        progress(Progress::Line(format!(
            "resuming {} after round {}",
            out.display(),
            first - 1
        )));
    }
    let rounds = cfg.rounds.min(set.rounds().len());
    if rounds == 0 {
        return Err(PipelineError::Config("the labels have no rounds".into()));
    }
    let total = rounds * cfg.align.steps;
    let status = |phase: &str, step: usize, finished: bool| Status {
        phase: phase.into(),
        step,
        of: total,
        finished,
    };
    run.write_status(&status("prior", first * cfg.align.steps, false))?;
    run.truncate_metrics(first * cfg.align.steps)?;
    let limit = stop_after.map_or(rounds, |n| (first + n).min(rounds));
    let reference_eval = if cfg.eval.episodes > 0 {
        let e =
            reference.evaluate_observed(env, cfg.eval.episodes, cfg.eval.seed, &mut |frame| {
                progress(Progress::Frame { round: None, frame })
            })?;
        Some(e)
    } else {
        None
    };
    let reference_return = reference_eval.as_ref().map(|e| e.mean);
    let reference_success = reference_eval.as_ref().and_then(|e| e.success);
    progress(Progress::Phase {
        name: method.name(),
        of: total,
    });
    let t0 = std::time::Instant::now();
    let mut io_err: Option<crate::io::ReadError> = None;
    let mut on_event = |e: Event<'_>| {
        let res: crate::io::ReadResult<()> = (|| {
            match e {
                Event::Prior { round, losses, net } => {
                    if let Some(n) = net {
                        crate::run::dir::save_module(
                            &run.path.join(format!("checkpoints/prior-r{round}.bpk")),
                            n,
                        )?;
                    }
                    if let Some(l) = losses.last() {
                        progress(Progress::Line(format!(
                            "round {round}: prior fitted ({} steps, final −ELBO {l:.3})",
                            losses.len()
                        )));
                    }
                }
                Event::Step {
                    round,
                    step,
                    terms,
                    lr,
                } => {
                    let g = round * cfg.align.steps + step;
                    progress(Progress::Tick {
                        done: g + 1,
                        msg: format!("round {round} loss {:.4}", terms.total),
                    });
                    progress(Progress::Step {
                        round,
                        step: g,
                        terms,
                        lr,
                    });
                    if step % 5 == 0 || step + 1 == cfg.align.steps {
                        let mut t = std::collections::BTreeMap::new();
                        t.insert("mle".into(), terms.mle);
                        t.insert("prior".into(), terms.prior);
                        t.insert("bc".into(), terms.bc);
                        t.insert("abar".into(), terms.abar);
                        t.insert("mean_abs_advantage".into(), terms.mean_abs_advantage);
                        run.append_metric(&Metric {
                            step: g,
                            round,
                            loss: terms.total,
                            lr,
                            steps_per_s: (g + 1) as f64 / t0.elapsed().as_secs_f64(),
                            terms: t,
                        })?;
                        run.write_status(&status("align", g + 1, false))?;
                    }
                }
                Event::Round(r, theta) => {
                    write_round(&run, &set, r)?;
                    let ck = run.path.join(format!("checkpoints/theta-r{}.bpk", r.round));
                    match theta {
                        Reference::Diffusion(p) => crate::run::dir::save_module(&ck, &p.model)?,
                        Reference::Gmm(p) => crate::run::dir::save_module(&ck, &p.model)?,
                    }
                    // Written last: its presence marks the round as finished.
                    let p = run.path.join(format!("rounds/r{}/result.json", r.round));
                    write_atomic(&p, &serde_json::to_vec(r).expect("serialisable"))
                        .map_err(|e| crate::io::ReadError::io(&p, e))?;
                    match &r.eval {
                        Some(e) if e.success.is_some() => progress(Progress::Line(format!(
                            "round {}: success {:.0} % (return {:.1} ± {:.1})",
                            r.round, e.normalised, e.mean, e.std
                        ))),
                        Some(e) => progress(Progress::Line(format!(
                            "round {}: return {:.1} ± {:.1} (normalised {:.1})",
                            r.round, e.mean, e.std, e.normalised
                        ))),
                        None => {}
                    }
                    progress(Progress::Round {
                        result: r,
                        step: (r.round + 1) * cfg.align.steps,
                    });
                }
                Event::Frame { round, frame } => progress(Progress::Frame {
                    round: Some(round),
                    frame,
                }),
            }
            Ok(())
        })();
        if let Err(e) = res {
            io_err.get_or_insert(e);
        }
    };
    let eval = (cfg.eval.episodes > 0).then_some((env, cfg.eval.episodes, cfg.eval.seed));
    let results = run_protocol_from(
        reference,
        &set,
        windows,
        &cfg.align,
        limit,
        eval,
        resume,
        &mut on_event,
    )?;
    if let Some(e) = io_err {
        return Err(e.into());
    }
    if results.len() < rounds {
        run.write_status(&status("align", results.len() * cfg.align.steps, false))?;
        return Ok(None);
    }
    let res = TrainResult {
        method: method.name().into(),
        seed,
        env: env.d4rl_name().into(),
        returns: results
            .iter()
            .filter_map(|r| r.eval.as_ref().map(|e| e.mean))
            .collect(),
        return_std: results
            .iter()
            .filter_map(|r| r.eval.as_ref().map(|e| e.std))
            .collect(),
        normalised: results
            .iter()
            .filter_map(|r| r.eval.as_ref().map(|e| e.normalised))
            .collect(),
        reference_return,
        success: results
            .iter()
            .filter_map(|r| r.eval.as_ref().and_then(|e| e.success))
            .collect(),
        reference_success,
        contradicting: results
            .iter()
            .map(|r| {
                r.margins.iter().filter(|m| m.contradicts).count() as f64
                    / r.margins.len().max(1) as f64
            })
            .collect(),
    };
    let p = run.path.join("results.json");
    write_atomic(&p, &serde_json::to_vec_pretty(&res).expect("serialisable"))
        .map_err(|e| crate::io::ReadError::io(&p, e))?;
    run.write_status(&status("done", total, true))?;
    Ok(Some(res))
}

/// The finished rounds of an existing run directory and the checkpoints after the last one.
fn resume_state(
    run: &RunDir,
    cfg: &TrainConfig,
    reference: &Reference,
    windows: &SegmentWindows,
) -> Result<Option<Resume>, PipelineError> {
    use burn::module::Module;
    let mut done: Vec<RoundResult> = Vec::new();
    while let Ok(b) = std::fs::read(run.path.join(format!("rounds/r{}/result.json", done.len()))) {
        match serde_json::from_slice(&b) {
            Ok(r) => done.push(r),
            Err(_) => break,
        }
    }
    let Some(last) = done.len().checked_sub(1) else {
        return Ok(None);
    };
    let bad = |p: &Path, e: String| crate::io::ReadError::Value {
        path: p.to_path_buf(),
        key: "/".into(),
        detail: e,
        hint: "delete the run directory to start over".into(),
    };
    let ck = run.path.join(format!("checkpoints/theta-r{last}.bpk"));
    let theta = match reference {
        Reference::Diffusion(p) => {
            let mut p = p.clone();
            p.model = p
                .model
                .clone()
                .try_load_file(&ck)
                .map_err(|e| bad(&ck, e.to_string()))?;
            Reference::Diffusion(p)
        }
        Reference::Gmm(p) => {
            let mut p = p.clone();
            p.model = p
                .model
                .clone()
                .try_load_file(&ck)
                .map_err(|e| bad(&ck, e.to_string()))?;
            Reference::Gmm(p)
        }
    };
    // The ELBO network as of the last prior fit (-C: round 0; -I: the last round).
    let prior_net = if cfg.align.method.uses_prior()
        && cfg.align.prior == crate::align::method::PriorKind::Elbo
    {
        let fit = match cfg.align.variant {
            crate::align::method::PriorVariant::Once => 0,
            crate::align::method::PriorVariant::Incremental => last,
        };
        let p = run.path.join(format!("checkpoints/prior-r{fit}.bpk"));
        Some(
            crate::align::protocol::prior_net(&cfg.align, windows)
                .try_load_file(&p)
                .map_err(|e| bad(&p, e.to_string()))?,
        )
    } else {
        None
    };
    Ok(Some(Resume {
        done,
        theta,
        prior_net,
    }))
}

/// Rows of the set's index space in `store`.
fn store_rows(set: &PreferenceSet, store: &TrajectoryStore) -> u64 {
    match set.index_space {
        crate::data::prefs::IndexSpace::D4rlQlearning => store.qlearning_rows().len() as u64,
        crate::data::prefs::IndexSpace::Raw => store.len() as u64,
    }
}

fn write_config(
    run: &RunDir,
    cfg: &TrainConfig,
    dataset: &Path,
    sha: &str,
    labels: &[PathBuf],
) -> crate::io::ReadResult<()> {
    #[derive(Serialize)]
    struct RunInfo<'a> {
        version: u32,
        dataset: &'a Path,
        dataset_sha256: &'a str,
        labels: Vec<(String, String)>,
    }
    #[derive(Serialize)]
    struct File<'a> {
        run: RunInfo<'a>,
        #[serde(flatten)]
        cfg: &'a TrainConfig,
    }
    let labels = labels
        .iter()
        .map(|p| {
            (
                p.display().to_string(),
                sha256_file(p).unwrap_or_else(|_| "(folder)".into()),
            )
        })
        .collect();
    let p = run.path.join("config.toml");
    let text = toml::to_string_pretty(&File {
        run: RunInfo {
            version: crate::run::dir::RUN_VERSION,
            dataset,
            dataset_sha256: sha,
            labels,
        },
        cfg,
    })
    .map_err(|e| crate::io::ReadError::Value {
        path: p.clone(),
        key: "/".into(),
        detail: e.to_string(),
        hint: "this is a bug in uapa".into(),
    })?;
    write_atomic(&p, text.as_bytes()).map_err(|e| crate::io::ReadError::io(&p, e))
}

fn write_round(run: &RunDir, set: &PreferenceSet, r: &RoundResult) -> crate::io::ReadResult<()> {
    let dir = run.path.join(format!("rounds/r{}", r.round));
    std::fs::create_dir_all(&dir).map_err(|e| crate::io::ReadError::io(&dir, e))?;
    let mut seg = String::from("segment,start,len,alpha,beta,advantage\n");
    for (i, s) in set.segments.iter().enumerate() {
        let (a, b) = r.priors.get(i).copied().unwrap_or((f64::NAN, f64::NAN));
        seg.push_str(&format!(
            "{i},{},{},{a},{b},{}\n",
            s.start, s.len, r.advantages[i]
        ));
    }
    let p = dir.join("segments.csv");
    write_atomic(&p, seg.as_bytes()).map_err(|e| crate::io::ReadError::io(&p, e))?;
    let mut pairs = String::from("pair,first,second,y,margin,contradicts\n");
    for m in &r.margins {
        let pr = set.pairs[m.pair as usize];
        pairs.push_str(&format!(
            "{},{},{},{},{},{}\n",
            m.pair, pr.a, pr.b, m.y, m.margin, m.contradicts
        ));
    }
    let p = dir.join("pairs.csv");
    write_atomic(&p, pairs.as_bytes()).map_err(|e| crate::io::ReadError::io(&p, e))?;
    if let Some(e) = &r.eval {
        let p = dir.join("eval.json");
        write_atomic(&p, &serde_json::to_vec_pretty(e).expect("serialisable"))
            .map_err(|e| crate::io::ReadError::io(&p, e))?;
    }
    Ok(())
}
