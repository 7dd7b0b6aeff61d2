//! Round trips through the project's own writers, in every layout variant the readers
//! accept, and the errors bad inputs must produce (never a panic).

mod common;

use std::collections::BTreeMap;
use std::path::Path;

use uapa_core::data::prefs::{Group, GroupKind, IndexSpace, PreferenceSet, Segment, Vote};
use uapa_core::data::store::{EpisodeEnd, Matrix};
use uapa_core::io::d4rl::{self, FlagType, WriteOptions};
use uapa_core::io::inspect::{self, Detected};
use uapa_core::io::robomimic::{self, Variant};
use uapa_core::io::ReadError;

fn variants() -> Vec<WriteOptions> {
    let base = WriteOptions::default();
    vec![
        base.clone(),
        WriteOptions {
            float64: true,
            ..base.clone()
        },
        WriteOptions {
            flags: FlagType::U8,
            column_2d: true,
            ..base.clone()
        },
        WriteOptions {
            flags: FlagType::F32,
            gzip: Some(4),
            next_observations: true,
            ..base.clone()
        },
        WriteOptions {
            float64: true,
            gzip: Some(9),
            column_2d: true,
            flags: FlagType::U8,
            ..base
        },
    ]
}

#[test]
fn d4rl_round_trip_in_every_layout_variant() {
    let dir = tempfile::tempdir().unwrap();
    let store = common::synthetic_store(&[5, 3, 4], 3, 2, "partial");
    for (i, opts) in variants().iter().enumerate() {
        let p = dir.path().join(format!("v{i}.hdf5"));
        d4rl::write(&p, &store, opts).unwrap();
        assert_eq!(inspect::detect(&p).unwrap(), Detected::D4rl);
        let got = d4rl::read(&p, &Default::default()).unwrap();
        assert_eq!(
            got.observations, store.observations,
            "variant {i}: {opts:?}"
        );
        assert_eq!(got.actions, store.actions, "variant {i}");
        assert_eq!(got.rewards, store.rewards, "variant {i}");
        assert_eq!(got.terminals, store.terminals, "variant {i}");
        assert_eq!(got.timeouts, store.timeouts, "variant {i}");
        assert_eq!(got.episodes, store.episodes, "variant {i}");
        assert_eq!(got.next_observations.is_some(), opts.next_observations);
    }
}

#[test]
fn gzip_variant_is_really_compressed() {
    let dir = tempfile::tempdir().unwrap();
    let store = common::synthetic_store(&[400, 600], 4, 2, "timeout");
    let plain = dir.path().join("plain.hdf5");
    let gz = dir.path().join("gz.hdf5");
    d4rl::write(&plain, &store, &WriteOptions::default()).unwrap();
    d4rl::write(
        &gz,
        &store,
        &WriteOptions {
            gzip: Some(9),
            ..Default::default()
        },
    )
    .unwrap();
    let f = uapa_core::io::h5::open(&gz).unwrap();
    let filters = f.dataset("observations").unwrap().filters();
    assert!(
        filters
            .iter()
            .any(|x| matches!(x, hdf5::filters::Filter::Deflate(_))),
        "{filters:?}"
    );
    assert_eq!(
        d4rl::read(&gz, &Default::default()).unwrap().observations,
        store.observations
    );
}

#[test]
fn trailing_partial_episode_is_kept_and_flagged() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("t.hdf5");
    let store = common::synthetic_store(&[4, 6, 2], 2, 1, "partial");
    d4rl::write(&p, &store, &WriteOptions::default()).unwrap();
    let got = d4rl::read(&p, &Default::default()).unwrap();
    let ends: Vec<EpisodeEnd> = got.episodes.iter().map(|e| e.end).collect();
    assert_eq!(
        ends,
        [
            EpisodeEnd::Terminal,
            EpisodeEnd::Timeout,
            EpisodeEnd::Partial
        ]
    );
    let inspect::Summary::Dataset(s) = inspect::inspect(&p).unwrap() else {
        panic!()
    };
    assert!(s.trailing_partial);
    assert_eq!(s.episodes, 3);
    assert_eq!(s.transitions, 12);
}

