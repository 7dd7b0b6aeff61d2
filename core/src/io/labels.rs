//! Preference-label files published with Uni-RLHF / Clean-Offline-RLHF and with
//! Preference Transformer, imported as one annotator group of a [`PreferenceSet`].
//!
//! * Uni-RLHF: `{human_label|fake_label}_domain_<d>_env_<env>_num_<n>_len_<len>_<hash>.pkl`
//!   beside `indices_1_…` and `indices_2_…` with the same tail. Crowd labels are int arrays
//!   `(n,)` in {0, 1, −1}; scripted ("fake") labels are float `(n, 2)` rows `[1,0]`, `[0,1]`,
//!   `[0.5,0.5]`.
//! * Preference Transformer: a folder `human_label/<env>/` with `label_human` (a pickled list
//!   of ints), `indices_num<n>[_q<len>]` and `indices_2_num<n>[_q<len>]` (int arrays, often
//!   longer than the label list: only the first `len(labels)` are labelled). Without a
//!   `_q<len>` suffix the segment length is PT's default query length, 100.
//!
//! Labels 0 / 1 / −1 mean first preferred / second preferred / equally preferable.

use std::path::{Path, PathBuf};

use super::error::{ReadError, ReadResult};
use super::pickle::{self, NdArray, Value};
use crate::data::prefs::{Group, GroupKind, IndexSpace, PreferenceSet, Segment, SourceFile, Vote};

/// Preference Transformer's default query (segment) length for D4RL tasks.
pub const PT_DEFAULT_QUERY_LEN: u32 = 100;

/// Which publication a label set follows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LabelFormat {
    /// Uni-RLHF crowd labels (`human_label_*`).
    UniRlhfHuman,
    /// Clean-Offline-RLHF scripted-teacher labels (`fake_label_*`).
    UniRlhfScripted,
    /// Preference Transformer `label_human`.
    PreferenceTransformer,
}

impl LabelFormat {
    /// Short name used in summaries and as the default group name.
    pub fn name(self) -> &'static str {
        match self {
            LabelFormat::UniRlhfHuman => "uni-rlhf-crowd",
            LabelFormat::UniRlhfScripted => "uni-rlhf-scripted",
            LabelFormat::PreferenceTransformer => "pt-human",
        }
    }
}

/// The files of one label set, found on disk.
#[derive(Debug, Clone, PartialEq)]
pub struct LabelFiles {
    /// Which convention.
    pub format: LabelFormat,
    /// The label file.
    pub labels: PathBuf,
    /// Start indices of the first segments.
    pub indices_1: PathBuf,
    /// Start indices of the second segments.
    pub indices_2: PathBuf,
    /// Environment name from the file or folder name.
    pub env: Option<String>,
    /// Segment length (from the file name, or the format's default).
    pub segment_len: u32,
    /// Query count stated in the file name.
    pub num_queries: Option<usize>,
}

/// Parsed pieces of a Uni-RLHF file name.
#[derive(Debug, Clone, PartialEq)]
struct UniName {
    kind: String,
    env: String,
    num: usize,
    len: u32,
    tail: String,
}

fn parse_uni_name(name: &str) -> Option<UniName> {
    let stem = name.strip_suffix(".pkl")?;
    let (kind, rest) = stem.split_once("_domain_")?;
    let (_domain, rest) = rest.split_once("_env_")?;
    let (env, rest) = rest.rsplit_once("_num_")?;
    let (num, rest) = rest.split_once("_len_")?;
    let (len, _hash) = rest.split_once('_').unwrap_or((rest, ""));
    let tail = stem[kind.len()..].to_string();
    Some(UniName {
        kind: kind.to_string(),
        env: env.to_string(),
        num: num.parse().ok()?,
        len: len.parse().ok()?,
        tail,
    })
}

/// What a Preference-Transformer index file name says: (is the second index file, query
/// count, segment length when stated).
type PtIndexName = (bool, usize, Option<u32>);

/// Parses `indices_num500_q100` / `indices_2_num100`.
fn parse_pt_indices(name: &str) -> Option<PtIndexName> {
    let (second, rest) = if let Some(r) = name.strip_prefix("indices_2_num") {
        (true, r)
    } else {
        (false, name.strip_prefix("indices_num")?)
    };
    let (n, q) = match rest.split_once("_q") {
        Some((n, q)) => (n, Some(q.parse().ok()?)),
        None => (rest, None),
    };
    Some((second, n.parse().ok()?, q))
}

