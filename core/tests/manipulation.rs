//! The manipulation tasks through their Python workers: real robosuite and gymnasium-robotics
//! processes (`.deps/venv-manip`, made by `make test`). Skips, saying why, when the
//! interpreter is absent (plain `cargo test` on a machine without the set-up).

use uapa_core::envs::rollout::{collect_in, Episodes};
use uapa_core::envs::scripted::{self, yaw, Noisy, Recorded};
use uapa_core::envs::{step_all, Env, EnvError, EnvKind, WorkerEnv, WorkerOptions};

fn options(kind: EnvKind) -> Option<WorkerOptions> {
    let o = WorkerOptions::new(kind);
    if o.python.exists() {
        Some(o)
    } else {
        println!(
            "SKIP: {} not found (run `make setup-manip` or set UAPA_MANIP_PYTHON)",
            o.python.display()
        );
        None
    }
}

/// `steps` steps of a fixed action sequence after `reset_seed(seed)`: observations,
/// rewards, sub-task counts.
fn trace(w: &mut WorkerEnv, seed: u64, steps: usize) -> Vec<(Vec<f64>, f64, Option<u32>)> {
    let first = w.reset_seed(seed).expect("reset");
    let mut out = vec![(first, 0.0, None)];
    let n = w.act_dim();
    for t in 0..steps {
        let a: Vec<f64> = (0..n)
            .map(|j| ((t * 7 + j * 3) % 11) as f64 / 5.0 - 1.0)
            .collect();
        let s = w.step(&a).expect("step");
        out.push((s.obs, s.reward, s.tasks_done));
    }
    out
}

#[test]
fn workers_step_and_reset_reproducibly() {
    // robosuite runs with `hard_reset = False`: a reset must not depend on the episodes
    // before it (the scripted experts' datasets seed each episode), checked for every task
    // with an expert as well as Kitchen.
    for (kind, obs_dim, act_dim, tasks) in [
        (EnvKind::Lift, 19, 7, 1),
        (EnvKind::Can, 23, 7, 1),
        (EnvKind::Square, 23, 7, 1),
        (EnvKind::Transport, 59, 14, 1),
        (EnvKind::Kitchen, 59, 9, 4),
    ] {
        let Some(mut opts) = options(kind) else {
            return;
        };
        opts.horizon = 20;
        let mut ws = WorkerEnv::spawn_many(&opts, 2).expect("two workers start");
        let spec = ws[0].spec().clone();
        assert_eq!(
            (ws[0].obs_dim(), ws[0].act_dim()),
            (obs_dim, act_dim),
            "{kind:?}"
        );
        assert_eq!(ws[0].tasks(), Some(tasks));
        ws[0].reset_seed(1).expect("reset");
        assert_eq!(ws[0].state().len(), spec.state_dim);
        // Bodies and their positions, for recordings.
        let sk = ws[0].skeleton().expect("skeleton");
        let pose = ws[0].pose().expect("pose");
        assert_eq!(pose.bodies.len(), sk.bodies.len());
        assert!(
            sk.bodies.len() > 10 && sk.parents[0] == 0,
            "{kind:?}: {:?}",
            sk.bodies
        );
        if kind == EnvKind::Lift {
            let keys: Vec<&str> = spec.obs_keys.iter().map(|k| k.0.as_str()).collect();
            assert_eq!(
                keys,
                [
                    "object",
                    "robot0_eef_pos",
                    "robot0_eef_quat",
                    "robot0_gripper_qpos"
                ]
            );
            assert_eq!(spec.env_args["env_name"], "Lift");
        }
        // The same seed reproduces exactly, in the same worker after other episodes and in
        // another process; another seed gives another start.
        let a = trace(&mut ws[0], 7, 10);
        let _ = trace(&mut ws[0], 8, 3);
        let b = trace(&mut ws[0], 7, 10);
        let c = trace(&mut ws[1], 7, 10);
        assert_eq!(a, b, "{kind:?}: same worker, same seed");
        assert_eq!(a, c, "{kind:?}: another worker, same seed");
        let d = trace(&mut ws[1], 9, 0);
        assert_ne!(a[0].0, d[0].0, "{kind:?}: seeds 7 and 9 start alike");
        assert!(a.iter().all(|s| s.0.iter().all(|x| x.is_finite())));
        // The robot moved.
        assert_ne!(a[0].0, a[10].0);
        // Stepping both in parallel gives what stepping each alone gave.
        ws[0].reset_seed(7).unwrap();
        ws[1].reset_seed(7).unwrap();
        let act: Vec<f64> = (0..act_dim)
            .map(|j| ((j * 3) % 11) as f64 / 5.0 - 1.0)
            .collect();
        let (w0, w1) = ws.split_at_mut(1);
        let both = step_all(&mut [&mut w0[0], &mut w1[0]], &[&act, &act]).expect("step_all");
        assert_eq!(both[0].obs, a[1].0);
        assert_eq!(both[1].obs, a[1].0);
    }
}

