//! The Square expert (robosuite NutAssemblySquare): put the square nut over its peg.
//!
//! Observation (23 values): `object` 0..14 (nut centre 0..3, quaternion 3..7, then the nut
//! relative to the gripper), `robot0_eef_pos` 14..17, `robot0_eef_quat` 17..21,
//! `robot0_gripper_qpos` 21..23. Scene constants (worker protocol 2): `square_peg`, the
//! peg's position, and `square_handle`, how far the handle site sits from the nut's centre
//! along the nut's x axis.
//!
//! Phases, decided from the observation: above the grasp point ([`OUTBOARD`] beyond the
//! handle site: at the site itself a finger can land on the ring) with the fingers turned
//! across the handle (yaw = nut yaw modulo π, the smaller wrist turn); descend; close; once
//! held, servo the nut's *centre* over the peg at the carry height while turning the handle
//! to the nearest of −y, −x and +y (+x is out of reach; the peg leaves ~6 mm a side, so exact
//! multiples of 90°); lower when centred within 4 mm and 2°; open near the bottom; and once
//! the nut is around the peg, retreat upwards. The grasp turns with the wrist, so each step
//! servoes on the live geometry rather than on a plan.

use std::f64::consts::{FRAC_PI_2, PI};

use super::{p, toward, turn, wrap, yaw, Expert};
use crate::envs::reply::WorkerSpec;

/// How far beyond the handle site the fingers close (metres).
pub const OUTBOARD: f64 = 0.01;
/// Height above the grasp point to hover at before descending (metres).
const HOVER: f64 = 0.06;
/// Horizontal distance and yaw error under which the gripper descends (metres, radians).
const ALIGNED: (f64, f64) = (0.008, 0.05);
/// Distance to the grasp point at which the gripper closes (metres).
const AT_HANDLE: f64 = 0.01;
/// Finger gap (metres) below which the fingers have closed on the handle (open: 8 cm).
const CLOSED: f64 = 0.036;
/// Distance from the gripper (metres) within which a closed gripper holds the handle.
const HELD: f64 = 0.03;
/// Nut height (metres) above which a held nut is off the table (resting: ~0.83).
const OFF_TABLE: f64 = 0.84;
/// Height of the nut's centre while carrying (metres), above the peg.
const CARRY: f64 = 1.0;
/// Horizontal distance of the nut's centre from the peg within which it counts as around it
/// (metres), below the height [`AROUND_BELOW`].
const AROUND: f64 = 0.02;
/// See [`AROUND`] (metres).
const AROUND_BELOW: f64 = 0.9;
/// Centring (metres, radians) at which lowering starts, and the looser centring under which
/// it goes on once the nut is lower than 3 cm below the carry height.
const CENTRED: [(f64, f64); 2] = [(0.004, 0.035), (0.008, 0.05)];
/// Nut height (metres) under which the gripper lets go (the nut slides down the peg).
const RELEASE: f64 = 0.865;

/// The phase-based Square expert.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SquareExpert {
    /// The peg's position (metres).
    pub peg: [f64; 3],
    /// Distance of the handle site from the nut's centre (metres).
    pub handle: f64,
}

impl SquareExpert {
    /// The expert for the scene the worker describes (`square_peg`, `square_handle`).
    pub fn new(spec: &WorkerSpec) -> Result<Self, String> {
        let peg = spec.constant("square_peg", 3)?;
        let handle = spec.constant("square_handle", 1)?[0];
        if !(handle > 0.0 && handle < 0.5) {
            return Err(format!(
                "the worker's `square_handle` {handle} m is not a handle length"
            ));
        }
        Ok(SquareExpert {
            peg: [peg[0], peg[1], peg[2]],
            handle,
        })
    }
}

/// The handle direction to turn to: the nearest of −y, −x and +y to the nut's yaw `psi`.
pub fn handle_target(psi: f64) -> f64 {
    [-FRAC_PI_2, PI, FRAC_PI_2]
        .into_iter()
        .min_by(|a, b| {
            wrap(a - psi, 2.0 * PI)
                .abs()
                .total_cmp(&wrap(b - psi, 2.0 * PI).abs())
        })
        .expect("three candidates")
}

impl Expert for SquareExpert {
    fn action(&self, obs: &[f64]) -> Vec<f64> {
        self.act(obs).to_vec()
    }

    fn task(&self) -> &'static str {
        "square"
    }
}

