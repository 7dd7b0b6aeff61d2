//! The moves both arms of the Transport expert are made of: reading an arm from the
//! observation, small rotation helpers, a top grasp, a carry over the bin walls, robot1's
//! side pose. Imports the scripted experts' servo helpers and [`super::super::geometry`].

use super::super::geometry::{mm, norm, quat_mat, rotvec, sub, transpose, M3};
use super::super::{p, toward, turn, wrap, yaw};

/// Height above a grasp point to hover at before descending (metres).
pub(super) const HOVER: f64 = 0.06;
/// Height the carried objects' lowest points keep until over their goal: the bin walls
/// top out at z = 0.951 (metres).
pub(super) const WALL_CLEAR: f64 = 1.02;
/// Gain from an orientation error (rotation vector, radians) to the rotation actions.
pub(super) const ORI_GAIN: f64 = 2.0;
/// How strongly robot1's side pose pulls its approach towards −y (0: keep its yaw).
pub(super) const PULL: f64 = 0.1;

/// One arm's part of the observation.
#[derive(Debug, Clone, Copy)]
pub(super) struct Arm {
    /// The hand's position.
    pub eef: [f64; 3],
    /// Its orientation (x, y, z, w).
    pub quat: [f64; 4],
    /// The fingers' gap (metres; 8 cm open).
    pub gap: f64,
}

impl Arm {
    /// The arm whose values start at `at` of `obs` (eef_pos, eef_quat, gripper_qpos).
    pub(super) fn read(obs: &[f64], at: usize) -> Self {
        Arm {
            eef: v3(&obs[at..at + 3]),
            quat: [obs[at + 3], obs[at + 4], obs[at + 5], obs[at + 6]],
            gap: obs[at + 7] - obs[at + 8],
        }
    }
}

/// The first three values of `x`.
pub(super) fn v3(x: &[f64]) -> [f64; 3] {
    [x[0], x[1], x[2]]
}

/// Rotation matrix of an (x, y, z, w) quaternion.
pub(super) fn rot(q: &[f64; 4]) -> M3 {
    quat_mat(&[q[3], q[0], q[1], q[2]])
}

/// Column `j` of `m`.
pub(super) fn col(m: &M3, j: usize) -> [f64; 3] {
    [m[0][j], m[1][j], m[2][j]]
}

/// `v` scaled to length `len`.
pub(super) fn scale_to(v: [f64; 3], len: f64) -> [f64; 3] {
    let n = norm(v).max(1e-12);
    v.map(|x| x * len / n)
}

/// Distance from `e` to the handle's segment (the centre ± 10 cm along `u`).
pub(super) fn seg(e: [f64; 3], hammer: [f64; 3], u: [f64; 3]) -> f64 {
    let d = sub(e, hammer);
    let t = (d[0] * u[0] + d[1] * u[1] + d[2] * u[2]).clamp(-0.1, 0.1);
    norm([d[0] - t * u[0], d[1] - t * u[1], d[2] - t * u[2]])
}

/// The rotation actions that turn orientation `q` towards `target`, and the angle left.
pub(super) fn orient(q: &[f64; 4], target: &M3) -> ([f64; 3], f64) {
    let e = rotvec(&mm(target, &transpose(&rot(q))));
    (e.map(|v| (ORI_GAIN * v).clamp(-1.0, 1.0)), norm(e))
}

/// robot1's side pose from orientation `q`: approach (local z) horizontal, keeping its yaw
/// with a weak pull towards −y (pure −y is past joint 5's limit), finger axis (local y)
/// vertical, `sign` up (or the sign nearer `q` when `None`). Returns the pose and its sign.
pub(super) fn side_pose(q: &[f64; 4], sign: Option<f64>) -> (M3, f64) {
    let r = rot(q);
    let mut z = col(&r, 2);
    z[2] = 0.0;
    if norm(z) < 0.3 {
        z = [0.0, -1.0, 0.0];
    }
    let z = scale_to(z, 1.0);
    let z = scale_to(
        [
            z[0] + PULL * (0.0 - z[0]),
            z[1] + PULL * (-1.0 - z[1]),
            z[2] + PULL * (0.0 - z[2]),
        ],
        1.0,
    );
    let mut best: Option<(f64, M3, f64)> = None;
    let signs: &[f64] = match sign {
        Some(s) => &[s][..],
        None => &[1.0, -1.0][..],
    };
    for &s in signs {
        let y = [0.0, 0.0, s];
        // x = y × z
        let x = [
            y[1] * z[2] - y[2] * z[1],
            y[2] * z[0] - y[0] * z[2],
            y[0] * z[1] - y[1] * z[0],
        ];
        let m = [[x[0], y[0], z[0]], [x[1], y[1], z[1]], [x[2], y[2], z[2]]];
        let ang = norm(rotvec(&mm(&m, &transpose(&r))));
        if best.as_ref().is_none_or(|b| ang < b.0) {
            best = Some((ang, m, s));
        }
    }
    let (_, m, s) = best.expect("one sign at least");
    (m, s)
}

/// Servo `obj` (held) to `goal`: up to the wall clearance first, across, then down.
pub(super) fn carry(obj: [f64; 3], goal: [f64; 3], grip: f64) -> [f64; 7] {
    let d = sub(goal, obj);
    if d[0].hypot(d[1]) > 0.02 {
        if obj[2] < WALL_CLEAR - 0.01 {
            return [
                0.2 * p(d[0]),
                0.2 * p(d[1]),
                p(WALL_CLEAR + 0.03 - obj[2]),
                0.0,
                0.0,
                0.0,
                grip,
            ];
        }
        let z = goal[2].max(WALL_CLEAR + 0.03) - obj[2];
        return [p(d[0]), p(d[1]), p(z), 0.0, 0.0, 0.0, grip];
    }
    toward(d, grip)
}

/// How [`grasp`] approaches and closes.
#[derive(Debug, Clone, Copy)]
pub(super) struct Grip {
    /// Gap under which the fingers have closed on the object.
    pub closed: f64,
    /// Height above the target to close at.
    pub lift: f64,
    /// How near in height before closing.
    pub zat: f64,
}

/// Grasp at `target` from above with the fingers' yaw at `tyaw` (modulo `period`): travel
/// at `HOVER` above it (at least 1 m), descend once above it and turned, close, and rise
/// once closed.
pub(super) fn grasp(arm: &Arm, target: [f64; 3], tyaw: f64, period: f64, g: Grip) -> [f64; 7] {
    let target = [target[0], target[1], target[2] + g.lift];
    let e = arm.eef;
    let d = sub(target, e);
    let hz = d[0].hypot(d[1]);
    let err = wrap(tyaw - yaw(&arm.quat), period);
    let mut a = if hz < 0.01 && d[2].abs() < g.zat {
        let up = if arm.gap < g.closed { 1.0 } else { 0.0 };
        [0.0, 0.0, up, 0.0, 0.0, 0.0, 1.0]
    } else if hz < 0.008 && err.abs() < 0.05 {
        toward(d, -1.0)
    } else if hz < 0.02 {
        toward([d[0], d[1], d[2] + HOVER], -1.0)
    } else {
        toward([d[0], d[1], (target[2] + HOVER).max(1.0) - e[2]], -1.0)
    };
    a[5] = turn(err);
    a
}
