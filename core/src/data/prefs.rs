//! Preference sets: pairs of segments with vote counts per annotator group and round.
//!
//! This is the model the paper's iterative alignment needs (Def. 3.1): every round, several
//! groups of annotators vote on pairs, and they disagree. A vote is stored as counts
//! (first preferred / second preferred / tie), never collapsed to one binary label.
//!
//! On disk a set is one JSON document, format `uapa.prefset`, version [`PREFSET_VERSION`],
//! written and read by [`crate::io::prefset`];
//! see `docs/formats/prefset.md`. Writing then reading a set gives an equal set.

use std::collections::{BTreeMap, HashMap};
use std::path::PathBuf;

use serde::{Deserialize, Serialize};

/// Format tag written into every preference-set file.
pub const PREFSET_FORMAT: &str = "uapa.prefset";
/// Current on-disk version; readers refuse newer versions.
pub const PREFSET_VERSION: u32 = 1;

/// The most votes one pair may hold over every group and round (first + second + tie):
/// per-pair sums downstream (diagnostics, losses) are then safe in `u32` arithmetic.
pub const MAX_PAIR_VOTES: u64 = u32::MAX as u64;

/// Which rows a segment's `start` counts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum IndexSpace {
    /// D4RL's `qlearning_dataset` rows (last row and time-out rows dropped). Uni-RLHF and
    /// Preference-Transformer D4RL labels use this space.
    D4rlQlearning,
    /// Raw rows of the dataset file, episodes laid end to end (robomimic demos in order).
    Raw,
}

impl IndexSpace {
    /// Name used in files and messages.
    pub fn as_str(self) -> &'static str {
        match self {
            IndexSpace::D4rlQlearning => "d4rl-qlearning",
            IndexSpace::Raw => "raw",
        }
    }
}

/// A segment: `len` consecutive rows of the index space, from `start`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Segment {
    /// First row in the set's index space.
    pub start: u64,
    /// Number of rows.
    pub len: u32,
}

/// Two segments compared by annotators. `a` is shown first ("left").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Pair {
    /// Segment id of the first segment.
    pub a: u32,
    /// Segment id of the second segment.
    pub b: u32,
}

/// What kind of annotators a group is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GroupKind {
    /// Real people (crowd workers, experts).
    Human,
    /// A scripted teacher that compares ground-truth returns.
    Scripted,
    /// A simulated annotator population with known noise.
    Simulated,
}

/// An annotator group (a population of raters that share a label source).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Group {
    /// Unique name within the set.
    pub name: String,
    /// Human, scripted or simulated.
    pub kind: GroupKind,
    /// Where its labels came from.
    pub sources: Vec<SourceFile>,
    /// Free-form description.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub note: String,
}

/// A file labels were imported from, with its digest.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct SourceFile {
    /// Path as given at import time.
    pub path: PathBuf,
    /// SHA-256 of its bytes.
    pub sha256: String,
}

/// One vote tally: what group `group` said about pair `pair` in round `round`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Votes {
    /// Index into `pairs`.
    pub pair: u32,
    /// Index into `groups`.
    pub group: u16,
    /// Round of the iterative procedure, from 0.
    pub round: u16,
    /// Votes for the first segment.
    pub first: u32,
    /// Votes for the second segment.
    pub second: u32,
    /// "Equally preferable" votes.
    pub tie: u32,
}

/// A single annotator decision, as label files encode it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Vote {
    /// The first segment is preferred (label 0).
    First,
    /// The second segment is preferred (label 1).
    Second,
    /// Equally preferable (label −1).
    Tie,
}

impl Vote {
    /// Decodes the labels used by Uni-RLHF and Preference Transformer: 0, 1, −1.
    pub fn from_label(l: i64) -> Option<Vote> {
        match l {
            0 => Some(Vote::First),
            1 => Some(Vote::Second),
            -1 => Some(Vote::Tie),
            _ => None,
        }
    }

    fn swapped(self) -> Vote {
        match self {
            Vote::First => Vote::Second,
            Vote::Second => Vote::First,
            Vote::Tie => Vote::Tie,
        }
    }
}

/// Totals over a set or a group.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Tally {
    /// Votes for the first segment.
    pub first: u64,
    /// Votes for the second segment.
    pub second: u64,
    /// Tie votes.
    pub tie: u64,
}

impl Tally {
    /// All votes.
    pub fn total(&self) -> u64 {
        self.first + self.second + self.tie
    }
}

