//! The columnar trajectory store: every reader turns its format into this one model.
//!
//! Rows are transitions laid end to end; episodes are contiguous row ranges. Observations
//! and actions are `f32` (what the policies train on); simulator states, when a format has
//! them, are kept in `f64` because MuJoCo needs them bit-exact to reset.

use std::collections::BTreeMap;
use std::path::PathBuf;

use serde::{Deserialize, Serialize};

/// A dense row-major matrix.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Matrix<T> {
    /// Number of rows.
    pub rows: usize,
    /// Number of columns.
    pub cols: usize,
    /// `rows * cols` values, row-major.
    pub data: Vec<T>,
}

impl<T: Copy> Matrix<T> {
    /// Wraps row-major `data`; `None` when its length is not `rows * cols`.
    pub fn new(rows: usize, cols: usize, data: Vec<T>) -> Option<Self> {
        (rows.checked_mul(cols)? == data.len()).then_some(Matrix { rows, cols, data })
    }

    /// An empty matrix with `cols` columns.
    pub fn empty(cols: usize) -> Self {
        Matrix {
            rows: 0,
            cols,
            data: Vec::new(),
        }
    }

    /// Row `i` as a slice.
    pub fn row(&self, i: usize) -> &[T] {
        &self.data[i * self.cols..(i + 1) * self.cols]
    }

    /// Rows `start..end` as a new matrix.
    pub fn slice_rows(&self, start: usize, end: usize) -> Self {
        Matrix {
            rows: end - start,
            cols: self.cols,
            data: self.data[start * self.cols..end * self.cols].to_vec(),
        }
    }

    /// Appends the rows of `other` (same column count required).
    pub fn extend(&mut self, other: &Matrix<T>) {
        assert_eq!(self.cols, other.cols, "column counts differ");
        self.data.extend_from_slice(&other.data);
        self.rows += other.rows;
    }
}

/// How an episode ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EpisodeEnd {
    /// The environment terminated (e.g. the hopper fell): no bootstrapping past it.
    Terminal,
    /// Cut by a time limit.
    Timeout,
    /// The data simply stops: a trailing episode with neither flag, or a demo file.
    Partial,
}

impl EpisodeEnd {
    /// The snake_case name used in tables.
    pub fn as_str(self) -> &'static str {
        match self {
            EpisodeEnd::Terminal => "terminal",
            EpisodeEnd::Timeout => "timeout",
            EpisodeEnd::Partial => "partial",
        }
    }
}

/// One episode: a contiguous range of rows.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Episode {
    /// First row.
    pub start: usize,
    /// Number of rows.
    pub len: usize,
    /// Sum of rewards, when the data has rewards.
    pub ret: Option<f64>,
    /// How it ended.
    pub end: EpisodeEnd,
    /// Name in the source file (e.g. `demo_7`), if it has one.
    pub name: Option<String>,
}

/// Where a store came from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Provenance {
    /// Format name, e.g. `d4rl` or `robomimic`.
    pub format: String,
    /// The file read.
    pub path: PathBuf,
    /// SHA-256 of the file's bytes, hex, when known. The readers leave it `None` (hashing a
    /// large file costs more than reading it); [`crate::io::sha256_file`] computes it.
    pub sha256: Option<String>,
}

/// Transitions of many episodes, column by column.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TrajectoryStore {
    /// Observations, `(rows, obs_dim)`; `obs_dim` is 0 when the source has none.
    pub observations: Matrix<f32>,
    /// Next observations `(rows, obs_dim)`, when the source stores them.
    pub next_observations: Option<Matrix<f32>>,
    /// Actions, `(rows, act_dim)`.
    pub actions: Matrix<f32>,
    /// Per-row reward, when the source has rewards.
    pub rewards: Option<Vec<f32>>,
    /// Per-row terminal flag.
    pub terminals: Vec<bool>,
    /// Per-row time-limit flag.
    pub timeouts: Vec<bool>,
    /// Simulator states `(rows, state_dim)`, when the source stores them.
    pub states: Option<Matrix<f64>>,
    /// Episodes in row order, covering every row exactly once.
    pub episodes: Vec<Episode>,
    /// Names of the observation columns (e.g. robomimic keys with their widths).
    pub obs_keys: Vec<(String, usize)>,
    /// Free-form metadata from the file (env name, version…), sorted by key.
    pub metadata: BTreeMap<String, String>,
    /// Where the data came from.
    pub provenance: Option<Provenance>,
}

