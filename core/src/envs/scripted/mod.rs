//! Scripted experts for the manipulation tasks, to make demonstrations without downloading
//! robomimic's datasets.
//!
//! Each expert is a state machine decided from the current observation alone (and scene
//! constants the worker sends once, [`crate::envs::reply::WorkerSpec::privileged`]), so it needs no
//! memory and any state is a valid start: a perturbed episode recovers where it is. The
//! Transport expert is the exception: its two-arm hand-over is a sequence whose stages look
//! alike in one observation, so it keeps a memory per episode ([`Expert::start_episode`]). Actions are
//! robomimic's OSC_POSE deltas (3 translation, 3 axis-angle, gripper; 1 = 5 cm or 0.5 rad) with
//! Gaussian noise on the three translation actions (`noise`, in action units) to grade the
//! demonstrations. Observations are the worker's robomimic low-dim keys in sorted order
//! (`object`, `robot0_eef_pos`, `robot0_eef_quat` (x, y, z, w), `robot0_gripper_qpos`).
//!
//! | expert | task | file |
//! |---|---|---|
//! | [`LiftExpert`] | Lift | [`lift`] |
//! | [`CanExpert`] | PickPlaceCan | [`can`] |
//! | [`SquareExpert`] | NutAssemblySquare | [`square`] |
//! | [`TransportExpert`] | TwoArmTransport (two arms; remembers within an episode) | [`transport`] |
//! | [`KitchenExpert`] | FrankaKitchen-v1 (joint velocities, its own kinematics) | [`kitchen`] |
//!
//! [`geometry`] holds the small linear algebra of the Kitchen expert's own kinematics.
//! Success rates per noise level are in `datasets/README.md`. May import `envs::rollout`,
//! `envs::reply` and `envs::EnvKind` only.

pub mod can;
pub mod geometry;
pub mod kitchen;
pub mod lift;
pub mod square;
pub mod transport;

use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

pub use can::CanExpert;
pub use kitchen::KitchenExpert;
pub use lift::LiftExpert;
pub use square::SquareExpert;
pub use transport::TransportExpert;

use super::reply::WorkerSpec;
use super::rollout::{Memory, Policy};
use super::EnvKind;

/// Proportional gain from a position error (metres) to an OSC_POSE action (1 = 5 cm): an
/// error of 10 cm or more is a full step.
pub(crate) const GAIN: f64 = 10.0;

/// Gain from a yaw error (radians) to the z-rotation action (1 = 0.5 rad). The sign is
/// OSC_POSE's as measured in the worker: a positive z-rotation action raises the yaw of
/// `robot0_eef_quat` (see [`yaw`]).
pub(crate) const YAW_GAIN: f64 = 3.0;

/// `GAIN · e` clamped to an action.
pub(crate) fn p(e: f64) -> f64 {
    (GAIN * e).clamp(-1.0, 1.0)
}

/// The action that moves by `GAIN · d` (`d`: position error in metres) with the gripper at
/// `grip` (−1 open, 1 closed) and no rotation: the servo every phase of the experts uses.
pub(crate) fn toward(d: [f64; 3], grip: f64) -> [f64; 7] {
    [p(d[0]), p(d[1]), p(d[2]), 0.0, 0.0, 0.0, grip]
}

/// The z-rotation action that turns a yaw error `err` (target − current, radians) away.
pub(crate) fn turn(err: f64) -> f64 {
    (YAW_GAIN * err).clamp(-1.0, 1.0)
}

/// Yaw (rotation about the world z axis) of an (x, y, z, w) quaternion.
pub fn yaw(q: &[f64]) -> f64 {
    let (x, y, z, w) = (q[0], q[1], q[2], q[3]);
    (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z))
}

/// `a` wrapped into [−period/2, period/2).
pub fn wrap(a: f64, period: f64) -> f64 {
    (a + period / 2.0).rem_euclid(period) - period / 2.0
}

/// Writes `a` into `out` with N(0, noise²) added to the values at `which` (clamped to the
/// action range), drawn in that order.
fn noisy(a: &[f64], which: &[usize], noise: f64, rng: &mut ChaCha8Rng, out: &mut [f64]) {
    out.copy_from_slice(a);
    if noise > 0.0 {
        let n = Normal::new(0.0, noise).expect("finite noise");
        for &i in which {
            if let Some(x) = out.get_mut(i) {
                *x = (*x + n.sample(rng)).clamp(-1.0, 1.0);
            }
        }
    }
}

