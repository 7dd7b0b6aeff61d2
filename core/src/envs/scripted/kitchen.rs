//! Franka Kitchen (gymnasium-robotics `FrankaKitchen-v1`): microwave, kettle, light switch
//! and slide cabinet, in that order, decided from the observation alone.
//!
//! The actions are joint velocities (9: seven arm joints, two fingers; the env integrates
//! them into position targets, `qpos + 2·a·dt` with dt = 0.08 s), so the expert needs the
//! arm's kinematics: it loads the MJCF file the worker's simulator was built from
//! ([`WorkerSpec::model_file`]) and runs MuJoCo's kinematics on the observation's joint
//! positions. Cartesian targets are reached by damped least squares on the Jacobian of site
//! `end_effector` (position and orientation; joints within 0.03 rad of a limit are left out
//! of the solve; a weak pull to mid-range in its null space), sent at twice the wanted step
//! because the env's position servo realises about half of it.
//!
//! Without memory (the ported version of `scripts/prototypes/kitchen_stateless.py`, whose
//! docstring has the measurements behind each choice):
//! - the task is the first unfinished one; finished is read from the object joints against
//!   the env's goals (privileged `kitchen_goal_*`, distance under `kitchen_threshold`), with
//!   hysteresis by engagement: the object the closed hand is at works to [`MARGIN`] inside
//!   the threshold, the others count at the threshold, so a released object stays finished;
//! - approaches are corridors from a pre-grasp point to the handle: inside one the hand
//!   moves in slowly with the orientation weighted low (joint 2 rests at its limit and a
//!   stiff orientation makes the hand drift sideways), outside it goes to the pre-grasp
//!   point;
//! - the kettle is grasped with the hand rolled 90° about its approach axis, fingers closing
//!   vertically on the horizontal handle, so the kettle cannot swing about it; the roll is
//!   made in joint space (the reset posture with joint 7 turned by π/2) and undone by going
//!   back to the reset posture, as a Cartesian roll runs joints 2, 4 and 7 into their limits;
//! - a finished task's handle with the hand still at it: open in place, then back off.
//!
//! Observation (59): robot qpos 0..9, robot qvel 9..18, object qpos 18..39 (MuJoCo qpos
//! 9..30), object qvel 39..59. Fingers: a positive action opens them (qpos 0.04 each is
//! open).

use std::sync::{Arc, Mutex};

use mujoco_rs::prelude::*;

use super::geometry::{
    add, invert6, mat, mm, mul_t, mv, norm, quat_mat, rotvec, sub, transpose, M3,
};
use super::Expert;
use crate::envs::reply::WorkerSpec;

/// Observation index of the microwave's hinge angle (MuJoCo qpos 22).
const MICROWAVE: usize = 31;
/// Observation indices of the light switch's two joints (qpos 17, 18).
const LIGHT: usize = 26;
/// Observation index of the slide cabinet's joint (qpos 19).
const SLIDE: usize = 28;
/// Observation indices of the kettle's free joint: position, then quaternion (w, x, y, z).
const KETTLE: usize = 32;
/// Damping of the least-squares solve.
const LAMBDA: f64 = 0.05;
/// Gain of the null-space pull towards the middle of each joint's range.
const NULL_GAIN: f64 = 0.02;
/// Largest Cartesian step asked for in free moves (m).
const VMAX: f64 = 0.08;
/// Step inside an approach corridor and while pushing (m).
const VSLOW: f64 = 0.04;
/// Step while carrying the kettle (m): faster carries lose it on some seeds.
const VCARRY: f64 = 0.03;
/// Weight of the orientation rows (against the position rows and the damping) in free
/// moves, and inside corridors and pushes.
const WROT: f64 = 0.5;
const WROT_SLOW: f64 = 0.2;
/// How far inside the env's threshold the engaged task works before it counts as done.
pub const MARGIN: f64 = 0.1;
/// Finger gap (sum of both fingers' qpos) under which the hand holds something: open is
/// 0.08; the kettle's handle stops the fingers at ~0.064, the door's at ~0.04.
const CLOSED: f64 = 0.07;
/// Seconds per env step (40 substeps of 2 ms) times the action scale 2.
const ACTION_STEP: f64 = 0.16;
/// Push lines of the light switch and the slide cabinet relative to their sites: the
/// start, the end, and the y of the point in front of the start the hand comes from.
const LIGHT_LINE: ([f64; 3], [f64; 3], f64) = ([0.068, -0.006, 0.0], [-0.112, 0.014, 0.0], -0.316);
const SLIDE_LINE: ([f64; 3], [f64; 3], f64) = ([-0.092, -0.007, 0.0], [0.208, -0.007, 0.0], -0.257);

