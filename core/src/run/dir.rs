//! Run directories: everything one training run writes, readable while it is written.
//!
//! Layout (version 1):
//!
//! | file | written | content |
//! |---|---|---|
//! | `config.toml` | once, atomically | the fully resolved training config plus `[run]` (dataset, its sha256, format version) |
//! | `metrics.jsonl` | appended, whole lines | one JSON object per logged step: `step`, `round`, `loss`, `lr`, `steps_per_s`, and for alignment runs `terms` (each loss term by name) |
//! | `status.json` | replaced atomically | `phase` (`train`/`eval`/`done`), `step`, `of`, `finished` |
//! | `checkpoints/last.{bpk,ema.bpk,optim.bpk,json}` | atomically, every `--checkpoint-every` steps | weights, EMA weights, optimiser state and step, for `--resume` |
//! | `checkpoints/final.bpk` | atomically | burn record of the ε-net used for evaluation (EMA weights by default) |
//! | `checkpoints/final.json` | atomically | what is needed to rebuild it: config, dimensions, normalisers |
//! | `eval.json` | atomically | evaluation returns, mean ± std, normalised score |
//!
//! A reader never sees half a record; a killed run leaves a readable directory.

use std::io::Write;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::io::{write_atomic, ReadError, ReadResult};
use crate::policy::bc::DiffusionPolicy;
use crate::policy::config::BcConfig;
use crate::policy::windows::Normalizer;

/// Version of the run-directory layout.
pub const RUN_VERSION: u32 = 1;

/// A run directory.
#[derive(Debug, Clone)]
pub struct RunDir {
    /// Its path.
    pub path: PathBuf,
}

/// The `status.json` of a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Status {
    /// `train`, `eval` or `done`.
    pub phase: String,
    /// Steps done.
    pub step: usize,
    /// Steps planned.
    pub of: usize,
    /// True once everything is written.
    pub finished: bool,
}

/// One line of `metrics.jsonl`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Metric {
    /// Optimiser step.
    pub step: usize,
    /// Alignment round (0 for BC).
    pub round: usize,
    /// Loss.
    pub loss: f64,
    /// Learning rate.
    pub lr: f64,
    /// Throughput.
    pub steps_per_s: f64,
    /// Every loss term by name (alignment runs: `mle`, `prior`, `bc`, `abar`); absent for BC.
    #[serde(default, skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub terms: std::collections::BTreeMap<String, f64>,
}

/// What `checkpoints/gmm.json` holds (Gaussian-mixture reference policies).
#[derive(Debug, Clone, Serialize, Deserialize)]
struct GmmMeta {
    version: u32,
    #[serde(deserialize_with = "crate::policy::config::deserialize_lenient")]
    config: BcConfig,
    components: usize,
    obs_norm: Normalizer,
    act_norm: Normalizer,
}

/// What `checkpoints/final.json` holds.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct PolicyMeta {
    version: u32,
    #[serde(deserialize_with = "crate::policy::config::deserialize_lenient")]
    config: BcConfig,
    obs_dim: usize,
    act_dim: usize,
    obs_norm: Normalizer,
    act_norm: Normalizer,
}

fn io(path: &Path, e: std::io::Error) -> ReadError {
    ReadError::io(path, e)
}

impl RunDir {
    /// Creates (or reuses) the directory and its `checkpoints/` folder.
    pub fn create(path: &Path) -> ReadResult<Self> {
        std::fs::create_dir_all(path.join("checkpoints")).map_err(|e| io(path, e))?;
        Ok(RunDir {
            path: path.to_path_buf(),
        })
    }

    /// Opens an existing run.
    pub fn open(path: &Path) -> ReadResult<Self> {
        if !path.join("checkpoints/final.json").exists() {
            return Err(ReadError::MissingKey {
                path: path.to_path_buf(),
                key: "checkpoints/final.json".into(),
                found: std::fs::read_dir(path).ok().map(|d| {
                    d.filter_map(|e| e.ok())
                        .map(|e| e.file_name().to_string_lossy().into_owned())
                        .collect::<Vec<_>>()
                        .join(", ")
                }),
                hint: "this is not a finished uapa run directory (see `uapa bc --help`)".into(),
            });
        }
        Ok(RunDir {
            path: path.to_path_buf(),
        })
    }

