//! Environments: MuJoCo locomotion with gymnasium's v5 semantics, and the `Env` trait every
//! simulator (later also the Python manipulation workers) implements.

pub mod ars;
pub mod locomotion;
pub mod rollout;

use std::path::PathBuf;

pub use locomotion::{HopperRule, Locomotion, LocomotionConfig};

/// What one environment step returns.
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    /// Observation after the step.
    pub obs: Vec<f64>,
    /// Reward of the step.
    pub reward: f64,
    /// The episode ended for a reason inside the task (e.g. the hopper fell).
    pub terminated: bool,
}

/// A simulator with continuous actions.
pub trait Env {
    /// Observation width.
    fn obs_dim(&self) -> usize;
    /// Action width.
    fn act_dim(&self) -> usize;
    /// Time limit of an episode, in steps.
    fn max_episode_steps(&self) -> usize;
    /// Starts an episode from the environment's own seeded reset distribution.
    fn reset(&mut self, rng: &mut dyn rand::Rng) -> Vec<f64>;
    /// Applies `action`.
    fn step(&mut self, action: &[f64]) -> Step;
    /// The simulator state to store with the data (e.g. MuJoCo qpos ++ qvel).
    fn state(&self) -> Vec<f64>;
    /// The bodies and joints [`Env::pose`] reports on, for recordings; `None` when the
    /// simulator has no bodies to show.
    fn skeleton(&self) -> Option<Skeleton> {
        None
    }
    /// Where the bodies are now and the joints' positions, in [`Env::skeleton`]'s order.
    fn pose(&self) -> Option<Pose> {
        None
    }
}

/// The rigid bodies and joints of a simulator, named as in its model.
#[derive(Debug, Clone, PartialEq)]
pub struct Skeleton {
    /// Body names (the world body included, as MuJoCo numbers them).
    pub bodies: Vec<String>,
    /// Parent body of each body (the world body is its own parent).
    pub parents: Vec<usize>,
    /// Names of the one-degree-of-freedom joints (hinges, slides).
    pub joints: Vec<String>,
}

/// One instant of a [`Skeleton`].
#[derive(Debug, Clone, PartialEq)]
pub struct Pose {
    /// World position of every body frame (metres).
    pub bodies: Vec<[f64; 3]>,
    /// Position of every joint (radians for hinges, metres for slides).
    pub joints: Vec<f64>,
}

/// One step of an evaluation rollout, as reported to observers (recordings).
pub struct Frame<'a> {
    /// Episode within the evaluation.
    pub episode: usize,
    /// Step within the episode (0 is the state after reset, before any action).
    pub t: usize,
    /// Reward of the step that led here (0 at `t = 0`).
    pub reward: f64,
    /// The environment after the step; ask it for [`Env::pose`] only when needed.
    pub env: &'a dyn Env,
}

/// The locomotion tasks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum EnvKind {
    /// HalfCheetah (17-D observation, 6-D action).
    HalfCheetah,
    /// Hopper (11-D observation, 3-D action).
    Hopper,
}

impl EnvKind {
    /// Parses `halfcheetah`, `half-cheetah`, `HalfCheetah`, `hopper` (case-insensitive).
    pub fn parse(s: &str) -> Option<EnvKind> {
        match s.to_ascii_lowercase().replace(['-', '_'], "").as_str() {
            "halfcheetah" => Some(EnvKind::HalfCheetah),
            "hopper" => Some(EnvKind::Hopper),
            _ => None,
        }
    }

    /// Name as D4RL spells it in dataset names (`halfcheetah`, `hopper`).
    pub fn d4rl_name(self) -> &'static str {
        match self {
            EnvKind::HalfCheetah => "halfcheetah",
            EnvKind::Hopper => "hopper",
        }
    }

    /// gymnasium's model file.
    pub fn xml_file(self) -> &'static str {
        match self {
            EnvKind::HalfCheetah => "half_cheetah.xml",
            EnvKind::Hopper => "hopper.xml",
        }
    }

    /// D4RL's reference returns (random, expert) for the normalised score.
    pub fn d4rl_reference(self) -> (f64, f64) {
        match self {
            EnvKind::HalfCheetah => (-280.178953, 12135.0),
            EnvKind::Hopper => (-20.272305, 3234.3),
        }
    }

    /// D4RL normalised score: 100 · (R − R_random) / (R_expert − R_random).
    pub fn normalised_score(self, ret: f64) -> f64 {
        let (lo, hi) = self.d4rl_reference();
        100.0 * (ret - lo) / (hi - lo)
    }
}

/// Folder with gymnasium's MJCF files: `$UAPA_ASSETS`, else `.deps/gymnasium/assets` in
/// this checkout (put there by `make`, from the gymnasium wheel).
pub fn assets_dir() -> PathBuf {
    std::env::var_os("UAPA_ASSETS")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../.deps/gymnasium/assets")
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normalised_scores_use_d4rl_references() {
        assert_eq!(EnvKind::Hopper.normalised_score(-20.272305), 0.0);
        assert!((EnvKind::HalfCheetah.normalised_score(12135.0) - 100.0).abs() < 1e-12);
        assert_eq!(EnvKind::parse("Half-Cheetah"), Some(EnvKind::HalfCheetah));
        assert_eq!(EnvKind::parse("walker"), None);
    }
}