impl TrajectoryStore {
    /// Number of transitions.
    pub fn len(&self) -> usize {
        self.actions.rows
    }

    /// True when the store holds no transitions.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Observation width.
    pub fn obs_dim(&self) -> usize {
        self.observations.cols
    }

    /// Action width.
    pub fn act_dim(&self) -> usize {
        self.actions.cols
    }

    /// The name of observation column `d`, `key[i]`, by [`TrajectoryStore::obs_keys`]
    /// (robomimic's low-dim keys, `robot0_` shortened to `r0_` so a label stays short);
    /// `None` when the keys do not cover the observation exactly.
    pub fn obs_name(&self, d: usize) -> Option<String> {
        let covered: usize = self.obs_keys.iter().map(|k| k.1).sum();
        if covered == self.obs_dim() {
            let mut first = 0;
            for (key, w) in &self.obs_keys {
                if d < first + w {
                    let short = key
                        .strip_prefix("robot")
                        .map_or(key.clone(), |rest| format!("r{rest}"));
                    return Some(format!("{short}[{}]", d - first));
                }
                first += w;
            }
        }
        None
    }

    /// A store from per-row columns (row-major matrices): observations, next observations,
    /// actions, rewards, terminal and time-out flags, simulator states; episodes are split
    /// at the flags ([`TrajectoryStore::episodes_from_flags`]).
    ///
    /// # Panics
    /// When a column's length is not its width times the reward count (a caller bug).
    #[allow(clippy::too_many_arguments)]
    pub fn from_columns(
        obs_dim: usize,
        act_dim: usize,
        obs: Vec<f32>,
        next: Vec<f32>,
        act: Vec<f32>,
        rewards: Vec<f32>,
        terminals: Vec<bool>,
        timeouts: Vec<bool>,
        states: Vec<f64>,
    ) -> TrajectoryStore {
        let rows = rewards.len();
        let state_dim = states.len().checked_div(rows).unwrap_or(0);
        TrajectoryStore {
            observations: Matrix::new(rows, obs_dim, obs).expect("observation rows"),
            next_observations: Some(Matrix::new(rows, obs_dim, next).expect("next rows")),
            actions: Matrix::new(rows, act_dim, act).expect("action rows"),
            episodes: TrajectoryStore::episodes_from_flags(&terminals, &timeouts, Some(&rewards)),
            rewards: Some(rewards),
            terminals,
            timeouts,
            states: Some(Matrix::new(rows, state_dim, states).expect("state rows")),
            ..TrajectoryStore::default()
        }
    }

    /// Appends the rows and episodes of `other` (same widths; optional columns are kept only
    /// where both stores have them).
    pub fn append(&mut self, other: TrajectoryStore) {
        let off = self.len();
        self.observations.extend(&other.observations);
        match (
            self.next_observations.as_mut(),
            other.next_observations.as_ref(),
        ) {
            (Some(a), Some(b)) => a.extend(b),
            _ => self.next_observations = None,
        }
        self.actions.extend(&other.actions);
        match (self.rewards.as_mut(), other.rewards.as_ref()) {
            (Some(a), Some(b)) => a.extend_from_slice(b),
            _ => self.rewards = None,
        }
        self.terminals.extend_from_slice(&other.terminals);
        self.timeouts.extend_from_slice(&other.timeouts);
        match (self.states.as_mut(), other.states.as_ref()) {
            (Some(a), Some(b)) => a.extend(b),
            _ => self.states = None,
        }
        self.episodes
            .extend(other.episodes.into_iter().map(|mut e| {
                e.start += off;
                e
            }));
    }

