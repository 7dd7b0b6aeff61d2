//! The vote journal of labelling sessions: votes are appended, every reader sees them, a
//! torn last line is dropped with a note, compaction neither loses nor doubles a vote, and a
//! session killed with SIGKILL while voting leaves a set that loads with every vote it gave.

use std::path::Path;

use uapa_core::data::prefs::{GroupKind, IndexSpace, PreferenceSet, Segment, Vote};
use uapa_core::io::journal::{self, APPLIED_KEY};
use uapa_core::labels::session::LabelSession;

mod common;

/// 50 pairs with one vote each by group "crowd".
fn base() -> PreferenceSet {
    let mut s = PreferenceSet::new(Some("hopper".into()), IndexSpace::Raw);
    s.add_group(common::group("crowd", GroupKind::Human))
        .unwrap();
    let seg = |i: u64| Segment {
        start: i * 10,
        len: 10,
    };
    for i in 0..50 {
        s.add_vote(seg(i), seg(i + 1), 0, 0, Vote::First, 1)
            .unwrap();
    }
    s
}

fn my_votes(s: &PreferenceSet) -> u64 {
    let Some(g) = s.group_id("me") else { return 0 };
    s.votes
        .iter()
        .filter(|v| v.group == g)
        .map(|v| (v.first + v.second + v.tie) as u64)
        .sum()
}

fn session(path: &Path, n: u32) -> LabelSession {
    let set = PreferenceSet::load(path).unwrap();
    LabelSession::open(path, set, "me", 1, (0..n).collect()).unwrap()
}

#[test]
fn votes_are_appended_seen_by_readers_and_folded_in_at_the_end() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join("set.json");
    base().save(&p).unwrap();
    let mut ls = session(&p, 10);
    ls.vote(Vote::First).unwrap();
    let after_first = std::fs::read(&p).unwrap();
    for v in [Vote::Second, Vote::Tie, Vote::First] {
        ls.vote(v).unwrap();
    }
    ls.undo().unwrap();
    // Only the journal grew; any reader sees the votes given.
    assert_eq!(std::fs::read(&p).unwrap(), after_first);
    let lines = std::fs::read_to_string(journal::path_of(&p)).unwrap();
    assert_eq!(lines.lines().count(), 5);
    assert_eq!(my_votes(&PreferenceSet::load(&p).unwrap()), 3);
    let set = ls.finish().unwrap();
    assert!(!journal::path_of(&p).exists());
    let back = PreferenceSet::load(&p).unwrap();
    assert_eq!(my_votes(&back), 3);
    assert_eq!(back.votes, set.votes);
    assert!(back.metadata[APPLIED_KEY].ends_with(" 5"));
}

#[test]
fn a_torn_last_line_is_dropped_and_said() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join("set.json");
    base().save(&p).unwrap();
    let mut ls = session(&p, 10);
    ls.vote(Vote::First).unwrap();
    ls.vote(Vote::Second).unwrap();
    drop(ls); // the terminal died: no finish
    use std::io::Write;
    let mut f = std::fs::OpenOptions::new()
        .append(true)
        .open(journal::path_of(&p))
        .unwrap();
    f.write_all(br#"{"v":1,"session":"x","seq":3,"op":"vo"#)
        .unwrap();
    drop(f);
    assert_eq!(my_votes(&PreferenceSet::load(&p).unwrap()), 2);
    let ls = session(&p, 10);
    let notes = ls.notes().join("; ");
    assert!(
        notes.contains("cut off") && notes.contains("37 bytes"),
        "{notes}"
    );
    assert!(!journal::path_of(&p).exists(), "folded in at open");
    assert_eq!(my_votes(ls.set()), 2);
    assert_eq!(ls.current(), Some(2), "answered pairs are not asked again");
    assert_eq!(my_votes(&PreferenceSet::load(&p).unwrap()), 2);
}

#[test]
fn a_crash_between_writing_the_set_and_removing_the_journal_doubles_nothing() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join("set.json");
    base().save(&p).unwrap();
    let mut ls = session(&p, 10);
    for _ in 0..3 {
        ls.vote(Vote::Tie).unwrap();
    }
    let j = std::fs::read(journal::path_of(&p)).unwrap();
    ls.finish().unwrap();
    // As if the process died after the set was written but before the journal was removed.
    std::fs::write(journal::path_of(&p), &j).unwrap();
    assert_eq!(my_votes(&PreferenceSet::load(&p).unwrap()), 3);
    let ls = session(&p, 10);
    assert_eq!(my_votes(ls.set()), 3);
    assert_eq!(my_votes(&ls.finish().unwrap()), 3);
}

#[test]
fn a_damaged_journal_line_is_named() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join("set.json");
    base().save(&p).unwrap();
    std::fs::write(journal::path_of(&p), b"{\"v\":1}\nnot json\n").unwrap();
    let e = PreferenceSet::load(&p).unwrap_err().to_string();
    assert!(
        e.contains("set.json.votes.jsonl") && e.contains("line 1"),
        "{e}"
    );
}

#[test]
fn votes_into_a_new_file_survive_without_finish() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join("new.json");
    let mut ls = LabelSession::open(&p, base(), "me", 0, vec![3, 4]).unwrap();
    ls.vote(Vote::Second).unwrap();
    drop(ls);
    let ls = LabelSession::open(&p, PreferenceSet::load(&p).unwrap(), "me", 0, vec![3, 4]).unwrap();
    assert_eq!(my_votes(ls.set()), 1);
    assert_eq!(ls.current(), Some(4));
}

/// The child of [`a_session_killed_while_voting_loses_no_vote`]: votes until killed.
#[test]
#[ignore = "run by a_session_killed_while_voting_loses_no_vote as its child process"]
fn voting_child() {
    let Some(p) = std::env::var_os("UAPA_JOURNAL_CHILD") else {
        return;
    };
    let p = std::path::PathBuf::from(p);
    let mut ls = session(&p, 50);
    loop {
        if ls.vote(Vote::First).is_err() {
            // Queue done: undo and vote again, forever, until killed.
            while ls.undo().unwrap().is_some() {}
        }
    }
}

#[test]
fn a_session_killed_while_voting_loses_no_vote() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join("set.json");
    base().save(&p).unwrap();
    let mut child = std::process::Command::new(std::env::current_exe().unwrap())
        .args(["--exact", "voting_child", "--ignored", "--nocapture"])
        .env("UAPA_JOURNAL_CHILD", &p)
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let jp = journal::path_of(&p);
    let t0 = std::time::Instant::now();
    while std::fs::metadata(&jp).map_or(0, |m| m.len()) < 20_000 {
        assert!(t0.elapsed().as_secs() < 60, "the child wrote no journal");
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    // Whole lines are the votes given; the set as read holds exactly their net count.
    let text = String::from_utf8_lossy(&std::fs::read(&jp).unwrap()).into_owned();
    let whole = &text[..text.rfind('\n').map_or(0, |i| i + 1)];
    let net: i64 = whole
        .lines()
        .map(|l| if l.contains("\"op\":\"vote\"") { 1 } else { -1 })
        .sum();
    let read = PreferenceSet::load(&p).unwrap();
    assert_eq!(my_votes(&read) as i64, net);
    assert!(net > 0);
    let ls = session(&p, 50);
    assert_eq!(my_votes(&ls.finish().unwrap()) as i64, net);
    assert_eq!(my_votes(&PreferenceSet::load(&p).unwrap()) as i64, net);
}