/// Finds a label set at `path`: a folder holding one set, or any one file of a set.
/// `None` when the path does not look like label files at all.
pub fn detect(path: &Path) -> ReadResult<Option<LabelFiles>> {
    let (dir, hint_file) = if path.is_dir() {
        (path.to_path_buf(), None)
    } else {
        let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
        let name = path.file_name().map(|n| n.to_string_lossy().into_owned());
        (dir, name)
    };
    let read_dir = std::fs::read_dir(if dir.as_os_str().is_empty() {
        Path::new(".")
    } else {
        &dir
    })
    .map_err(|e| ReadError::io(&dir, e))?;
    let mut names: Vec<String> = read_dir
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();

    // Uni-RLHF: a label file and the indices with the same tail.
    let uni: Vec<UniName> = names.iter().filter_map(|n| parse_uni_name(n)).collect();
    let label_files: Vec<&UniName> = uni
        .iter()
        .filter(|u| u.kind == "human_label" || u.kind == "fake_label")
        .filter(|u| match &hint_file {
            Some(h) => parse_uni_name(h).is_some_and(|x| x.tail == u.tail),
            None => true,
        })
        .collect();
    if let Some(l) = label_files.first() {
        if label_files.len() > 1 && hint_file.is_none() {
            return Err(ReadError::Unrecognised {
                path: path.to_path_buf(),
                detail: format!(
                    "{} label sets in this folder; name one file of the set you want",
                    label_files.len()
                ),
            });
        }
        let file = |kind: &str| dir.join(format!("{kind}{}.pkl", l.tail));
        let (i1, i2) = (file("indices_1"), file("indices_2"));
        for p in [&i1, &i2] {
            if !p.exists() {
                // Named after what was given (a file in the working folder has an empty
                // parent, which made this read `: missing …`).
                return Err(ReadError::MissingKey {
                    path: path.to_path_buf(),
                    key: p.file_name().unwrap().to_string_lossy().into_owned(),
                    found: None,
                    hint: "Uni-RLHF labels come with indices_1_* and indices_2_* files of the same name tail, in the same folder".into(),
                });
            }
        }
        return Ok(Some(LabelFiles {
            format: if l.kind == "human_label" {
                LabelFormat::UniRlhfHuman
            } else {
                LabelFormat::UniRlhfScripted
            },
            labels: file(&l.kind),
            indices_1: i1,
            indices_2: i2,
            env: Some(l.env.clone()),
            segment_len: l.len,
            num_queries: Some(l.num),
        }));
    }

    // Preference Transformer.
    if names.iter().any(|n| n == "label_human") {
        let pt: Vec<(String, PtIndexName)> = names
            .iter()
            .filter_map(|n| parse_pt_indices(n).map(|p| (n.clone(), p)))
            .collect();
        let first = pt.iter().find(|(_, p)| !p.0);
        let second = pt.iter().find(|(_, p)| p.0);
        let (Some(first), Some(second)) = (first, second) else {
            return Err(ReadError::MissingKey {
                path: dir.clone(),
                key: "indices_num* / indices_2_num*".into(),
                found: Some(names.join(", ")),
                hint:
                    "a Preference-Transformer label folder holds label_human with both index files"
                        .into(),
            });
        };
        let env = dir.file_name().map(|n| n.to_string_lossy().into_owned());
        return Ok(Some(LabelFiles {
            format: LabelFormat::PreferenceTransformer,
            labels: dir.join("label_human"),
            indices_1: dir.join(&first.0),
            indices_2: dir.join(&second.0),
            env,
            segment_len: first.1 .2.unwrap_or(PT_DEFAULT_QUERY_LEN),
            num_queries: Some(first.1 .1),
        }));
    }
    Ok(None)
}

fn read_pickle(path: &Path) -> ReadResult<Value> {
    let bytes = std::fs::read(path).map_err(|e| ReadError::io(path, e))?;
    if bytes.is_empty() {
        return Err(ReadError::Empty {
            path: path.to_path_buf(),
        });
    }
    pickle::read(&bytes).map_err(|reason| ReadError::Pickle {
        path: path.to_path_buf(),
        reason,
    })
}

fn int_vector(path: &Path, v: Value) -> ReadResult<Vec<i64>> {
    let dtype_err = |found: String| ReadError::Dtype {
        path: path.to_path_buf(),
        key: "<pickle root>".into(),
        expected: "a 1-D integer numpy array or a list of ints".into(),
        found,
    };
    match v {
        Value::Array(a) => {
            if a.shape.len() != 1 {
                return Err(ReadError::Shape {
                    path: path.to_path_buf(),
                    key: "<pickle root>".into(),
                    expected: "(N,)".into(),
                    found: format!("{:?}", a.shape),
                });
            }
            a.to_i64()
                .ok_or_else(|| dtype_err(format!("numpy {}", a.dtype)))
        }
        Value::List(items) => items
            .into_iter()
            .enumerate()
            .map(|(i, x)| match x {
                Value::Int(n) => Ok(n),
                other => Err(dtype_err(format!(
                    "list item {i} is a {}",
                    other.type_name()
                ))),
            })
            .collect(),
        other => Err(dtype_err(other.type_name().into())),
    }
}

