//! The Can expert (robosuite PickPlaceCan): put the can into its quadrant of the right bin.
//!
//! Observation (23 values): `object` 0..14 (can position 0..3, quaternion 3..7, then the can
//! relative to the gripper), `robot0_eef_pos` 14..17, `robot0_eef_quat` 17..21,
//! `robot0_gripper_qpos` 21..23. Scene constant `can_bin` (worker protocol 2): the
//! quadrant's x and y ranges and the height under which the can counts as in the bin,
//! robosuite's `not_in_bin`.
//!
//! Phases, decided from the observation: above the can with the gripper open (clear of its
//! top until near above it); descend;
//! close; once held, rise to the carry height first (the bin walls top out at z = 0.90),
//! then carry over the drop point; open; and once the can is over its quadrant and no longer
//! held, retreat upwards (`_check_success` needs the gripper ~4 cm away from the can). The
//! quadrant's centre at carry height is beyond the Panda's reach (joint 4 at its limit), so
//! the drop point is [`INSET`] inwards of it, towards the robot. A can is a cylinder: no yaw
//! is needed.

use super::{p, toward, Expert};
use crate::envs::reply::WorkerSpec;

/// Height above the can's centre to hover at before descending (metres).
const HOVER: f64 = 0.05;
/// Height above the can's centre the gripper keeps while it is not yet near above the can
/// (metres): the can stands ~12 cm tall, so at [`HOVER`] the open fingers would sweep into
/// its top and push it (4 of 50 noiseless episodes ended with the gripper pressed against a
/// pushed can before this).
const CLEAR: f64 = 0.10;
/// Horizontal distance within which the gripper lowers from [`CLEAR`] to [`HOVER`] (metres).
const NEAR: f64 = 0.02;
/// Horizontal distance under which the gripper counts as above the can (metres).
const ALIGNED: f64 = 0.01;
/// Distance to the can's centre at which the gripper closes (metres).
const AT_CAN: f64 = 0.012;
/// Height above the can's centre under which an aligned gripper closes even if it has not
/// reached [`AT_CAN`] (metres): at the far end of the bin the arm can stall ~1.3 cm above the
/// centre, where the fingers still close on the can's body.
const LOW_ENOUGH: f64 = 0.02;
/// Finger gap (metres) below which the fingers have closed on the can (open: 8 cm).
const CLOSED: f64 = 0.07;
/// Distance from the gripper (metres) within which a closed gripper holds the can.
const HELD: f64 = 0.03;
/// Can height (metres) above which a held can is off the table (resting: 0.86).
const OFF_TABLE: f64 = 0.84;
/// Height of the gripper while carrying (metres), above the bin walls.
const CARRY: f64 = 1.0;
/// How far inwards of the quadrant's centre the can is dropped, in x and in y (metres).
pub const INSET: f64 = 0.04;
/// Horizontal distance to the drop point at which the gripper opens (metres).
const AT_DROP: f64 = 0.015;

/// The phase-based Can expert.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CanExpert {
    /// The target quadrant: x from, x to, y from, y to (metres).
    pub bin: [f64; 4],
    /// Where the can is released: x, y (metres).
    pub drop: [f64; 2],
}

impl CanExpert {
    /// The expert for the scene the worker describes (its `can_bin` constant).
    pub fn new(spec: &WorkerSpec) -> Result<Self, String> {
        let b = spec.constant("can_bin", 5)?;
        let bin = [b[0], b[1], b[2], b[3]];
        if !(bin[0] < bin[1] && bin[2] < bin[3]) {
            return Err(format!(
                "the worker's `can_bin` {b:?} is not an x and a y range"
            ));
        }
        Ok(CanExpert {
            bin,
            drop: [
                (bin[0] + bin[1]) / 2.0 - INSET,
                (bin[2] + bin[3]) / 2.0 - INSET,
            ],
        })
    }
}

impl Expert for CanExpert {
    fn action(&self, obs: &[f64]) -> Vec<f64> {
        self.act(obs).to_vec()
    }

    fn task(&self) -> &'static str {
        "can"
    }
}