/// A preference set. Build it with [`PreferenceSet::new`] and [`PreferenceSet::add_vote`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PreferenceSet {
    /// Always [`PREFSET_FORMAT`].
    pub format: String,
    /// On-disk version.
    pub version: u32,
    /// Environment / dataset name (e.g. `hopper-medium-replay-v2`), if known.
    pub env: Option<String>,
    /// Which rows segment starts count.
    pub index_space: IndexSpace,
    /// Distinct segments; pairs refer to them by position.
    pub segments: Vec<Segment>,
    /// Distinct pairs of segments.
    pub pairs: Vec<Pair>,
    /// Annotator groups.
    pub groups: Vec<Group>,
    /// Vote tallies, one per (pair, group, round) at most.
    pub votes: Vec<Votes>,
    /// Free-form metadata (segment length conventions, importer notes), sorted by key.
    #[serde(default)]
    pub metadata: BTreeMap<String, String>,
    #[serde(skip)]
    seg_index: HashMap<Segment, u32>,
    #[serde(skip)]
    pair_index: HashMap<(u32, u32), u32>,
    #[serde(skip)]
    vote_index: HashMap<(u32, u16, u16), usize>,
    /// Votes per pair over every group and round (first + second + tie).
    #[serde(skip)]
    pair_totals: Vec<u64>,
}

/// Errors building, merging or loading preference sets.
#[derive(Debug, thiserror::Error)]
pub enum PrefError {
    /// Two groups with the same name.
    #[error("group `{0}` already exists in this preference set; give the imported labels another group name")]
    DuplicateGroup(String),
    /// Undoing a vote that is not there.
    #[error("pair {pair} has no such vote of group {group} in round {round} to take back")]
    NoVote {
        /// Pair id.
        pair: u32,
        /// Group id.
        group: u16,
        /// Round.
        round: u16,
    },
    /// Sets with different index spaces cannot be merged.
    #[error("cannot merge a {other} preference set into a {this} one: their segment starts count different rows")]
    IndexSpace {
        /// This set's space.
        this: &'static str,
        /// The other set's space.
        other: &'static str,
    },
    /// A vote names a group that does not exist.
    #[error("no group with index {0}")]
    NoGroup(u16),
    /// Too many groups or pairs for the on-disk widths.
    #[error("too many {0} for one preference set")]
    TooMany(&'static str),
    /// A pair of a segment with itself says nothing about preferences.
    #[error("segment {start}+{len} is compared with itself; a pair needs two different segments")]
    SelfPair {
        /// First row of the segment.
        start: u64,
        /// Its length.
        len: u32,
    },
    /// A segment without steps.
    #[error("a segment starting at row {start} has length 0; segments need at least one step")]
    EmptySegment {
        /// First row of the segment.
        start: u64,
    },
    /// More votes on one pair than [`MAX_PAIR_VOTES`].
    #[error(
        "pair {pair} would hold {total} votes, more than the {MAX_PAIR_VOTES} one pair may hold"
    )]
    TooManyVotes {
        /// Pair id.
        pair: u32,
        /// Its votes after the change.
        total: u64,
    },
}

impl PreferenceSet {
    /// An empty set over `index_space`.
    pub fn new(env: Option<String>, index_space: IndexSpace) -> Self {
        PreferenceSet {
            format: PREFSET_FORMAT.into(),
            version: PREFSET_VERSION,
            env,
            index_space,
            segments: Vec::new(),
            pairs: Vec::new(),
            groups: Vec::new(),
            votes: Vec::new(),
            metadata: BTreeMap::new(),
            seg_index: HashMap::new(),
            pair_index: HashMap::new(),
            vote_index: HashMap::new(),
            pair_totals: Vec::new(),
        }
    }

    /// Adds a group and returns its index.
    pub fn add_group(&mut self, group: Group) -> Result<u16, PrefError> {
        if self.groups.iter().any(|g| g.name == group.name) {
            return Err(PrefError::DuplicateGroup(group.name));
        }
        let id = u16::try_from(self.groups.len()).map_err(|_| PrefError::TooMany("groups"))?;
        self.groups.push(group);
        Ok(id)
    }

    /// Index of the group called `name`.
    pub fn group_id(&self, name: &str) -> Option<u16> {
        self.groups
            .iter()
            .position(|g| g.name == name)
            .map(|i| i as u16)
    }

    fn segment_id(&mut self, s: Segment) -> Result<u32, PrefError> {
        if let Some(&id) = self.seg_index.get(&s) {
            return Ok(id);
        }
        let id = u32::try_from(self.segments.len()).map_err(|_| PrefError::TooMany("segments"))?;
        self.segments.push(s);
        self.seg_index.insert(s, id);
        Ok(id)
    }