#[test]
fn a_killed_worker_gives_an_error_naming_task_and_seed() {
    let Some(opts) = options(EnvKind::Lift) else {
        return;
    };
    let mut w = WorkerEnv::spawn(&opts).expect("start");
    w.reset_seed(1234).expect("reset");
    let pid = w.pid();
    w.kill();
    let err = w.step(&[0.0; 7]).expect_err("a dead worker cannot step");
    assert!(matches!(err, EnvError::Worker { .. }), "{err:?}");
    let msg = err.to_string();
    assert!(msg.contains("lift worker"), "{msg}");
    assert!(msg.contains(&format!("pid {pid}")), "{msg}");
    assert!(msg.contains("reset seed 1234"), "{msg}");
    assert!(msg.contains("exited"), "{msg}");

    // A worker that stops answering is timed out and killed.
    let mut w = WorkerEnv::spawn(&opts).expect("start");
    w.reset_seed(6).unwrap();
    w.set_timeout(std::time::Duration::from_secs(1));
    // SIGSTOP: the process lives but never replies.
    let stopped = std::process::Command::new("kill")
        .args(["-STOP", &w.pid().to_string()])
        .status()
        .expect("kill -STOP");
    assert!(stopped.success());
    let err = w.step(&[0.0; 7]).expect_err("a stopped worker times out");
    let msg = err.to_string();
    assert!(matches!(err, EnvError::Hang { .. }), "{msg}");
    assert!(
        msg.contains("within 1 s") && msg.contains("reset seed 6"),
        "{msg}"
    );

    // A missing interpreter says what to run.
    let mut none = opts;
    none.python = "/nonexistent/python".into();
    let msg = WorkerEnv::spawn(&none).expect_err("no python").to_string();
    assert!(msg.contains("make setup-manip"), "{msg}");
}

/// Workers of `kind` with episodes of `horizon` steps, as `Env`s, and their spec.
fn envs(
    kind: EnvKind,
    horizon: usize,
    n: usize,
) -> Option<(Vec<Box<dyn Env>>, uapa_core::envs::worker::WorkerSpec)> {
    let mut opts = options(kind)?;
    opts.horizon = horizon;
    let ws = WorkerEnv::spawn_many(&opts, n).expect("start");
    let spec = ws[0].spec().clone();
    Some((
        ws.into_iter()
            .map(|w| Box::new(w) as Box<dyn Env>)
            .collect(),
        spec,
    ))
}

