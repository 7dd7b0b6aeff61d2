//! The vote journal beside a preference set: `<set>.votes.jsonl`, one JSON line per vote or
//! undo of a hand-labelling session, appended and flushed to disk (fsync) before the vote
//! counts as given. A vote then costs one short append instead of rewriting the whole set;
//! the journal is folded into the set (compacted) when the session ends or the next one
//! opens.
//!
//! Line (format version 1): `{"v":1,"session":"<id>","seq":<n>,"op":"vote"|"undo",
//! "pair":<id>,"group":"<name>","round":<r>,"vote":"first"|"second"|"tie"}`. `pair` is the
//! pair's id in the set, `vote` as stored on the pair (`first` = its first segment); a group
//! the set does not have yet is created (kind `human`).
//!
//! Reading a set ([`PreferenceSet::load`]) applies a journal it finds, so every reader sees
//! every vote given. A last line without its newline is a write the crash interrupted (its
//! vote was never acknowledged): it is dropped, and [`pending`] says so. Compaction writes
//! the set atomically with `metadata["journal/applied"] = "<session> <seq>"`, then deletes the
//! journal; a crash between the two leaves entries the set already holds, which the marker
//! skips, so nothing is lost or doubled.

use std::io::Write;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::error::{ReadError, ReadResult};
use crate::data::prefs::{Group, GroupKind, PreferenceSet, Vote};

/// Format version of a journal line.
pub const JOURNAL_VERSION: u32 = 1;

/// Metadata key of the last journal entry a set holds.
pub const APPLIED_KEY: &str = "journal/applied";

/// The journal of the set at `set_path`.
pub fn path_of(set_path: &Path) -> PathBuf {
    let mut name = set_path.file_name().unwrap_or_default().to_os_string();
    name.push(".votes.jsonl");
    set_path.with_file_name(name)
}

/// What an entry does.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Op {
    /// Adds one vote.
    Vote,
    /// Takes one vote back.
    Undo,
}

/// A vote as written in a line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Side {
    /// The pair's first segment.
    First,
    /// Its second segment.
    Second,
    /// Equally preferable.
    Tie,
}

impl From<Vote> for Side {
    fn from(v: Vote) -> Side {
        match v {
            Vote::First => Side::First,
            Vote::Second => Side::Second,
            Vote::Tie => Side::Tie,
        }
    }
}

impl From<Side> for Vote {
    fn from(s: Side) -> Vote {
        match s {
            Side::First => Vote::First,
            Side::Second => Vote::Second,
            Side::Tie => Vote::Tie,
        }
    }
}

/// One line of the journal.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Entry {
    /// [`JOURNAL_VERSION`].
    pub v: u32,
    /// The session that wrote it.
    pub session: String,
    /// Its position in that session, from 1.
    pub seq: u64,
    /// Vote or undo.
    pub op: Op,
    /// Pair id in the set.
    pub pair: u32,
    /// Group name.
    pub group: String,
    /// Round.
    pub round: u16,
    /// The vote given or taken back.
    pub vote: Side,
}

/// What reading a journal found.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Pending {
    /// Whole entries the set does not hold yet.
    pub entries: Vec<Entry>,
    /// Bytes of an interrupted last line that were dropped.
    pub torn: Option<usize>,
    /// The last whole entry in the file (session, seq), held by the set or not.
    pub last: Option<(String, u64)>,
}

/// The entries of `set`'s journal at `set_path` that `set` does not hold yet (none when
/// there is no journal).
pub fn pending(set_path: &Path, set: &PreferenceSet) -> ReadResult<Pending> {
    let jp = path_of(set_path);
    let bytes = match std::fs::read(&jp) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Pending::default()),
        Err(e) => return Err(ReadError::io(&jp, e)),
    };
    let whole = bytes.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
    let torn = (whole < bytes.len()).then_some(bytes.len() - whole);
    let applied = set.metadata.get(APPLIED_KEY).and_then(|m| {
        let (s, n) = m.split_once(' ')?;
        Some((s.to_string(), n.parse::<u64>().ok()?))
    });
    let mut entries = Vec::new();
    let mut last = None;
    for (i, line) in bytes[..whole].split(|&b| b == b'\n').enumerate() {
        if line.is_empty() {
            continue;
        }
        let e: Entry = serde_json::from_slice(line).map_err(|e| ReadError::Value {
            path: jp.clone(),
            key: format!("line {}", i + 1),
            detail: format!("not a journal entry ({e})"),
            hint: "the vote journal is damaged before its last line; move it away to open the set without those votes".into(),
        })?;
        if e.v == 0 || e.v > JOURNAL_VERSION {
            return Err(ReadError::Value {
                path: jp.clone(),
                key: format!("line {}", i + 1),
                detail: format!(
                    "journal version {}; this uapa reads 1..={JOURNAL_VERSION}",
                    e.v
                ),
                hint: "upgrade uapa to read files written by a newer version".into(),
            });
        }
        let done = applied
            .as_ref()
            .is_some_and(|(s, n)| *s == e.session && e.seq <= *n);
        last = Some((e.session.clone(), e.seq));
        if !done {
            entries.push(e);
        }
    }
    Ok(Pending {
        entries,
        torn,
        last,
    })
}