    /// Records `n` votes of `group` in `round` on the pair (`first`, `second`).
    ///
    /// The same two segments shown in the other order are the same pair: the vote is
    /// mirrored onto the pair as first stored. Returns the pair's index.
    pub fn add_vote(
        &mut self,
        first: Segment,
        second: Segment,
        group: u16,
        round: u16,
        vote: Vote,
        n: u32,
    ) -> Result<u32, PrefError> {
        if group as usize >= self.groups.len() {
            return Err(PrefError::NoGroup(group));
        }
        for s in [first, second] {
            if s.len == 0 {
                return Err(PrefError::EmptySegment { start: s.start });
            }
        }
        if first == second {
            return Err(PrefError::SelfPair {
                start: first.start,
                len: first.len,
            });
        }
        // Checked before anything changes, so a refused vote leaves the set as it was.
        let known = |s: &Segment| self.seg_index.get(s).copied();
        if let (Some(a), Some(b)) = (known(&first), known(&second)) {
            let p = self
                .pair_index
                .get(&(a, b))
                .or_else(|| self.pair_index.get(&(b, a)));
            if let Some(&p) = p {
                let total = self.pair_votes(p) + n as u64;
                if total > MAX_PAIR_VOTES {
                    return Err(PrefError::TooManyVotes { pair: p, total });
                }
            }
        }
        let a = self.segment_id(first)?;
        let b = self.segment_id(second)?;
        let (pair, vote) = if let Some(&p) = self.pair_index.get(&(a, b)) {
            (p, vote)
        } else if let Some(&p) = self.pair_index.get(&(b, a)) {
            (p, vote.swapped())
        } else {
            let p = u32::try_from(self.pairs.len()).map_err(|_| PrefError::TooMany("pairs"))?;
            self.pairs.push(Pair { a, b });
            self.pair_index.insert((a, b), p);
            self.pair_totals.resize(self.pairs.len(), 0);
            (p, vote)
        };
        let slot = match self.vote_index.get(&(pair, group, round)) {
            Some(&i) => i,
            None => {
                self.votes.push(Votes {
                    pair,
                    group,
                    round,
                    first: 0,
                    second: 0,
                    tie: 0,
                });
                self.vote_index
                    .insert((pair, group, round), self.votes.len() - 1);
                self.votes.len() - 1
            }
        };
        let v = &mut self.votes[slot];
        match vote {
            Vote::First => v.first += n,
            Vote::Second => v.second += n,
            Vote::Tie => v.tie += n,
        }
        if let Some(t) = self.pair_totals.get_mut(pair as usize) {
            *t += n as u64;
        }
        Ok(pair)
    }

    /// All votes on pair `p` over every group and round, in `u64` (never overflows: each
    /// tally is a `u32` and a set holds fewer than 2³² tallies).
    pub fn pair_votes(&self, p: u32) -> u64 {
        match self.pair_totals.get(p as usize) {
            Some(&t) => t,
            None => self
                .votes
                .iter()
                .filter(|v| v.pair == p)
                .map(|v| v.first as u64 + v.second as u64 + v.tie as u64)
                .sum(),
        }
    }

    /// Takes back `n` votes of `group` in `round` on pair `pair` (as stored: `First` means
    /// the pair's first segment). A tally that reaches zero is removed. Undoing a vote the
    /// set does not hold is an error and changes nothing.
    pub fn remove_vote(
        &mut self,
        pair: u32,
        group: u16,
        round: u16,
        vote: Vote,
        n: u32,
    ) -> Result<(), PrefError> {
        let Some(&slot) = self.vote_index.get(&(pair, group, round)) else {
            return Err(PrefError::NoVote { pair, group, round });
        };
        let v = &mut self.votes[slot];
        let c = match vote {
            Vote::First => &mut v.first,
            Vote::Second => &mut v.second,
            Vote::Tie => &mut v.tie,
        };
        if *c < n {
            return Err(PrefError::NoVote { pair, group, round });
        }
        *c -= n;
        if let Some(t) = self.pair_totals.get_mut(pair as usize) {
            *t -= n as u64;
        }
        if v.first + v.second + v.tie == 0 {
            self.votes.remove(slot);
            self.reindex();
        }
        Ok(())
    }

    /// The tally of `group` in `round` on `pair`, if any.
    pub fn votes_of(&self, pair: u32, group: u16, round: u16) -> Option<&Votes> {
        self.vote_index
            .get(&(pair, group, round))
            .map(|&i| &self.votes[i])
    }