#[test]
fn qlearning_index_space_drops_last_row_and_timeouts() {
    // Episodes of 4 (terminal), 6 (timeout at row 9), 2 (partial, rows 10–11).
    let store = common::synthetic_store(&[4, 6, 2], 2, 1, "partial");
    let q = store.qlearning_rows();
    let want: Vec<usize> = (0..11).filter(|&r| r != 9).collect();
    assert_eq!(q, want);
}

#[test]
fn missing_timeouts_are_synthesised_like_d4rl_v0() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("v0.hdf5");
    // One long episode of 7 rows, no flags at all, max 3 steps: time-outs at rows 2 and 5.
    let mut store = common::synthetic_store(&[7], 2, 1, "partial");
    store.timeouts = vec![false; 7];
    d4rl::write(
        &p,
        &store,
        &WriteOptions {
            omit_timeouts: true,
            ..Default::default()
        },
    )
    .unwrap();
    let got = d4rl::read(
        &p,
        &d4rl::ReadOptions {
            max_episode_steps: 3,
        },
    )
    .unwrap();
    assert_eq!(
        got.timeouts,
        [false, false, true, false, false, true, false]
    );
    assert!(got.metadata["uapa/timeouts"].contains("synthesised"));
}

#[test]
fn robomimic_dataset_round_trip_with_masks_and_numeric_demo_order() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("rm.hdf5");
    // 12 demos so that demo_10 and demo_11 sort after demo_2 only numerically.
    let lens: Vec<usize> = (0..12).map(|i| 3 + i % 4).collect();
    let mut store = common::synthetic_store(&lens, 5, 3, "terminal");
    store.obs_keys = vec![("object".into(), 3), ("robot0_eef_pos".into(), 2)];
    store.states = Some(
        Matrix::new(
            store.len(),
            2,
            (0..store.len() * 2).map(|x| x as f64).collect(),
        )
        .unwrap(),
    );
    let mut masks = BTreeMap::new();
    masks.insert(
        "train".to_string(),
        (0..10).map(|i| format!("demo_{i}")).collect::<Vec<_>>(),
    );
    masks.insert(
        "valid".to_string(),
        vec!["demo_10".into(), "demo_11".into()],
    );
    let args = serde_json::json!({"env_name": "Lift", "type": 1, "env_kwargs": {}});
    robomimic::write(
        &p,
        &store,
        &robomimic::WriteOptions {
            obs: true,
            masks,
            env_args: Some(args),
            uapa_demos: None,
        },
    )
    .unwrap();
    // robomimic's own files store these counts as int64, and its SequenceDataset's index
    // arithmetic wraps on uint64 (`negative dimensions are not allowed`).
    {
        use hdf5::types::{IntSize, TypeDescriptor};
        let f = uapa_core::io::h5::open(&p).unwrap();
        let dtype = |loc: &hdf5::Location, name: &str| {
            loc.attr(name)
                .unwrap()
                .dtype()
                .unwrap()
                .to_descriptor()
                .unwrap()
        };
        let data = f.group("data").unwrap();
        assert_eq!(dtype(&data, "total"), TypeDescriptor::Integer(IntSize::U8));
        for i in [0, 11] {
            let g = data.group(&format!("demo_{i}")).unwrap();
            assert_eq!(
                dtype(&g, "num_samples"),
                TypeDescriptor::Integer(IntSize::U8)
            );
        }
    }

    let got = robomimic::read(&p, &Default::default()).unwrap();
    assert_eq!(got.variant, Variant::Dataset);
    assert_eq!(got.env_name.as_deref(), Some("Lift"));
    let names: Vec<String> = got
        .store
        .episodes
        .iter()
        .map(|e| e.name.clone().unwrap())
        .collect();
    let want: Vec<String> = (0..12).map(|i| format!("demo_{i}")).collect();
    assert_eq!(names, want);
    assert_eq!(got.store.observations, store.observations);
    assert_eq!(got.store.actions, store.actions);
    assert_eq!(got.store.rewards, store.rewards);
    assert_eq!(got.store.states, store.states);
    assert_eq!(got.store.obs_keys, store.obs_keys);
    assert_eq!(got.masks["valid"], ["demo_10", "demo_11"]);

    let valid = robomimic::read(
        &p,
        &robomimic::ReadOptions {
            filter_key: Some("valid".into()),
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(valid.store.episodes.len(), 2);
    assert_eq!(valid.store.len(), lens[10] + lens[11]);
}

#[test]
fn robomimic_rollout_without_obs() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("rollout.hdf5");
    let mut store = common::synthetic_store(&[6, 4], 0, 7, "partial");
    // run_trained_agent.py writes dones all false.
    store.terminals = vec![false; 10];
    store.timeouts = vec![false; 10];
    store.episodes = uapa_core::TrajectoryStore::episodes_from_flags(
        &[false; 10],
        &[false; 10],
        store.rewards.as_deref(),
    );
    // A rollout of two episodes has one flagless run; split it as the writer would see it.
    store.episodes = vec![
        uapa_core::data::store::Episode {
            start: 0,
            len: 6,
            ret: None,
            end: EpisodeEnd::Partial,
            name: None,
        },
        uapa_core::data::store::Episode {
            start: 6,
            len: 4,
            ret: None,
            end: EpisodeEnd::Partial,
            name: None,
        },
    ];
    robomimic::write(
        &p,
        &store,
        &robomimic::WriteOptions {
            env_args: Some(serde_json::json!({"env_name": "PickPlaceCan"})),
            ..Default::default()
        },
    )
    .unwrap();
    let got = robomimic::read(&p, &Default::default()).unwrap();
    assert_eq!(got.variant, Variant::Rollout);
    assert_eq!(got.store.obs_dim(), 0);
    assert_eq!(got.store.episodes.len(), 2);
    let r = store.rewards.as_ref().unwrap();
    let want: f64 = r[..6].iter().map(|&x| x as f64).sum();
    assert_eq!(got.store.episodes[0].ret, Some(want));
}

