//! Scripted experts for the manipulation tasks, to make demonstrations without downloading
//! robomimic's datasets.
//!
//! [`LiftExpert`] reads robomimic's Lift observation, keys in sorted order as the worker
//! sends them (`object` 0..10 with the cube position 0..3 and quaternion 3..7 (x, y, z, w),
//! `robot0_eef_pos` 10..13, `robot0_eef_quat` 13..17, `robot0_gripper_qpos` 17..19) and drives OSC_POSE deltas through four phases
//! decided from the observation alone (so it needs no memory and any state is a valid start):
//! move above the cube with the gripper open, turning to the cube's yaw (modulo 90°);
//! descend; close; lift once the fingers have closed on the cube. Without noise it lifts the
//! cube in every one of 10 seeded episodes (measured while writing it, `scripts/` worker and
//! robosuite 1.4.1). Gaussian noise on the translation deltas (`noise`, in action units)
//! grades the demonstrations: 0.2 → ~80 %, 0.5 and 1.0 → ~50 % success in 150 steps.

use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use super::rollout::Policy;

/// Height above the cube's centre to hover at before descending (metres).
const HOVER: f64 = 0.05;
/// Horizontal distance under which the gripper counts as above the cube (metres).
const ALIGNED: f64 = 0.01;
/// Distance to the cube's centre at which the gripper closes (metres).
const AT_CUBE: f64 = 0.012;
/// Finger gap (metres) below which the fingers have closed on the 4 cm cube (open: 8 cm).
const CLOSED: f64 = 0.066;
/// Cube height (metres) above which it counts as lifted off the 0.8 m table.
const LIFTED: f64 = 0.86;
/// Proportional gain from a position error (metres) to an OSC_POSE action (1 = 5 cm).
const GAIN: f64 = 10.0;
/// Gain from a yaw error (radians) to the z-rotation action (1 = 0.5 rad).
const YAW_GAIN: f64 = 3.0;

/// A phase-based Lift expert with Gaussian noise on its translation actions.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LiftExpert {
    /// Standard deviation of the noise added to the three translation actions.
    pub noise: f64,
}

/// Yaw (rotation about the world z axis) of an (x, y, z, w) quaternion.
fn yaw(q: &[f64]) -> f64 {
    let (x, y, z, w) = (q[0], q[1], q[2], q[3]);
    (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z))
}

impl LiftExpert {
    /// The noiseless action for a Lift observation (7 values: OSC_POSE deltas, gripper).
    pub fn action(obs: &[f64]) -> [f64; 7] {
        let cube = &obs[0..3];
        let eef = &obs[10..13];
        let gap = obs[17] - obs[18];
        let d = [cube[0] - eef[0], cube[1] - eef[1], cube[2] - eef[2]];
        let horizontal = d[0].hypot(d[1]);
        let dist = (horizontal * horizontal + d[2] * d[2]).sqrt();
        let p = |e: f64| (GAIN * e).clamp(-1.0, 1.0);
        let mut a = [0.0; 7];
        if cube[2] > LIFTED {
            // Lifted: keep it centred and go up.
            a[0] = p(d[0]);
            a[1] = p(d[1]);
            a[2] = 1.0;
            a[6] = 1.0;
        } else if dist < AT_CUBE {
            a[6] = 1.0;
            a[2] = if gap < CLOSED { 1.0 } else { 0.0 };
        } else if horizontal < ALIGNED {
            a[0] = p(d[0]);
            a[1] = p(d[1]);
            a[2] = p(d[2]);
            a[6] = -1.0;
        } else {
            a[0] = p(d[0]);
            a[1] = p(d[1]);
            a[2] = p(d[2] + HOVER);
            a[6] = -1.0;
        }
        // Turn the fingers square to the cube: the smallest yaw error modulo 90°. The sign
        // is OSC_POSE's: a positive z-rotation action lowers the measured yaw difference.
        let quarter = std::f64::consts::FRAC_PI_2;
        let err = (yaw(&obs[3..7]) - yaw(&obs[13..17]) + quarter / 2.0).rem_euclid(quarter)
            - quarter / 2.0;
        a[5] = (-YAW_GAIN * err).clamp(-1.0, 1.0);
        a
    }
}

impl Policy for LiftExpert {
    fn act(&self, obs: &[f64], rng: &mut ChaCha8Rng, out: &mut [f64]) {
        let a = Self::action(obs);
        out.copy_from_slice(&a);
        if self.noise > 0.0 {
            let n = Normal::new(0.0, self.noise).expect("finite noise");
            for x in out.iter_mut().take(3) {
                *x = (*x + n.sample(rng)).clamp(-1.0, 1.0);
            }
        }
    }

    fn name(&self) -> String {
        format!("lift-expert-noise{}", self.noise)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An observation with the gripper at `eef`, fingers `gap` apart, the cube at `cube`,
    /// both unrotated.
    fn obs(eef: [f64; 3], gap: f64, cube: [f64; 3]) -> Vec<f64> {
        let mut o = vec![0.0; 19];
        o[0..3].copy_from_slice(&cube);
        o[3..7].copy_from_slice(&[0.0, 0.0, 0.0, 1.0]);
        o[10..13].copy_from_slice(&eef);
        o[13..17].copy_from_slice(&[0.0, 0.0, 0.0, 1.0]);
        o[17] = gap / 2.0;
        o[18] = -gap / 2.0;
        o
    }

    #[test]
    fn phases_follow_the_geometry() {
        // Far away: head for the hover point with the gripper open.
        let a = LiftExpert::action(&obs([0.1, 0.0, 1.0], 0.08, [0.0, 0.0, 0.82]));
        assert_eq!((a[0], a[6]), (-1.0, -1.0));
        assert!((a[2] - (10.0f64 * (0.82 + 0.05 - 1.0)).clamp(-1.0, 1.0)).abs() < 1e-12);
        // Above it: descend.
        let a = LiftExpert::action(&obs([0.0, 0.0, 0.87], 0.08, [0.0, 0.0, 0.82]));
        assert!(a[2] < -0.4 && a[6] == -1.0);
        // At it, open: close without moving up; closed on it: lift.
        let a = LiftExpert::action(&obs([0.0, 0.0, 0.825], 0.08, [0.0, 0.0, 0.82]));
        assert_eq!((a[2], a[6]), (0.0, 1.0));
        let a = LiftExpert::action(&obs([0.0, 0.0, 0.825], 0.045, [0.0, 0.0, 0.82]));
        assert_eq!((a[2], a[6]), (1.0, 1.0));
        // A 30° cube yaw is turned towards; 90° is the same square and needs nothing.
        let mut o = obs([0.0, 0.0, 1.0], 0.08, [0.0, 0.0, 0.82]);
        let h = 15f64.to_radians();
        o[3..7].copy_from_slice(&[0.0, 0.0, h.sin(), h.cos()]);
        assert!((LiftExpert::action(&o)[5] - (-3.0 * 30f64.to_radians()).max(-1.0)).abs() < 1e-9);
        let h = 45f64.to_radians();
        o[3..7].copy_from_slice(&[0.0, 0.0, h.sin(), h.cos()]);
        assert!(LiftExpert::action(&o)[5].abs() < 1e-9);
    }
}