/// A noiseless expert: the action for an observation.
pub trait Expert: Send + Sync {
    /// The noiseless action for `obs`, as wide as the task's actions: 7 OSC_POSE values
    /// for the one-arm robosuite tasks, 14 for Transport's two arms, 9 joint velocities for
    /// Franka Kitchen. An expert with memory ([`Expert::start_episode`]) acts here as on an
    /// episode's first step.
    fn action(&self, obs: &[f64]) -> Vec<f64>;
    /// A fresh memory for a new episode: `None` (the default) for the experts that decide
    /// from the observation alone.
    fn start_episode(&self) -> Option<Memory> {
        None
    }
    /// The action for `obs` with the episode's memory, which the expert updates. By
    /// default [`Expert::action`].
    fn action_remembering(&self, obs: &[f64], memory: &mut Option<Memory>) -> Vec<f64> {
        let _ = memory;
        self.action(obs)
    }
    /// Which action values the graded noise perturbs: OSC_POSE's three translations unless
    /// the expert says otherwise.
    fn noisy_actions(&self) -> &'static [usize] {
        &[0, 1, 2]
    }
    /// The task's short name (`lift`, `can`, …).
    fn task(&self) -> &'static str;
}

/// Which action a scripted demonstration records for a step.
///
/// `Executed` (the default) records what the arm did, noise included: the demonstrations
/// are then of graded quality, the spread preference labels need. `Expert` records the
/// expert's own, noiseless action for the state the noisy execution reached: DART (Laskey
/// et al., 2017, "DART: Noise Injection for Robust Imitation Learning"). Its data show
/// how to recover from perturbed states, which a policy cloned from noiseless or
/// executed-noise demonstrations never sees; on Franka Kitchen a BC policy of such data
/// leaves the demonstrated states after a few wrong steps and does not come back
/// (`datasets/README.md`). Rewards, dones and successes stay those of the executed
/// episode, so DART data are for training a reference: segment preference labels cut from
/// them (`label.unit = "segment"`) would rank windows by returns their recorded actions did
/// not earn. The robot presets label the reference's own rollouts instead.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Recorded {
    /// The executed, noisy action.
    #[default]
    Executed,
    /// The expert's noiseless action (DART).
    Expert,
}

impl Recorded {
    /// The names [`Recorded::parse`] accepts.
    pub const NAMES: &'static str = "executed or expert";

    /// `executed` or `expert`.
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "executed" => Some(Recorded::Executed),
            "expert" => Some(Recorded::Expert),
            _ => None,
        }
    }

    /// Whether this is the default, [`Recorded::Executed`] (left out of configs then).
    pub fn is_executed(&self) -> bool {
        *self == Recorded::Executed
    }

    /// The name [`Recorded::parse`] reads.
    pub fn name(self) -> &'static str {
        match self {
            Recorded::Executed => "executed",
            Recorded::Expert => "expert",
        }
    }
}

/// An [`Expert`] with Gaussian noise on its translation actions: a [`Policy`].
pub struct Noisy<'a> {
    /// The expert.
    pub expert: &'a dyn Expert,
    /// Standard deviation of the noise on the three translation actions.
    pub noise: f64,
    /// The action recorded: the executed one or the expert's own.
    pub recorded: Recorded,
}

impl Policy for Noisy<'_> {
    fn act(&self, obs: &[f64], rng: &mut ChaCha8Rng, out: &mut [f64]) {
        let a = self.expert.action(obs);
        noisy(&a, self.expert.noisy_actions(), self.noise, rng, out);
    }

    fn act_recorded(
        &self,
        obs: &[f64],
        rng: &mut ChaCha8Rng,
        out: &mut [f64],
        recorded: &mut [f64],
    ) {
        self.act_remembering(obs, &mut None, rng, out, recorded);
    }

    fn start_episode(&self) -> Option<Memory> {
        self.expert.start_episode()
    }

    fn act_remembering(
        &self,
        obs: &[f64],
        memory: &mut Option<Memory>,
        rng: &mut ChaCha8Rng,
        out: &mut [f64],
        recorded: &mut [f64],
    ) {
        let a = self.expert.action_remembering(obs, memory);
        noisy(&a, self.expert.noisy_actions(), self.noise, rng, out);
        match self.recorded {
            Recorded::Executed => recorded.copy_from_slice(out),
            Recorded::Expert => recorded.copy_from_slice(&a),
        }
    }

    fn name(&self) -> String {
        let dart = match self.recorded {
            Recorded::Executed => "",
            Recorded::Expert => "-dart",
        };
        format!("{}-expert-noise{}{dart}", self.expert.task(), self.noise)
    }
}