// ---------------------------------------------------------------- bad inputs

fn err_text(e: ReadError) -> String {
    e.to_string()
}

#[test]
fn empty_file() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("empty.hdf5");
    std::fs::write(&p, b"").unwrap();
    let e = d4rl::read(&p, &Default::default()).unwrap_err();
    assert!(matches!(e, ReadError::Empty { .. }), "{e}");
    assert!(err_text(e).contains("empty.hdf5"));
    assert!(matches!(inspect::detect(&p), Err(ReadError::Empty { .. })));
}

#[test]
fn not_hdf5() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("page.hdf5");
    std::fs::write(&p, b"<html>404 not found</html>").unwrap();
    let e = d4rl::read(&p, &Default::default()).unwrap_err();
    let t = err_text(e);
    assert!(
        t.contains("not an HDF5 file") && t.contains("page.hdf5"),
        "{t}"
    );
    assert!(inspect::detect(&p).is_err());
}

#[test]
fn truncated_hdf5() {
    let dir = tempfile::tempdir().unwrap();
    let good = dir.path().join("good.hdf5");
    let store = common::synthetic_store(&[300, 200], 8, 4, "timeout");
    d4rl::write(&good, &store, &WriteOptions::default()).unwrap();
    let bytes = std::fs::read(&good).unwrap();
    for frac in [2, 3, 10] {
        let p = dir.path().join(format!("cut{frac}.hdf5"));
        std::fs::write(&p, &bytes[..bytes.len() / frac]).unwrap();
        let e = d4rl::read(&p, &Default::default()).unwrap_err();
        let t = err_text(e);
        assert!(t.contains(&format!("cut{frac}.hdf5")), "{t}");
    }
}

