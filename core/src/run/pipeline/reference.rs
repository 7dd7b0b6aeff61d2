//! Stage 3, the BC reference π_ref: a diffusion (or GMM) policy trained on the data once per
//! seed and settings, cached in the work folder; and its rollouts, which the paper's
//! manipulation protocol labels instead of the data.

use std::path::{Path, PathBuf};

use super::data::sha_of;
use super::events::{PipelineError, Progress};
use super::settings::TrainConfig;
use crate::align::train::Reference;
use crate::data::store::TrajectoryStore;
use crate::envs::EnvKind;
use crate::io::inspect::{self, Loaded};
use crate::io::sha256_file;
use crate::policy::bc::Trainer;
use crate::policy::config::BcConfig;
use crate::policy::gmm::train_gmm;
use crate::run::dir::RunDir;

/// What identifies a BC reference: the data, the BC settings with the seed, the policy class.
/// `bc.shards = 1` is left out of the settings, so a reference trained on one shard keeps
/// the key (and cache folder) it had before the setting existed.
pub(super) fn reference_key(
    cfg: &TrainConfig,
    dataset_sha: &str,
    gaussian: bool,
    seed: u64,
) -> String {
    let bc = cfg.bc.clone().with_seed(seed);
    let mut settings = serde_json::to_value(&bc).expect("serialisable");
    if bc.shards == 1 {
        if let Some(m) = settings.as_object_mut() {
            m.remove("shards");
        }
    }
    format!(
        "{}{}{}",
        dataset_sha,
        settings,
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
    let mut t = resume_partial(store, &dir, &bc).unwrap_or_else(|| Trainer::new(store, &bc));
    if t.step > 0 {
        progress(Progress::Line(format!(
            "resuming the BC reference in {} at step {}",
            dir.display(),
            t.step
        )));
    }
    while t.step < bc.steps {
        let l = t.step();
        if t.step.is_multiple_of(CHECKPOINT_EVERY) && t.step < bc.steps {
            save_partial(&t, &dir)?;
        }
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
    for d in [PARTIAL, PARTIAL_NEXT] {
        let _ = std::fs::remove_dir_all(dir.join(d));
    }
    Ok(Reference::Diffusion(p))
}

/// BC steps between two checkpoints of a reference in training (a few seconds to a minute of
/// training; one checkpoint is a few MB).
pub(super) const CHECKPOINT_EVERY: usize = 1000;
/// The folder of the last complete checkpoint of a reference in training.
pub(super) const PARTIAL: &str = "checkpoints/partial";
/// Where the next checkpoint is written before it replaces [`PARTIAL`].
const PARTIAL_NEXT: &str = "checkpoints/partial-next";

/// Writes `t` as the reference's partial checkpoint so that a kill at any moment leaves one
/// complete checkpoint: written whole into [`PARTIAL_NEXT`] (its `.json` last), then moved
/// over [`PARTIAL`].
fn save_partial(t: &Trainer, dir: &Path) -> Result<(), PipelineError> {
    let (cur, next) = (dir.join(PARTIAL), dir.join(PARTIAL_NEXT));
    let io = |p: &Path, e| PipelineError::from(crate::io::ReadError::io(p, e));
    if next.exists() {
        std::fs::remove_dir_all(&next).map_err(|e| io(&next, e))?;
    }
    std::fs::create_dir_all(&next).map_err(|e| io(&next, e))?;
    t.save(&next.join("trainer"))?;
    if cur.exists() {
        std::fs::remove_dir_all(&cur).map_err(|e| io(&cur, e))?;
    }
    std::fs::rename(&next, &cur).map_err(|e| io(&cur, e))
}

/// The trainer of a reference killed while training, when its last complete checkpoint was
/// made with these settings (else `None`: start afresh).
fn resume_partial(store: &TrajectoryStore, dir: &Path, bc: &BcConfig) -> Option<Trainer> {
    [PARTIAL, PARTIAL_NEXT]
        .into_iter()
        .map(|d| dir.join(d).join("trainer"))
        .filter(|stem| stem.with_extension("json").exists())
        .find_map(|stem| Trainer::resume(store, &stem).ok())
        .filter(|t| &t.config == bc)
}

/// Steps of a batch of rollouts between two progress ticks.
const ROLLOUT_TICK_STEPS: usize = 50;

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
        // Episodes run in batches in lockstep: a tick every 50 steps of a batch, counting
        // the episodes of the batches before it (a batch starts with its resets, t = 0).
        let (mut batch_start, mut in_resets) = (0, false);
        let (e, store) = reference.rollouts(env, n, seed, &mut |f| {
            if f.t == 0 {
                if !in_resets {
                    batch_start = f.episode;
                }
                in_resets = true;
                return;
            }
            if in_resets || f.t % ROLLOUT_TICK_STEPS == 0 {
                progress(Progress::Tick {
                    done: batch_start,
                    msg: format!("step {}", f.t),
                });
            }
            in_resets = false;
        })?;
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
