//! Readers on the real files in the shared fixtures. Expected counts were computed
//! independently with Python's own `pickle` module (a restricted unpickler that decodes the
//! numpy payloads with `struct`) and `h5dump`; see the note on the foundation issue.

mod common;

use uapa_core::data::prefs::{IndexSpace, PreferenceSet};
use uapa_core::io::inspect::{self, Detected, Summary};
use uapa_core::io::labels::{self, ImportOptions, LabelFormat};
use uapa_core::io::robomimic::{self, Variant};

/// (folder, first, second, tie) for the Uni-RLHF crowd labels.
const CROWD: &[(&str, u64, u64, u64)] = &[
    ("boxing-medium-v0_human_labels", 902, 882, 216),
    ("halfcheetah-medium-expert-v2_human_labels", 967, 874, 159),
    ("halfcheetah-medium-replay-v2_human_labels", 908, 899, 193),
    ("hopper-medium-expert-v2_human_labels", 917, 886, 197),
    ("hopper-medium-replay-v2_human_labels", 875, 833, 292),
    ("walker2d-medium-replay-v2_human_labels", 960, 865, 175),
];

/// (env, first, second, tie, unlabelled extra indices, segment length) for PT labels.
const PT: &[(&str, u64, u64, u64, usize, u32)] = &[
    ("hopper-medium-replay-v2", 121, 188, 191, 0, 100),
    ("hopper-medium-expert-v2", 32, 40, 28, 400, 100),
    ("walker2d-medium-replay-v2", 164, 219, 117, 0, 100),
    ("antmaze-large-play-v2", 200, 163, 637, 0, 100),
    ("Lift_ph", 35, 10, 55, 0, 50),
    ("Can_mh", 167, 177, 156, 0, 100),
    ("Square_ph", 41, 31, 28, 0, 50),
    ("pen-human-v1", 38, 27, 35, 900, 100),
];

#[test]
fn uni_rlhf_crowd_label_counts() {
    let Some(fx) = common::fixtures() else { return };
    for &(dir, first, second, tie) in CROWD {
        let path = fx
            .join("clean_offline_rlhf/crowdsource_human_labels")
            .join(dir);
        let Detected::Labels(files) = inspect::detect(&path).unwrap() else {
            panic!("{dir} not detected as labels")
        };
        assert_eq!(files.format, LabelFormat::UniRlhfHuman);
        let set = labels::import(&files, &ImportOptions::default()).unwrap();
        let t = set.tally(None);
        assert_eq!((t.first, t.second, t.tie), (first, second, tie), "{dir}");
        assert_eq!(set.index_space, IndexSpace::D4rlQlearning);
        let want_len = if dir.starts_with("boxing") { 40 } else { 200 };
        assert_eq!(set.segment_lengths(), vec![want_len], "{dir}");
    }
}

#[test]
fn hopper_medium_replay_crowd_details() {
    let Some(fx) = common::fixtures() else { return };
    let path =
        fx.join("clean_offline_rlhf/crowdsource_human_labels/hopper-medium-replay-v2_human_labels");
    let Summary::Preferences(s) = inspect::inspect(&path).unwrap() else {
        panic!()
    };
    assert_eq!(s.env.as_deref(), Some("hopper-medium-replay-v2"));
    assert_eq!(s.pairs, 2000);
    assert_eq!(s.groups.len(), 1);
    assert_eq!(s.groups[0].total, 2000);
    // Largest start in indices_1 is 401202, in indices_2 401160; +200.
    assert_eq!(s.max_end, 401_402);
}

#[test]
fn scripted_labels_decode_one_hot_rows() {
    let Some(fx) = common::fixtures() else { return };
    let path =
        fx.join("clean_offline_rlhf/generated_fake_labels/hopper-medium-replay-v2_fake_labels");
    let Detected::Labels(files) = inspect::detect(&path).unwrap() else {
        panic!()
    };
    assert_eq!(files.format, LabelFormat::UniRlhfScripted);
    let set = labels::import(&files, &ImportOptions::default()).unwrap();
    let t = set.tally(None);
    // [1,0] = first: 943, [0,1] = second: 965, [0.5,0.5] = tie: 92.
    assert_eq!((t.first, t.second, t.tie), (943, 965, 92));
}