/// The tasks that have a scripted expert ([`expert`] builds one for each).
pub const TASKS: [EnvKind; 5] = [
    EnvKind::Lift,
    EnvKind::Can,
    EnvKind::Square,
    EnvKind::Transport,
    EnvKind::Kitchen,
];

/// The scripted expert of `env`, built from its worker's spec (observation width, scene
/// constants), or why there is none.
pub fn expert(env: EnvKind, spec: &WorkerSpec) -> Result<Box<dyn Expert>, String> {
    let (want, e): (usize, Box<dyn Expert>) = match env {
        EnvKind::Lift => (19, Box::new(LiftExpert)),
        EnvKind::Can => (23, Box::new(CanExpert::new(spec)?)),
        EnvKind::Square => (23, Box::new(SquareExpert::new(spec)?)),
        EnvKind::Transport => (59, Box::new(TransportExpert)),
        EnvKind::Kitchen => (59, Box::new(KitchenExpert::new(spec)?)),
        other => {
            return Err(format!(
                "no scripted expert for {} (lift, can, square, transport and kitchen have one)",
                other.d4rl_name()
            ))
        }
    };
    if spec.obs_dim() != want {
        return Err(format!(
            "the {} expert reads {want} observation values, the worker sends {}",
            e.task(),
            spec.obs_dim()
        ));
    }
    Ok(e)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_listed_task_has_an_expert_and_no_other() {
        let spec = WorkerSpec::empty();
        for env in EnvKind::ALL {
            let msg = match expert(env, &spec) {
                Ok(_) => String::new(),
                Err(e) => e,
            };
            assert_eq!(
                !msg.contains("no scripted expert"),
                TASKS.contains(&env),
                "{env:?}: {msg}"
            );
        }
    }

    /// An expert whose action is fixed: what `Noisy` records is then checkable exactly.
    struct Fixed;
    impl Expert for Fixed {
        fn action(&self, _obs: &[f64]) -> Vec<f64> {
            vec![0.5, -0.25, 0.0, 0.1, 0.0, 0.0, 1.0]
        }
        fn task(&self) -> &'static str {
            "fixed"
        }
    }

    #[test]
    fn dart_records_the_expert_action_and_executes_the_noisy_one() {
        use rand::SeedableRng;
        let a = Fixed.action(&[]);
        for recorded in [Recorded::Executed, Recorded::Expert] {
            let p = Noisy {
                expert: &Fixed,
                noise: 0.3,
                recorded,
            };
            let mut rng = ChaCha8Rng::seed_from_u64(7);
            let (mut out, mut rec) = (vec![0.0; 7], vec![0.0; 7]);
            p.act_recorded(&[], &mut rng, &mut out, &mut rec);
            // The noise moves the three translations only.
            assert!((0..3).all(|i| out[i] != a[i]), "{out:?}");
            assert_eq!(out[3..], a[3..]);
            match recorded {
                Recorded::Executed => assert_eq!(rec, out),
                Recorded::Expert => assert_eq!(rec, a),
            }
            // The executed action is the same whichever is recorded (same RNG draws).
            let mut rng = ChaCha8Rng::seed_from_u64(7);
            let mut plain = vec![0.0; 7];
            p.act(&[], &mut rng, &mut plain);
            assert_eq!(plain, out);
        }
        assert_eq!(Recorded::parse("expert"), Some(Recorded::Expert));
        assert_eq!(Recorded::parse("executed"), Some(Recorded::Executed));
        assert_eq!(Recorded::parse("dart"), None);
    }

    #[test]
    fn yaw_and_wrap_match_hand_values() {
        let h = 0.3f64;
        assert!((yaw(&[0.0, 0.0, h.sin(), h.cos()]) - 0.6).abs() < 1e-12);
        // 180° about x (the gripper pointing down) has no yaw.
        assert!(yaw(&[1.0, 0.0, 0.0, 0.0]).abs() < 1e-12);
        assert!((wrap(3.5, std::f64::consts::PI) - (3.5 - std::f64::consts::PI)).abs() < 1e-12);
        assert!((wrap(-0.2, 1.0) + 0.2).abs() < 1e-12);
        assert_eq!(turn(1.0), 1.0);
        assert!((turn(-0.1) + 0.3).abs() < 1e-12);
    }
}