#[test]
fn missing_key_lists_what_is_there() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("nokey.hdf5");
    let f = hdf5::File::create(&p).unwrap();
    f.new_dataset_builder()
        .with_data(&[1.0f32, 2.0])
        .create("actions")
        .unwrap();
    f.close().unwrap();
    let e = d4rl::read(&p, &Default::default()).unwrap_err();
    match &e {
        ReadError::MissingKey { key, found, .. } => {
            assert_eq!(key, "observations");
            assert_eq!(found.as_deref(), Some("actions"));
        }
        other => panic!("{other}"),
    }
}

fn write_raw_d4rl(p: &Path, obs: &[f32], n_act: usize, flags_as_text: bool) {
    let f = hdf5::File::create(p).unwrap();
    let n = obs.len() / 2;
    f.new_dataset_builder()
        .with_data(ndarray::ArrayView2::from_shape((n, 2), obs).unwrap())
        .create("observations")
        .unwrap();
    let act = vec![0.0f32; n_act];
    f.new_dataset_builder()
        .with_data(ndarray::ArrayView2::from_shape((n_act, 1), &act).unwrap())
        .create("actions")
        .unwrap();
    f.new_dataset_builder()
        .with_data(&vec![0.0f32; n])
        .create("rewards")
        .unwrap();
    if flags_as_text {
        let s: Vec<hdf5::types::VarLenUnicode> = (0..n).map(|_| "no".parse().unwrap()).collect();
        f.new_dataset_builder()
            .with_data(&s)
            .create("terminals")
            .unwrap();
    } else {
        f.new_dataset_builder()
            .with_data(&vec![false; n])
            .create("terminals")
            .unwrap();
    }
    f.close().unwrap();
}

#[test]
fn wrong_dtype_names_key_expected_and_found() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("dtype.hdf5");
    write_raw_d4rl(&p, &[0.0; 8], 4, true);
    let e = d4rl::read(&p, &Default::default()).unwrap_err();
    match &e {
        ReadError::Dtype {
            key,
            expected,
            found,
            ..
        } => {
            assert_eq!(key, "terminals");
            assert!(expected.contains("bool"), "{expected}");
            assert!(found.contains("str"), "{found}");
        }
        other => panic!("{other}"),
    }
    // Integer observations are refused too.
    let p2 = dir.path().join("intobs.hdf5");
    let f = hdf5::File::create(&p2).unwrap();
    f.new_dataset_builder()
        .with_data(ndarray::ArrayView2::from_shape((2, 1), &[1i32, 2]).unwrap())
        .create("actions")
        .unwrap();
    f.close().unwrap();
    let e = d4rl::read(&p2, &Default::default()).unwrap_err();
    assert!(
        matches!(&e, ReadError::Dtype { found, .. } if found == "int32"),
        "{e}"
    );
}

#[test]
fn mismatched_lengths() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("len.hdf5");
    write_raw_d4rl(&p, &[0.0; 8], 3, false); // 4 observations, 3 actions
    let e = d4rl::read(&p, &Default::default()).unwrap_err();
    match &e {
        ReadError::Shape {
            key,
            expected,
            found,
            ..
        } => {
            assert_eq!(key, "observations");
            assert!(expected.contains("N = 3"), "{expected}");
            assert_eq!(found, "(4, 2)");
        }
        other => panic!("{other}"),
    }
}

