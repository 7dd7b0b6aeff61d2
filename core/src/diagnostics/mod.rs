//! Preference-uncertainty diagnostics: Beta posteriors per segment and trajectory, vote
//! disagreement per pair, agreement and reliability per group, whole-set agreement,
//! suspects, query suggestions, calibration and regret margins.
//!
//! Everything is computed from a [`PreferenceSet`] (optionally with the dataset it indexes)
//! and returned as typed results; [`tables`] turns them into polars DataFrames so the CLI,
//! TUI, notebooks and reports all show the same numbers.
//!
//! Counting conventions (see [`Options`]): a segment wins a vote when it is preferred, loses
//! it when the other segment is; a tie counts `tie_weight` (default ½) as a win and as a
//! loss for both. κ, α, Dawid–Skene and suspects use raw counts; posteriors use weighted
//! counts.
//!
//! May import: [`crate::data`] only.

pub mod agreement;
pub mod beta;
pub mod calibration;
pub mod dawid_skene;
pub mod margins;
pub mod options;
pub mod pairs;
pub mod posteriors;
pub mod queries;
pub mod suspects;
pub mod tables;

pub use beta::BetaPosterior;
pub use options::{Options, OptionsError, Validated};

use serde::Serialize;

use crate::data::prefs::PreferenceSet;
use crate::data::store::TrajectoryStore;

/// Dawid–Skene stopping rule used by [`diagnose`] (relative log-likelihood gain).
pub const DS_TOL: f64 = 1e-7;
/// Dawid–Skene iteration cap used by [`diagnose`]; EM creeps on nearly flat likelihoods
/// (e.g. random votes), and the report says when the cap was hit.
pub const DS_MAX_ITER: usize = 200;

/// All diagnostics of one preference set.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    /// Whole-set and per-round statistics.
    pub set: agreement::SetStats,
    /// Per group agreement with the others.
    pub groups: Vec<agreement::GroupAgreement>,
    /// Dawid–Skene reliability (its per-pair posteriors are left out of JSON).
    pub dawid_skene: dawid_skene::DawidSkene,
    /// Per pair.
    #[serde(skip_serializing)]
    pub pairs: Vec<pairs::PairStats>,
    /// Per segment.
    #[serde(skip_serializing)]
    pub segments: Vec<posteriors::SegmentPosterior>,
    /// Per trajectory, when a dataset was given.
    #[serde(skip_serializing)]
    pub trajectories: Option<Vec<posteriors::TrajectoryPosterior>>,
    /// Segment returns, when a dataset with rewards was given.
    #[serde(skip_serializing)]
    pub segment_returns: Option<Vec<f64>>,
    /// Suspect labels, most contradicted first.
    #[serde(skip_serializing)]
    pub suspects: Vec<suspects::Suspect>,
    /// Suggested queries, most informative first.
    #[serde(skip_serializing)]
    pub queries: Vec<queries::Query>,
}

/// Why diagnostics could not run.
#[derive(Debug, thiserror::Error)]
pub enum DiagnoseError {
    /// Bad options.
    #[error(transparent)]
    Options(#[from] OptionsError),
    /// A segment lies outside the dataset.
    #[error("segment {segment} (start {start}, length {len}) lies outside the dataset's {space} index space; pair the labels with the dataset they were made for")]
    OutOfRange {
        /// Segment id.
        segment: u32,
        /// Its start.
        start: u64,
        /// Its length.
        len: u32,
        /// Index space.
        space: &'static str,
    },
}

/// Computes every diagnostic. `store` adds per-trajectory posteriors and segment returns.
pub fn diagnose(
    set: &PreferenceSet,
    store: Option<&TrajectoryStore>,
    opts: &Options,
) -> Result<Report, DiagnoseError> {
    let v = opts.validate(set)?;
    let by = pairs::ByPair::new(set);
    let pair_stats = pairs::pair_stats(set, &v, &by);
    let segments = posteriors::segment_posteriors(set, &v);
    let out_of_range = |s: u32| {
        let seg = set.segments[s as usize];
        DiagnoseError::OutOfRange {
            segment: s,
            start: seg.start,
            len: seg.len,
            space: set.index_space.as_str(),
        }
    };
    let (trajectories, segment_returns) = match store {
        Some(st) => (
            Some(posteriors::trajectory_posteriors(set, st, &v).map_err(out_of_range)?),
            posteriors::segment_returns(set, st).map_err(out_of_range)?,
        ),
        None => (None, None),
    };
    Ok(Report {
        set: agreement::set_stats(set, &pair_stats),
        groups: agreement::group_agreement(set, &by),
        dawid_skene: dawid_skene::dawid_skene(set, &by, DS_TOL, DS_MAX_ITER),
        suspects: suspects::suspects(set, &by, &v),
        queries: queries::suggest(&pair_stats, 1000),
        pairs: pair_stats,
        segments,
        trajectories,
        segment_returns,
    })
}
