//! Helpers shared by the integration tests: fixture lookup and small synthetic stores.

#![allow(dead_code)]

use std::path::PathBuf;

use uapa_core::data::prefs::{Group, GroupKind};
use uapa_core::data::store::{Matrix, TrajectoryStore};

/// A group of `kind` named `name`, with no source files.
pub fn group(name: &str, kind: GroupKind) -> Group {
    Group {
        name: name.into(),
        kind,
        sources: vec![],
        note: String::new(),
    }
}

/// The shared fixtures folder: `$UAPA_FIXTURES`, else `../shared/fixtures` beside the repo.
/// Returns `None` (after printing why) when it is absent, so the caller can skip.
pub fn fixtures() -> Option<PathBuf> {
    let dir = std::env::var_os("UAPA_FIXTURES")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/fixtures"));
    if dir.is_dir() {
        Some(dir)
    } else {
        println!(
            "SKIP: fixtures folder {} not found (set UAPA_FIXTURES to the shared fixtures)",
            dir.display()
        );
        None
    }
}

/// A store with episodes of the given lengths; the last episode ends with `last_end`
/// ("terminal", "timeout" or "partial"), earlier ones alternate terminal / timeout.
/// Values are distinct and exactly representable in f32 so round trips compare exactly.
pub fn synthetic_store(
    lens: &[usize],
    obs_dim: usize,
    act_dim: usize,
    last_end: &str,
) -> TrajectoryStore {
    let n: usize = lens.iter().sum();
    let obs: Vec<f32> = (0..n * obs_dim).map(|i| i as f32 * 0.25 - 3.0).collect();
    let act: Vec<f32> = (0..n * act_dim)
        .map(|i| (i % 7) as f32 * 0.125 - 0.5)
        .collect();
    let rewards: Vec<f32> = (0..n).map(|i| (i % 5) as f32 * 0.5).collect();
    let mut terminals = vec![false; n];
    let mut timeouts = vec![false; n];
    let mut end = 0;
    for (k, &l) in lens.iter().enumerate() {
        end += l;
        let last = k + 1 == lens.len();
        let kind = if last {
            last_end
        } else if k % 2 == 0 {
            "terminal"
        } else {
            "timeout"
        };
        match kind {
            "terminal" => terminals[end - 1] = true,
            "timeout" => timeouts[end - 1] = true,
            _ => {}
        }
    }
    let episodes = TrajectoryStore::episodes_from_flags(&terminals, &timeouts, Some(&rewards));
    TrajectoryStore {
        observations: Matrix::new(n, obs_dim, obs).unwrap(),
        actions: Matrix::new(n, act_dim, act).unwrap(),
        rewards: Some(rewards),
        terminals,
        timeouts,
        episodes,
        ..Default::default()
    }
}

/// A generated Hopper dataset (the committed behaviour policies, 8 environments in lockstep).
pub fn hopper(
    kind: uapa_core::envs::datasets::DatasetKind,
    steps: usize,
    seed: u64,
) -> uapa_core::TrajectoryStore {
    use uapa_core::envs::datasets::{generate, Budget, GenerateSpec, PolicySet};
    use uapa_core::envs::EnvKind;
    let spec = GenerateSpec {
        env: EnvKind::Hopper,
        kind,
        budget: Budget::Steps(steps),
        seed,
        batch: 8,
    };
    generate(
        &spec,
        PolicySet::embedded(EnvKind::Hopper).as_ref(),
        &mut |_| {},
    )
    .unwrap()
    .store
}

/// `n` draws of the 1-D bimodal target the generative tests learn: modes at ±0.6, equally
/// likely (alternating items), spread 0.03.
pub fn bimodal(rng: &mut rand_chacha::ChaCha8Rng, n: usize) -> Vec<f32> {
    (0..n)
        .map(|i| {
            let z: f32 = rand_distr::Distribution::sample(&rand_distr::StandardNormal, rng);
            if i % 2 == 0 {
                0.6 + 0.03 * z
            } else {
                -0.6 + 0.03 * z
            }
        })
        .collect()
}
