//! Stage 6, evaluation: the reference before alignment and the summary of a finished run
//! (`results.json`); the rounds' own evaluations run inside the protocol.

use serde::{Deserialize, Serialize};

use super::events::{PipelineError, Progress};
use super::settings::TrainConfig;
use crate::align::protocol::RoundResult;
use crate::align::train::Reference;
use crate::envs::EnvKind;
use crate::policy::eval::Evaluation;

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

/// The reference evaluated before alignment (`cfg.eval.final_count()` episodes from
/// `cfg.eval.seed`, as many as the last round's, which it is compared with; `None` when
/// evaluation is off), its states shown as round-less frames.
pub(super) fn reference(
    cfg: &TrainConfig,
    env: EnvKind,
    reference: &Reference,
    progress: &mut dyn FnMut(Progress<'_>),
) -> Result<Option<Evaluation>, PipelineError> {
    if cfg.eval.episodes == 0 {
        return Ok(None);
    }
    let e =
        reference.evaluate_observed(env, cfg.eval.final_count(), cfg.eval.seed, &mut |frame| {
            progress(Progress::Frame { round: None, frame })
        })?;
    Ok(Some(e))
}

/// The line printed for a round's evaluation, if it had one.
pub(super) fn round_line(r: &RoundResult) -> Option<String> {
    r.eval.as_ref().map(|e| match e.success {
        Some(_) => format!(
            "round {}: success {:.0} % (return {:.1} ± {:.1})",
            r.round, e.normalised, e.mean, e.std
        ),
        None => format!(
            "round {}: return {:.1} ± {:.1} (normalised {:.1})",
            r.round, e.mean, e.std, e.normalised
        ),
    })
}

/// The summary of a finished run: every round's evaluation and the share of margins that
/// contradict the votes.
pub(super) fn result(
    cfg: &TrainConfig,
    env: EnvKind,
    results: &[RoundResult],
    reference: Option<&Evaluation>,
) -> TrainResult {
    TrainResult {
        method: cfg.align.method.name().into(),
        seed: cfg.align.seed,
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
        reference_return: reference.map(|e| e.mean),
        success: results
            .iter()
            .filter_map(|r| r.eval.as_ref().and_then(|e| e.success))
            .collect(),
        reference_success: reference.and_then(|e| e.success),
        contradicting: results
            .iter()
            .map(|r| {
                r.margins.iter().filter(|m| m.contradicts).count() as f64
                    / r.margins.len().max(1) as f64
            })
            .collect(),
    }
}