    /// Splits rows into episodes at `terminal || timeout`; a trailing run without either flag
    /// becomes a [`EpisodeEnd::Partial`] episode. Returns are summed when rewards exist.
    pub fn episodes_from_flags(
        terminals: &[bool],
        timeouts: &[bool],
        rewards: Option<&[f32]>,
    ) -> Vec<Episode> {
        let mut out = Vec::new();
        let mut start = 0;
        let n = terminals.len();
        for i in 0..n {
            let end = if terminals[i] {
                Some(EpisodeEnd::Terminal)
            } else if timeouts[i] {
                Some(EpisodeEnd::Timeout)
            } else if i + 1 == n {
                Some(EpisodeEnd::Partial)
            } else {
                None
            };
            if let Some(end) = end {
                out.push(Episode {
                    start,
                    len: i + 1 - start,
                    ret: rewards.map(|r| r[start..=i].iter().map(|&x| x as f64).sum()),
                    end,
                    name: None,
                });
                start = i + 1;
            }
        }
        out
    }

    /// The store cut before episode `first`: (episodes before it, episodes from it on),
    /// every column sliced alike, metadata and provenance kept on both. `None` when `first`
    /// is 0 or past the last episode (one side would be empty).
    pub fn split_at_episode(&self, first: usize) -> Option<(TrajectoryStore, TrajectoryStore)> {
        if first == 0 || first >= self.episodes.len() {
            return None;
        }
        let row = self.episodes[first].start;
        let part = |a: usize, b: usize, eps: &[Episode]| TrajectoryStore {
            observations: self.observations.slice_rows(a, b),
            next_observations: self.next_observations.as_ref().map(|m| m.slice_rows(a, b)),
            actions: self.actions.slice_rows(a, b),
            rewards: self.rewards.as_ref().map(|r| r[a..b].to_vec()),
            terminals: self.terminals[a..b].to_vec(),
            timeouts: self.timeouts[a..b].to_vec(),
            states: self.states.as_ref().map(|m| m.slice_rows(a, b)),
            episodes: eps
                .iter()
                .map(|e| Episode {
                    start: e.start - a,
                    ..e.clone()
                })
                .collect(),
            obs_keys: self.obs_keys.clone(),
            metadata: self.metadata.clone(),
            provenance: self.provenance.clone(),
        };
        Some((
            part(0, row, &self.episodes[..first]),
            part(row, self.len(), &self.episodes[first..]),
        ))
    }

    /// Episode index and offset of raw row `row` (binary search over episode starts).
    pub fn locate(&self, row: usize) -> Option<(usize, usize)> {
        if row >= self.len() {
            return None;
        }
        let e = self.episodes.partition_point(|e| e.start <= row) - 1;
        Some((e, row - self.episodes[e].start))
    }

    /// Raw rows of D4RL's `qlearning_dataset` index space, in order: every row but the last,
    /// minus the time-out rows (D4RL skips those transitions). Index `k` of that space is raw
    /// row `qlearning_rows()[k]`; published preference indices live in this space.
    pub fn qlearning_rows(&self) -> Vec<usize> {
        let n = self.len();
        (0..n.saturating_sub(1))
            .filter(|&i| !self.timeouts[i])
            .collect()
    }

    /// Sum of rewards over raw rows `start..start+len`, when rewards exist.
    pub fn segment_return(&self, start: usize, len: usize) -> Option<f64> {
        let r = self.rewards.as_ref()?;
        r.get(start..start + len)
            .map(|s| s.iter().map(|&x| x as f64).sum())
    }

    /// [`Self::segment_return`] of rows `start..start+len`, and for rows that end at a
    /// terminal row with fewer than `horizon` of them, their last reward once more for each
    /// missing row. A manipulation episode ends at its success (as robomimic's do), so the
    /// plain sum of its shaped rewards grows with the time it took: on Lift rollouts every
    /// failure (400 rows of partial reward) outscored every success. Padding scores a
    /// success as if it had been held to the horizon, so sooner is better and any success
    /// beats a failure whose last reward is lower. Locomotion terminals are falls: never
    /// pad those.
    pub fn padded_return(&self, start: usize, len: usize, horizon: usize) -> Option<f64> {
        let sum = self.segment_return(start, len)?;
        let last = start + len.checked_sub(1)?;
        if len >= horizon || !self.terminals.get(last).copied().unwrap_or(false) {
            return Some(sum);
        }
        let r = self.rewards.as_ref()?[last] as f64;
        Some(sum + (horizon - len) as f64 * r)
    }

