//! Behaviour policies, generated datasets and scripted annotators.

use std::path::PathBuf;
use std::process::Command;

use uapa_core::data::prefs::Vote;
use uapa_core::data::store::{EpisodeEnd, TrajectoryStore};
use uapa_core::envs::ars::train;
use uapa_core::envs::datasets::{generate, Budget, DatasetKind, GenerateSpec, PolicySet};
use uapa_core::envs::rollout::{collect, CollectSpec, RandomPolicy};
use uapa_core::envs::{EnvKind, LocomotionConfig};
use uapa_core::io::d4rl;
use uapa_core::labels::annotators::{label, LabelError, LabelSpec, Noise, Scheme, Unit};

fn committed(env: &str) -> PolicySet {
    let p =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("../datasets/policies/{env}.json"));
    PolicySet::load(&p).unwrap()
}

/// The committed checkpoints are reproduced by their command: re-running its first ten
/// iterations (on one thread instead of all cores) gives bit-identical weights and returns.
#[test]
fn committed_policies_are_reproduced_by_their_command() {
    for env in ["hopper", "halfcheetah"] {
        let set = committed(env);
        assert!(
            set.command
                .starts_with(&format!("uapa policies train {env} ")),
            "{}",
            set.command
        );
        let mut cfg = set.config.clone();
        cfg.iterations = cfg.eval_every;
        cfg.threads = 1;
        let got = train(&cfg, |_| {}).unwrap();
        assert_eq!(got.len(), 2);
        for (k, (g, want)) in got.iter().zip(&set.checkpoints).enumerate() {
            assert_eq!(g.iteration, want.iteration);
            assert_eq!(g.steps, want.steps, "{env} checkpoint {k}");
            assert_eq!(
                g.eval_return.to_bits(),
                want.eval_return.to_bits(),
                "{env} {k}"
            );
            assert_eq!(g.policy, want.policy, "{env} {k}");
        }
    }
}

#[test]
fn committed_policies_are_graded() {
    for env in ["hopper", "halfcheetah"] {
        let s = committed(env);
        let (m, e) = (s.medium(), s.expert());
        let (rm, re) = (s.checkpoints[m].eval_return, s.checkpoints[e].eval_return);
        assert!(m < e && rm < re, "{env}: medium {rm} expert {re}");
        assert!(re > 2000.0, "{env} expert return {re}");
    }
}

fn quick(
    env: EnvKind,
    kind: DatasetKind,
    steps: usize,
    batch: usize,
) -> uapa_core::envs::datasets::Generated {
    let p = committed(env.d4rl_name());
    let pol = (kind != DatasetKind::Random).then_some(&p);
    generate(
        &GenerateSpec {
            env,
            kind,
            budget: Budget::Steps(steps),
            seed: 42,
            batch,
        },
        pol,
        &mut |_| {},
    )
    .unwrap()
}

fn same_store(a: &TrajectoryStore, b: &TrajectoryStore) {
    assert_eq!(a.observations, b.observations);
    assert_eq!(a.next_observations, b.next_observations);
    assert_eq!(a.actions, b.actions);
    assert_eq!(a.rewards, b.rewards);
    assert_eq!(a.terminals, b.terminals);
    assert_eq!(a.timeouts, b.timeouts);
    assert_eq!(a.states, b.states);
    assert_eq!(a.episodes, b.episodes);
}

