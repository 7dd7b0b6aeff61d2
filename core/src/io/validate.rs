//! Checks every dataset passes before it is computed on: values are finite (a NaN
//! observation or an infinite reward would otherwise decide votes or diverge a loss far from
//! its cause), episodes are well formed.
//!
//! [`crate::io::inspect::load`] runs [`check_store`] on every dataset it reads, so the
//! commands that compute (`label`, `bc`, `train`, `diagnose --dataset`, the TUI) refuse such
//! data naming the first offending row; `uapa inspect` and `uapa export` read without the
//! check ([`crate::io::inspect::load_unchecked`]) and report what [`scan`] finds.

use std::path::Path;

use serde::Serialize;

use super::error::{ReadError, ReadResult};
use crate::data::store::TrajectoryStore;

/// A non-finite value of a dataset.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct NonFinite {
    /// The column group: `observations`, `next_observations`, `actions`, `rewards`,
    /// `states`.
    pub key: String,
    /// Transition row (0-based, over the whole store).
    pub row: usize,
    /// Column within the group (0 for rewards).
    pub col: usize,
    /// The observation key the column belongs to and its offset there (robomimic).
    pub obs_key: Option<(String, usize)>,
    /// The episode holding the row: index and name in the file, if it has one.
    pub episode: Option<(usize, Option<String>)>,
    /// The value (NaN, ∞ or −∞), as text.
    pub value: String,
}

/// What [`scan`] found: how many values are not finite, and the first of them.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct NonFiniteReport {
    /// Non-finite values over all columns.
    pub count: u64,
    /// Rows holding at least one.
    pub rows: u64,
    /// The first in row order (observations before actions before rewards within a row).
    pub first: NonFinite,
}

impl std::fmt::Display for NonFinite {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} at row {}, column {}", self.value, self.row, self.col)?;
        if let Some((k, off)) = &self.obs_key {
            write!(f, " (`{k}`[{off}])")?;
        }
        if let Some((e, name)) = &self.episode {
            match name {
                Some(n) => write!(f, ", episode {e} (`{n}`)")?,
                None => write!(f, ", episode {e}")?,
            }
        }
        Ok(())
    }
}

/// Every non-finite value of `store`: `None` when all are finite.
pub fn scan(store: &TrajectoryStore) -> Option<NonFiniteReport> {
    let mut first: Option<NonFinite> = None;
    let (mut count, mut rows) = (0u64, 0u64);
    let groups: [(&str, Option<&crate::data::store::Matrix<f32>>); 3] = [
        ("observations", Some(&store.observations)),
        ("next_observations", store.next_observations.as_ref()),
        ("actions", Some(&store.actions)),
    ];
    for r in 0..store.len() {
        let mut in_row = 0u64;
        let mut note = |key: &str, col: usize, v: f64, first: &mut Option<NonFinite>| {
            in_row += 1;
            if first.is_none() {
                *first = Some(NonFinite {
                    key: key.into(),
                    row: r,
                    col,
                    obs_key: None,
                    episode: None,
                    value: format!("{v}"),
                });
            }
        };
        for (key, m) in groups.iter() {
            let Some(m) = m else { continue };
            if r >= m.rows {
                continue;
            }
            for (c, &x) in m.row(r).iter().enumerate() {
                if !x.is_finite() {
                    note(key, c, x as f64, &mut first);
                }
            }
        }
        if let Some(x) = store.rewards.as_ref().and_then(|rw| rw.get(r)) {
            if !x.is_finite() {
                note("rewards", 0, *x as f64, &mut first);
            }
        }
        if let Some(m) = store.states.as_ref().filter(|m| r < m.rows) {
            for (c, &x) in m.row(r).iter().enumerate() {
                if !x.is_finite() {
                    note("states", c, x, &mut first);
                }
            }
        }
        count += in_row;
        rows += (in_row > 0) as u64;
    }
    let mut first = first?;
    if first.key.ends_with("observations") {
        let mut off = first.col;
        for (k, w) in &store.obs_keys {
            if off < *w {
                first.obs_key = Some((k.clone(), off));
                break;
            }
            off -= w;
        }
    }
    first.episode = store
        .episodes
        .iter()
        .position(|e| first.row >= e.start && first.row < e.start + e.len)
        .map(|i| (i, store.episodes[i].name.clone()));
    Some(NonFiniteReport { count, rows, first })
}

