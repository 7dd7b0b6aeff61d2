//! The structural rules of preference sets, enforced where sets are built (`add_vote`) and
//! where they are read (label imports), and arithmetic on vote counts that cannot overflow.

use std::path::Path;

use uapa_core::data::prefs::{
    GroupKind, IndexSpace, PrefError, PreferenceSet, Segment, Vote, MAX_PAIR_VOTES,
};
use uapa_core::diagnostics::{self, options::Options};
use uapa_core::io::labels::{self, SELF_PAIRS_KEY};

mod common;

fn set_with_group() -> PreferenceSet {
    let mut s = PreferenceSet::new(None, IndexSpace::Raw);
    s.add_group(common::group("g", GroupKind::Human)).unwrap();
    s
}

fn seg(start: u64, len: u32) -> Segment {
    Segment { start, len }
}

#[test]
fn add_vote_refuses_self_pairs_empty_segments_and_overflow_and_changes_nothing() {
    let mut s = set_with_group();
    s.add_vote(seg(0, 5), seg(10, 5), 0, 0, Vote::First, 3)
        .unwrap();
    let before = s.clone();
    assert!(matches!(
        s.add_vote(seg(20, 5), seg(20, 5), 0, 0, Vote::First, 1),
        Err(PrefError::SelfPair { start: 20, len: 5 })
    ));
    assert!(matches!(
        s.add_vote(seg(20, 0), seg(30, 5), 0, 0, Vote::First, 1),
        Err(PrefError::EmptySegment { start: 20 })
    ));
    // u32::MAX − 3 more fit exactly; one more does not, in any round, group or direction.
    s.add_vote(seg(10, 5), seg(0, 5), 0, 1, Vote::Tie, u32::MAX - 3)
        .unwrap();
    assert_eq!(s.pair_votes(0), MAX_PAIR_VOTES);
    let full = s.clone();
    let e = s
        .add_vote(seg(0, 5), seg(10, 5), 0, 2, Vote::Second, 1)
        .unwrap_err();
    assert!(
        matches!(e, PrefError::TooManyVotes { pair: 0, total } if total == MAX_PAIR_VOTES + 1),
        "{e}"
    );
    assert_eq!(s, full, "a refused vote leaves the set as it was");
    assert_ne!(s, before);
    // Undoing keeps the per-pair total in step.
    s.remove_vote(0, 0, 1, Vote::Tie, 10).unwrap();
    assert_eq!(s.pair_votes(0), MAX_PAIR_VOTES - 10);
    s.add_vote(seg(0, 5), seg(10, 5), 0, 2, Vote::Second, 10)
        .unwrap();
}

#[test]
fn diagnostics_of_the_largest_counts_a_pair_may_hold_do_not_overflow() {
    // `uapa diagnose` panicked on a file with larger counts (u32 per-pair sums); such files
    // are now refused when read (tests/tests/bad_input.rs), and this is the most a set may hold.
    let mut s = set_with_group();
    s.add_group(common::group("h", GroupKind::Human)).unwrap();
    let half = (MAX_PAIR_VOTES / 2) as u32;
    s.add_vote(seg(0, 5), seg(10, 5), 0, 0, Vote::First, half)
        .unwrap();
    s.add_vote(seg(0, 5), seg(10, 5), 1, 0, Vote::Second, half)
        .unwrap();
    s.add_vote(seg(0, 5), seg(20, 5), 1, 1, Vote::First, u32::MAX)
        .unwrap();
    let r = diagnostics::diagnose(&s, None, &Options::default()).unwrap();
    assert_eq!(
        r.pairs[0].first as u64 + r.pairs[0].second as u64,
        2 * half as u64
    );
    assert_eq!(r.pairs[1].first, u32::MAX);
}

/// Writes a Uni-RLHF label set (pickled int lists, all votes for the second segment) of the
/// pairs (`first[k]`, `second[k]`), `len` in its name; returns the label file.
fn uni_rlhf(dir: &Path, len: u32, first: &[u8], second: &[u8]) -> std::path::PathBuf {
    fn list(xs: &[u8]) -> Vec<u8> {
        let mut b = b"\x80\x04]\x94(".to_vec();
        for &x in xs {
            b.extend_from_slice(&[b'K', x]);
        }
        b.extend_from_slice(b"e.");
        b
    }
    let n = first.len();
    let tail = format!("_domain_mujoco_env_hopper-medium-replay-v2_num_{n}_len_{len}_abc.pkl");
    std::fs::write(dir.join(format!("human_label{tail}")), list(&vec![1; n])).unwrap();
    std::fs::write(dir.join(format!("indices_1{tail}")), list(first)).unwrap();
    std::fs::write(dir.join(format!("indices_2{tail}")), list(second)).unwrap();
    dir.join(format!("human_label{tail}"))
}

#[test]
fn label_imports_leave_out_self_pairs_and_say_so() {
    // One query of the published pen-human-v1 indices compares a segment with itself.
    let dir = tempfile::tempdir().unwrap();
    let p = uni_rlhf(dir.path(), 5, &[0, 7, 20, 30], &[10, 7, 40, 30]);
    let files = labels::detect(&p).unwrap().unwrap();
    let set = labels::import(&files, &Default::default()).unwrap();
    assert_eq!(set.pairs.len(), 2);
    assert_eq!(set.metadata[SELF_PAIRS_KEY], "2 (label positions 1, 3)");
    assert!(set.pairs.iter().all(|p| p.a != p.b));
}

#[test]
fn label_imports_refuse_segments_of_length_zero() {
    let dir = tempfile::tempdir().unwrap();
    let p = uni_rlhf(dir.path(), 0, &[0, 20], &[10, 40]);
    let files = labels::detect(&p).unwrap().unwrap();
    let e = labels::import(&files, &Default::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("length 0") && e.contains("human_label_"), "{e}");
    let p = uni_rlhf(dir.path(), 5, &[0, 20], &[10, 40]);
    let files = labels::detect(&p).unwrap().unwrap();
    let opts = labels::ImportOptions {
        segment_len: Some(0),
        ..Default::default()
    };
    assert!(labels::import(&files, &opts).is_err());
}

#[test]
fn read_errors_say_their_cause_once() {
    use std::error::Error;
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("nope.json");
    let e = PreferenceSet::load(&missing).unwrap_err();
    // The OS error is in the message; no source repeats it in a printed chain.
    assert!(e.source().is_none(), "{e}");
    assert!(e.to_string().contains("nope.json"), "{e}");
}