/// Decodes scripted labels `(n, 2)` float rows into votes.
fn scripted_votes(path: &Path, a: &NdArray) -> ReadResult<Vec<Vote>> {
    if a.shape.len() != 2 || a.shape[1] != 2 {
        return Err(ReadError::Shape {
            path: path.to_path_buf(),
            key: "<pickle root>".into(),
            expected: "(N, 2)".into(),
            found: format!("{:?}", a.shape),
        });
    }
    let v = a.to_f64();
    v.chunks_exact(2)
        .enumerate()
        .map(|(i, r)| match (r[0], r[1]) {
            (x, y) if x == 1.0 && y == 0.0 => Ok(Vote::First),
            (x, y) if x == 0.0 && y == 1.0 => Ok(Vote::Second),
            (x, y) if x == 0.5 && y == 0.5 => Ok(Vote::Tie),
            (x, y) => Err(ReadError::Value {
                path: path.to_path_buf(),
                key: format!("[{i}]"),
                detail: format!("label row [{x}, {y}] is not [1,0], [0,1] or [0.5,0.5]"),
                hint: "soft labels are not supported; this is not a Clean-Offline-RLHF label file"
                    .into(),
            }),
        })
        .collect()
}

/// Options for [`import`].
#[derive(Debug, Clone, Default)]
pub struct ImportOptions {
    /// Group name; defaults to the format's name (e.g. `uni-rlhf-crowd`).
    pub group: Option<String>,
    /// Round to file the votes under (default 0).
    pub round: u16,
    /// Override the segment length taken from the file name.
    pub segment_len: Option<u32>,
}

/// Reads a label set as a one-group [`PreferenceSet`].
pub fn import(files: &LabelFiles, opts: &ImportOptions) -> ReadResult<PreferenceSet> {
    let labels_val = read_pickle(&files.labels)?;
    let votes: Vec<Vote> = match (&files.format, labels_val) {
        (LabelFormat::UniRlhfScripted, Value::Array(a)) if a.shape.len() == 2 => {
            scripted_votes(&files.labels, &a)?
        }
        (_, v) => int_vector(&files.labels, v)?
            .into_iter()
            .enumerate()
            .map(|(i, l)| {
                Vote::from_label(l).ok_or_else(|| ReadError::Value {
                    path: files.labels.clone(),
                    key: format!("[{i}]"),
                    detail: format!("label {l} is not 0, 1 or -1"),
                    hint: "labels must be 0 (first preferred), 1 (second) or -1 (equal)".into(),
                })
            })
            .collect::<ReadResult<_>>()?,
    };
    let i1 = int_vector(&files.indices_1, read_pickle(&files.indices_1)?)?;
    let i2 = int_vector(&files.indices_2, read_pickle(&files.indices_2)?)?;
    let n = votes.len();
    for (p, idx) in [(&files.indices_1, &i1), (&files.indices_2, &i2)] {
        if idx.len() < n {
            return Err(ReadError::Shape {
                path: p.clone(),
                key: "<pickle root>".into(),
                expected: format!(
                    "(N,) with N >= {n}, the number of labels in {}",
                    files.labels.display()
                ),
                found: format!("({},)", idx.len()),
            });
        }
        if files.format != LabelFormat::PreferenceTransformer && idx.len() != n {
            return Err(ReadError::Shape {
                path: p.clone(),
                key: "<pickle root>".into(),
                expected: format!("({n},), one start per label"),
                found: format!("({},)", idx.len()),
            });
        }
        if let Some((pos, &bad)) = idx.iter().enumerate().take(n).find(|(_, &x)| x < 0) {
            return Err(ReadError::Value {
                path: p.clone(),
                key: format!("[{pos}]"),
                detail: format!("start index {bad} is negative"),
                hint: "indices are row offsets and cannot be negative".into(),
            });
        }
    }
    let len = opts.segment_len.unwrap_or(files.segment_len);
    if len == 0 {
        return Err(ReadError::Value {
            path: files.labels.clone(),
            key: "segment length".into(),
            detail: "segments of length 0 hold no steps".into(),
            hint: "give --segment-len N with N ≥ 1 (or fix the len_ part of the file name)".into(),
        });
    }
    let mut set = PreferenceSet::new(files.env.clone(), index_space_for(files.env.as_deref()));
    let mut sources = Vec::new();
    for p in [&files.labels, &files.indices_1, &files.indices_2] {
        sources.push(SourceFile {
            path: p.clone(),
            sha256: super::sha256_file(p).map_err(|e| ReadError::io(p, e))?,
        });
    }
    let kind = match files.format {
        LabelFormat::UniRlhfScripted => GroupKind::Scripted,
        _ => GroupKind::Human,
    };
    let g = set
        .add_group(Group {
            name: opts
                .group
                .clone()
                .unwrap_or_else(|| files.format.name().into()),
            kind,
            sources,
            note: String::new(),
        })
        .expect("a fresh set has no groups");
    // A query of a segment with itself carries no preference (one such query is in the
    // published pen-human-v1 indices): it is left out and said in the set's metadata.
    let mut self_pairs = Vec::new();
    for (k, vote) in votes.into_iter().enumerate() {
        if i1[k] == i2[k] {
            self_pairs.push(k);
            continue;
        }
        let a = Segment {
            start: i1[k] as u64,
            len,
        };
        let b = Segment {
            start: i2[k] as u64,
            len,
        };
        set.add_vote(a, b, g, opts.round, vote, 1)
            .map_err(|e| ReadError::Value {
                path: files.labels.clone(),
                key: format!("[{k}]"),
                detail: e.to_string(),
                hint: String::new(),
            })?;
    }
    set.metadata.insert("segment_len".into(), len.to_string());
    if !self_pairs.is_empty() {
        let shown: Vec<String> = self_pairs.iter().take(5).map(|k| k.to_string()).collect();
        set.metadata.insert(
            SELF_PAIRS_KEY.into(),
            format!(
                "{} (label positions {}{})",
                self_pairs.len(),
                shown.join(", "),
                if self_pairs.len() > 5 { ", …" } else { "" }
            ),
        );
    }
    if files.format == LabelFormat::PreferenceTransformer {
        let extra = i1.len() - n;
        set.metadata
            .insert("pt/unlabelled_indices".into(), extra.to_string());
    }
    Ok(set)
}

