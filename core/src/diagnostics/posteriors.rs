//! Per-segment and per-trajectory Beta posteriors by conjugate counting.
//!
//! A segment's α = α0 + (weighted) votes it won + tie_weight · ties it was in; β likewise
//! with votes lost. A trajectory (episode of a dataset) pools the counts of the segments
//! that start inside it.

use serde::Serialize;

use super::beta::BetaPosterior;
use super::options::Validated;
use crate::data::prefs::{IndexSpace, PreferenceSet};
use crate::data::store::TrajectoryStore;

/// Posterior of one segment.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SegmentPosterior {
    /// Segment id in the set.
    pub segment: u32,
    /// First row in the set's index space.
    pub start: u64,
    /// Length.
    pub len: u32,
    /// Weighted wins (ties included at `tie_weight`).
    pub won: f64,
    /// Weighted losses (ties included at `tie_weight`).
    pub lost: f64,
    /// Number of pairs the segment appears in.
    pub pairs: u32,
    /// Beta(α0 + won, β0 + lost).
    pub posterior: BetaPosterior,
}

/// Wins and losses of every segment, in segment-id order.
pub fn segment_counts(set: &PreferenceSet, v: &Validated) -> (Vec<f64>, Vec<f64>) {
    let n = set.segments.len();
    let (mut won, mut lost) = (vec![0.0; n], vec![0.0; n]);
    let t = v.opts.tie_weight;
    for vote in &set.votes {
        let w = v.weight(vote.group, vote.round);
        let p = set.pairs[vote.pair as usize];
        let (a, b) = (p.a as usize, p.b as usize);
        let (f, s, tie) = (
            vote.first as f64 * w,
            vote.second as f64 * w,
            vote.tie as f64 * w,
        );
        won[a] += f + t * tie;
        lost[a] += s + t * tie;
        won[b] += s + t * tie;
        lost[b] += f + t * tie;
    }
    (won, lost)
}

/// Posteriors of every segment, in segment-id order.
pub fn segment_posteriors(set: &PreferenceSet, v: &Validated) -> Vec<SegmentPosterior> {
    let (won, lost) = segment_counts(set, v);
    let mut pairs = vec![0u32; set.segments.len()];
    for p in &set.pairs {
        pairs[p.a as usize] += 1;
        pairs[p.b as usize] += 1;
    }
    let (a0, b0) = v.opts.prior;
    set.segments
        .iter()
        .enumerate()
        .map(|(i, s)| SegmentPosterior {
            segment: i as u32,
            start: s.start,
            len: s.len,
            won: won[i],
            lost: lost[i],
            pairs: pairs[i],
            posterior: BetaPosterior::new(a0 + won[i], b0 + lost[i]).expect("validated prior"),
        })
        .collect()
}

/// Posterior of one trajectory (episode).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrajectoryPosterior {
    /// Episode index in the dataset.
    pub episode: usize,
    /// Episode name, if the file names episodes.
    pub name: Option<String>,
    /// Episode return, when the dataset has rewards.
    pub ret: Option<f64>,
    /// Labelled segments starting in this episode.
    pub segments: u32,
    /// Pooled weighted wins.
    pub won: f64,
    /// Pooled weighted losses.
    pub lost: f64,
    /// Beta(α0 + won, β0 + lost).
    pub posterior: BetaPosterior,
}

/// The raw store row of each row of the set's index space: `Some(rows)` for D4RL's
/// qlearning space, `None` when the index space is the raw rows.
pub fn index_rows(set: &PreferenceSet, store: &TrajectoryStore) -> Option<Vec<usize>> {
    match set.index_space {
        IndexSpace::D4rlQlearning => Some(store.qlearning_rows()),
        IndexSpace::Raw => None,
    }
}

/// Raw store rows of one segment, given [`index_rows`]' result; `None` when it does not fit.
pub fn segment_rows(
    index: Option<&[usize]>,
    store_len: usize,
    seg: crate::data::prefs::Segment,
) -> Option<Vec<usize>> {
    let (a, b) = (seg.start as usize, seg.start as usize + seg.len as usize);
    match index {
        Some(q) => q.get(a..b).map(<[usize]>::to_vec),
        None => (b <= store_len).then(|| (a..b).collect()),
    }
}

/// Raw row of the first row of every segment, or the first segment that lies outside.
pub fn segment_first_rows(set: &PreferenceSet, store: &TrajectoryStore) -> Result<Vec<usize>, u32> {
    let q = index_rows(set, store);
    set.segments
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let start = s.start as usize;
            match &q {
                Some(q) => q.get(start).copied().ok_or(i as u32),
                None => (start < store.len()).then_some(start).ok_or(i as u32),
            }
        })
        .collect()
}

/// Sum of rewards over each segment's rows (following the index space's row mapping);
/// `None` when the dataset has no rewards, `Err(segment)` when a segment does not fit.
pub fn segment_returns(
    set: &PreferenceSet,
    store: &TrajectoryStore,
) -> Result<Option<Vec<f64>>, u32> {
    let Some(r) = store.rewards.as_ref() else {
        return Ok(None);
    };
    let q = index_rows(set, store);
    // Whole-episode labels that padded successes to a horizon: score them the same way.
    let horizon = set
        .metadata
        .get(crate::labels::annotators::HORIZON_KEY)
        .and_then(|h| h.parse::<usize>().ok());
    let mut out = Vec::with_capacity(set.segments.len());
    for (i, s) in set.segments.iter().enumerate() {
        let (a, b) = (s.start as usize, s.start as usize + s.len as usize);
        let sum = match (&q, horizon) {
            (Some(q), _) => q
                .get(a..b)
                .map(|rows| rows.iter().map(|&k| r[k] as f64).sum()),
            (None, Some(h)) => store.padded_return(a, b - a, h),
            (None, None) => store.segment_return(a, b - a),
        };
        out.push(sum.ok_or(i as u32)?);
    }
    Ok(Some(out))
}

/// Posteriors per episode, pooling the segments that start in it; episodes without
/// labelled segments are left out. `Err(segment)` names a segment outside the dataset.
pub fn trajectory_posteriors(
    set: &PreferenceSet,
    store: &TrajectoryStore,
    v: &Validated,
) -> Result<Vec<TrajectoryPosterior>, u32> {
    let rows = segment_first_rows(set, store)?;
    let (won, lost) = segment_counts(set, v);
    let ne = store.episodes.len();
    let (mut w, mut l, mut n) = (vec![0.0; ne], vec![0.0; ne], vec![0u32; ne]);
    for (s, &row) in rows.iter().enumerate() {
        let (e, _) = store.locate(row).expect("row inside the store");
        w[e] += won[s];
        l[e] += lost[s];
        n[e] += 1;
    }
    let (a0, b0) = v.opts.prior;
    Ok((0..ne)
        .filter(|&e| n[e] > 0)
        .map(|e| TrajectoryPosterior {
            episode: e,
            name: store.episodes[e].name.clone(),
            ret: store.episodes[e].ret,
            segments: n[e],
            won: w[e],
            lost: l[e],
            posterior: BetaPosterior::new(a0 + w[e], b0 + l[e]).expect("validated prior"),
        })
        .collect())
}