/// The end effector's pose and Jacobian for one observation.
struct Kin {
    /// The arm's joint positions it was computed from.
    q: [f64; 7],
    p: [f64; 3],
    r: M3,
    j: [[f64; 7]; 6],
}

/// The env's goals, from the worker (gymnasium-robotics' `OBS_ELEMENT_GOALS`).
#[derive(Debug, Clone, Copy)]
struct Goals {
    microwave: f64,
    kettle: [f64; 7],
    light: [f64; 2],
    slide: f64,
    threshold: f64,
}

/// The Franka Kitchen expert. See the module docs.
pub struct KitchenExpert {
    data: Mutex<MjData<Arc<MjModel>>>,
    ee: usize,
    lo: [f64; 7],
    hi: [f64; 7],
    home: [f64; 7],
    rolled_home: [f64; 7],
    r0: M3,
    rk: M3,
    goals: Goals,
    hinge: [f64; 2],
    door_handle: [f64; 3],
    /// The door handle's distance from the hinge axis and its angle about it at reset.
    door_radius: f64,
    door_angle0: f64,
    kettle_handle: [f64; 3],
    light_site: [f64; 3],
    slide_site: [f64; 3],
}

impl KitchenExpert {
    /// Loads the worker's model and reads the scene constants from it (handle and site
    /// positions at the reset state, the microwave's hinge), the goals from the worker.
    pub fn new(spec: &WorkerSpec) -> Result<Self, String> {
        let file = spec
            .model_file
            .as_ref()
            .ok_or("the kitchen worker sends no `model_file` (the expert needs the arm's model)")?;
        let model = Arc::new(MjModel::from_xml(file).map_err(|e| {
            format!(
                "the kitchen model {} does not load in MuJoCo {}: {e}",
                file.display(),
                mujoco_rs::mujoco_version()
            )
        })?);
        let id = |kind: MjtObjBase, name: &str| {
            model
                .name_to_id(kind, name)
                .ok_or_else(|| format!("the kitchen model {} has no `{name}`", file.display()))
        };
        let ee = id(MjtObjBase::mjOBJ_SITE, "end_effector")?;
        let sites = [
            id(MjtObjBase::mjOBJ_SITE, "microhandle_site")?,
            id(MjtObjBase::mjOBJ_SITE, "kettle_site")?,
            id(MjtObjBase::mjOBJ_SITE, "light_site")?,
            id(MjtObjBase::mjOBJ_SITE, "slide_site")?,
        ];
        let hinge_joint = id(MjtObjBase::mjOBJ_JOINT, "microwave")?;
        if model.ffi().nq != 30 || model.ffi().nv < 7 {
            return Err(format!(
                "the kitchen model {} has {} qpos values, expected 30 (9 robot, 21 objects)",
                file.display(),
                model.ffi().nq
            ));
        }
        let v = |name: &str, n: usize| spec.constant(name, n).map(<[f64]>::to_vec);
        let goals = Goals {
            microwave: v("kitchen_goal_microwave", 1)?[0],
            kettle: v("kitchen_goal_kettle", 7)?.try_into().expect("7 values"),
            light: v("kitchen_goal_light_switch", 2)?
                .try_into()
                .expect("2 values"),
            slide: v("kitchen_goal_slide_cabinet", 1)?[0],
            threshold: v("kitchen_threshold", 1)?[0],
        };
        let home9 = v("kitchen_home", 9)?;
        let mut home = [0.0; 7];
        home.copy_from_slice(&home9[..7]);
        let (mut lo, mut hi) = ([0.0; 7], [0.0; 7]);
        for j in 0..7 {
            lo[j] = model.jnt_range()[j][0];
            hi[j] = model.jnt_range()[j][1];
        }
        let mut data = MjData::new(model.clone());
        // The reset state: the arm at home, the objects where the model puts them.
        data.qpos_mut()[..9].copy_from_slice(&home9);
        data.kinematics();
        let r0 = mat(&data.site_xmat()[ee]);
        let at = |s: usize| data.site_xpos()[s];
        let door_handle = at(sites[0]);
        let (light_site, slide_site) = (at(sites[2]), at(sites[3]));
        let hinge = [
            data.xanchor()[hinge_joint][0],
            data.xanchor()[hinge_joint][1],
        ];
        let q = data.qpos();
        let kettle_pos = [q[KETTLE - 9], q[KETTLE - 8], q[KETTLE - 7]];
        let kq = quat_mat(&q[KETTLE - 6..KETTLE - 2]);
        let kettle_handle = mul_t(&kq, sub(at(sites[1]), kettle_pos));
        // The kettle grasp's orientation: the reset orientation turned −90° about world y
        // (the approach axis there), and the joint-7 turn that makes it.
        let ry: M3 = [[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]];
        let rk = mm(&ry, &r0);
        let mut best = (f64::INFINITY, home);
        for s in [1.0, -1.0] {
            let mut q7 = home;
            q7[6] += s * std::f64::consts::FRAC_PI_2;
            if !(lo[6] < q7[6] && q7[6] < hi[6]) {
                continue;
            }
            data.qpos_mut()[..7].copy_from_slice(&q7);
            data.kinematics();
            let err = norm(rotvec(&mm(&rk, &transpose(&mat(&data.site_xmat()[ee])))));
            if err < best.0 {
                best = (err, q7);
            }
        }
        Ok(KitchenExpert {
            data: Mutex::new(data),
            ee,
            lo,
            hi,
            home,
            rolled_home: best.1,
            r0,
            rk,
            goals,
            hinge,
            door_handle,
            door_radius: (door_handle[0] - hinge[0]).hypot(door_handle[1] - hinge[1]),
            door_angle0: (door_handle[1] - hinge[1]).atan2(door_handle[0] - hinge[0]),
            kettle_handle,
            light_site,
            slide_site,
        })
    }