    /// A set holding only the pairs `pairs` (with their segments and votes, renumbered in
    /// the given order), all groups and the metadata. Used to report on a selection.
    pub fn subset(&self, pairs: &[u32]) -> PreferenceSet {
        let mut out = PreferenceSet::new(self.env.clone(), self.index_space);
        out.groups = self.groups.clone();
        out.metadata = self.metadata.clone();
        let mut by_pair: HashMap<u32, Vec<&Votes>> = HashMap::new();
        for v in &self.votes {
            by_pair.entry(v.pair).or_default().push(v);
        }
        for &p in pairs {
            let Some(pair) = self.pairs.get(p as usize) else {
                continue;
            };
            let (sa, sb) = (
                self.segments[pair.a as usize],
                self.segments[pair.b as usize],
            );
            // Segments and pairs through the same index as `add_vote`, votes copied whole.
            let a = out
                .segment_id(sa)
                .expect("fewer segments than the source set");
            let b = out
                .segment_id(sb)
                .expect("fewer segments than the source set");
            if out.pair_index.contains_key(&(a, b)) {
                continue;
            }
            let np = out.pairs.len() as u32;
            out.pairs.push(Pair { a, b });
            out.pair_index.insert((a, b), np);
            for v in by_pair.get(&p).into_iter().flatten() {
                out.votes.push(Votes { pair: np, ..**v });
            }
        }
        out.reindex();
        out
    }

    /// The two segments of pair `p`.
    pub fn pair_segments(&self, p: u32) -> (Segment, Segment) {
        let pair = self.pairs[p as usize];
        (
            self.segments[pair.a as usize],
            self.segments[pair.b as usize],
        )
    }

    /// Totals over all votes, or over one group's.
    pub fn tally(&self, group: Option<u16>) -> Tally {
        let mut t = Tally::default();
        for v in self
            .votes
            .iter()
            .filter(|v| group.is_none_or(|g| v.group == g))
        {
            t.first += v.first as u64;
            t.second += v.second as u64;
            t.tie += v.tie as u64;
        }
        t
    }

    /// Rounds present, sorted.
    pub fn rounds(&self) -> Vec<u16> {
        let mut r: Vec<u16> = self.votes.iter().map(|v| v.round).collect();
        r.sort_unstable();
        r.dedup();
        r
    }

    /// Distinct segment lengths, sorted.
    pub fn segment_lengths(&self) -> Vec<u32> {
        let mut l: Vec<u32> = self.segments.iter().map(|s| s.len).collect();
        l.sort_unstable();
        l.dedup();
        l
    }

    /// Merges `other` into `self`: its groups are added (names must not clash) and pairs
    /// over the same two segments become one pair, so groups can be compared where their
    /// pairs coincide. Returns how many of `other`'s pairs already existed here.
    pub fn merge(&mut self, other: &PreferenceSet) -> Result<usize, PrefError> {
        if other.index_space != self.index_space {
            return Err(PrefError::IndexSpace {
                this: self.index_space.as_str(),
                other: other.index_space.as_str(),
            });
        }
        let mut gmap = Vec::new();
        for g in &other.groups {
            gmap.push(self.add_group(g.clone())?);
        }
        let before: std::collections::HashSet<u32> = (0..self.pairs.len() as u32).collect();
        let mut shared = std::collections::HashSet::new();
        for v in &other.votes {
            let (a, b) = other.pair_segments(v.pair);
            let g = gmap[v.group as usize];
            let mut p = 0;
            for (vote, n) in [
                (Vote::First, v.first),
                (Vote::Second, v.second),
                (Vote::Tie, v.tie),
            ] {
                if n > 0 {
                    p = self.add_vote(a, b, g, v.round, vote, n)?;
                }
            }
            if before.contains(&p) {
                shared.insert(v.pair);
            }
        }
        for (k, val) in &other.metadata {
            self.metadata
                .entry(k.clone())
                .or_insert_with(|| val.clone());
        }
        Ok(shared.len())
    }

    /// Rebuilds the lookup tables after the public fields were set directly (a reader
    /// deserialising a set calls it).
    pub(crate) fn reindex(&mut self) {
        self.seg_index = self
            .segments
            .iter()
            .enumerate()
            .map(|(i, s)| (*s, i as u32))
            .collect();
        self.pair_index = self
            .pairs
            .iter()
            .enumerate()
            .map(|(i, p)| ((p.a, p.b), i as u32))
            .collect();
        self.vote_index = self
            .votes
            .iter()
            .enumerate()
            .map(|(i, v)| ((v.pair, v.group, v.round), i))
            .collect();
        self.pair_totals = vec![0; self.pairs.len()];
        for v in &self.votes {
            if let Some(t) = self.pair_totals.get_mut(v.pair as usize) {
                *t += v.first as u64 + v.second as u64 + v.tie as u64;
            }
        }
    }
}