#[test]
fn flag_values_other_than_zero_one_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("flags.hdf5");
    let f = hdf5::File::create(&p).unwrap();
    f.new_dataset_builder()
        .with_data(ndarray::ArrayView2::from_shape((3, 1), &[0f32; 3]).unwrap())
        .create("observations")
        .unwrap();
    f.new_dataset_builder()
        .with_data(ndarray::ArrayView2::from_shape((3, 1), &[0f32; 3]).unwrap())
        .create("actions")
        .unwrap();
    f.new_dataset_builder()
        .with_data(&[0f32; 3])
        .create("rewards")
        .unwrap();
    f.new_dataset_builder()
        .with_data(&[0u8, 2, 1])
        .create("terminals")
        .unwrap();
    f.close().unwrap();
    let e = d4rl::read(&p, &Default::default()).unwrap_err();
    assert!(
        matches!(&e, ReadError::Value { key, detail, .. } if key == "terminals" && detail.contains("row 1 holds 2")),
        "{e}"
    );
}

/// Writes a Uni-RLHF-named label set (labels + indices) with the given contents.
fn write_uni_labels(dir: &Path, labels: &[u8], idx1: &[u8], idx2: &[u8]) -> std::path::PathBuf {
    let tail = "_domain_mujoco_env_toy-v2_num_3_len_4_0123456789abcdef0123456789abcdef.pkl";
    std::fs::write(dir.join(format!("human_label{tail}")), labels).unwrap();
    std::fs::write(dir.join(format!("indices_1{tail}")), idx1).unwrap();
    std::fs::write(dir.join(format!("indices_2{tail}")), idx2).unwrap();
    dir.to_path_buf()
}

/// `pickle.dumps([a, b, c], protocol=2)` for small non-negative ints (< 256).
fn int_list_pickle(v: &[u8]) -> Vec<u8> {
    let mut b = vec![0x80, 2, b']', b'('];
    for &x in v {
        b.extend_from_slice(&[b'K', x]);
    }
    b.extend_from_slice(b"e.");
    b
}

#[test]
fn label_index_out_of_range_for_the_dataset() {
    let dir = tempfile::tempdir().unwrap();
    // Dataset: 12 rows, qlearning space has 10 (row 9 is a time-out, row 11 is last).
    let store = common::synthetic_store(&[4, 6, 2], 2, 1, "partial");
    let ds = dir.path().join("toy.hdf5");
    d4rl::write(&ds, &store, &WriteOptions::default()).unwrap();
    let ldir = dir.path().join("labels");
    std::fs::create_dir(&ldir).unwrap();
    // -1 in a protocol-2 list pickle is BININT; use labels 0, 1, 0.
    write_uni_labels(
        &ldir,
        &int_list_pickle(&[0, 1, 0]),
        &int_list_pickle(&[0, 2, 6]),
        &int_list_pickle(&[1, 3, 7]),
    );
    let Detected::Labels(files) = inspect::detect(&ldir).unwrap() else {
        panic!()
    };
    assert_eq!(files.segment_len, 4);
    let data = d4rl::read(&ds, &Default::default()).unwrap();
    // indices_2[2] = 7 with length 4 ends at 11 > 10 rows.
    let e = inspect::check_labels(&ldir, &data).unwrap_err();
    match &e {
        ReadError::IndexOutOfRange {
            index,
            end,
            limit,
            space,
            position,
            ..
        } => {
            assert_eq!((*index, *end, *limit, *position), (7, 11, 10, 2));
            assert_eq!(space, "d4rl-qlearning");
        }
        other => panic!("{other}"),
    }
    assert!(
        e.to_string().contains("indices_2_domain_mujoco_env_toy-v2"),
        "{e}"
    );
    // The same check on the imported preference set names its segment instead.
    let set = uapa_core::io::labels::import(&files, &Default::default()).unwrap();
    let pf = dir.path().join("toy.prefs.json");
    set.save(&pf).unwrap();
    let e = inspect::check_labels(&pf, &data).unwrap_err();
    assert!(
        matches!(e, ReadError::IndexOutOfRange { index: 7, .. }),
        "{e}"
    );
}

