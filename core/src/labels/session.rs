//! Labelling by hand: a researcher becomes one more annotator group.
//!
//! A [`LabelSession`] walks a queue of pairs (normally the diagnostics' suggested queries,
//! most informative first) and records each vote into a preference set as the session's
//! group and round. Every vote (and undo) is appended to the set's journal and flushed to
//! disk before it counts ([`crate::io::journal`]), so a terminal that dies loses nothing, a
//! reader of the set sees every vote given, and a vote costs a short append instead of
//! rewriting the whole set. [`LabelSession::finish`] folds the journal into the set file
//! (atomically); a session that could not finish is folded in when the next one opens.
//! Votes can be undone and pairs skipped.

use std::path::{Path, PathBuf};

use crate::data::prefs::{Group, GroupKind, PrefError, PreferenceSet, Vote};
use crate::io::journal::{self, Journal, Op};
use crate::io::ReadError;

/// Why a labelling step failed. The set in memory is unchanged when saving fails.
#[derive(Debug, thiserror::Error)]
pub enum LabelError {
    /// The set refused the change.
    #[error(transparent)]
    Pref(#[from] PrefError),
    /// Writing the set failed.
    #[error(transparent)]
    Save(#[from] ReadError),
    /// No pair is left to vote on.
    #[error("no pair left to label; every suggested query was answered or skipped")]
    Finished,
    /// A queued pair id the set does not have.
    #[error("pair {pair} is not in the preference set ({pairs} pairs)")]
    NoPair {
        /// Queued id.
        pair: u32,
        /// Pairs in the set.
        pairs: usize,
    },
}

/// What happened to one queue position.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Answer {
    /// Voted (as stored on the pair).
    Voted(Vote),
    /// Skipped.
    Skipped,
}

/// One hand-labelling session over a preference-set file.
#[derive(Debug)]
pub struct LabelSession {
    path: PathBuf,
    set: PreferenceSet,
    group: u16,
    round: u16,
    queue: Vec<u32>,
    /// Answers for `queue[..answers.len()]`.
    answers: Vec<Answer>,
    /// Opened at the first vote (a session that only looks writes nothing).
    journal: Option<Journal>,
    notes: Vec<String>,
}

impl LabelSession {
    /// Starts labelling `set` (saved to `path`) as group `group_name` in `round`.
    ///
    /// `set` is the set as read from `path` ([`PreferenceSet::load`] applies a journal a
    /// session left behind); such a journal is folded into the file first. The group is
    /// created (kind `human`) when the set has none of that name. Pairs of `queue` that this
    /// group already voted on in this round are dropped, so reopening a session continues
    /// where the last one stopped.
    pub fn open(
        path: &Path,
        mut set: PreferenceSet,
        group_name: &str,
        round: u16,
        queue: Vec<u32>,
    ) -> Result<Self, LabelError> {
        let mut notes = Vec::new();
        if journal::path_of(path).exists() {
            let left = journal::pending(path, &PreferenceSet::new(None, set.index_space))?;
            if let Some(n) = left.torn {
                notes.push(format!(
                    "the last session was cut off while writing a vote: its unfinished line ({n} bytes) was dropped"
                ));
            }
            if !path.exists() {
                // The set file was never written (a new --save file): the votes are only in
                // the journal.
                journal::apply(&mut set, &left.entries, path)?;
            }
            let last = left.last.clone();
            journal::compact(&mut set, path, last.as_ref().map(|(s, n)| (s.as_str(), *n)))?;
            notes.push(format!(
                "{} journal entries of the last session folded into {}",
                left.entries.len(),
                path.display()
            ));
        }
        if let Some(&pair) = queue.iter().find(|&&p| p as usize >= set.pairs.len()) {
            return Err(LabelError::NoPair {
                pair,
                pairs: set.pairs.len(),
            });
        }
        let group = match set.group_id(group_name) {
            Some(g) => g,
            None => set.add_group(Group {
                name: group_name.into(),
                kind: GroupKind::Human,
                sources: vec![],
                note: "labelled by hand in `uapa tui`".into(),
            })?,
        };
        let mut seen = std::collections::HashSet::new();
        let queue = queue
            .into_iter()
            .filter(|&p| seen.insert(p) && set.votes_of(p, group, round).is_none())
            .collect();
        Ok(LabelSession {
            path: path.to_path_buf(),
            set,
            group,
            round,
            queue,
            answers: Vec::new(),
            journal: None,
            notes,
        })
    }