/// Refuses a store read from `path` that holds non-finite values or malformed episodes,
/// naming the first offending row.
pub fn check_store(store: &TrajectoryStore, path: &Path) -> ReadResult<()> {
    if let Some(r) = scan(store) {
        return Err(ReadError::NonFinite {
            path: path.to_path_buf(),
            key: r.first.key.clone(),
            detail: format!(
                "{} ({} non-finite value{} in {} row{})",
                r.first,
                r.count,
                if r.count == 1 { "" } else { "s" },
                r.rows,
                if r.rows == 1 { "" } else { "s" }
            ),
        });
    }
    let mut next = 0;
    for (i, e) in store.episodes.iter().enumerate() {
        if e.start != next || e.len == 0 {
            return Err(ReadError::Value {
                path: path.to_path_buf(),
                key: format!("episode {i}"),
                detail: format!(
                    "rows {}..{} do not follow the previous episode's end at row {next}{}",
                    e.start,
                    e.start + e.len,
                    if e.len == 0 { " (or are empty)" } else { "" }
                ),
                hint: "the episode boundaries of the file are inconsistent; regenerate it".into(),
            });
        }
        next = e.start + e.len;
    }
    if next != store.len() {
        return Err(ReadError::Value {
            path: path.to_path_buf(),
            key: "episodes".into(),
            detail: format!(
                "the episodes cover rows 0..{next} of {} transitions",
                store.len()
            ),
            hint: "the episode boundaries of the file are inconsistent; regenerate it".into(),
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::store::{Episode, EpisodeEnd};

    fn store(obs: Vec<f32>, rewards: Vec<f32>) -> TrajectoryStore {
        let n = rewards.len();
        let mut s = TrajectoryStore::from_columns(
            obs.len() / n,
            1,
            obs.clone(),
            vec![0.0; obs.len()],
            vec![0.0; n],
            rewards,
            vec![false; n],
            vec![false; n],
            Vec::new(),
        );
        s.obs_keys = vec![("a".into(), 1), ("b".into(), 1)];
        s
    }

    #[test]
    fn finite_data_pass() {
        let s = store(vec![0.0; 6], vec![1.0, 2.0, 3.0]);
        assert_eq!(scan(&s), None);
        check_store(&s, Path::new("x.hdf5")).unwrap();
    }

    #[test]
    fn the_first_non_finite_value_is_named_with_its_key_and_episode() {
        let mut obs = vec![0.0; 6];
        obs[5] = f32::NAN; // row 2, column 1 → key `b`
        let s = store(obs, vec![1.0, f32::INFINITY, f32::NEG_INFINITY]);
        let r = scan(&s).unwrap();
        assert_eq!((r.count, r.rows), (3, 2));
        assert_eq!(r.first.key, "rewards");
        assert_eq!(r.first.row, 1);
        assert_eq!(r.first.value, "inf");
        let e = check_store(&s, Path::new("d.hdf5"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("d.hdf5"), "{e}");
        assert!(e.contains("`rewards`"), "{e}");
        assert!(e.contains("inf at row 1, column 0"), "{e}");
        let mut obs = vec![0.0; 6];
        obs[5] = f32::NAN;
        let r = scan(&store(obs, vec![0.0; 3])).unwrap();
        assert_eq!(r.first.obs_key, Some(("b".into(), 0)));
        assert_eq!((r.first.row, r.first.col), (2, 1));
        assert_eq!(r.first.episode.as_ref().map(|e| e.0), Some(0));
    }

    #[test]
    fn gaps_between_episodes_are_refused() {
        let mut s = store(vec![0.0; 6], vec![0.0; 3]);
        s.episodes = vec![
            Episode {
                start: 0,
                len: 1,
                ret: None,
                end: EpisodeEnd::Terminal,
                name: None,
            },
            Episode {
                start: 2,
                len: 1,
                ret: None,
                end: EpisodeEnd::Terminal,
                name: None,
            },
        ];
        let e = check_store(&s, Path::new("d.hdf5"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("episode 1"), "{e}");
    }
}