impl CanExpert {
    /// The noiseless OSC_POSE action for `obs`.
    pub fn act(&self, obs: &[f64]) -> [f64; 7] {
        let can = &obs[0..3];
        let eef = &obs[14..17];
        let gap = obs[21] - obs[22];
        let d = [can[0] - eef[0], can[1] - eef[1], can[2] - eef[2]];
        let horizontal = d[0].hypot(d[1]);
        let dist = (horizontal * horizontal + d[2] * d[2]).sqrt();
        let over_bin = self.bin[0] < can[0]
            && can[0] < self.bin[1]
            && self.bin[2] < can[1]
            && can[1] < self.bin[3];
        let held = gap < CLOSED && dist < HELD;
        let mut a = [0.0; 7];
        if held && can[2] > OFF_TABLE {
            let t = [self.drop[0] - eef[0], self.drop[1] - eef[1], CARRY - eef[2]];
            let th = t[0].hypot(t[1]);
            if th < AT_DROP {
                a[6] = -1.0;
            } else if eef[2] < CARRY - 0.05 && th > 0.05 {
                // Up first, barely moving sideways: clear the bin walls.
                a = [0.2 * p(t[0]), 0.2 * p(t[1]), 1.0, 0.0, 0.0, 0.0, 1.0];
            } else {
                a = toward(t, 1.0);
            }
        } else if over_bin {
            a[2] = 1.0;
            a[6] = -1.0;
        } else if dist < AT_CAN || (horizontal < ALIGNED && -d[2] < LOW_ENOUGH) {
            a[6] = 1.0;
            a[2] = if gap < CLOSED { 1.0 } else { 0.0 };
        } else if horizontal < ALIGNED {
            a = toward(d, -1.0);
        } else {
            let above = if horizontal < NEAR { HOVER } else { CLEAR };
            a = toward([d[0], d[1], d[2] + above], -1.0);
        }
        a
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn expert() -> CanExpert {
        let mut spec = WorkerSpec::empty();
        spec.privileged
            .insert("can_bin".into(), vec![0.1, 0.295, 0.28, 0.525, 0.9]);
        CanExpert::new(&spec).unwrap()
    }

    /// Gripper at `eef` with fingers `gap` apart, the can at `can`.
    fn obs(eef: [f64; 3], gap: f64, can: [f64; 3]) -> Vec<f64> {
        let mut o = vec![0.0; 23];
        o[0..3].copy_from_slice(&can);
        o[14..17].copy_from_slice(&eef);
        o[21] = gap / 2.0;
        o[22] = -gap / 2.0;
        o
    }

    #[test]
    fn the_drop_point_is_inside_the_quadrant_towards_the_robot() {
        let e = expert();
        assert!((e.drop[0] - 0.1575).abs() < 1e-12 && (e.drop[1] - 0.3625).abs() < 1e-12);
        let mut spec = WorkerSpec::empty();
        assert!(CanExpert::new(&spec).unwrap_err().contains("can_bin"));
        spec.privileged
            .insert("can_bin".into(), vec![1.0, 0.0, 0.0, 1.0, 0.9]);
        assert!(CanExpert::new(&spec).unwrap_err().contains("range"));
    }

    #[test]
    fn phases_follow_the_geometry() {
        let e = expert();
        let can = [0.1, -0.3, 0.86];
        // Far: towards the can at a height clear of its top, open.
        let a = e.action(&obs([-0.1, -0.1, 1.0], 0.08, can));
        assert_eq!((a[0], a[1], a[6]), (1.0, -1.0, -1.0));
        assert!(
            (a[2] + 0.4).abs() < 1e-9,
            "to 0.96, not the hover height: {a:?}"
        );
        // Beside the can at hover height (where the fingers would push it): up first.
        let a = e.action(&obs([0.1, -0.33, 0.91], 0.08, can));
        assert!(a[2] > 0.0 && a[1] > 0.0, "{a:?}");
        // Near above it: down to the hover height.
        let a = e.action(&obs([0.1, -0.315, 0.96], 0.08, can));
        assert!((a[2] + 0.5).abs() < 1e-9, "{a:?}");
        // Aligned but stalled 1.3 cm above the centre: close anyway.
        let a = e.action(&obs([0.103, -0.3, 0.873], 0.08, can));
        assert_eq!((a[2], a[6]), (0.0, 1.0));
        // At the can, open: close in place; closed on it: lift.
        let a = e.action(&obs([0.1, -0.3, 0.865], 0.08, can));
        assert_eq!((a[2], a[6]), (0.0, 1.0));
        let a = e.action(&obs([0.1, -0.3, 0.865], 0.066, can));
        assert_eq!((a[2], a[6]), (1.0, 1.0));
        // Held low: straight up first; held high: towards the drop point.
        let a = e.action(&obs([0.1, -0.3, 0.9], 0.066, [0.1, -0.3, 0.895]));
        assert_eq!(a[2], 1.0);
        assert!(a[1].abs() <= 0.2 && a[6] == 1.0);
        let a = e.action(&obs([0.1, -0.3, 1.0], 0.066, [0.1, -0.3, 0.995]));
        assert_eq!((a[0], a[1], a[6]), (0.575, 1.0, 1.0));
        // Over the drop point: open; then, over the bin and not held: retreat up.
        let a = e.action(&obs([0.16, 0.36, 1.0], 0.066, [0.16, 0.36, 0.995]));
        assert_eq!(a[6], -1.0);
        let a = e.action(&obs([0.16, 0.36, 1.0], 0.08, [0.16, 0.36, 0.9]));
        assert_eq!((a[2], a[6]), (1.0, -1.0));
    }
}