#[test]
fn pickle_with_forbidden_global_is_refused_with_the_file_named() {
    let dir = tempfile::tempdir().unwrap();
    let evil = b"\x80\x02cposix\nsystem\nX\x05\x00\x00\x00touchR.".to_vec();
    write_uni_labels(
        dir.path(),
        &evil,
        &int_list_pickle(&[0, 1, 2]),
        &int_list_pickle(&[3, 4, 5]),
    );
    let Detected::Labels(files) = inspect::detect(dir.path()).unwrap() else {
        panic!()
    };
    let e = uapa_core::io::labels::import(&files, &Default::default()).unwrap_err();
    let t = e.to_string();
    assert!(t.contains("forbidden global `posix.system`"), "{t}");
    assert!(t.contains("human_label_domain"), "{t}");
}

#[test]
fn pickle_with_unknown_opcode_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let bad = vec![0x80, 4, b']', 0x8f, b'.']; // EMPTY_SET is not allowed
    write_uni_labels(
        dir.path(),
        &int_list_pickle(&[0, 1, 0]),
        &bad,
        &int_list_pickle(&[3, 4, 5]),
    );
    let Detected::Labels(files) = inspect::detect(dir.path()).unwrap() else {
        panic!()
    };
    let e = uapa_core::io::labels::import(&files, &Default::default()).unwrap_err();
    let t = e.to_string();
    assert!(t.contains("EMPTY_SET") && t.contains("indices_1"), "{t}");
}

#[test]
fn labels_outside_zero_one_minus_one_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    write_uni_labels(
        dir.path(),
        &int_list_pickle(&[0, 2, 0]),
        &int_list_pickle(&[0, 1, 2]),
        &int_list_pickle(&[3, 4, 5]),
    );
    let Detected::Labels(files) = inspect::detect(dir.path()).unwrap() else {
        panic!()
    };
    let e = uapa_core::io::labels::import(&files, &Default::default()).unwrap_err();
    assert!(e.to_string().contains("label 2 is not 0, 1 or -1"), "{e}");
}

#[test]
fn label_and_index_counts_must_agree() {
    let dir = tempfile::tempdir().unwrap();
    write_uni_labels(
        dir.path(),
        &int_list_pickle(&[0, 1, 0]),
        &int_list_pickle(&[0, 1]),
        &int_list_pickle(&[3, 4, 5]),
    );
    let Detected::Labels(files) = inspect::detect(dir.path()).unwrap() else {
        panic!()
    };
    let e = uapa_core::io::labels::import(&files, &Default::default()).unwrap_err();
    assert!(
        matches!(&e, ReadError::Shape { found, .. } if found == "(2,)"),
        "{e}"
    );
}

// ---------------------------------------------------------------- preference sets

fn group(name: &str) -> Group {
    Group {
        name: name.into(),
        kind: GroupKind::Simulated,
        sources: vec![],
        note: String::new(),
    }
}

#[test]
fn prefset_votes_per_group_and_round_round_trip() {
    let mut s = PreferenceSet::new(Some("toy".into()), IndexSpace::Raw);
    let a = s.add_group(group("experts")).unwrap();
    let b = s.add_group(group("crowd")).unwrap();
    let seg = |x| Segment { start: x, len: 8 };
    s.add_vote(seg(0), seg(10), a, 0, Vote::First, 3).unwrap();
    s.add_vote(seg(0), seg(10), b, 0, Vote::Second, 2).unwrap();
    // Shown the other way round: the same pair, mirrored.
    let p = s.add_vote(seg(10), seg(0), b, 1, Vote::First, 1).unwrap();
    assert_eq!(p, 0);
    s.add_vote(seg(20), seg(30), a, 1, Vote::Tie, 1).unwrap();
    assert_eq!(s.pairs.len(), 2);
    let t = s.tally(Some(b));
    assert_eq!((t.first, t.second, t.tie), (0, 3, 0));
    assert_eq!(s.rounds(), vec![0, 1]);

    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("s.json");
    s.save(&f).unwrap();
    let back = PreferenceSet::load(&f).unwrap();
    assert_eq!(back, s);
    // Adding to the loaded copy keeps using the same pair ids.
    let mut back = back;
    assert_eq!(
        back.add_vote(seg(20), seg(30), a, 1, Vote::Tie, 1).unwrap(),
        1
    );
}