impl SquareExpert {
    /// The noiseless OSC_POSE action for `obs`.
    pub fn act(&self, obs: &[f64]) -> [f64; 7] {
        let c = &obs[0..3];
        let psi = yaw(&obs[3..7]);
        let eef = &obs[14..17];
        let gap = obs[21] - obs[22];
        let reach = self.handle + OUTBOARD;
        let g = [c[0] + reach * psi.cos(), c[1] + reach * psi.sin(), c[2]];
        let d = [g[0] - eef[0], g[1] - eef[1], g[2] - eef[2]];
        let horizontal = d[0].hypot(d[1]);
        let dist = (horizontal * horizontal + d[2] * d[2]).sqrt();
        let e = [self.peg[0] - c[0], self.peg[1] - c[1]];
        let around = e[0].abs() < AROUND && e[1].abs() < AROUND && c[2] < AROUND_BELOW;
        let held = gap < CLOSED && dist < HELD && c[2] > OFF_TABLE;
        let mut a = [0.0; 7];
        if held {
            let err = wrap(handle_target(psi) - psi, 2.0 * PI);
            let off = e[0].hypot(e[1]);
            let lower = (off < CENTRED[0].0 && err.abs() < CENTRED[0].1)
                || (c[2] < CARRY - 0.03 && off < CENTRED[1].0 && err.abs() < CENTRED[1].1);
            a[5] = turn(err);
            a[6] = 1.0;
            if lower {
                a[0] = p(e[0]);
                a[1] = p(e[1]);
                a[2] = -0.5;
                if c[2] < RELEASE {
                    a[6] = -1.0;
                }
            } else {
                // Low after the lift: mostly up until near the carry height.
                let side = if c[2] < CARRY - 0.06 { 0.2 } else { 1.0 };
                a[0] = side * p(e[0]);
                a[1] = side * p(e[1]);
                a[2] = p(CARRY - c[2]);
            }
        } else if around {
            a[2] = 1.0;
            a[6] = -1.0;
        } else {
            let err = wrap(psi - yaw(&obs[17..21]), PI);
            if dist < AT_HANDLE {
                a[6] = 1.0;
                a[2] = if gap < CLOSED { 1.0 } else { 0.0 };
            } else if horizontal < ALIGNED.0 && err.abs() < ALIGNED.1 {
                a = toward(d, -1.0);
            } else {
                a = toward([d[0], d[1], d[2] + HOVER], -1.0);
            }
            a[5] = turn(err);
        }
        a
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn expert() -> SquareExpert {
        let mut spec = WorkerSpec::empty();
        spec.privileged
            .insert("square_peg".into(), vec![0.23, 0.1, 0.85]);
        spec.privileged.insert("square_handle".into(), vec![0.054]);
        SquareExpert::new(&spec).unwrap()
    }

    /// Gripper at `eef` (unrotated) with fingers `gap` apart, the nut's centre at `c` with
    /// yaw `psi`.
    fn obs(eef: [f64; 3], gap: f64, c: [f64; 3], psi: f64) -> Vec<f64> {
        let mut o = vec![0.0; 23];
        o[0..3].copy_from_slice(&c);
        o[3..7].copy_from_slice(&[0.0, 0.0, (psi / 2.0).sin(), (psi / 2.0).cos()]);
        o[14..17].copy_from_slice(&eef);
        o[17..21].copy_from_slice(&[0.0, 0.0, 0.0, 1.0]);
        o[21] = gap / 2.0;
        o[22] = -gap / 2.0;
        o
    }

    #[test]
    fn the_handle_turns_to_the_nearest_reachable_direction() {
        assert_eq!(handle_target(0.1), FRAC_PI_2);
        assert_eq!(handle_target(-0.1), -FRAC_PI_2);
        assert_eq!(handle_target(3.0), PI);
        assert_eq!(handle_target(-3.0), PI);
        assert_eq!(handle_target(-2.0), -FRAC_PI_2);
    }

    #[test]
    fn phases_follow_the_geometry() {
        let e = expert();
        let c = [0.0, 0.2, 0.83];
        // The grasp point of an unrotated nut is 6.4 cm along +x from its centre; far
        // above it: hover, open; yaw already matches.
        let a = e.action(&obs([0.064, 0.2, 1.0], 0.08, c, 0.0));
        assert!(a[0].abs() < 1e-9 && a[1].abs() < 1e-9 && a[5].abs() < 1e-9);
        assert_eq!(a[6], -1.0);
        assert!(a[2] < -0.5);
        // A nut turned by 20° is turned towards, the same way modulo π (200°).
        let a = e.action(&obs([0.0, 0.0, 1.0], 0.08, c, 0.2));
        let b = e.action(&obs([0.0, 0.0, 1.0], 0.08, c, 0.2 + PI));
        assert!((a[5] - 3.0 * 0.2).abs() < 1e-9 && (b[5] - a[5]).abs() < 1e-9);
        // At the grasp point: close; closed: lift.
        let a = e.action(&obs([0.064, 0.2, 0.835], 0.08, c, 0.0));
        assert_eq!((a[2], a[6]), (0.0, 1.0));
        // Held over the peg, centred, handle at +y: lower; low: let go.
        let (px, py) = (0.23, 0.1);
        let held = |z: f64| obs([px, py + 0.064, z], 0.03, [px, py, z], FRAC_PI_2);
        let a = e.action(&held(0.95));
        assert_eq!((a[2], a[6]), (-0.5, 1.0));
        let a = e.action(&held(0.86));
        assert_eq!(a[6], -1.0);
        // Held but 3 cm off: carry towards the peg at the carry height, no lowering.
        let a = e.action(&obs(
            [px, 0.164 - 0.03, 1.0],
            0.03,
            [px, 0.07, 1.0],
            FRAC_PI_2,
        ));
        assert!(a[1] > 0.29 && a[2].abs() < 1e-9);
        // Around the peg and let go: retreat.
        let a = e.action(&obs(
            [px, py + 0.064, 0.86],
            0.08,
            [px, py, 0.85],
            FRAC_PI_2,
        ));
        assert_eq!((a[2], a[6]), (1.0, -1.0));
    }
}
