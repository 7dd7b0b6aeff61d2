//! Stage 2, the preference labels: label files or preference sets given in the config, or
//! scripted annotator groups labelling the data (or the reference's rollouts), cached in the
//! work folder by their settings.

use std::path::{Path, PathBuf};

use super::data::sha_of;
use super::events::PipelineError;
use super::settings::TrainConfig;
use crate::data::prefs::PreferenceSet;
use crate::data::store::TrajectoryStore;
use crate::io::inspect;
use crate::labels::annotators::{label, LabelSpec, Noise};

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
pub(super) fn preferences_of(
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
    // Manipulation episodes end at their success: whole-episode labels pad successes to
    // the task's horizon (`TrajectoryStore::padded_return`).
    let horizon = crate::envs::EnvKind::parse(&cfg.data.env)
        .filter(|e| e.is_manipulation() && l.unit == crate::labels::annotators::Unit::Trajectory)
        .map(|e| e.horizon());
    let mut key = serde_json::to_vec(l).expect("serialisable");
    if let Some(h) = horizon {
        // Sets labelled before the padding existed ranked failures first: a new key.
        key.extend_from_slice(format!("padded{h}").as_bytes());
    }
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
        scheme: l.scheme,
        unit: l.unit,
        horizon,
        seed: l.seed,
    };
    let (set, _) = label(store, &spec)?;
    std::fs::create_dir_all(work).map_err(|e| crate::io::ReadError::io(work, e))?;
    set.save(&p)?;
    Ok((set, vec![p]))
}

/// Rows of the set's index space in `store`.
pub(super) fn store_rows(set: &PreferenceSet, store: &TrajectoryStore) -> u64 {
    match set.index_space {
        crate::data::prefs::IndexSpace::D4rlQlearning => store.qlearning_rows().len() as u64,
        crate::data::prefs::IndexSpace::Raw => store.len() as u64,
    }
}