    /// End-effector position, orientation and the first 7 columns of its Jacobian
    /// (position rows, then rotation rows) for the observation's joint positions: computed
    /// once a step, read by the decision and by [`KitchenExpert::servo`].
    fn kinematics(&self, obs: &[f64]) -> Kin {
        let mut d = self.data.lock().expect("kitchen kinematics lock");
        d.qpos_mut()[..9].copy_from_slice(&obs[..9]);
        d.qpos_mut()[9..30].copy_from_slice(&obs[18..39]);
        d.kinematics();
        d.com_pos();
        let p = d.site_xpos()[self.ee];
        let r = mat(&d.site_xmat()[self.ee]);
        let (jp, jr) = d.jac_site(true, true, self.ee);
        let nv = jp.len() / 3;
        let mut j = [[0.0; 7]; 6];
        for c in 0..7 {
            for row in 0..3 {
                j[row][c] = jp[row * nv + c];
                j[row + 3][c] = jr[row * nv + c];
            }
        }
        let mut q = [0.0; 7];
        q.copy_from_slice(&obs[..7]);
        Kin { q, p, r, j }
    }

    /// The joint velocities that move the hand towards `target` (at most `vmax` a step)
    /// with orientation `rt` (weighted `wrot`), fingers at `grip` (1 closed, −1 open).
    fn servo(
        &self,
        k: &Kin,
        target: [f64; 3],
        rt: &M3,
        grip: f64,
        vmax: f64,
        wrot: f64,
    ) -> Vec<f64> {
        let (p, r, j) = (k.p, k.r, &k.j);
        let mut dp = sub(target, p);
        let n = norm(dp);
        if n > vmax {
            dp = dp.map(|x| x * vmax / n);
        }
        let w = rotvec(&mm(rt, &transpose(&r)));
        let err = [
            dp[0],
            dp[1],
            dp[2],
            wrot * 0.5 * w[0],
            wrot * 0.5 * w[1],
            wrot * 0.5 * w[2],
        ];
        let q = &k.q;
        let free: Vec<usize> = (0..7)
            .filter(|&i| q[i] > self.lo[i] + 0.03 && q[i] < self.hi[i] - 0.03)
            .collect();
        // Jf: 6 × k with the rotation rows weighted.
        let jf: Vec<[f64; 6]> = free
            .iter()
            .map(|&c| {
                let mut col = [0.0; 6];
                for (row, x) in col.iter_mut().enumerate() {
                    *x = j[row][c] * if row >= 3 { wrot } else { 1.0 };
                }
                col
            })
            .collect();
        let mut a = [[0.0; 6]; 6];
        for (r_, row) in a.iter_mut().enumerate() {
            for (c_, x) in row.iter_mut().enumerate() {
                *x = jf.iter().map(|col| col[r_] * col[c_]).sum::<f64>()
                    + if r_ == c_ { LAMBDA * LAMBDA } else { 0.0 };
            }
        }
        let ainv = invert6(&a);
        // J⁺ = Jfᵀ A⁻¹ (k × 6).
        let jpinv: Vec<[f64; 6]> = jf
            .iter()
            .map(|col| {
                let mut row = [0.0; 6];
                for (c_, x) in row.iter_mut().enumerate() {
                    *x = (0..6).map(|k| col[k] * ainv[k][c_]).sum();
                }
                row
            })
            .collect();
        let k = free.len();
        let mut dq = vec![0.0; k];
        for (i, row) in jpinv.iter().enumerate() {
            dq[i] = (0..6).map(|c| row[c] * err[c]).sum();
        }
        // Null space: (I − J⁺ Jf) · pull towards mid-range.
        let pull: Vec<f64> = free
            .iter()
            .map(|&i| {
                let span = (self.hi[i] - self.lo[i]) / 2.0;
                NULL_GAIN * ((self.lo[i] + self.hi[i]) / 2.0 - q[i]) / (span * span)
            })
            .collect();
        for i in 0..k {
            for (m, pm) in pull.iter().enumerate() {
                let jj: f64 = (0..6).map(|c| jpinv[i][c] * jf[m][c]).sum();
                dq[i] += (if i == m { 1.0 } else { 0.0 } - jj) * pm;
            }
        }
        let mut out = vec![0.0; 9];
        for (i, &c) in free.iter().enumerate() {
            out[c] = (2.0 * dq[i] / ACTION_STEP).clamp(-1.0, 1.0);
        }
        out[7] = -grip;
        out[8] = -grip;
        out
    }