#[test]
fn prefset_refuses_other_formats_and_future_versions() {
    let dir = tempfile::tempdir().unwrap();
    let s = PreferenceSet::new(None, IndexSpace::Raw);
    let f = dir.path().join("s.json");
    s.save(&f).unwrap();
    let text = std::fs::read_to_string(&f).unwrap();
    std::fs::write(&f, text.replace("\"version\": 1", "\"version\": 99")).unwrap();
    let e = PreferenceSet::load(&f).unwrap_err();
    assert!(e.to_string().contains("version 99"), "{e}");
    std::fs::write(&f, "{\"format\": \"something-else\"}").unwrap();
    assert!(PreferenceSet::load(&f)
        .unwrap_err()
        .to_string()
        .contains("not a uapa preference set"));
    std::fs::write(
        &f,
        "{\"format\": \"uapa.prefset\", \"version\": 1, \"pairs\": [",
    )
    .unwrap();
    assert!(PreferenceSet::load(&f).is_err());
}

#[test]
fn prefset_with_dangling_reference_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let mut s = PreferenceSet::new(None, IndexSpace::Raw);
    let g = s.add_group(group("g")).unwrap();
    s.add_vote(
        Segment { start: 0, len: 2 },
        Segment { start: 4, len: 2 },
        g,
        0,
        Vote::First,
        1,
    )
    .unwrap();
    let f = dir.path().join("s.json");
    s.save(&f).unwrap();
    let mut v: serde_json::Value = serde_json::from_slice(&std::fs::read(&f).unwrap()).unwrap();
    v["pairs"][0]["b"] = serde_json::json!(7);
    std::fs::write(&f, serde_json::to_vec(&v).unwrap()).unwrap();
    let e = PreferenceSet::load(&f).unwrap_err();
    assert!(e.to_string().contains("pairs[0]"), "{e}");
}

#[test]
fn d4rl_infos_and_metadata_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("meta.hdf5");
    let mut store = common::synthetic_store(&[3, 2], 2, 1, "timeout");
    let n = store.len();
    store.states = Some(Matrix::new(n, 5, (0..n * 5).map(|x| x as f64 * 0.5).collect()).unwrap());
    store.metadata.insert("algorithm".into(), "SAC".into());
    store
        .metadata
        .insert("policy/name".into(), "behaviour-42".into());
    d4rl::write(
        &p,
        &store,
        &WriteOptions {
            qpos_dim: Some(3),
            ..Default::default()
        },
    )
    .unwrap();
    let got = d4rl::read(&p, &Default::default()).unwrap();
    assert_eq!(got.states, store.states);
    assert_eq!(got.metadata["uapa/state_layout"], "qpos[3] ++ qvel[2]");
    assert_eq!(got.metadata["metadata/algorithm"], "SAC");
    assert_eq!(got.metadata["metadata/policy.name"], "behaviour-42");
    assert_eq!(got.metadata["infos"], "qpos,qvel");
}