#[test]
fn generated_datasets_read_back_exactly_and_are_deterministic() {
    let dir = tempfile::tempdir().unwrap();
    for (env, nq) in [(EnvKind::Hopper, 6), (EnvKind::HalfCheetah, 9)] {
        for kind in [
            DatasetKind::Random,
            DatasetKind::MediumReplay,
            DatasetKind::MediumExpert,
        ] {
            let g = quick(env, kind, 2500, 4);
            assert_eq!(g.store.len(), 2500, "{env:?} {kind:?}");
            assert!(g.store.check().is_ok());
            // Never both flags; episodes end exactly at a flag or at the end of the data.
            assert!(g
                .store
                .terminals
                .iter()
                .zip(&g.store.timeouts)
                .all(|(t, o)| !(t & o)));
            let p = dir
                .path()
                .join(format!("{}-{}.hdf5", env.d4rl_name(), kind.as_str()));
            d4rl::write(
                &p,
                &g.store,
                &d4rl::WriteOptions {
                    next_observations: true,
                    qpos_dim: Some(nq),
                    ..Default::default()
                },
            )
            .unwrap();
            let back = d4rl::read(&p, &Default::default()).unwrap();
            same_store(&back, &g.store);
            assert_eq!(
                back.metadata["metadata/name"],
                format!("{}-{}-uapa", env.d4rl_name(), kind.as_str())
            );
        }
    }
    // Same seed, other batch size: identical data.
    let a = quick(EnvKind::Hopper, DatasetKind::Medium, 3000, 1);
    let b = quick(EnvKind::Hopper, DatasetKind::Medium, 3000, 8);
    same_store(&a.store, &b.store);
    assert_eq!(a.returns, b.returns);
}

#[test]
fn hopper_episodes_terminate_when_unhealthy() {
    let c = collect(
        &RandomPolicy,
        &CollectSpec {
            env: LocomotionConfig::new(EnvKind::Hopper),
            episodes: 5,
            max_steps: None,
            batch: 2,
            seed: 7,
        },
    )
    .unwrap();
    assert_eq!(c.store.episodes.len(), 5);
    // Random actions make the hopper fall long before the time limit.
    assert!(c
        .store
        .episodes
        .iter()
        .all(|e| e.end == EpisodeEnd::Terminal && e.len < 1000));
}

fn gym_python() -> Option<PathBuf> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../.deps/venv-gym/bin/python");
    if p.exists() {
        Some(p)
    } else {
        println!("SKIP: {} missing (make test creates it)", p.display());
        None
    }
}