    /// Writes `config.toml` atomically.
    pub fn write_config(&self, cfg: &BcConfig, dataset: &Path, sha256: &str) -> ReadResult<()> {
        #[derive(Serialize)]
        struct RunInfo<'a> {
            version: u32,
            dataset: &'a Path,
            dataset_sha256: &'a str,
        }
        #[derive(Serialize)]
        struct File<'a> {
            run: RunInfo<'a>,
            bc: &'a BcConfig,
        }
        let p = self.path.join("config.toml");
        let text = toml::to_string_pretty(&File {
            run: RunInfo {
                version: RUN_VERSION,
                dataset,
                dataset_sha256: sha256,
            },
            bc: cfg,
        })
        .map_err(|e| ReadError::Value {
            path: p.clone(),
            key: "/".into(),
            detail: e.to_string(),
            hint: "this is a bug in uapa".into(),
        })?;
        write_atomic(&p, text.as_bytes()).map_err(|e| io(&p, e))
    }

    /// Appends one metrics line.
    pub fn append_metric(&self, m: &Metric) -> ReadResult<()> {
        let p = self.path.join("metrics.jsonl");
        let mut line = serde_json::to_string(m).expect("serialisable");
        line.push('\n');
        let mut f = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&p)
            .map_err(|e| io(&p, e))?;
        // One write call per whole line: readers never see a partial record.
        f.write_all(line.as_bytes()).map_err(|e| io(&p, e))
    }

    /// Drops metrics lines of steps ≥ `step` (written after the checkpoint a run resumes
    /// from), rewriting the file atomically.
    pub fn truncate_metrics(&self, step: usize) -> ReadResult<()> {
        let p = self.path.join("metrics.jsonl");
        let Ok(text) = std::fs::read_to_string(&p) else {
            return Ok(());
        };
        let kept: String = text
            .lines()
            .filter(|l| serde_json::from_str::<Metric>(l).is_ok_and(|m| m.step < step))
            .map(|l| format!("{l}\n"))
            .collect();
        write_atomic(&p, kept.as_bytes()).map_err(|e| io(&p, e))
    }

    /// Replaces `status.json`.
    pub fn write_status(&self, s: &Status) -> ReadResult<()> {
        let p = self.path.join("status.json");
        write_atomic(&p, &serde_json::to_vec(s).expect("serialisable")).map_err(|e| io(&p, e))
    }

    /// Reads `status.json`.
    pub fn status(&self) -> ReadResult<Status> {
        let p = self.path.join("status.json");
        let b = std::fs::read(&p).map_err(|e| io(&p, e))?;
        serde_json::from_slice(&b).map_err(|e| ReadError::Value {
            path: p,
            key: "/".into(),
            detail: e.to_string(),
            hint: "the status file is corrupt".into(),
        })
    }

    /// Saves the policy under `checkpoints/final.*`, each file atomically.
    pub fn save_policy(&self, p: &DiffusionPolicy) -> ReadResult<()> {
        use burn::module::Module;
        let bpk = self.path.join("checkpoints/final.bpk");
        let tmp = crate::io::tmp_path(&bpk);
        p.model
            .clone()
            .save_file(&tmp)
            .map_err(|e| ReadError::Value {
                path: bpk.clone(),
                key: "/".into(),
                detail: e.to_string(),
                hint: "could not write the checkpoint".into(),
            })?;
        // burn may add its extension to the file name it was given.
        let written = if tmp.exists() {
            tmp.clone()
        } else {
            tmp.with_extension("bpk")
        };
        std::fs::rename(&written, &bpk).map_err(|e| io(&bpk, e))?;
        let meta = PolicyMeta {
            version: RUN_VERSION,
            config: p.config.clone(),
            obs_dim: p.obs_dim,
            act_dim: p.act_dim,
            obs_norm: p.obs_norm.clone(),
            act_norm: p.act_norm.clone(),
        };
        let j = self.path.join("checkpoints/final.json");
        write_atomic(&j, &serde_json::to_vec_pretty(&meta).expect("serialisable"))
            .map_err(|e| io(&j, e))
    }

    /// Saves a Gaussian-mixture policy under `checkpoints/gmm.{bpk,json}`, atomically.
    pub fn save_gmm(&self, p: &crate::policy::gmm::GmmPolicy) -> ReadResult<()> {
        let bpk = self.path.join("checkpoints/gmm.bpk");
        save_module(&bpk, &p.model)?;
        let meta = GmmMeta {
            version: RUN_VERSION,
            config: p.config.clone(),
            components: p.components,
            obs_norm: p.obs_norm.clone(),
            act_norm: p.act_norm.clone(),
        };
        let j = self.path.join("checkpoints/gmm.json");
        write_atomic(&j, &serde_json::to_vec_pretty(&meta).expect("serialisable"))
            .map_err(|e| io(&j, e))
    }

    /// Loads the policy saved by [`RunDir::save_gmm`], or `None` when there is none.
    pub fn load_gmm(&self) -> ReadResult<Option<crate::policy::gmm::GmmPolicy>> {
        use burn::module::Module;
        let j = self.path.join("checkpoints/gmm.json");
        if !j.exists() {
            return Ok(None);
        }
        let b = std::fs::read(&j).map_err(|e| io(&j, e))?;
        let meta: GmmMeta = serde_json::from_slice(&b).map_err(|e| corrupt(&j, e))?;
        let c = &meta.config;
        let net = crate::policy::gmm::GmmConfig::new(
            meta.act_norm.lo.len(),
            c.horizon,
            meta.obs_norm.lo.len(),
            c.obs_steps,
        )
        .with_components(meta.components)
        .with_hidden(c.hidden)
        .with_layers(c.layers);
        let bpk = self.path.join("checkpoints/gmm.bpk");
        let device = crate::policy::backend::device();
        // Drawn under the initialisation lock (the values are replaced by the file's), so a
        // load never advances burn's RNG while another thread initialises a seeded model.
        let model = crate::policy::layers::init_seeded(&device, 0, || net.init(&device))
            .try_load_file(&bpk)
            .map_err(|e| corrupt(&bpk, e))?;
        Ok(Some(crate::policy::gmm::GmmPolicy {
            config: meta.config,
            components: meta.components,
            model,
            obs_norm: meta.obs_norm,
            act_norm: meta.act_norm,
        }))
    }

    /// Loads the policy saved by [`RunDir::save_policy`].
    pub fn load_policy(&self) -> ReadResult<DiffusionPolicy> {
        use burn::module::Module;
        let j = self.path.join("checkpoints/final.json");
        let b = std::fs::read(&j).map_err(|e| io(&j, e))?;
        let meta: PolicyMeta = serde_json::from_slice(&b).map_err(|e| ReadError::Value {
            path: j.clone(),
            key: "/".into(),
            detail: e.to_string(),
            hint: "the checkpoint description is corrupt".into(),
        })?;
        let c = &meta.config;
        let device = crate::policy::backend::device();
        let net = c.net_config(meta.obs_dim, meta.act_dim);
        let bpk = self.path.join("checkpoints/final.bpk");
        // Under the initialisation lock, as in `load_gmm`.
        let model = net
            .init_seeded(&device, 0)
            .try_load_file(&bpk)
            .map_err(|e| ReadError::Value {
                path: bpk.clone(),
                key: "/".into(),
                detail: e.to_string(),
                hint: "the weights do not match checkpoints/final.json".into(),
            })?;
        Ok(DiffusionPolicy {
            config: meta.config,
            model,
            obs_norm: meta.obs_norm,
            act_norm: meta.act_norm,
            obs_dim: meta.obs_dim,
            act_dim: meta.act_dim,
        })
    }
}

fn corrupt(path: &Path, e: impl std::fmt::Display) -> ReadError {
    ReadError::Value {
        path: path.to_path_buf(),
        key: "/".into(),
        detail: e.to_string(),
        hint: "the file is missing or corrupt; rerun the step that writes it".into(),
    }
}

/// Writes a module's burn record to `path` atomically (temporary file, then rename).
pub fn save_module<M: burn::module::Module>(path: &Path, m: &M) -> ReadResult<()> {
    let tmp = crate::io::tmp_path(path);
    m.clone().save_file(&tmp).map_err(|e| corrupt(path, e))?;
    // burn may add its extension to the file name it was given.
    let written = if tmp.exists() {
        tmp.clone()
    } else {
        tmp.with_extension("bpk")
    };
    std::fs::rename(&written, path).map_err(|e| io(path, e))
}