/// Metadata key naming the queries of a segment with itself that an import left out.
pub const SELF_PAIRS_KEY: &str = "import/self_pairs_skipped";

/// Checks that every labelled segment of `files` fits in an index space of `rows` rows,
/// naming the index file and position of the first that does not.
pub fn check_range(files: &LabelFiles, opts: &ImportOptions, rows: u64) -> ReadResult<()> {
    let n = match read_pickle(&files.labels)? {
        Value::Array(a) => a.shape.first().copied().unwrap_or(0),
        Value::List(l) => l.len(),
        _ => 0,
    };
    let len = opts.segment_len.unwrap_or(files.segment_len);
    let space = index_space_for(files.env.as_deref());
    for p in [&files.indices_1, &files.indices_2] {
        let idx = int_vector(p, read_pickle(p)?)?;
        for (pos, &start) in idx.iter().enumerate().take(n) {
            let end = start as u64 + len as u64;
            if start < 0 || end > rows {
                return Err(ReadError::IndexOutOfRange {
                    path: p.clone(),
                    key: "<pickle root>".into(),
                    position: pos,
                    index: start.max(0) as u64,
                    len,
                    end,
                    limit: rows,
                    space: space.as_str().into(),
                });
            }
        }
    }
    Ok(())
}

/// Robomimic tasks index raw demo rows; D4RL tasks index `qlearning_dataset` rows.
pub fn index_space_for(env: Option<&str>) -> IndexSpace {
    let robomimic = ["Lift", "Can", "Square", "Transport", "ToolHang"];
    match env {
        Some(e) if robomimic.iter().any(|r| e.starts_with(r)) => IndexSpace::Raw,
        _ => IndexSpace::D4rlQlearning,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_uni_rlhf_names() {
        let n = parse_uni_name(
            "human_label_domain_mujoco_env_hopper-medium-replay-v2_num_2000_len_200_dac88b98e362447ca003697ebbb5e848.pkl",
        )
        .unwrap();
        assert_eq!(n.kind, "human_label");
        assert_eq!(n.env, "hopper-medium-replay-v2");
        assert_eq!((n.num, n.len), (2000, 200));
        assert!(n.tail.starts_with("_domain_mujoco"));
        assert!(parse_uni_name("label_human").is_none());
    }

    #[test]
    fn parses_pt_index_names() {
        assert_eq!(
            parse_pt_indices("indices_num500_q100"),
            Some((false, 500, Some(100)))
        );
        assert_eq!(
            parse_pt_indices("indices_2_num100"),
            Some((true, 100, None))
        );
        assert_eq!(parse_pt_indices("label_human"), None);
    }
}