#[test]
fn robomimic_bad_inputs() {
    let dir = tempfile::tempdir().unwrap();
    // No data group at all.
    let p = dir.path().join("nodata.hdf5");
    let f = hdf5::File::create(&p).unwrap();
    f.create_group("something").unwrap();
    f.close().unwrap();
    let e = robomimic::read(&p, &Default::default()).unwrap_err();
    assert!(
        matches!(&e, ReadError::MissingKey { key, .. } if key == "data"),
        "{e}"
    );
    // num_samples disagreeing with the actions.
    let p = dir.path().join("ns.hdf5");
    let f = hdf5::File::create(&p).unwrap();
    let g = f
        .create_group("data")
        .unwrap()
        .create_group("demo_0")
        .unwrap();
    g.new_attr::<u64>()
        .create("num_samples")
        .unwrap()
        .write_scalar(&7u64)
        .unwrap();
    g.new_dataset_builder()
        .with_data(ndarray::ArrayView2::from_shape((3, 2), &[0f64; 6]).unwrap())
        .create("actions")
        .unwrap();
    f.close().unwrap();
    let e = robomimic::read(&p, &Default::default()).unwrap_err();
    assert!(
        e.to_string().contains("data/demo_0@num_samples") && e.to_string().contains("says 7"),
        "{e}"
    );
    // An unknown filter key lists the ones present.
    let store = common::synthetic_store(&[3, 3], 2, 2, "terminal");
    let p = dir.path().join("mask.hdf5");
    let mut masks = BTreeMap::new();
    masks.insert("train".to_string(), vec!["demo_0".to_string()]);
    robomimic::write(
        &p,
        &store,
        &robomimic::WriteOptions {
            masks,
            ..Default::default()
        },
    )
    .unwrap();
    let e = robomimic::read(
        &p,
        &robomimic::ReadOptions {
            filter_key: Some("valid".into()),
            ..Default::default()
        },
    )
    .unwrap_err();
    assert!(
        matches!(&e, ReadError::MissingKey { key, found: Some(f), .. } if key == "mask/valid" && f == "train"),
        "{e}"
    );
}

/// Regression: a child process spawned while this process had an HDF5 file open for
/// writing inherits the descriptor with HDF5's exclusive lock (HDF5 does not set
/// O_CLOEXEC); reading the finished file then failed with EAGAIN ("unable to lock file")
/// until the child exited. Seen in CI between parallel tests.
#[test]
fn reading_ignores_a_lock_held_by_an_inherited_descriptor() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("locked.hdf5");
    let f = hdf5::File::create(&p).unwrap();
    let mut child = std::process::Command::new("sleep")
        .arg("10")
        .spawn()
        .unwrap();
    let m = |n: usize| ndarray::Array2::<f32>::zeros((4, n));
    f.new_dataset_builder()
        .with_data(&m(2))
        .create("observations")
        .unwrap();
    f.new_dataset_builder()
        .with_data(&m(1))
        .create("actions")
        .unwrap();
    f.new_dataset_builder()
        .with_data(&[0f32; 4])
        .create("rewards")
        .unwrap();
    f.new_dataset_builder()
        .with_data(&[false, false, false, true])
        .create("terminals")
        .unwrap();
    f.close().unwrap();
    let r = d4rl::read(&p, &Default::default());
    child.kill().ok();
    child.wait().ok();
    let store = r.unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(store.len(), 4);
}

/// Inputs the robomimic fuzz target found (fuzz/README.md), each a bug fixed in uapa:
/// non-ASCII bytes in a fixed-length string of `mask/` (read through `FixedAscii::as_str`,
/// a panic in debug builds), and a `mask/valid` whose layout claims 4 GB of contiguous
/// storage in a 31 KB file (read at that size: 4 GB of RSS before libhdf5 failed).
#[test]
fn inputs_found_by_fuzzing_give_errors_not_panics_or_memory_bombs() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/fuzz");
    let non_ascii = dir.join("robomimic-non-ascii-mask.hdf5");
    // Either outcome is fine as long as it is one: the names come out with U+FFFD.
    let _ = robomimic::read(&non_ascii, &Default::default());
    let claim = dir.join("robomimic-storage-claim.hdf5");
    let e = err_text(robomimic::read(&claim, &Default::default()).unwrap_err());
    assert!(e.contains("mask/valid") && e.contains("stored"), "{e}");
}