    /// Checks the invariants every reader promises: equal column lengths and episodes that
    /// tile the rows. Returns a description of the first violation.
    pub fn check(&self) -> Result<(), String> {
        let n = self.len();
        let lens = [
            ("observations", self.observations.rows),
            ("terminals", self.terminals.len()),
            ("timeouts", self.timeouts.len()),
        ];
        for (k, l) in lens {
            if k == "observations" && self.obs_dim() == 0 {
                continue;
            }
            if l != n {
                return Err(format!("{k} has {l} rows, actions has {n}"));
            }
        }
        if let Some(r) = &self.rewards {
            if r.len() != n {
                return Err(format!("rewards has {} rows, actions has {n}", r.len()));
            }
        }
        if let Some(s) = &self.states {
            if s.rows != n {
                return Err(format!("states has {} rows, actions has {n}", s.rows));
            }
        }
        let mut next = 0;
        for (i, e) in self.episodes.iter().enumerate() {
            if e.start != next || e.len == 0 {
                return Err(format!(
                    "episode {i} starts at {} (expected {next})",
                    e.start
                ));
            }
            next += e.len;
        }
        if next != n {
            return Err(format!("episodes cover {next} of {n} rows"));
        }
        Ok(())
    }
}

/// Minimum, mean and maximum of a list of numbers.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Spread {
    /// Smallest value.
    pub min: f64,
    /// Arithmetic mean.
    pub mean: f64,
    /// Largest value.
    pub max: f64,
}

impl Spread {
    /// The spread of `xs`; `None` when empty.
    pub fn of(xs: impl IntoIterator<Item = f64>) -> Option<Spread> {
        let mut n = 0usize;
        let (mut min, mut max, mut sum) = (f64::INFINITY, f64::NEG_INFINITY, 0.0);
        for x in xs {
            n += 1;
            min = min.min(x);
            max = max.max(x);
            sum += x;
        }
        (n > 0).then(|| Spread {
            min,
            mean: sum / n as f64,
            max,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn episodes_split_at_terminal_or_timeout_and_keep_partial_tail() {
        let t = [false, true, false, false, false, false];
        let o = [false, false, false, true, false, false];
        let r = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
        let eps = TrajectoryStore::episodes_from_flags(&t, &o, Some(&r));
        let got: Vec<_> = eps.iter().map(|e| (e.start, e.len, e.end, e.ret)).collect();
        assert_eq!(
            got,
            vec![
                (0, 2, EpisodeEnd::Terminal, Some(3.0)),
                (2, 2, EpisodeEnd::Timeout, Some(7.0)),
                (4, 2, EpisodeEnd::Partial, Some(11.0)),
            ]
        );
    }

    #[test]
    fn locate_maps_rows_to_episode_offsets() {
        let t = [false, true, false, true];
        let f = [false; 4];
        let s = TrajectoryStore {
            actions: Matrix::new(4, 1, vec![0.0; 4]).unwrap(),
            terminals: t.to_vec(),
            timeouts: f.to_vec(),
            episodes: TrajectoryStore::episodes_from_flags(&t, &f, None),
            ..Default::default()
        };
        assert_eq!(s.locate(0), Some((0, 0)));
        assert_eq!(s.locate(1), Some((0, 1)));
        assert_eq!(s.locate(2), Some((1, 0)));
        assert_eq!(s.locate(3), Some((1, 1)));
        assert_eq!(s.locate(4), None);
        assert!(s.check().is_ok());
    }

    #[test]
    fn observation_columns_are_named_by_their_keys() {
        let mut s = TrajectoryStore {
            observations: Matrix::new(1, 5, vec![0.0; 5]).unwrap(),
            ..Default::default()
        };
        assert_eq!(s.obs_name(3), None);
        s.obs_keys = vec![("object".into(), 3), ("robot0_eef_pos".into(), 2)];
        let names: Vec<String> = (0..5).map(|d| s.obs_name(d).unwrap()).collect();
        assert_eq!(
            names,
            [
                "object[0]",
                "object[1]",
                "object[2]",
                "r0_eef_pos[0]",
                "r0_eef_pos[1]"
            ]
        );
        // Keys that do not cover the observation are not trusted.
        s.obs_keys.pop();
        assert_eq!(s.obs_name(4), None);
    }
}