#[test]
fn the_scripted_experts_succeed_without_noise() {
    // (task, horizon, episodes): robomimic's scripted-free horizons are 400; the experts
    // need ~60 (Lift), ~110 (Can) and ~130 (Square) steps; Kitchen's all four sub-tasks
    // ~200 of its 280.
    for (kind, horizon, episodes) in [
        (EnvKind::Lift, 120, 4),
        (EnvKind::Can, 200, 2),
        (EnvKind::Square, 220, 2),
        (EnvKind::Kitchen, 280, 2),
    ] {
        let Some((mut envs, wspec)) = envs(kind, horizon, 2) else {
            return;
        };
        let expert = scripted::expert(kind, &wspec).expect("an expert");
        let policy = Noisy {
            expert: expert.as_ref(),
            noise: 0.0,
            recorded: Recorded::Executed,
        };
        let spec = Episodes {
            episodes,
            max_steps: None,
            seed: 42,
            stop_on_success: true,
        };
        let c = collect_in(&policy, &mut envs, &spec, &mut |_| {}).expect("collect");
        assert_eq!(c.tasks_done.len(), episodes);
        // A success is every sub-task (Kitchen: 4).
        let succeeded = c.tasks_done.iter().filter(|&&d| d == wspec.tasks).count();
        assert!(
            succeeded + 1 >= episodes && succeeded >= 1,
            "{kind:?}: the noiseless expert succeeded {succeeded} of {episodes}: {:?}",
            c.tasks_done
        );
        // Successful demos end at their success, as a termination, like robomimic's.
        assert!(
            c.store.terminals.iter().filter(|&&t| t).count() >= succeeded,
            "{kind:?}"
        );
        assert!(c.store.len() < episodes * horizon, "{kind:?}");
        if kind == EnvKind::Lift {
            // robosuite's flattened MjSimState (time, qpos, qvel).
            assert_eq!(c.store.states.as_ref().unwrap().cols, 32);
        }
    }
}

#[test]
fn the_transport_expert_clears_the_lid_and_the_trash_and_lifts_the_hammer() {
    // The whole task takes ~450 of its 700 steps and succeeds on about half the
    // placements (datasets/README.md): too long and too uncertain for `make test`. Its
    // first 260 steps are reliable (10 of 10 seeded episodes measured): the lid off, the
    // trash in its bin (the worker's staged reward 0.25 each) and the hammer lifted.
    let Some((mut envs, wspec)) = envs(EnvKind::Transport, 260, 2) else {
        return;
    };
    let expert = scripted::expert(EnvKind::Transport, &wspec).expect("an expert");
    let policy = Noisy {
        expert: expert.as_ref(),
        noise: 0.0,
        recorded: Recorded::Executed,
    };
    let spec = Episodes {
        episodes: 2,
        max_steps: None,
        seed: 0,
        stop_on_success: true,
    };
    let c = collect_in(&policy, &mut envs, &spec, &mut |_| {}).expect("collect");
    let rewards = c.store.rewards.as_ref().expect("rewards");
    for e in &c.store.episodes {
        let last = rewards[e.start + e.len - 1];
        assert!(
            last >= 0.5,
            "episode {e:?}: staged reward {last} at its end"
        );
        let top = (e.start..e.start + e.len)
            .map(|r| c.store.observations.row(r)[2])
            .fold(f32::MIN, f32::max);
        assert!(top > 0.9, "episode {e:?}: the hammer rose to z {top} only");
    }
}

#[test]
fn dart_data_execute_the_same_noisy_actions_and_record_the_experts_own() {
    // Same seed, same noise: the episodes run through the same states (the RNG draws are
    // the same), only the recorded actions differ; the expert's recorded actions are its
    // noiseless ones for the states the noisy execution reached.
    let Some((mut envs, wspec)) = envs(EnvKind::Lift, 40, 1) else {
        return;
    };
    let expert = scripted::expert(EnvKind::Lift, &wspec).expect("an expert");
    let spec = Episodes {
        episodes: 1,
        max_steps: None,
        seed: 42,
        stop_on_success: true,
    };
    let mut runs = Vec::new();
    for recorded in [Recorded::Executed, Recorded::Expert] {
        let policy = Noisy {
            expert: expert.as_ref(),
            noise: 0.5,
            recorded,
        };
        runs.push(collect_in(&policy, &mut envs, &spec, &mut |_| {}).expect("collect"));
    }
    let (exec, dart) = (&runs[0].store, &runs[1].store);
    assert_eq!(exec.observations.data, dart.observations.data);
    assert_ne!(exec.actions.data, dart.actions.data);
    for r in 0..dart.len() {
        let obs: Vec<f64> = dart.observations.row(r).iter().map(|&x| x as f64).collect();
        let want = expert.action(&obs);
        for (j, (&got, w)) in dart.actions.row(r).iter().zip(want).enumerate() {
            assert!(
                (got as f64 - w.clamp(-1.0, 1.0)).abs() < 1e-3,
                "row {r} dim {j}: recorded {got}, the expert says {w}"
            );
        }
    }
}