#[test]
fn crowd_and_scripted_share_every_pair() {
    let Some(fx) = common::fixtures() else { return };
    let base = fx.join("clean_offline_rlhf");
    let load = |p: &str| {
        let Detected::Labels(f) = inspect::detect(&base.join(p)).unwrap() else {
            panic!()
        };
        labels::import(&f, &ImportOptions::default()).unwrap()
    };
    let mut set = load("crowdsource_human_labels/hopper-medium-replay-v2_human_labels");
    let scripted = load("generated_fake_labels/hopper-medium-replay-v2_fake_labels");
    let shared = set.merge(&scripted).unwrap();
    // The two files use identical index arrays (same queries, int64 vs int32).
    assert_eq!(shared, 2000);
    assert_eq!(set.pairs.len(), 2000);
    assert_eq!(set.groups.len(), 2);
    let g = set.group_id("uni-rlhf-scripted").unwrap();
    assert_eq!(set.tally(Some(g)).total(), 2000);
}

#[test]
fn preference_transformer_label_counts() {
    let Some(fx) = common::fixtures() else { return };
    for &(env, first, second, tie, extra, len) in PT {
        let path = fx.join("preference_transformer/human_label").join(env);
        let Detected::Labels(files) = inspect::detect(&path).unwrap() else {
            panic!("{env} not detected")
        };
        assert_eq!(files.format, LabelFormat::PreferenceTransformer, "{env}");
        let set = labels::import(&files, &ImportOptions::default()).unwrap();
        let t = set.tally(None);
        assert_eq!((t.first, t.second, t.tie), (first, second, tie), "{env}");
        assert_eq!(
            set.metadata["pt/unlabelled_indices"],
            extra.to_string(),
            "{env}"
        );
        assert_eq!(set.segment_lengths(), vec![len], "{env}");
        let robomimic = env.contains('_');
        let space = if robomimic {
            IndexSpace::Raw
        } else {
            IndexSpace::D4rlQlearning
        };
        assert_eq!(set.index_space, space, "{env}");
    }
}

#[test]
fn labels_survive_a_prefset_round_trip() {
    let Some(fx) = common::fixtures() else { return };
    let path = fx.join("preference_transformer/human_label/walker2d-medium-replay-v2");
    let Detected::Labels(files) = inspect::detect(&path).unwrap() else {
        panic!()
    };
    let set = labels::import(&files, &ImportOptions::default()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("w.prefs.json");
    set.save(&out).unwrap();
    assert_eq!(PreferenceSet::load(&out).unwrap(), set);
    assert_eq!(inspect::detect(&out).unwrap(), Detected::PrefSet);
}

fn demos(fx: &std::path::Path, rel: &str) -> robomimic::RobomimicData {
    let p = fx
        .join("robosuite141/robosuite/models/assets/demonstrations")
        .join(rel);
    robomimic::read(&p, &Default::default()).unwrap()
}

#[test]
fn robosuite_raw_demo_files() {
    let Some(fx) = common::fixtures() else { return };
    let lift = demos(&fx, "lift/demo.hdf5");
    assert_eq!(lift.variant, Variant::RobosuiteRaw);
    assert_eq!(lift.env_name.as_deref(), Some("Lift"));
    let lens: Vec<usize> = lift.store.episodes.iter().map(|e| e.len).collect();
    assert_eq!(lens, vec![482, 510, 392]);
    let names: Vec<_> = lift
        .store
        .episodes
        .iter()
        .map(|e| e.name.clone().unwrap())
        .collect();
    assert_eq!(names, ["demo_1", "demo_2", "demo_3"]);
    assert_eq!(
        (
            lift.store.act_dim(),
            lift.store.states.as_ref().unwrap().cols
        ),
        (7, 32)
    );
    assert_eq!(lift.store.obs_dim(), 0);
    assert!(lift.store.rewards.is_none());

    let wipe = demos(&fx, "wipe/panda/demo.hdf5");
    assert_eq!(wipe.store.len(), 174);
    assert_eq!(
        (
            wipe.store.act_dim(),
            wipe.store.states.as_ref().unwrap().cols
        ),
        (6, 15)
    );
}

#[test]
fn roboturk_layout_with_env_args_and_totals() {
    let Some(fx) = common::fixtures() else { return };
    let h = demos(&fx, "handover/panda_panda/demo.hdf5");
    assert_eq!(h.variant, Variant::RobosuiteRaw);
    assert_eq!(h.env_name.as_deref(), Some("TwoArmHandover"));
    assert_eq!(h.env_args.as_ref().unwrap()["env_name"], "TwoArmHandover");
    let lens: Vec<usize> = h.store.episodes.iter().map(|e| e.len).collect();
    assert_eq!(lens, vec![641, 522, 376, 307, 253, 247, 429]);
    assert_eq!(h.store.len(), 2775); // data@total
    assert_eq!(
        (h.store.act_dim(), h.store.states.as_ref().unwrap().cols),
        (14, 50)
    );
}