    /// What opening found and did (a journal folded in, an interrupted line dropped).
    pub fn notes(&self) -> &[String] {
        &self.notes
    }

    /// Opens the journal at the first vote; a set file that does not exist yet is written
    /// first (before the vote, which only the journal holds), so readers find the set.
    fn ensure_journal(&mut self) -> Result<(), ReadError> {
        if self.journal.is_none() {
            if !self.path.exists() {
                self.set.save(&self.path)?;
            }
            self.journal = Some(Journal::open(&self.path)?);
        }
        Ok(())
    }

    /// Appends `op` to the journal and flushes it.
    fn log(&mut self, op: Op, pair: u32, vote: Vote) -> Result<(), ReadError> {
        self.ensure_journal()?;
        let name = self.set.groups[self.group as usize].name.clone();
        let j = self.journal.as_mut().expect("opened above");
        j.append(op, pair, &name, self.round, vote)
    }

    /// Folds the session's journal into the set file (atomically) and removes it. Call it
    /// when labelling ends; if it is never called, the next session (or any reader) still
    /// finds every vote.
    pub fn finish(mut self) -> Result<PreferenceSet, LabelError> {
        if let Some(j) = self.journal.take() {
            j.compact(&mut self.set, &self.path)?;
        } else if !self.path.exists() {
            // A new file: the group (and any merged inputs) are written even without votes.
            self.set.save(&self.path)?;
        }
        Ok(self.set)
    }

    /// The set with every vote so far.
    pub fn set(&self) -> &PreferenceSet {
        &self.set
    }

    /// The file votes are written to.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The session's group id and round.
    pub fn group_round(&self) -> (u16, u16) {
        (self.group, self.round)
    }

    /// The pair to show now, if any is left.
    pub fn current(&self) -> Option<u32> {
        self.queue.get(self.answers.len()).copied()
    }

    /// (answered, skipped, left) so far.
    pub fn progress(&self) -> (usize, usize, usize) {
        let skipped = self
            .answers
            .iter()
            .filter(|a| **a == Answer::Skipped)
            .count();
        (
            self.answers.len() - skipped,
            skipped,
            self.queue.len() - self.answers.len(),
        )
    }

    /// Records one vote on the current pair (`First` = the pair's first segment), in memory
    /// and in the journal on disk. Returns the pair.
    pub fn vote(&mut self, vote: Vote) -> Result<u32, LabelError> {
        let pair = self.current().ok_or(LabelError::Finished)?;
        self.ensure_journal()?;
        // The pair's own segment order, so the vote is stored as given (never mirrored).
        let (a, b) = self.set.pair_segments(pair);
        self.set.add_vote(a, b, self.group, self.round, vote, 1)?;
        if let Err(e) = self.log(Op::Vote, pair, vote) {
            self.set
                .remove_vote(pair, self.group, self.round, vote, 1)
                .expect("the vote just added");
            return Err(e.into());
        }
        self.answers.push(Answer::Voted(vote));
        Ok(pair)
    }

    /// Skips the current pair (nothing is written).
    pub fn skip(&mut self) -> Result<u32, LabelError> {
        let pair = self.current().ok_or(LabelError::Finished)?;
        self.answers.push(Answer::Skipped);
        Ok(pair)
    }

