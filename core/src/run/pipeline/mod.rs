//! Algorithm 1 end to end, as `uapa train` runs it: data (a D4RL-layout file or generated),
//! preference labels (label files / a preference set, or scripted annotators), the BC
//! reference, the Beta prior and the alignment rounds, evaluated in MuJoCo, written as a run
//! directory.
//!
//! One module per stage, behind [`train`]:
//!
//! | stage | module |
//! |---|---|
//! | settings, progress events, errors | `settings`, `events` |
//! | 1. data (given, generated, scripted demos) | `data` ([`dataset`]) |
//! | 2. preference labels | `labels` ([`preferences`]) |
//! | 3. the BC reference and its rollouts | `reference` ([`reference()`], [`reference_rollouts`]) |
//! | 4. the Beta prior's checkpoints | `prior` |
//! | 5. the alignment rounds as a run directory | `rounds` ([`train_rounds`]) |
//! | 6. evaluation and `results.json` | `eval` ([`TrainResult`]) |
//!
//! Shared inputs (generated data, labels, BC references and their evaluations) are cached
//! in a work folder keyed by their settings, so the cells of an experiment reuse them and a
//! rerun recomputes nothing that exists.
//!
//! Alignment run directories (version 1, beside the BC layout of [`crate::run::dir`]):
//!
//! | file | content |
//! |---|---|
//! | `config.toml` | the resolved [`TrainConfig`] plus `[run]` (version, dataset, labels, their sha256) |
//! | `metrics.jsonl` | one line every 5 steps: global `step`, `round`, `loss` (total), `lr`, `steps_per_s`, `terms` (`mle`, `prior`, `bc`, `abar`, `mean_abs_advantage`, `saturated`: the batch's share of pairs with σ(|A₁ − A₂|) > 0.95; on every 25th step of a round also `grad_norm_mle`, `grad_norm_prior`, `grad_norm_bc`: ‖∇θ‖ of each term as weighted in the total, and `grad_ratio_prior_mle`, `grad_ratio_bc_mle`) |
//! | `status.json` | `phase` (`prior`/`align`/`eval`/`done`), `step`, `of`, `finished` |
//! | `rounds/r<k>/segments.csv` | per segment: `segment,start,len,alpha,beta,advantage` |
//! | `rounds/r<k>/pairs.csv` | per pair of the round: `pair,first,second,y,margin,contradicts` |
//! | `rounds/r<k>/eval.json` | evaluation after round k |
//! | `rounds/r<k>/quality.json` | the round's instruments ([`crate::align::quality::RoundQuality`]): `flip_rate` (labels against the true returns), `prior_vs_next_share`, `prior_vs_return` (Spearman ρ of the prior mean), `prior_strength_mean`/`_sd` (α+β), `advantage_vs_return`, `abar_exact` vs `abar_running`, drift: `bc_loss_policy` vs `bc_loss_reference` (BC loss of the evaluated policy and of the reference on 256 held-out dataset windows, same steps and noise; `bc_loss_held_out`: whether they avoid every labelled step); `null` where an input is missing |
//! | `rounds/r<k>/result.json` | the round's [`crate::align::protocol::RoundResult`], written last: it marks the round finished |
//! | `checkpoints/theta-r<k>.bpk` | θ's live weights after round k (resumes continue from them) |
//! | `checkpoints/theta-ema-r<k>.bpk` | with `align.ema`: the moving average of θ, the evaluated policy |
//! | `results.json` | [`TrainResult`]: per-round returns and the final one |

mod data;
mod eval;
mod events;
mod labels;
mod prior;
mod reference;
mod rounds;
mod settings;

use std::path::Path;

pub use data::dataset;
pub use eval::TrainResult;
pub use events::{PipelineError, Progress};
pub use labels::preferences;
use labels::preferences_of;
use reference::reference_key;
pub use reference::{reference, reference_rollouts};
pub use rounds::train_rounds;
pub use settings::{
    env_of, DataSpec, EvalSettings, GenerateSettings, LabelSettings, TrainConfig, GRID_KEYS,
};

use crate::io::sha256_file;

/// Fills the cache in `work` with what [`train`] of `cfg` needs: the dataset, the labels,
/// the BC reference of its seed and policy class and the reference's evaluation. Cells run
/// in parallel afterwards find them.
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
    let key = reference_key(cfg, &sha, cfg.align.method.gaussian(), cfg.align.seed);
    let env = env_of(cfg)?;
    if cfg.data.rollouts > 0 {
        let (ro, _, ro_sha) = reference_rollouts(cfg, env, &r, &key, work, progress)?;
        preferences_of(cfg, &ro, Some(&ro_sha), work)?;
    } else {
        preferences(cfg, &store, work)?;
    }
    eval::reference(cfg, env, &r, &key, work, progress)?;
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
