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

#[test]
fn scripted_lift_demos_train_a_policy_that_is_evaluated_by_success() {
    if !have_workers() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let ds = dir.path().join("lift.hdf5");
    let o = run(&[
        "datasets",
        "generate",
        "lift",
        "--kind",
        "scripted",
        "--steps",
        "400",
        "--noise",
        "0,1",
        "--out",
        ds.to_str().unwrap(),
    ]);
    let out = text(&o.stdout);
    assert!(o.status.success(), "{}{}", out, text(&o.stderr));
    assert!(out.contains("400 transitions"), "{out}");
    // The noiseless expert succeeds; its demonstrations end at the success.
    assert!(out.contains("noise 0   :"), "{out}");

    let o = run(&["inspect", ds.to_str().unwrap(), "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("inspect --json");
    assert_eq!(v["transitions"], 400);
    assert_eq!(v["obs_dim"], 19);
    assert_eq!(v["act_dim"], 7);

    let runs = dir.path().join("bc");
    let o = run(&[
        "bc",
        "--dataset",
        ds.to_str().unwrap(),
        "--env",
        "lift",
        "--steps",
        "20",
        "--eval-episodes",
        "2",
        "--out",
        runs.to_str().unwrap(),
    ]);
    let out = text(&o.stdout);
    assert!(o.status.success(), "{}{}", out, text(&o.stderr));
    assert!(out.contains("2 episodes: success"), "{out}");
    let e: serde_json::Value =
        serde_json::from_slice(&std::fs::read(runs.join("eval.json")).unwrap()).unwrap();
    assert_eq!(e["tasks"], 1);
    assert_eq!(e["tasks_done"].as_array().unwrap().len(), 2);
    let sr = e["success"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&sr));
    assert_eq!(e["normalised"].as_f64().unwrap(), 100.0 * sr);

    // Locomotion kinds are refused for manipulation, and the reverse.
    let o = run(&[
        "datasets", "generate", "lift", "--kind", "medium", "--out", "x.hdf5",
    ]);
    assert!(!o.status.success());
    assert!(
        text(&o.stderr).contains("--kind scripted"),
        "{}",
        text(&o.stderr)
    );
    let o = run(&[
        "datasets", "generate", "can", "--kind", "scripted", "--out", "x.hdf5",
    ]);
    assert!(!o.status.success());
    assert!(
        text(&o.stderr).contains("no scripted expert for can"),
        "{}",
        text(&o.stderr)
    );
}
