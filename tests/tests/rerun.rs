//! `--rerun` recordings, written by the real binary and read back by the rerun CLI of the
//! pinned PyPI package (`scripts/setup-rerun-venv.sh`, run by `make test`).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

mod common;

use common::repo;

fn uapa(args: &[&str]) -> Output {
    Command::new(common::bin())
        .args(args)
        .output()
        .expect("uapa runs")
}

fn ok(o: Output) -> Output {
    assert!(
        o.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

/// The rerun CLI of the pinned rerun-sdk, or `None` (with the reason printed).
fn rerun_cli() -> Option<PathBuf> {
    let bin = std::env::var_os("UAPA_RERUN")
        .map(PathBuf::from)
        .unwrap_or_else(|| repo().join(".deps/venv-rerun/bin/rerun"));
    if bin.exists() {
        Some(bin)
    } else {
        println!(
            "SKIP: {} not found (scripts/setup-rerun-venv.sh installs it; make test runs that)",
            bin.display()
        );
        None
    }
}

/// What `rerun <args> <rrd>` prints (it must succeed).
fn rerun_out(cli: &Path, rrd: &Path, args: &[&str]) -> String {
    let o = Command::new(cli)
        .args(args)
        .arg(rrd)
        .env("RERUN_ANALYTICS", "0")
        .output()
        .expect("rerun runs");
    assert!(
        o.status.success(),
        "rerun {args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// Rows of data per entity path of a recording, from `rerun rrd print` (after `rerun rrd
/// verify`); static series styles (`SeriesLines`) are not data and are not counted.
fn entities(cli: &Path, rrd: &Path) -> BTreeMap<String, usize> {
    rerun_out(cli, rrd, &["rrd", "verify"]);
    let mut rows = BTreeMap::new();
    // `Chunk(<id>) with <n> rows (<size>) - /<entity> - data columns: [...]`
    for line in rerun_out(cli, rrd, &["rrd", "print"]).lines() {
        let Some(rest) = line.strip_prefix("Chunk(") else {
            continue;
        };
        if rest.contains("data columns: [SeriesLines:") {
            continue;
        }
        let n: usize = rest
            .split(" with ")
            .nth(1)
            .and_then(|s| s.split(' ').next())
            .and_then(|s| s.parse().ok())
            .unwrap_or_else(|| panic!("unexpected chunk line {line:?}"));
        let path = rest
            .split(" - ")
            .nth(1)
            .unwrap_or_else(|| panic!("unexpected chunk line {line:?}"));
        *rows.entry(path.to_string()).or_default() += n;
    }
    rows
}

/// A small generated Hopper dataset in `dir`.
fn hopper_data(dir: &Path) -> PathBuf {
    let data = dir.join("hopper.hdf5");
    ok(uapa(&[
        "datasets",
        "generate",
        "hopper",
        "--kind",
        "medium",
        "--steps",
        "1500",
        "--seed",
        "42",
        "--out",
        data.to_str().unwrap(),
    ]));
    data
}

/// The series name (`SeriesLines:names`) logged at each entity path, from the tables of
/// `rerun rrd print -vvv`: a chunk's header line names its entity, a `SeriesLines:names`
/// column's first row holds `[name]`.
fn series_names(cli: &Path, rrd: &Path) -> BTreeMap<String, String> {
    let mut names = BTreeMap::new();
    let (mut entity, mut in_names) = (String::new(), false);
    for line in rerun_out(cli, rrd, &["rrd", "print", "-vvv"]).lines() {
        if let Some(rest) = line.strip_prefix("Chunk(") {
            entity = rest.split(" - ").nth(1).unwrap_or("").trim().to_string();
            in_names = false;
        } else if line.contains("component: SeriesLines:names") {
            in_names = true;
        } else if in_names && line.contains("row_") {
            // `│ │ row_… ┆ [thigh]   │ │`: the list between the last cell's brackets.
            let cell = line.rsplit('┆').next().unwrap_or("");
            let name = cell.split_once('[').and_then(|(_, r)| r.split_once(']'));
            names.insert(entity.clone(), name.map_or("", |n| n.0).to_string());
            in_names = false;
        }
    }
    names
}

fn rows(e: &BTreeMap<String, usize>, path: &str) -> usize {
    *e.get(path)
        .unwrap_or_else(|| panic!("no entity {path}; the recording has {:?}", e.keys()))
}

/// `uapa train --config presets/quick.toml --rerun`: every loss term once per step with the
/// round staircase, the per-round histograms once per round, and the rollouts of the first
/// `--rerun-episodes` episodes of every evaluation (reference and after each round).
#[test]
fn train_recording_reads_back_with_the_rerun_cli() {
    let Some(cli) = rerun_cli() else { return };
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("rec/quick.rrd");
    let out = dir.path().join("run");
    let preset = repo().join("presets/quick.toml");
    let o = ok(uapa(&[
        "train",
        "--config",
        preset.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--rerun",
        rrd.to_str().unwrap(),
        "--rerun-episodes",
        "1",
    ]));
    assert!(String::from_utf8_lossy(&o.stdout).contains("rerun recording in"));
    let cfg: toml::Table = toml::from_str(&std::fs::read_to_string(&preset).unwrap()).unwrap();
    let rounds = cfg["rounds"].as_integer().unwrap() as usize;
    let steps = cfg["align"]["steps"].as_integer().unwrap() as usize;
    let e = entities(&cli, &rrd);
    for term in ["total", "mle", "prior", "bc"] {
        assert_eq!(
            rows(&e, &format!("/train/loss/{term}")),
            rounds * steps,
            "{term}"
        );
    }
    assert_eq!(rows(&e, "/train/round"), rounds * steps);
    assert_eq!(rows(&e, "/train/events"), rounds);
    for h in [
        "beta_mean",
        "beta_variance",
        "regret_margin",
        "contradicting",
        "return",
    ] {
        assert_eq!(rows(&e, &format!("/rounds/{h}")), rounds, "{h}");
    }
    // Hopper's six joints (root slides and hinge, thigh, leg, foot), the bodies and their
    // links once per state; a reward per step (one fewer: none at reset).
    let mut who = vec!["reference".to_string()];
    who.extend((0..rounds).map(|r| format!("r{r}")));
    for w in &who {
        let base = format!("/rollouts/{w}/ep0");
        let states = rows(&e, &format!("{base}/bodies"));
        assert!(states >= 2, "{base}: {states} states");
        assert_eq!(rows(&e, &format!("{base}/skeleton")), states);
        assert_eq!(rows(&e, &format!("{base}/return")), states);
        assert_eq!(rows(&e, &format!("{base}/reward")), states - 1);
        let joints: Vec<&String> = e
            .keys()
            .filter(|k| k.starts_with(&format!("{base}/joints/")))
            .collect();
        assert_eq!(joints.len(), 6, "{joints:?}");
        for j in joints {
            assert_eq!(e[j], states, "{j}");
        }
        // --rerun-episodes 1: the second evaluation episode is not recorded.
        assert!(!e.contains_key(&format!("/rollouts/{w}/ep1/bodies")));
    }
    // The run directory is the same as without a recording.
    assert!(out.join("results.json").exists());
}

/// `uapa label --rerun`: both segments of the first pairs as time series (reward and every
/// observation dimension, one row per step) with one votes entry, and the posterior
/// histograms once per round.
#[test]
fn label_recording_holds_pairs_and_posteriors() {
    let Some(cli) = rerun_cli() else { return };
    let dir = tempfile::tempdir().unwrap();
    let data = hopper_data(dir.path());
    let d = data.to_str().unwrap();
    let rrd = dir.path().join("label.rrd");
    let prefs = dir.path().join("p.json");
    ok(uapa(&[
        "label",
        d,
        "--groups",
        "2",
        "--rounds",
        "3",
        "--pairs",
        "20",
        "--segment-len",
        "16",
        "-o",
        prefs.to_str().unwrap(),
        "--rerun",
        rrd.to_str().unwrap(),
        "--rerun-pairs",
        "3",
    ]));
    let e = entities(&cli, &rrd);
    for p in 0..3 {
        for side in ["a", "b"] {
            assert_eq!(rows(&e, &format!("/pairs/p{p}/{side}/reward")), 16);
            // Hopper observations have 11 dimensions.
            for d in 0..11 {
                assert_eq!(rows(&e, &format!("/pairs/p{p}/{side}/obs/{d}")), 16);
            }
            assert!(!e.contains_key(&format!("/pairs/p{p}/{side}/obs/11")));
        }
        assert_eq!(rows(&e, &format!("/pairs/p{p}/votes")), 1);
    }
    assert!(!e.keys().any(|k| k.starts_with("/pairs/p3/")));
    // The observation series carry gymnasium's documented Hopper names (the task read from
    // the dataset's name), the entity paths the index.
    let names = series_names(&cli, &rrd);
    assert_eq!(names["/pairs/p0/a/obs/2"], "thigh", "{names:?}");
    assert_eq!(names["/pairs/p2/b/obs/5"], "v_rootx", "{names:?}");
    assert_eq!(names.len(), 3 * 2 * 11, "{names:?}");
    assert_eq!(rows(&e, "/posteriors/beta_mean"), 3);
    assert_eq!(rows(&e, "/posteriors/beta_variance"), 3);
}

/// `uapa bc --rerun` records the loss of every step and the evaluation rollouts; `uapa eval
/// --rerun` the rollouts of its own evaluation.
#[test]
fn bc_and_eval_recordings() {
    let Some(cli) = rerun_cli() else { return };
    let dir = tempfile::tempdir().unwrap();
    let data = hopper_data(dir.path());
    let d = data.to_str().unwrap();
    let run = dir.path().join("bc");
    let r = run.to_str().unwrap();
    let rrd = dir.path().join("bc.rrd");
    ok(uapa(&[
        "bc",
        "--dataset",
        d,
        "--env",
        "hopper",
        "--steps",
        "20",
        "--eval-episodes",
        "1",
        "--out",
        r,
        "--rerun",
        rrd.to_str().unwrap(),
    ]));
    let e = entities(&cli, &rrd);
    assert_eq!(rows(&e, "/bc/loss"), 20);
    assert_eq!(rows(&e, "/bc/lr"), 20);
    assert!(rows(&e, "/rollouts/bc/ep0/bodies") >= 2);
    let rrd = dir.path().join("eval.rrd");
    ok(uapa(&[
        "eval",
        r,
        "--env",
        "hopper",
        "--episodes",
        "3",
        "--rerun",
        rrd.to_str().unwrap(),
        "--rerun-episodes",
        "3",
    ]));
    let e = entities(&cli, &rrd);
    for k in 0..3 {
        let states = rows(&e, &format!("/rollouts/eval/ep{k}/bodies"));
        assert_eq!(
            rows(&e, &format!("/rollouts/eval/ep{k}/reward")),
            states - 1
        );
    }
}

/// An unwritable recording path fails before any work: no run directory appears.
#[test]
fn unwritable_recording_fails_before_training() {
    let dir = tempfile::tempdir().unwrap();
    let blocker = dir.path().join("plain-file");
    std::fs::write(&blocker, b"x").unwrap();
    let bad = blocker.join("x.rrd");
    let out = dir.path().join("run");
    let o = uapa(&[
        "train",
        "--config",
        repo().join("presets/quick.toml").to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--rerun",
        bad.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("cannot write the rerun recording"), "{err}");
    assert!(err.contains(&bad.display().to_string()), "{err}");
    assert!(!out.exists(), "training started anyway");
}

/// `uapa experiment --rerun` with two cells at once: each cell's events under
/// `cells/<cell>/`, complete for both even though they ran in parallel threads.
#[test]
fn experiment_recording_prefixes_every_cell() {
    let Some(cli) = rerun_cli() else { return };
    let dir = tempfile::tempdir().unwrap();
    let base = std::fs::read_to_string(repo().join("presets/quick.toml")).unwrap();
    let cfg = dir.path().join("exp.toml");
    std::fs::write(
        &cfg,
        format!("methods = [\"diff-uapa\"]\nseeds = [42, 43]\n{base}"),
    )
    .unwrap();
    let t: toml::Table = toml::from_str(&base).unwrap();
    let per_cell = t["rounds"].as_integer().unwrap() as usize
        * t["align"]["steps"].as_integer().unwrap() as usize;
    let rrd = dir.path().join("exp.rrd");
    let out = dir.path().join("exp");
    ok(uapa(&[
        "experiment",
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--jobs",
        "2",
        "--rerun",
        rrd.to_str().unwrap(),
    ]));
    let e = entities(&cli, &rrd);
    let cells: Vec<String> = std::fs::read_dir(out.join("cells"))
        .unwrap()
        .map(|d| d.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(cells.len(), 2, "{cells:?}");
    for c in &cells {
        assert_eq!(
            rows(&e, &format!("/cells/{c}/train/loss/total")),
            per_cell,
            "{c}"
        );
        assert!(rows(&e, &format!("/cells/{c}/rollouts/r0/ep0/bodies")) >= 2);
    }
    assert!(!e.contains_key("/train/loss/total"));
}