/// Applies `entries` to `set` (read from `set_path`, named in errors).
pub fn apply(set: &mut PreferenceSet, entries: &[Entry], set_path: &Path) -> ReadResult<()> {
    let jp = path_of(set_path);
    for (k, e) in entries.iter().enumerate() {
        let bad = |detail: String| ReadError::Value {
            path: jp.clone(),
            key: format!("entry {} (session {}, seq {})", k + 1, e.session, e.seq),
            detail,
            hint: "the journal does not belong to this preference set; move it away".into(),
        };
        if e.pair as usize >= set.pairs.len() {
            return Err(bad(format!(
                "pair {} of a set with {} pairs",
                e.pair,
                set.pairs.len()
            )));
        }
        let g = match set.group_id(&e.group) {
            Some(g) => g,
            None => set
                .add_group(Group {
                    name: e.group.clone(),
                    kind: GroupKind::Human,
                    sources: vec![],
                    note: "labelled by hand in `uapa tui`".into(),
                })
                .map_err(|x| bad(x.to_string()))?,
        };
        match e.op {
            Op::Vote => {
                let (a, b) = set.pair_segments(e.pair);
                set.add_vote(a, b, g, e.round, e.vote.into(), 1)
                    .map_err(|x| bad(x.to_string()))?;
            }
            Op::Undo => set
                .remove_vote(e.pair, g, e.round, e.vote.into(), 1)
                .map_err(|x| bad(x.to_string()))?,
        }
    }
    Ok(())
}

/// An open journal being appended to by one session.
#[derive(Debug)]
pub struct Journal {
    path: PathBuf,
    file: std::fs::File,
    session: String,
    seq: u64,
}

impl Journal {
    /// Opens (creating) the journal of the set at `set_path` for a new session.
    pub fn open(set_path: &Path) -> ReadResult<Journal> {
        let path = path_of(set_path);
        let file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .map_err(|e| ReadError::io(&path, e))?;
        // Unique enough across sessions of one file: time and process.
        let t = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos());
        Ok(Journal {
            path,
            file,
            session: format!("{t:x}-{}", std::process::id()),
            seq: 0,
        })
    }

    /// Appends one entry and flushes it to disk; only then has the vote been given.
    pub fn append(
        &mut self,
        op: Op,
        pair: u32,
        group: &str,
        round: u16,
        vote: Vote,
    ) -> ReadResult<()> {
        let e = Entry {
            v: JOURNAL_VERSION,
            session: self.session.clone(),
            seq: self.seq + 1,
            op,
            pair,
            group: group.into(),
            round,
            vote: vote.into(),
        };
        let mut line = serde_json::to_vec(&e).expect("serialisable");
        line.push(b'\n');
        self.file
            .write_all(&line)
            .and_then(|_| self.file.sync_data())
            .map_err(|e| ReadError::io(&self.path, e))?;
        self.seq += 1;
        Ok(())
    }

    /// Folds the journal into `set` on disk: writes the set (holding every entry) atomically
    /// with the applied marker, then removes the journal.
    pub fn compact(self, set: &mut PreferenceSet, set_path: &Path) -> ReadResult<()> {
        compact(set, set_path, Some((&self.session, self.seq)))
    }
}

/// Writes `set` (which holds every journal entry) to `set_path` and removes its journal;
/// `last` is the last entry written, recorded so a crash before the removal doubles nothing.
pub fn compact(
    set: &mut PreferenceSet,
    set_path: &Path,
    last: Option<(&str, u64)>,
) -> ReadResult<()> {
    if let Some((s, n)) = last.filter(|(_, n)| *n > 0) {
        set.metadata.insert(APPLIED_KEY.into(), format!("{s} {n}"));
    }
    set.save(set_path)?;
    let jp = path_of(set_path);
    match std::fs::remove_file(&jp) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(ReadError::io(&jp, e)),
        _ => Ok(()),
    }
}