#[test]
fn the_can_expert_neither_pushes_the_can_nor_stalls_above_it() {
    // Regression: the Can expert approached at its hover height, 5 cm above the can's
    // centre, where the open fingers sweep into the ~12 cm can and push it; it then sat
    // pressed against it (reset seeds 56 and 57 of `--seed 42 --episodes 50`). At the far
    // end of the bin it stalled 1.3 cm above the centre, short of its closing distance
    // (seed 67). Each seed failed all 400 steps before the fix and succeeds now.
    let Some((mut envs, wspec)) = envs(EnvKind::Can, 250, 1) else {
        return;
    };
    let expert = scripted::expert(EnvKind::Can, &wspec).expect("an expert");
    let policy = Noisy {
        expert: expert.as_ref(),
        noise: 0.0,
        recorded: Recorded::Executed,
    };
    for seed in [56, 67] {
        let spec = Episodes {
            episodes: 1,
            max_steps: None,
            seed,
            stop_on_success: true,
        };
        let c = collect_in(&policy, &mut envs, &spec, &mut |_| {}).expect("collect");
        assert_eq!(c.tasks_done, vec![1], "reset seed {seed}");
    }
}

#[test]
fn the_lift_expert_turns_the_fingers_square_to_the_cube() {
    // Regression: the yaw gain had the wrong sign and turned the fingers to 45° off the
    // cube's faces, the worst alignment (the grasp worked anyway, so nothing else saw it).
    let Some(opts) = options(EnvKind::Lift) else {
        return;
    };
    let mut w = WorkerEnv::spawn(&opts).expect("start");
    let mut obs = w.reset_seed(1003).expect("reset");
    let quarter = std::f64::consts::FRAC_PI_2;
    let err = |o: &[f64]| {
        let e = (yaw(&o[3..7]) - yaw(&o[13..17])).rem_euclid(quarter);
        e.min(quarter - e)
    };
    let start = err(&obs);
    for _ in 0..25 {
        let mut a = scripted::LiftExpert::action(&obs);
        a[..3].fill(0.0);
        obs = w.step(&a).expect("step").obs;
    }
    assert!(
        start > 3f64.to_radians(),
        "seed 1003 starts aligned: pick another"
    );
    assert!(
        err(&obs) < 2f64.to_radians(),
        "yaw error {}° after 25 steps (from {}°)",
        err(&obs).to_degrees(),
        start.to_degrees()
    );
}

#[test]
fn can_square_and_transport_build_with_robomimic_low_dim_widths() {
    // (task, observation width, action width): robomimic's low-dim widths.
    let tasks = [
        (EnvKind::Can, 23, 7),
        (EnvKind::Square, 23, 7),
        (EnvKind::Transport, 59, 14),
    ];
    let mut started = Vec::new();
    for (kind, obs, act) in tasks {
        let Some(mut opts) = options(kind) else {
            return;
        };
        opts.horizon = 5;
        started.push((WorkerEnv::spawn(&opts).expect("start"), kind, obs, act));
    }
    for (mut w, kind, obs, act) in started {
        assert_eq!((w.obs_dim(), w.act_dim()), (obs, act), "{kind:?}");
        assert_eq!(w.spec().obs_keys[0].0, "object", "{kind:?}");
        let first = w.reset_seed(3).expect("reset");
        assert_eq!(first.len(), obs);
        for _ in 0..3 {
            let s = w.step(&vec![0.0; act]).expect("step");
            assert_eq!(
                s.tasks_done,
                Some(0),
                "{kind:?}: no success from standing still"
            );
        }
    }
}
