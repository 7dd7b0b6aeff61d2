//! The Lift expert: pick the cube up.
//!
//! Observation: `object` 0..10 (cube position 0..3, quaternion 3..7), `robot0_eef_pos`
//! 10..13, `robot0_eef_quat` 13..17, `robot0_gripper_qpos` 17..19. Four phases decided from
//! the observation: move above the cube with the gripper open, turning the fingers square to
//! the cube (yaw modulo 90°); descend; close; lift once the fingers have closed on the cube.

use super::{toward, turn, wrap, yaw, Expert};

/// Height above the cube's centre to hover at before descending (metres).
const HOVER: f64 = 0.05;
/// Horizontal distance under which the gripper counts as above the cube (metres).
const ALIGNED: f64 = 0.01;
/// Distance to the cube's centre at which the gripper closes (metres).
const AT_CUBE: f64 = 0.012;
/// Finger gap (metres) below which the fingers have closed on the cube (4.0–4.4 cm wide,
/// robosuite draws its size; open: 8 cm). Measured closed: 0.040–0.042. (With the old yaw
/// sign the fingers closed on the 5.7 cm diagonal, at ~0.06, and this was 0.066: square
/// to the cube that fires while the fingers are still closing, so the lift never held.)
const CLOSED: f64 = 0.05;
/// Cube height (metres) above which it counts as lifted off the 0.8 m table.
const LIFTED: f64 = 0.86;

/// The phase-based Lift expert (no scene constants needed).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LiftExpert;

impl LiftExpert {
    /// The noiseless action for a Lift observation (19 values).
    pub fn action(obs: &[f64]) -> [f64; 7] {
        let cube = &obs[0..3];
        let eef = &obs[10..13];
        let gap = obs[17] - obs[18];
        let d = [cube[0] - eef[0], cube[1] - eef[1], cube[2] - eef[2]];
        let horizontal = d[0].hypot(d[1]);
        let dist = (horizontal * horizontal + d[2] * d[2]).sqrt();
        let mut a = if cube[2] > LIFTED {
            // Lifted: keep it centred and go up.
            let mut a = toward(d, 1.0);
            a[2] = 1.0;
            a
        } else if dist < AT_CUBE {
            let up = if gap < CLOSED { 1.0 } else { 0.0 };
            [0.0, 0.0, up, 0.0, 0.0, 0.0, 1.0]
        } else if horizontal < ALIGNED {
            toward(d, -1.0)
        } else {
            toward([d[0], d[1], d[2] + HOVER], -1.0)
        };
        // Turn the fingers square to the cube: the smallest yaw error modulo 90°. (Until
        // 2026-12-17 the sign was reversed, which turned the fingers to 45° off the faces:
        // the cube's 5.7 cm diagonal still fitted the 8 cm opening, so it went unseen.)
        let err = wrap(
            yaw(&obs[3..7]) - yaw(&obs[13..17]),
            std::f64::consts::FRAC_PI_2,
        );
        a[5] = turn(err);
        a
    }
}

impl Expert for LiftExpert {
    fn action(&self, obs: &[f64]) -> Vec<f64> {
        LiftExpert::action(obs).to_vec()
    }

    fn task(&self) -> &'static str {
        "lift"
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
        let a = LiftExpert::action(&obs([0.0, 0.0, 0.825], 0.042, [0.0, 0.0, 0.82]));
        assert_eq!((a[2], a[6]), (1.0, 1.0));
        // A 30° cube yaw is turned towards (positive action raises the gripper's yaw);
        // 90° is the same square and needs nothing.
        let mut o = obs([0.0, 0.0, 1.0], 0.08, [0.0, 0.0, 0.82]);
        let h = 15f64.to_radians();
        o[3..7].copy_from_slice(&[0.0, 0.0, h.sin(), h.cos()]);
        assert!((LiftExpert::action(&o)[5] - (3.0 * 30f64.to_radians()).min(1.0)).abs() < 1e-9);
        let h = 45f64.to_radians();
        o[3..7].copy_from_slice(&[0.0, 0.0, h.sin(), h.cos()]);
        assert!(LiftExpert::action(&o)[5].abs() < 1e-9);
    }
}
