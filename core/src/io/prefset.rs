//! The preference-set file (`uapa.prefset`, version [`PREFSET_VERSION`], documented in
//! `docs/formats/prefset.md`): writing and reading [`PreferenceSet`]s as JSON, and checking a
//! set against the dataset it indexes. Writing then reading a set gives an equal set.

use std::path::Path;

use super::error::{ReadError, ReadResult};
use crate::data::prefs::{PreferenceSet, MAX_PAIR_VOTES, PREFSET_FORMAT, PREFSET_VERSION};

impl PreferenceSet {
    /// Checks that every segment fits in an index space of `rows` rows.
    pub fn check_range(&self, rows: u64, path: &Path) -> ReadResult<()> {
        for (i, s) in self.segments.iter().enumerate() {
            let end = s.start + s.len as u64;
            if end > rows {
                return Err(ReadError::IndexOutOfRange {
                    path: path.to_path_buf(),
                    key: "segments".into(),
                    position: i,
                    index: s.start,
                    len: s.len,
                    end,
                    limit: rows,
                    space: self.index_space.as_str().into(),
                });
            }
        }
        Ok(())
    }

    /// Writes the set as JSON, atomically.
    pub fn save(&self, path: &Path) -> ReadResult<()> {
        let bytes = serde_json::to_vec_pretty(self).map_err(|e| ReadError::Value {
            path: path.to_path_buf(),
            key: "/".into(),
            detail: e.to_string(),
            hint: "this is a bug in uapa".into(),
        })?;
        super::write_atomic(path, &bytes).map_err(|e| ReadError::io(path, e))
    }

    /// Reads a set written by [`PreferenceSet::save`], checking format, version and references,
    /// with the votes of its journal ([`super::journal`]) applied when one is beside it.
    pub fn load(path: &Path) -> ReadResult<Self> {
        let bytes = std::fs::read(path).map_err(|e| ReadError::io(path, e))?;
        if bytes.is_empty() {
            return Err(ReadError::Empty {
                path: path.to_path_buf(),
            });
        }
        let v: serde_json::Value =
            serde_json::from_slice(&bytes).map_err(|e| ReadError::Value {
                path: path.to_path_buf(),
                key: "/".into(),
                detail: format!("not valid JSON ({e})"),
                hint: "a preference set is a JSON file written by `uapa`".into(),
            })?;
        let fmt = v.get("format").and_then(|f| f.as_str()).unwrap_or("");
        if fmt != PREFSET_FORMAT {
            return Err(ReadError::Value {
                path: path.to_path_buf(),
                key: "format".into(),
                detail: format!("expected {PREFSET_FORMAT:?}, found {fmt:?}"),
                hint: "this JSON file is not a uapa preference set".into(),
            });
        }
        let ver = v.get("version").and_then(|f| f.as_u64()).unwrap_or(0);
        if ver == 0 || ver > PREFSET_VERSION as u64 {
            return Err(ReadError::Value {
                path: path.to_path_buf(),
                key: "version".into(),
                detail: format!("version {ver}; this uapa reads versions 1..={PREFSET_VERSION}"),
                hint: "upgrade uapa to read files written by a newer version".into(),
            });
        }
        // Through serde_path_to_error, so the error names the entry (`votes[3].first`).
        let mut set: PreferenceSet = serde_path_to_error::deserialize(v).map_err(|e| {
            let key = e.path().to_string();
            ReadError::Value {
                path: path.to_path_buf(),
                key: if key == "." { "/".into() } else { key },
                detail: e.into_inner().to_string(),
                hint: "the file does not follow docs/formats/prefset.md".into(),
            }
        })?;
        validate(&set, path)?;
        set.reindex();
        // Votes of a labelling session not yet folded into the file (crash, or still open).
        let pending = super::journal::pending(path, &set)?;
        super::journal::apply(&mut set, &pending.entries, path)?;
        Ok(set)
    }
}

/// Checks the structure of a set read from `path`: group names are unique, every segment
/// has steps and appears once, pairs name two different segments, votes name pairs and groups, one tally per
/// pair, group and round, and no pair holds more than [`MAX_PAIR_VOTES`] votes (so the
/// per-pair sums downstream cannot overflow). The error names the first offending entry.
fn validate(set: &PreferenceSet, path: &Path) -> ReadResult<()> {
    let bad = |key: String, detail: String| ReadError::Value {
        path: path.to_path_buf(),
        key,
        detail,
        hint: "the file was edited or corrupted; regenerate it".into(),
    };
    let mut first_of = std::collections::HashMap::new();
    for (i, s) in set.segments.iter().enumerate() {
        if s.len == 0 {
            return Err(bad(
                format!("segments[{i}].len"),
                format!("segment starting at row {} has length 0", s.start),
            ));
        }
        if let Some(j) = first_of.insert(*s, i) {
            return Err(bad(
                format!("segments[{i}]"),
                format!("the same segment as segments[{j}] ({}+{})", s.start, s.len),
            ));
        }
    }
    let mut names = std::collections::HashMap::new();
    for (i, g) in set.groups.iter().enumerate() {
        if let Some(j) = names.insert(g.name.as_str(), i) {
            return Err(bad(
                format!("groups[{i}].name"),
                format!(
                    "`{}` is also the name of groups[{j}]; group names are unique",
                    g.name
                ),
            ));
        }
    }
    let ns = set.segments.len();
    for (i, p) in set.pairs.iter().enumerate() {
        if p.a as usize >= ns || p.b as usize >= ns {
            return Err(bad(
                format!("pairs[{i}]"),
                format!("refers to segment {} of {ns}", p.a.max(p.b)),
            ));
        }
        if p.a == p.b {
            return Err(bad(
                format!("pairs[{i}]"),
                format!("compares segment {} with itself", p.a),
            ));
        }
    }
    let np = set.pairs.len();
    let ng = set.groups.len();
    let mut seen = std::collections::HashSet::new();
    let mut totals = vec![0u64; np];
    for (i, v) in set.votes.iter().enumerate() {
        if v.pair as usize >= np || v.group as usize >= ng {
            return Err(bad(
                format!("votes[{i}]"),
                format!(
                    "refers to pair {} of {np} / group {} of {ng}",
                    v.pair, v.group
                ),
            ));
        }
        if !seen.insert((v.pair, v.group, v.round)) {
            return Err(bad(
                format!("votes[{i}]"),
                "a second tally for the same pair, group and round".into(),
            ));
        }
        let t = &mut totals[v.pair as usize];
        *t += v.first as u64 + v.second as u64 + v.tie as u64;
        if *t > MAX_PAIR_VOTES {
            return Err(ReadError::Value {
                path: path.to_path_buf(),
                key: format!("votes[{i}]"),
                detail: format!(
                    "pair {} holds {t} votes up to here, more than the {MAX_PAIR_VOTES} one pair may hold",
                    v.pair
                ),
                hint: "vote counts this large are not real votes; check how the file was made".into(),
            });
        }
    }
    Ok(())
}
