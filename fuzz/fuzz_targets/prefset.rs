//! Fuzzes the preference-set reader (JSON, rules, vote journal) and what `uapa diagnose`
//! computes from a set that loads. Input: the set's JSON, then (after the separator) its
//! journal `<set>.votes.jsonl`. A set that loads must save and load back equal.
#![no_main]

mod common;

use uapa_core::diagnostics::{diagnose, Options};
use uapa_core::io::journal;
use uapa_core::PreferenceSet;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let parts = common::split(data, 2);
    let set_path = common::file("set.json", parts[0]);
    let journal_path = journal::path_of(&set_path);
    if parts[1].is_empty() {
        let _ = std::fs::remove_file(&journal_path);
    } else {
        std::fs::write(&journal_path, parts[1]).expect("scratch write");
    }
    let Ok(set) = PreferenceSet::load(&set_path) else {
        return;
    };
    let _ = diagnose(&set, None, &Options::default());
    let again = common::scratch().join("again.json");
    set.save(&again).expect("a loaded set saves");
    let back = PreferenceSet::load(&again).expect("a saved set loads");
    assert!(back == set, "a set changed in a save/load round trip");
});