/// A generated file opens in h5py with D4RL's keys and dtypes.
#[test]
fn generated_file_has_d4rl_keys_and_dtypes_in_h5py() {
    let Some(py) = gym_python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("h.hdf5");
    let g = quick(EnvKind::Hopper, DatasetKind::Medium, 1500, 2);
    d4rl::write(
        &p,
        &g.store,
        &d4rl::WriteOptions {
            next_observations: true,
            qpos_dim: Some(6),
            ..Default::default()
        },
    )
    .unwrap();
    let script = r#"
import sys, h5py
f = h5py.File(sys.argv[1], "r")
for k in ["observations", "next_observations", "actions", "rewards", "terminals", "timeouts", "infos/qpos", "infos/qvel"]:
    print(k, f[k].dtype, f[k].shape)
print("metadata", sorted(f["metadata"].keys()))
"#;
    let out = Command::new(py)
        .args(["-c", script, p.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let t = String::from_utf8_lossy(&out.stdout);
    for line in [
        "observations float32 (1500, 11)",
        "next_observations float32 (1500, 11)",
        "actions float32 (1500, 3)",
        "rewards float32 (1500,)",
        "terminals bool (1500,)",
        "timeouts bool (1500,)",
        "infos/qpos float64 (1500, 6)",
        "infos/qvel float64 (1500, 6)",
    ] {
        assert!(t.contains(line), "missing {line:?} in\n{t}");
    }
    assert!(t.contains("'algorithm'") && t.contains("'name'"), "{t}");
}

fn labelled(
    noise: &str,
    pairs: usize,
) -> (
    uapa_core::PreferenceSet,
    uapa_core::labels::annotators::LabelStats,
    TrajectoryStore,
) {
    let g = quick(EnvKind::Hopper, DatasetKind::MediumReplay, 6000, 4);
    let spec = LabelSpec {
        groups: 2,
        rounds: 4,
        voters: 3,
        pairs,
        segment_len: 20,
        noise: vec![Noise::parse(noise).unwrap()],
        scheme: Scheme::AllGroups,
        unit: Unit::Segment,
        horizon: None,
        seed: 42,
    };
    let (set, stats) = label(&g.store, &spec).unwrap();
    (set, stats, g.store)
}

/// Per round, the share of pairs whose round label (`align::data::round_pairs`, the label the
/// losses read) is strictly on the wrong side of ½ (a wrong majority; ½ is no majority),
/// against the segments' true returns.
fn round_label_flips(
    set: &uapa_core::PreferenceSet,
    store: &TrajectoryStore,
    round: u16,
) -> (f64, usize) {
    let ret = |s| segment_return(store, s);
    let (mut wrong, mut n) = (0usize, 0usize);
    for (pair, y) in uapa_core::align::data::round_pairs(set, round, Default::default()) {
        let (a, b) = set.pair_segments(pair);
        if ret(a) == ret(b) {
            continue;
        }
        n += 1;
        if (ret(a) > ret(b) && y < 0.5) || (ret(a) < ret(b) && y > 0.5) {
            wrong += 1;
        }
    }
    (wrong as f64 / n as f64, n)
}

#[test]
fn group_per_round_gives_one_label_per_pair_per_round_at_the_papers_flip_rate() {
    let g = quick(EnvKind::Hopper, DatasetKind::MediumReplay, 6000, 4);
    let spec = |scheme, noise: &str| LabelSpec {
        groups: 4,
        rounds: 4,
        voters: 1,
        pairs: 800,
        segment_len: 20,
        noise: vec![Noise::parse(noise).unwrap()],
        scheme,
        unit: Unit::Segment,
        horizon: None,
        seed: 42,
    };
    let (set, stats) = label(&g.store, &spec(Scheme::GroupPerRound, "reversal:0.2:0.5")).unwrap();
    // Def. 3.1: round n is labelled by group n alone, one vote per pair.
    for round in 0..4 {
        for grp in 0..4 {
            let want = if grp == round { 800 } else { 0 };
            assert_eq!(
                stats.votes[grp][round], want,
                "group {grp} in round {round}"
            );
        }
        let (flips, n) = round_label_flips(&set, &g.store, round as u16);
        let sd = (0.1f64 * 0.9 / n as f64).sqrt();
        assert!(
            (flips - 0.1).abs() < 4.0 * sd,
            "round {round}: flip rate {flips} over {n} pairs (sd {sd})"
        );
    }
    assert_eq!(set.metadata["annotators/scheme"], "group-per-round");
    // All groups voting: a round's label is a 4-vote mean whose majority is wrong only when
    // 3 or 4 of the votes are: 4·0.1³·0.9 + 0.1⁴ ≈ 0.37 % (800 pairs: ~3).
    let (all, _) = label(&g.store, &spec(Scheme::AllGroups, "reversal:0.2:0.5")).unwrap();
    let (flips, _) = round_label_flips(&all, &g.store, 0);
    assert!(flips < 0.015, "all-groups round label flip rate {flips}");
    // The same seed draws the same pairs whatever the noise: `none` is the noise-free set.
    let (clean, _) = label(&g.store, &spec(Scheme::GroupPerRound, "none")).unwrap();
    assert_eq!(clean.segments, set.segments);
    assert_eq!(clean.pairs, set.pairs);
    assert_eq!(round_label_flips(&clean, &g.store, 2).0, 0.0);
    assert_eq!(Scheme::parse("group-per-round"), Ok(Scheme::GroupPerRound));
    assert!(Scheme::parse("every-group")
        .unwrap_err()
        .contains("all-groups or group-per-round"));
}

/// The true return of segment `s` of `store`.
fn segment_return(store: &TrajectoryStore, s: uapa_core::data::prefs::Segment) -> f64 {
    let r = store.rewards.as_ref().unwrap();
    r[s.start as usize..(s.start + s.len as u64) as usize]
        .iter()
        .map(|&x| x as f64)
        .sum()
}

/// Share of decisive votes that go against the segments' true returns, recomputed from the
/// preference set and the dataset (not from the labeller's own bookkeeping).
fn measured_reversal(set: &uapa_core::PreferenceSet, store: &TrajectoryStore) -> (f64, u64, u64) {
    let ret = |s| segment_return(store, s);
    let (mut against, mut n) = (0u64, 0u64);
    for v in &set.votes {
        let (a, b) = set.pair_segments(v.pair);
        let truth = if ret(a) > ret(b) {
            Vote::First
        } else if ret(b) > ret(a) {
            Vote::Second
        } else {
            continue;
        };
        n += (v.first + v.second) as u64;
        against += if truth == Vote::First {
            v.second
        } else {
            v.first
        } as u64;
    }
    (against as f64 / n as f64, n, against)
}

#[test]
fn reversal_noise_matches_its_settings() {
    // Paper default: 20 % of pairs per round, each vote reversed with probability 50 %:
    // 10 % of votes against the truth.
    let (set, stats, store) = labelled("reversal:0.2:0.5", 800);
    let (rate, n, against) = measured_reversal(&set, &store);
    let sd = (0.1f64 * 0.9 / n as f64).sqrt();
    assert!(
        (rate - 0.1).abs() < 4.0 * sd,
        "reversal rate {rate} over {n} votes (sd {sd})"
    );
    // The labeller's own bookkeeping agrees with the recount from the set.
    let bookkept: u64 = stats.against_truth.iter().flatten().sum();
    assert_eq!(bookkept, against);
    let votes: u64 = stats.votes.iter().flatten().sum();
    assert_eq!(votes, 800 * 2 * 4 * 3);
    assert_eq!(set.groups.len(), 2);
    assert_eq!(set.rounds(), vec![0, 1, 2, 3]);
    // Reversals differ between rounds, so majorities flip for some pairs.
    let r = uapa_core::diagnostics::diagnose(&set, Some(&store), &Default::default()).unwrap();
    assert!(r.set.flipped_pairs > 0);
}

#[test]
fn mistake_and_perfect_teachers() {
    let (set, _, store) = labelled("mistake:0.3", 600);
    let (rate, n, _) = measured_reversal(&set, &store);
    let sd = (0.3f64 * 0.7 / n as f64).sqrt();
    assert!((rate - 0.3).abs() < 4.0 * sd, "mistake rate {rate} (n {n})");
    let (set, _, store) = labelled("none", 300);
    assert_eq!(measured_reversal(&set, &store).0, 0.0);
    // Equal teacher: more ties as the threshold grows.
    let (a, _, _) = labelled("equal:0.05", 300);
    let (b, _, _) = labelled("equal:0.5", 300);
    assert!(b.tally(None).tie > a.tally(None).tie);
    assert!(Noise::parse("reversal:1.5:0.5").is_err());
    assert!(Noise::parse("bogus").is_err());
}

#[test]
fn stochastic_myopic_and_skip_teachers() {
    // Boltzmann voters err more at a higher temperature.
    let (cold, _, store) = labelled("stochastic:1:1", 400);
    let (hot, _, _) = labelled("stochastic:3:3", 400);
    let (rc, _, _) = measured_reversal(&cold, &store);
    let (rh, _, _) = measured_reversal(&hot, &store);
    assert!(rc > 0.0 && rh > rc, "T=1: {rc}, T=3: {rh}");
    // A discount of 1 is the undiscounted return: no errors; a short horizon makes some.
    let (far, _, _) = labelled("myopic:1:1", 300);
    assert_eq!(measured_reversal(&far, &store).0, 0.0);
    let (near, _, _) = labelled("myopic:0.5:0.5", 300);
    assert!(measured_reversal(&near, &store).0 > 0.0);
    // Skip: pairs whose two segments both lie below the median are skipped, about ¼ of them.
    let (_, stats, _) = labelled("skip:0.5", 2000);
    let skipped: u64 = stats.skipped.iter().flatten().sum();
    let cast: u64 = stats.votes.iter().flatten().sum();
    let frac = skipped as f64 / (skipped + cast) as f64;
    assert!((frac - 0.25).abs() < 0.05, "skipped {frac}");
}

#[test]
fn hopper_v2_rule_pays_the_healthy_reward_on_the_final_step() {
    use uapa_core::envs::{HopperRule, Locomotion};
    let run = |rule| {
        let mut cfg = LocomotionConfig::new(EnvKind::Hopper);
        cfg.hopper_rule = rule;
        let mut env = Locomotion::new(cfg).unwrap();
        let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(3);
        env.reset(&mut rng);
        let mut rewards = Vec::new();
        loop {
            let s = env.step(&[1.0, -1.0, 1.0]);
            rewards.push(s.reward);
            if s.terminated {
                return rewards;
            }
        }
    };
    let (v5, v2) = (run(HopperRule::V5), run(HopperRule::V2));
    assert_eq!(v5.len(), v2.len());
    let n = v5.len();
    assert_eq!(&v5[..n - 1], &v2[..n - 1]);
    assert_eq!(v2[n - 1] - v5[n - 1], 1.0);
}

/// The skeleton and pose recordings draw: Hopper's bodies and joints as its XML names them,
/// and body positions from the XML's offsets by hand (rootz has ref 1.25, so the torso frame
/// sits at (rootx, 0, rootz); with every hinge at 0 the thigh, leg and foot hang 0.2, 0.7 and
/// (0.35 down, 0.13 forward) below their parents).
#[test]
fn hopper_skeleton_and_pose_follow_the_model() {
    use uapa_core::envs::{Env, Locomotion};
    let mut env = Locomotion::new(LocomotionConfig::new(EnvKind::Hopper)).unwrap();
    let sk = env.skeleton().unwrap();
    assert_eq!(sk.bodies, ["world", "torso", "thigh", "leg", "foot"]);
    assert_eq!(sk.parents, [0, 0, 1, 2, 3]);
    assert_eq!(
        sk.joints,
        [
            "rootx",
            "rootz",
            "rooty",
            "thigh_joint",
            "leg_joint",
            "foot_joint"
        ]
    );
    env.reset_to(&[0.3, 1.1, 0.0, 0.0, 0.0, 0.0], &[0.0; 6]);
    let pose = env.pose().unwrap();
    assert_eq!(pose.joints, [0.3, 1.1, 0.0, 0.0, 0.0, 0.0]);
    let want = [
        [0.0, 0.0, 0.0],
        [0.3, 0.0, 1.1],
        [0.3, 0.0, 0.9],
        [0.3, 0.0, 0.2],
        [0.43, 0.0, -0.15],
    ];
    for (got, want) in pose.bodies.iter().zip(want) {
        for d in 0..3 {
            assert!((got[d] - want[d]).abs() < 1e-9, "{got:?} vs {want:?}");
        }
    }
}

#[test]
fn trajectory_pairs_compare_whole_episodes_that_recur_across_pairs() {
    let g = quick(EnvKind::Hopper, DatasetKind::MediumReplay, 6000, 4);
    let eps: Vec<_> = g.store.episodes.iter().filter(|e| e.len >= 2).collect();
    let k = eps.len();
    let pairs = k.min(60);
    let spec = LabelSpec {
        groups: 2,
        rounds: 2,
        voters: 1,
        pairs,
        segment_len: 20,
        noise: vec![Noise::None],
        scheme: Scheme::GroupPerRound,
        unit: Unit::Trajectory,
        horizon: None,
        seed: 7,
    };
    let (set, _) = label(&g.store, &spec).unwrap();
    // Every segment is a whole episode.
    for s in &set.segments {
        assert!(
            eps.iter()
                .any(|e| e.start as u64 == s.start && e.len as u32 == s.len),
            "{s:?} is not an episode"
        );
    }
    // Pairs are distinct, and episodes recur: fewer segments than pair sides.
    let mut distinct: Vec<(u32, u32)> = set
        .pairs
        .iter()
        .map(|p| (p.a.min(p.b), p.a.max(p.b)))
        .collect();
    distinct.sort();
    distinct.dedup();
    assert_eq!(distinct.len(), set.pairs.len());
    assert!(
        set.segments.len() < 2 * set.pairs.len(),
        "{} segments for {} pairs",
        set.segments.len(),
        set.pairs.len()
    );
    assert_eq!(set.metadata["annotators/unit"], "trajectory");
    // Noise-free votes follow the episode returns.
    assert_eq!(round_label_flips(&set, &g.store, 0).0, 0.0);
    // Asking for more distinct pairs than the episodes give is a clear error.
    let too_many = LabelSpec {
        pairs: k * (k - 1) / 2 + 1,
        ..spec
    };
    assert!(matches!(
        label(&g.store, &too_many),
        Err(LabelError::TooFewTrajectories { .. })
    ));
}

/// Three manipulation-like episodes: a quick success (3 rows, terminal, ending at reward
/// 1), a slow success (6 rows) and a failure that runs to the horizon (10 rows of 0.4, a
/// time-out). Their plain sums rank the failure first and the slow success above the quick.
fn success_store() -> TrajectoryStore {
    let rewards: Vec<f32> = [0.3, 0.6, 1.0]
        .into_iter()
        .chain([0.2, 0.3, 0.4, 0.5, 0.6, 1.0])
        .chain([0.4; 10])
        .collect();
    let n = rewards.len();
    let mut terminals = vec![false; n];
    let mut timeouts = vec![false; n];
    terminals[2] = true;
    terminals[8] = true;
    timeouts[n - 1] = true;
    TrajectoryStore {
        observations: uapa_core::data::store::Matrix::new(n, 1, vec![0.0; n]).unwrap(),
        actions: uapa_core::data::store::Matrix::new(n, 1, vec![0.0; n]).unwrap(),
        episodes: TrajectoryStore::episodes_from_flags(&terminals, &timeouts, Some(&rewards)),
        rewards: Some(rewards),
        terminals,
        timeouts,
        ..Default::default()
    }
}

#[test]
fn padded_returns_rank_successes_by_speed_and_above_failures() {
    let st = success_store();
    let h = 10;
    // By hand: 1.9 + 7·1.0; 3.0 + 4·1.0; the failure ends in a time-out: its plain 4.0.
    let quick = st.padded_return(0, 3, h).unwrap();
    let slow = st.padded_return(3, 6, h).unwrap();
    let fail = st.padded_return(9, 10, h).unwrap();
    assert!((quick - 8.9).abs() < 1e-6, "{quick}");
    assert!((slow - 7.0).abs() < 1e-6, "{slow}");
    assert!((fail - 4.0).abs() < 1e-6, "{fail}");
    // The plain sums are the other way round.
    let plain = |s, n| st.segment_return(s, n).unwrap();
    assert!(plain(9, 10) > plain(3, 6) && plain(3, 6) > plain(0, 3));

    let spec = |horizon| LabelSpec {
        groups: 1,
        rounds: 1,
        voters: 1,
        pairs: 3,
        segment_len: 2,
        noise: vec![Noise::None],
        scheme: Scheme::GroupPerRound,
        unit: Unit::Trajectory,
        horizon,
        seed: 3,
    };
    // Noise-free whole-episode votes: the first of each pair wins iff it scores higher.
    let wins = |set: &uapa_core::PreferenceSet, score: &dyn Fn(u64) -> f64| {
        set.pairs.iter().all(|p| {
            let (a, b) = (&set.segments[p.a as usize], &set.segments[p.b as usize]);
            let y = uapa_core::align::data::round_pairs(set, 0, Default::default())
                .into_iter()
                .find(|(q, _)| set.pairs[*q as usize] == *p)
                .unwrap()
                .1;
            (y > 0.5) == (score(a.start) > score(b.start))
        })
    };
    let by_start = |s: u64| match s {
        0 => quick,
        3 => slow,
        _ => fail,
    };
    let (padded, _) = label(&st, &spec(Some(h))).unwrap();
    assert_eq!(padded.pairs.len(), 3);
    assert!(wins(&padded, &by_start));
    assert_eq!(padded.metadata["annotators/horizon"], "10");
    // The instruments read the set's horizon and score the episodes alike.
    let r = uapa_core::diagnostics::posteriors::segment_returns(&padded, &st)
        .unwrap()
        .unwrap();
    for (s, got) in padded.segments.iter().zip(r) {
        assert!((got - by_start(s.start)).abs() < 1e-6);
    }
    // Without a horizon the plain sums decide: the failure wins its pairs.
    let (plain_set, _) = label(&st, &spec(None)).unwrap();
    let len_at = |s: u64| {
        st.episodes
            .iter()
            .find(|e| e.start as u64 == s)
            .unwrap()
            .len
    };
    assert!(wins(&plain_set, &|s| plain(s as usize, len_at(s))));
    assert!(!plain_set.metadata.contains_key("annotators/horizon"));
}
