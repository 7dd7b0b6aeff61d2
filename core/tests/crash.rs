//! Crash safety of the files uapa rewrites: a process killed with SIGKILL while it writes a
//! preference set, a checkpoint or a D4RL-layout file (the rollout cache's format) over and
//! over leaves a file that loads, holding one of the versions it wrote, whole.
//!
//! Each case re-runs this test binary as a child (an ignored test that writes in a loop when
//! `UAPA_CRASH_CHILD` is set), waits until it has written a few times, kills it, and reads.

use std::path::{Path, PathBuf};
use std::process::{Child, Command};

use uapa_core::data::prefs::{GroupKind, IndexSpace, PreferenceSet, Segment, Vote};
use uapa_core::data::store::{Matrix, TrajectoryStore};
use uapa_core::io::d4rl;

mod common;

/// Version `k` (0 or 1) of a preference set: 2000 pairs, all votes `k + 1`.
fn set(k: u32) -> PreferenceSet {
    let mut s = PreferenceSet::new(None, IndexSpace::Raw);
    s.add_group(common::group("g", GroupKind::Human)).unwrap();
    for i in 0..2000u64 {
        let seg = |x| Segment { start: x, len: 5 };
        s.add_vote(seg(i * 10), seg(i * 10 + 5), 0, 0, Vote::First, k + 1)
            .unwrap();
    }
    s
}

/// Version `k` of a 20 000-row store: every reward is `k`.
fn store(k: u32) -> TrajectoryStore {
    let n = 20_000;
    let mut terminals = vec![false; n];
    terminals[n - 1] = true;
    let timeouts = vec![false; n];
    let rewards = vec![k as f32; n];
    TrajectoryStore {
        observations: Matrix::new(n, 8, vec![0.25; 8 * n]).unwrap(),
        actions: Matrix::new(n, 3, vec![0.5; 3 * n]).unwrap(),
        episodes: TrajectoryStore::episodes_from_flags(&terminals, &timeouts, Some(&rewards)),
        rewards: Some(rewards),
        terminals,
        timeouts,
        ..Default::default()
    }
}

fn net() -> uapa_core::policy::mlp::EpsMlp {
    let device = uapa_core::policy::backend::device();
    uapa_core::policy::mlp::EpsMlpConfig::new(3, 4, 8, 2)
        .with_hidden(64)
        .init_seeded(&device, 7)
}

/// The writing child: `UAPA_CRASH_CHILD=<what>:<path>`; counts writes in `<path>.count`.
#[test]
#[ignore = "run by the crash tests below as their child process"]
fn crash_child() {
    let Some(spec) = std::env::var_os("UAPA_CRASH_CHILD") else {
        return;
    };
    let spec = spec.to_string_lossy().into_owned();
    let (what, path) = spec.split_once(':').unwrap();
    let path = PathBuf::from(path);
    let count = path.with_extension("count");
    let (sets, stores, m) = (
        [set(0), set(1)],
        [store(0), store(1)],
        (what == "checkpoint").then(net),
    );
    for i in 0u64.. {
        let k = (i % 2) as usize;
        match what {
            "prefset" => sets[k].save(&path).unwrap(),
            "d4rl" => d4rl::write(&path, &stores[k], &Default::default()).unwrap(),
            "checkpoint" => uapa_core::run::dir::save_module(&path, m.as_ref().unwrap()).unwrap(),
            _ => panic!("unknown {what}"),
        }
        std::fs::write(&count, (i + 1).to_string()).unwrap();
    }
}

/// Starts the child writing `what` to `path` and kills it once it wrote `n` times.
fn kill_while_writing(what: &str, path: &Path, n: u64) {
    let mut child: Child = Command::new(std::env::current_exe().unwrap())
        .args(["--exact", "crash_child", "--ignored", "--nocapture"])
        .env("UAPA_CRASH_CHILD", format!("{what}:{}", path.display()))
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let count = path.with_extension("count");
    let t0 = std::time::Instant::now();
    loop {
        let done: u64 = std::fs::read_to_string(&count)
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(0);
        if done >= n {
            break;
        }
        assert!(
            t0.elapsed().as_secs() < 120,
            "the child wrote {done} of {n} times"
        );
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    // A few more milliseconds so the kill lands inside a write as often as between two.
    std::thread::sleep(std::time::Duration::from_millis(3));
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
}

#[test]
fn a_preference_set_killed_while_saved_loads_whole() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join("set.json");
    kill_while_writing("prefset", &p, 3);
    let s = PreferenceSet::load(&p).unwrap();
    let firsts: std::collections::BTreeSet<u32> = s.votes.iter().map(|v| v.first).collect();
    assert_eq!(s.pairs.len(), 2000);
    assert!(
        firsts.len() == 1 && (firsts.contains(&1) || firsts.contains(&2)),
        "one version, whole: {firsts:?}"
    );
}

#[test]
fn a_dataset_killed_while_written_loads_whole() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join("rollouts.hdf5");
    kill_while_writing("d4rl", &p, 3);
    let s = d4rl::read(&p, &Default::default()).unwrap();
    assert_eq!(s.len(), 20_000);
    let r = s.rewards.unwrap();
    assert!(r.iter().all(|&x| x == r[0]) && (r[0] == 0.0 || r[0] == 1.0));
}

#[test]
fn a_checkpoint_killed_while_saved_loads() {
    use burn::module::Module;
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join("theta.bpk");
    kill_while_writing("checkpoint", &p, 3);
    net().try_load_file(&p).unwrap();
}
