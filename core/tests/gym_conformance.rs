//! Conformance with gymnasium itself: the same start states and the same action bits must
//! give bit-identical observations, rewards and terminations over ≥ 1000 steps.
//!
//! The reference comes from `scripts/gym_reference.py`, run here in the virtualenv that
//! `make test` creates (`scripts/setup-gym-venv.sh`: gymnasium 1.4.0 + mujoco 3.17.0).

use std::path::PathBuf;
use std::process::Command;

use serde_json::Value;
use uapa_core::envs::{Env, EnvKind, Locomotion, LocomotionConfig};

fn python() -> Option<PathBuf> {
    let p = std::env::var_os("UAPA_GYM_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../.deps/venv-gym/bin/python")
        });
    if p.exists() {
        Some(p)
    } else {
        println!(
            "SKIP: {} not found; `make test` creates it (scripts/setup-gym-venv.sh)",
            p.display()
        );
        None
    }
}

fn f(v: &Value) -> f64 {
    f64::from_bits(v.as_u64().expect("bit pattern"))
}

fn floats(v: &Value) -> Vec<f64> {
    v.as_array().unwrap().iter().map(f).collect()
}

fn conform(name: &str, kind: EnvKind) {
    let Some(py) = python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("ref.json");
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scripts/gym_reference.py");
    let st = Command::new(&py)
        .args([
            script.to_str().unwrap(),
            name,
            "1000",
            "42",
            out.to_str().unwrap(),
        ])
        // Python's MuJoCo writes MUJOCO_LOG.TXT into its working folder: keep it out of ours.
        .current_dir(dir.path())
        .status()
        .expect("python runs");
    assert!(st.success(), "reference script failed");
    let r: Value = serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
    let mut cfg = LocomotionConfig::new(kind);
    cfg.clip_actions = false; // raw gymnasium; the script's actions lie in [-1, 1] anyway
    let mut env = Locomotion::new(cfg).unwrap();
    assert_eq!(f(&r["meta"]["dt"]), env.dt());
    let (mut steps, mut mismatches) = (0usize, 0usize);
    let mut first_bad = None;
    for (e, ep) in r["episodes"].as_array().unwrap().iter().enumerate() {
        let obs0 = env.reset_to(&floats(&ep["qpos"]), &floats(&ep["qvel"]));
        assert_eq!(obs0, floats(&ep["obs0"]), "episode {e} start");
        let acts = ep["actions"].as_array().unwrap();
        for (t, a) in acts.iter().enumerate() {
            let s = env.step(&floats(a));
            steps += 1;
            let want_obs = floats(&ep["obs"][t]);
            let want_r = f(&ep["rewards"][t]);
            let want_term = ep["terminated"][t].as_bool().unwrap();
            let same = s
                .obs
                .iter()
                .zip(&want_obs)
                .all(|(x, y)| x.to_bits() == y.to_bits())
                && s.reward.to_bits() == want_r.to_bits()
                && s.terminated == want_term;
            if !same {
                mismatches += 1;
                first_bad.get_or_insert((e, t, s.reward, want_r));
            }
        }
    }
    assert!(steps >= 1000, "only {steps} steps");
    assert_eq!(
        mismatches, 0,
        "{name}: {mismatches} of {steps} steps differ; first {first_bad:?}"
    );
    assert_eq!(env.obs_dim(), floats(&r["episodes"][0]["obs0"]).len());
}

#[test]
fn halfcheetah_matches_gymnasium_bit_for_bit() {
    conform("HalfCheetah", EnvKind::HalfCheetah);
}

#[test]
fn hopper_matches_gymnasium_bit_for_bit() {
    conform("Hopper", EnvKind::Hopper);
}

/// Set in the child process that [`mujoco_warnings_go_to_the_hook_not_a_log_file`] starts.
const HOOK_CHILD: &str = "UAPA_TEST_MUJOCO_HOOK_CHILD";

#[test]
fn mujoco_warnings_go_to_the_hook_not_a_log_file() {
    // HalfCheetah's XML (gymnasium 1.4.0) makes MuJoCo 3.17 warn (deprecated
    // `settotalmass`); without the hook that warning lands in MUJOCO_LOG.TXT in the working
    // folder.
    //
    // Regression (CI, stop 33): this test loaded Hopper, whose XML has no `settotalmass`, and
    // passed only when the HalfCheetah conformance test, on another thread of the same
    // process, had compiled its model first; when it had not, the warning was missing from
    // the process-wide message list. The check now loads the model that warns, in a child
    // process of this test binary, alone and in an empty working folder, so nothing else
    // shares its hook or writes to the folder it checks for MUJOCO_LOG.TXT.
    if std::env::var_os(HOOK_CHILD).is_some() {
        let _env = Locomotion::new(LocomotionConfig::new(EnvKind::HalfCheetah)).unwrap();
        let msgs = uapa_core::envs::locomotion::mujoco_messages();
        assert!(msgs.iter().any(|m| m.contains("settotalmass")), "{msgs:?}");
        let log = std::env::current_dir().unwrap().join("MUJOCO_LOG.TXT");
        assert!(!log.exists(), "{} was written", log.display());
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let out = Command::new(std::env::current_exe().unwrap())
        .args([
            "--exact",
            "mujoco_warnings_go_to_the_hook_not_a_log_file",
            "--test-threads=1",
            "--nocapture",
        ])
        .env(HOOK_CHILD, "1")
        .current_dir(dir.path())
        .output()
        .expect("the test binary runs again");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "child check failed:\n{text}");
    // Guards against a filter that runs nothing and passes.
    assert!(text.contains("1 passed"), "the child ran no test:\n{text}");
    assert!(
        !dir.path().join("MUJOCO_LOG.TXT").exists(),
        "MUJOCO_LOG.TXT was written"
    );
}
