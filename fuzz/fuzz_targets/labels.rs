//! Fuzzes the label importer (Uni-RLHF crowd and scripted, Preference Transformer) through
//! the files it reads: the first byte picks the format, the rest is the label file, the
//! first index file and the second, between separators.
#![no_main]

mod common;

use uapa_core::io::labels::{check_range, import, ImportOptions, LabelFiles, LabelFormat};

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let Some((&pick, rest)) = data.split_first() else {
        return;
    };
    let format = match pick % 3 {
        0 => LabelFormat::UniRlhfHuman,
        1 => LabelFormat::UniRlhfScripted,
        _ => LabelFormat::PreferenceTransformer,
    };
    let parts = common::split(rest, 3);
    let files = LabelFiles {
        format,
        labels: common::file("labels.pkl", parts[0]),
        indices_1: common::file("indices_1.pkl", parts[1]),
        indices_2: common::file("indices_2.pkl", parts[2]),
        env: Some("hopper-medium-replay-v2".into()),
        segment_len: 1 + (pick as u32 >> 2) % 64,
        num_queries: None,
    };
    let opts = ImportOptions::default();
    if let Ok(set) = import(&files, &opts) {
        for rows in [0, 100, 1_000_000, u64::MAX] {
            let _ = check_range(&files, &opts, rows);
            let _ = set.check_range(rows, &files.labels);
        }
    }
});