    /// Takes back the last answer: a vote is removed from the set (an undo entry in the
    /// journal); a skip is forgotten. Returns the pair shown again, or `None` when nothing
    /// was answered.
    pub fn undo(&mut self) -> Result<Option<u32>, LabelError> {
        let Some(&last) = self.answers.last() else {
            return Ok(None);
        };
        let pair = self.queue[self.answers.len() - 1];
        if let Answer::Voted(v) = last {
            self.set.remove_vote(pair, self.group, self.round, v, 1)?;
            if let Err(e) = self.log(Op::Undo, pair, v) {
                let (a, b) = self.set.pair_segments(pair);
                self.set
                    .add_vote(a, b, self.group, self.round, v, 1)
                    .expect("the vote just removed");
                return Err(e.into());
            }
        }
        self.answers.pop();
        Ok(Some(pair))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::prefs::{IndexSpace, Segment};

    fn set() -> PreferenceSet {
        let mut s = PreferenceSet::new(Some("hopper".into()), IndexSpace::Raw);
        let g = s
            .add_group(Group {
                name: "crowd".into(),
                kind: GroupKind::Human,
                sources: vec![],
                note: String::new(),
            })
            .unwrap();
        let seg = |i: u64| Segment {
            start: i * 10,
            len: 10,
        };
        for i in 0..4 {
            s.add_vote(seg(i), seg(i + 1), g, 0, Vote::First, 2)
                .unwrap();
        }
        s
    }

    #[test]
    fn votes_are_saved_at_once_and_undo_restores_the_file() {
        let d = tempfile::tempdir().unwrap();
        let path = d.path().join("p.json");
        let original = set();
        original.save(&path).unwrap();
        let mut ls =
            LabelSession::open(&path, original.clone(), "me", 1, vec![2, 0, 2, 3]).unwrap();
        assert_eq!(ls.progress(), (0, 0, 3), "duplicate queue entries dropped");
        assert_eq!(ls.vote(Vote::Second).unwrap(), 2);
        // The file on disk already holds the vote: a crash now loses nothing.
        let on_disk = PreferenceSet::load(&path).unwrap();
        let me = on_disk.group_id("me").unwrap();
        assert_eq!(on_disk.groups[me as usize].kind, GroupKind::Human);
        let v = on_disk.votes_of(2, me, 1).unwrap();
        assert_eq!((v.first, v.second, v.tie), (0, 1, 0));
        assert_eq!(ls.skip().unwrap(), 0);
        assert_eq!(ls.vote(Vote::Tie).unwrap(), 3);
        assert_eq!(ls.progress(), (2, 1, 0));
        assert!(matches!(ls.vote(Vote::First), Err(LabelError::Finished)));
        // Undo the tie, the skip, then the first vote: the set equals the original plus
        // the (empty) group.
        assert_eq!(ls.undo().unwrap(), Some(3));
        assert_eq!(ls.undo().unwrap(), Some(0));
        assert_eq!(ls.current(), Some(0));
        assert_eq!(ls.undo().unwrap(), Some(2));
        assert_eq!(ls.undo().unwrap(), None);
        let back = PreferenceSet::load(&path).unwrap();
        assert_eq!(back.votes, original.votes);
        assert_eq!(back.groups.len(), 2);
        // Reopening skips pairs already answered in this round.
        let mut again = LabelSession::open(&path, back, "me", 1, vec![2, 0]).unwrap();
        again.vote(Vote::First).unwrap();
        let reopened = PreferenceSet::load(&path).unwrap();
        let ls2 = LabelSession::open(&path, reopened, "me", 1, vec![2, 0]).unwrap();
        assert_eq!(ls2.current(), Some(0));
    }

    #[test]
    fn failed_save_leaves_the_set_unchanged() {
        let d = tempfile::tempdir().unwrap();
        let path = d.path().join("missing-dir/p.json");
        let mut ls = LabelSession::open(&path, set(), "me", 0, vec![1]).unwrap();
        let before = ls.set().votes.clone();
        assert!(matches!(ls.vote(Vote::First), Err(LabelError::Save(_))));
        assert_eq!(ls.set().votes, before);
        assert_eq!(ls.current(), Some(1));
        assert!(matches!(
            LabelSession::open(&path, set(), "me", 0, vec![9]),
            Err(LabelError::NoPair { pair: 9, pairs: 4 })
        ));
    }

    #[test]
    fn remove_vote_and_subset() {
        let mut s = set();
        assert!(s.remove_vote(0, 0, 0, Vote::Second, 1).is_err());
        s.remove_vote(0, 0, 0, Vote::First, 1).unwrap();
        assert_eq!(s.votes_of(0, 0, 0).unwrap().first, 1);
        s.remove_vote(0, 0, 0, Vote::First, 1).unwrap();
        assert!(s.votes_of(0, 0, 0).is_none());
        assert_eq!(s.votes.len(), 3);
        assert_eq!(s.votes_of(1, 0, 0).unwrap().first, 2, "index rebuilt");
        let sub = set().subset(&[3, 1, 3]);
        assert_eq!(sub.pairs.len(), 2);
        assert_eq!(sub.segments.len(), 4);
        let (a, b) = sub.pair_segments(0);
        assert_eq!((a.start, b.start), (30, 40));
        assert_eq!(sub.votes.len(), 2);
        assert_eq!(sub.votes[1].pair, 1);
        assert_eq!(sub.groups, set().groups);
    }
}