    /// Joint-space move towards the posture `q` (fingers at `grip`).
    fn posture(&self, obs: &[f64], q: &[f64; 7], grip: f64) -> Vec<f64> {
        let mut out = vec![0.0; 9];
        for i in 0..7 {
            out[i] = (2.0 * 0.5 * (q[i] - obs[i]) / ACTION_STEP).clamp(-1.0, 1.0);
        }
        out[7] = -grip;
        out[8] = -grip;
        out
    }

    /// The door handle's position with the door at `angle` (the hinge joint's value; 0 is
    /// the reset state): on its circle about the hinge.
    fn on_arc(&self, angle: f64) -> [f64; 3] {
        let (c, r, a) = (self.hinge, self.door_radius, self.door_angle0 + angle);
        [c[0] + r * a.cos(), c[1] + r * a.sin(), self.door_handle[2]]
    }

    /// The kettle handle's centre, from the kettle's pose in the observation.
    fn kettle_handle(&self, obs: &[f64]) -> [f64; 3] {
        let k = &obs[KETTLE..KETTLE + 7];
        let r = quat_mat(&k[3..7]);
        add([k[0], k[1], k[2]], mv(&r, self.kettle_handle))
    }

    /// Distance of the kettle's pose (position and quaternion) from its goal.
    fn kettle_distance(&self, obs: &[f64]) -> f64 {
        let k = &obs[KETTLE..KETTLE + 7];
        k.iter()
            .zip(&self.goals.kettle)
            .map(|(a, b)| (a - b) * (a - b))
            .sum::<f64>()
            .sqrt()
    }
}

