//! The manipulation path from the command line: scripted Lift demonstrations in robosuite
//! workers → robomimic file → BC → evaluation by success rate. Tiny sizes (seconds); skips,
//! saying why, without the worker virtualenv (`make setup-manip`; `make test` makes it).

mod common;

use std::process::{Command, Output};

fn run(args: &[&str]) -> Output {
    Command::new(common::bin())
        .args(args)
        .env("NO_COLOR", "1")
        .output()
        .expect("run uapa")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// Runs uapa, which must fail with `needle` in its error output.
fn fails_with(args: &[&str], needle: &str) {
    let o = run(args);
    assert!(!o.status.success(), "{args:?} succeeded");
    assert!(text(&o.stderr).contains(needle), "{}", text(&o.stderr));
}

fn have_workers() -> bool {
    let py = std::env::var_os("UAPA_MANIP_PYTHON")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| common::repo().join(".deps/venv-manip/bin/python"));
    let ok = py.exists();
    if !ok {
        println!("SKIP: {} not found (run `make setup-manip`)", py.display());
    }
    ok
}

/// `datasets generate ENV GEN_ARGS` → `inspect --json` → `bc --steps BC_STEPS
/// --eval-episodes 2`: the generator's stdout, the summary, bc's stdout and eval.json.
fn generate_inspect_bc(
    dir: &std::path::Path,
    env: &str,
    gen_args: &[&str],
    bc_steps: &str,
) -> (String, serde_json::Value, String, serde_json::Value) {
    let ds = dir.join(format!("{env}.hdf5"));
    let ds = ds.to_str().unwrap();
    let mut args = vec!["datasets", "generate", env];
    args.extend_from_slice(gen_args);
    args.extend_from_slice(&["--out", ds]);
    let o = run(&args);
    let out = text(&o.stdout);
    assert!(o.status.success(), "{}{}", out, text(&o.stderr));
    let o = run(&["inspect", ds, "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("inspect --json");
    let runs = dir.join("bc");
    let runs = runs.to_str().unwrap();
    let o = run(&[
        "bc",
        "--dataset",
        ds,
        "--env",
        env,
        "--steps",
        bc_steps,
        "--eval-episodes",
        "2",
        "--out",
        runs,
    ]);
    let bc = text(&o.stdout);
    assert!(o.status.success(), "{}{}", bc, text(&o.stderr));
    let e = serde_json::from_slice(&std::fs::read(dir.join("bc/eval.json")).unwrap()).unwrap();
    (out, v, bc, e)
}

#[test]
fn scripted_lift_demos_train_a_policy_that_is_evaluated_by_success() {
    if !have_workers() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let (out, v, bc, e) = generate_inspect_bc(
        dir.path(),
        "lift",
        &["--kind", "scripted", "--steps", "400", "--noise", "0,1"],
        "20",
    );
    assert!(out.contains("400 transitions"), "{out}");
    // The noiseless expert succeeds; its demonstrations end at the success.
    assert!(out.contains("noise 0   :"), "{out}");
    assert_eq!(v["transitions"], 400);
    assert_eq!(v["obs_dim"], 19);
    assert_eq!(v["act_dim"], 7);
    assert!(bc.contains("2 episodes: success"), "{bc}");
    assert_eq!(e["tasks"], 1);
    assert_eq!(e["tasks_done"].as_array().unwrap().len(), 2);
    let sr = e["success"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&sr));
    assert_eq!(e["normalised"].as_f64().unwrap(), 100.0 * sr);

    // A locomotion kind is refused for Lift, the scripted kind for a locomotion task (every
    // manipulation task has an expert since Transport's).
    fails_with(
        &[
            "datasets", "generate", "lift", "--kind", "medium", "--out", "x.hdf5",
        ],
        "--kind scripted",
    );
    fails_with(
        &[
            "datasets", "generate", "hopper", "--kind", "scripted", "--out", "x.hdf5",
        ],
        "--kind scripted is for manipulation tasks",
    );
}

/// `data.rollouts`: the BC reference's rollouts are recorded, labelled and aligned on (the
/// paper's manipulation protocol); shown on the quick Hopper preset (seconds, no workers).
/// The run's dataset is the rollout file, whose episodes are the reference's.
#[test]
fn rollouts_of_the_reference_are_labelled_and_aligned_on() {
    let dir = tempfile::tempdir().unwrap();
    let base = std::fs::read_to_string(common::repo().join("presets/quick.toml")).unwrap();
    let cfg = dir.path().join("ro.toml");
    std::fs::write(&cfg, base.replace("[data]\n", "[data]\nrollouts = 6\n")).unwrap();
    let out = dir.path().join("run");
    let o = run(&[
        "train",
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let c: toml::Table =
        toml::from_str(&std::fs::read_to_string(out.join("config.toml")).unwrap()).unwrap();
    assert_eq!(c["data"]["rollouts"].as_integer(), Some(6));
    let ds = c["run"]["dataset"].as_str().unwrap();
    assert!(ds.contains("rollouts-hopper-6-"), "{ds}");
    let o = run(&["inspect", ds, "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["episodes"].as_u64(), Some(6), "{v}");
    let res: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("results.json")).unwrap()).unwrap();
    assert_eq!(res["returns"].as_array().unwrap().len(), 2);
    // Label files cannot be combined with rollouts (their indices are the dataset's).
    let bad = dir.path().join("bad.toml");
    std::fs::write(
        &bad,
        base.replace("[data]\n", "[data]\nrollouts = 6\nlabels = [\"x.json\"]\n"),
    )
    .unwrap();
    fails_with(
        &[
            "train",
            "--config",
            bad.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
        "cannot be combined with data.labels",
    );
}

/// Franka Kitchen end to end: random-action data in kitchen workers → BC → evaluation that
/// reports the paper's p1–p4 (shares of episodes with at least k of the 4 sub-tasks done).
#[test]
fn kitchen_random_and_scripted_data_train_and_evaluate_with_p1_to_p4() {
    if !have_workers() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let (_, v, bc, e) = generate_inspect_bc(
        dir.path(),
        "kitchen",
        &["--kind", "random", "--steps", "300"],
        "10",
    );
    assert_eq!(
        (v["obs_dim"].as_u64(), v["act_dim"].as_u64()),
        (Some(59), Some(9))
    );
    assert!(bc.contains("p1 ") && bc.contains("p4 "), "{bc}");
    assert_eq!(e["tasks"], 4);

    // The scripted expert: its noiseless episode (reset seed 42) does all four sub-tasks,
    // and the generator reports p1–p4 per noise level. DART recording (noiseless here, so
    // the same episode) is written into the file's provenance attribute.
    let ds = dir.path().join("kitchen-scripted.hdf5");
    let generate = |settings: &[&str]| {
        let mut args = vec!["datasets", "generate", "kitchen", "--kind", "scripted"];
        args.extend_from_slice(settings);
        args.extend_from_slice(&["--out", ds.to_str().unwrap()]);
        run(&args)
    };
    let o = generate(&["--episodes", "1", "--noise", "0", "--record", "expert"]);
    let out = text(&o.stdout);
    assert!(o.status.success(), "{}{}", out, text(&o.stderr));
    assert!(
        out.contains("1 successful (100 %); p1 100 %, p2 100 %, p3 100 %, p4 100 %"),
        "{out}"
    );
    let o = run(&["inspect", ds.to_str().unwrap(), "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("inspect --json");
    let prov: serde_json::Value = serde_json::from_str(
        v["metadata"]["data@uapa_demos"]
            .as_str()
            .expect("provenance"),
    )
    .unwrap();
    assert_eq!(prov["recorded_actions"], "expert", "{prov}");
    assert_eq!(prov["noise_levels"], serde_json::json!([0.0]), "{prov}");
    assert_eq!(prov["generator"], "uapa scripted", "{prov}");
    // A wrong --record value is refused, naming the accepted ones.
    let o = generate(&["--record", "clean"]);
    assert!(!o.status.success());
    assert!(
        text(&o.stderr).contains("executed or expert"),
        "{}",
        text(&o.stderr)
    );
}