impl Expert for KitchenExpert {
    fn action(&self, o: &[f64]) -> Vec<f64> {
        let k = self.kinematics(o);
        let (p, r) = (k.p, k.r);
        let g = self.goals;
        let fingers = o[7] + o[8];
        let closed = fingers < CLOSED;
        let hp = self.on_arc(o[MICROWAVE]);
        let kh = self.kettle_handle(o);
        let at_door = norm(sub(p, hp)) < 0.03;
        let at_kettle = norm(sub(p, kh)) < if closed { 0.06 } else { 0.04 };
        let engaged = |at: bool| if at && closed { MARGIN } else { 0.0 };
        let light_d = (o[LIGHT] - g.light[0]).hypot(o[LIGHT + 1] - g.light[1]);
        let done = [
            (o[MICROWAVE] - g.microwave).abs() < g.threshold - engaged(at_door),
            self.kettle_distance(o) < g.threshold - engaged(at_kettle),
            light_d < g.threshold - MARGIN,
            (o[SLIDE] - g.slide).abs() < g.threshold - MARGIN,
        ];
        let rolled = norm(rotvec(&mm(&self.rk, &transpose(&r)))) < 0.6;
        // Let go of a finished task's handle and back away first.
        if done[0] && at_door && closed {
            return self.servo(&k, p, &self.r0, -1.0, VMAX, WROT);
        }
        if done[1] && at_kettle && closed {
            return self.servo(&k, p, &self.rk, -1.0, VMAX, WROT);
        }
        if done[1] && rolled && (p[0] - kh[0]).hypot(p[1] - kh[1]) < 0.2 && p[1] > g.kettle[1] - 0.3
        {
            return self.servo(&k, [p[0], p[1] - 0.2, p[2]], &self.rk, -1.0, VMAX, WROT);
        }
        let Some(task) = done.iter().position(|d| !d) else {
            return self.servo(&k, p, &self.r0, -1.0, VMAX, WROT);
        };
        match task {
            0 => {
                let pre = add(hp, [0.0, -0.15, 0.0]);
                if at_door {
                    if fingers > 0.045 && o[MICROWAVE] > -0.05 {
                        return self.servo(&k, hp, &self.r0, 1.0, VMAX, WROT);
                    }
                    // Pull along the door's arc, a quarter radian ahead of it.
                    let t = self.on_arc(o[MICROWAVE] - 0.25);
                    return self.servo(&k, t, &self.r0, 1.0, VMAX, WROT);
                }
                if in_corridor(p, pre, hp, 0.03) {
                    return self.servo(&k, hp, &self.r0, -1.0, VSLOW, WROT);
                }
                self.servo(&k, pre, &self.r0, -1.0, VMAX, WROT)
            }
            1 => {
                let hz = g.kettle[2] + self.kettle_handle[2];
                if at_kettle && closed {
                    // Carry 3 cm up to the goal, then set it down.
                    let goal = [g.kettle[0] + self.kettle_handle[0], g.kettle[1], hz];
                    if (goal[0] - p[0]).hypot(goal[1] - p[1]) > 0.02 {
                        return self.servo(
                            &k,
                            [goal[0], goal[1], hz + 0.03],
                            &self.rk,
                            1.0,
                            VCARRY,
                            WROT,
                        );
                    }
                    return self.servo(&k, goal, &self.rk, 1.0, VCARRY, WROT);
                }
                if at_kettle {
                    return self.servo(&k, kh, &self.rk, 1.0, VMAX, WROT);
                }
                if !rolled {
                    return self.posture(o, &self.rolled_home, -1.0);
                }
                let pre = add(kh, [0.0, -0.15, 0.0]);
                if in_corridor(p, pre, kh, 0.03) {
                    return self.servo(
                        &k,
                        add(kh, [0.0, -0.01, 0.0]),
                        &self.rk,
                        -1.0,
                        VSLOW,
                        WROT_SLOW,
                    );
                }
                self.servo(&k, pre, &self.rk, -1.0, VMAX, WROT)
            }
            _ => {
                if norm(rotvec(&mm(&self.r0, &transpose(&r)))) > 0.6 {
                    return self.posture(o, &self.home, 1.0);
                }
                let (site, (s, e, fy)) = if task == 2 {
                    (self.light_site, LIGHT_LINE)
                } else {
                    (self.slide_site, SLIDE_LINE)
                };
                let (start, end) = (add(site, s), add(site, e));
                let below = [start[0], site[1] + fy, start[2]];
                let dir = (end[0] - start[0]).signum();
                let on_line = (p[1] - start[1]).abs() < 0.03
                    && (p[2] - start[2]).abs() < 0.03
                    && (p[0] - start[0]) * dir > -0.02;
                if on_line {
                    return self.servo(&k, end, &self.r0, 1.0, VMAX, WROT_SLOW);
                }
                let in_front = (p[0] - start[0]).abs() < 0.1
                    && (p[2] - start[2]).abs() < 0.05
                    && below[1] - 0.03 < p[1]
                    && p[1] < start[1];
                if in_front {
                    return self.servo(&k, start, &self.r0, 1.0, VSLOW, WROT_SLOW);
                }
                self.servo(&k, below, &self.r0, 1.0, VMAX, WROT)
            }
        }
    }

    fn noisy_actions(&self) -> &'static [usize] {
        // The seven arm joints; the two finger actions stay as commanded.
        &[0, 1, 2, 3, 4, 5, 6]
    }

    fn task(&self) -> &'static str {
        "kitchen"
    }
}

/// Whether `p` is in the corridor from `pre` to `target` (along +y), `half` wide in x and z.
fn in_corridor(p: [f64; 3], pre: [f64; 3], target: [f64; 3], half: f64) -> bool {
    (p[0] - target[0]).abs() < half
        && (p[2] - target[2]).abs() < half
        && pre[1] - 0.03 < p[1]
        && p[1] < target[1]
}
