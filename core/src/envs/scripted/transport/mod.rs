//! The Transport expert (robosuite TwoArmTransport, two Pandas facing each other): robot0
//! takes the lid off the start bin and hands the hammer over; robot1 puts the trash into
//! the trash bin, takes the hammer and drops it into the target bin.
//!
//! Observation (59 values): `object` 0..41 (hammer handle centre 0..3 and quaternion
//! 3..7, trash 7..10 and 10..14, lid handle 14..17 and 17..21, target bin 21..24, trash
//! bin 24..27, four gripper-relative vectors 27..39, hammer in target bin 39, trash in
//! trash bin 40), then per arm `eef_pos`, `eef_quat` (x, y, z, w) and `gripper_qpos`:
//! robot0 41..50, robot1 50..59. Actions: robot0's 7 OSC_POSE values, then robot1's.
//!
//! Unlike the one-arm experts this one **remembers** within an episode
//! ([`Expert::start_episode`]): robot1's hand-over is a sequence (wait, turn to the side
//! pose, approach, close, carry, let go, back out) whose stages look alike in one
//! observation, and the start bin's place is read from the lid's first position. It is a
//! port of `scripts/prototypes/transport_handover.py` with the knob values its docstring
//! ends on (`STALL=0.10 RETREAT=1 WAIT_TOL=0.08 AWAY=0.03 T0OFF=0.07`); that docstring
//! holds what was tried and why each constant is what it is. In short:
//! - robot0 grasps the hammer from above 7 cm from the handle centre towards the head (the
//!   head's box stops it pivoting about the fingers' axis: MuJoCo's pads have no torsional
//!   friction), slides it 3 cm towards the tail while lifting (the head would otherwise
//!   scrape up the start bin's wall and tip the hammer), turns the handle along x and
//!   presents it at [`HANDOVER`].
//! - robot1 takes it with a **side grasp**: approach horizontal, fingers closing vertically,
//!   so the grasp's free pivot is vertical and gravity cannot swing the hammer out. After
//!   letting go over the bin it opens, waits and backs out along its approach (its lower
//!   finger would otherwise hold the hammer up), and it lets go up to [`STALL_R`] from the
//!   bin's centre when it stops getting nearer (its reach ends short of the centre on
//!   some placements).
//!
//! [`moves`] holds the moves both arms are made of. May import the scripted experts'
//! helpers, [`super::geometry`] and `envs::rollout`.

use std::f64::consts::{FRAC_PI_2, PI};

mod moves;

use moves::{carry, col, grasp, orient, rot, scale_to, seg, side_pose, v3, Arm, Grip};

use super::geometry::{norm, sub};
use super::{p, toward, turn, wrap, yaw, Expert};
use crate::envs::rollout::Memory;

/// Finger gap (metres) under which robot0's fingers have closed on the hammer's 3 cm handle.
const CLOSED: f64 = 0.036;
/// Where robot0 presents the handle's centre (metres).
pub const HANDOVER: [f64; 3] = [0.0, -0.02, 1.05];
/// Where robot0 drops the lid: off the table in +x (in −x its own arm is in the way).
const LID_DROP: [f64; 2] = [0.52, -0.45];
/// robot0's grasp on the handle, from its centre towards the head (metres).
const GRASP0: f64 = 0.07;
/// robot1's grasp on the handle, from its centre towards the tail (metres).
const GRASP1: f64 = 0.05;
/// How far robot0 slides the hammer towards the tail while lifting it off the bin's base.
const AWAY: f64 = 0.03;
/// robot1's waiting point, from [`HANDOVER`] (metres): out of robot0's way.
const WAIT: [f64; 3] = [0.0, 0.22, 0.0];
/// How near the waiting point counts as there (metres): on some placements robot1 cannot
/// reach it exactly with its reset orientation.
const WAIT_TOL: f64 = 0.08;
/// Let go when the hammer is this near the target bin's centre in xy (metres)…
const DROP_R: f64 = 0.02;
/// …or this near when the last 20 steps brought it less than [`STALL_STEP`] nearer.
pub const STALL_R: f64 = 0.10;
/// See [`STALL_R`] (metres).
const STALL_STEP: f64 = 0.003;

/// The Transport expert. It has no parameters: the scene's places are all in the
/// observation except the start bin's, which [`TransportMemory`] takes from the lid.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct TransportExpert;

/// robot1's stage of the hand-over.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Stage {
    /// At the waiting point with the reset orientation (also while it does the trash).
    #[default]
    Wait,
    /// Turning to the side pose, then to the pre-grasp point once robot0 presents.
    Side,
    /// Sliding in along its approach to the grasp point.
    Approach,
    /// Closing on the handle.
    Close,
    /// Holding the hammer: waits for robot0 to let go, then carries.
    Held,
    /// Let go: open, then back out.
    Drop,
    /// The hammer is in the target bin.
    Done,
}

/// What the expert remembers within an episode.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TransportMemory {
    /// The lid's first position (the start bin's place).
    pub start: Option<[f64; 3]>,
    /// robot1's first orientation (x, y, z, w): the one it waits with.
    pub q1_start: Option<[f64; 4]>,
    /// robot1's stage.
    pub stage: Stage,
    /// Whether robot0 has let go of the hammer.
    pub released: bool,
    /// Where robot0 slides the handle's centre to while lifting (xy).
    pub lift_to: Option<[f64; 2]>,
    /// Which way up robot1's side pose has its fingers (+1: finger axis along +z).
    pub side_sign: Option<f64>,
    /// Steps robot1's fingers have been closed in [`Stage::Close`].
    pub closed_steps: u32,
    /// The hammer's last 21 xy distances to the target bin's centre while carried.
    pub distances: Vec<f64>,
    /// Steps since robot1 let go.
    pub drop_steps: u32,
    /// Where robot1 backs out to after letting go.
    pub back: Option<[f64; 3]>,
}

impl Expert for TransportExpert {
    fn action(&self, obs: &[f64]) -> Vec<f64> {
        self.act(obs, &mut TransportMemory::default()).to_vec()
    }

    fn start_episode(&self) -> Option<Memory> {
        Some(Box::new(TransportMemory::default()))
    }

    fn action_remembering(&self, obs: &[f64], memory: &mut Option<Memory>) -> Vec<f64> {
        let m = memory.get_or_insert_with(|| Box::new(TransportMemory::default()));
        if !m.is::<TransportMemory>() {
            // Another policy's memory: start this episode afresh rather than fail.
            *m = Box::new(TransportMemory::default());
        }
        let m = m
            .downcast_mut::<TransportMemory>()
            .expect("replaced by a TransportMemory above");
        self.act(obs, m).to_vec()
    }

    fn noisy_actions(&self) -> &'static [usize] {
        // Both arms' translations.
        &[0, 1, 2, 7, 8, 9]
    }

    fn task(&self) -> &'static str {
        "transport"
    }
}

/// What both arms' decisions read.
#[derive(Debug, Clone, Copy)]
struct Scene {
    hammer: [f64; 3],
    /// The handle's axis in the horizontal plane (unit; towards the head).
    u: [f64; 3],
    /// The handle axis's z component (0: level).
    uz: f64,
    /// The hammer's lowest point, roughly (metres).
    low: f64,
    /// The handle's yaw.
    hyaw: f64,
    /// The yaw robot0 turns the handle to.
    tyaw: f64,
    hammer_in: bool,
    held0: bool,
}

impl TransportExpert {
    /// The noiseless action (robot0's 7 values, then robot1's) for `obs`, updating the
    /// episode's memory `m`.
    pub fn act(&self, obs: &[f64], m: &mut TransportMemory) -> [f64; 14] {
        let hammer = v3(&obs[0..3]);
        let hq = [obs[3], obs[4], obs[5], obs[6]];
        let lid = v3(&obs[14..17]);
        let arm0 = Arm::read(obs, 41);
        let arm1 = Arm::read(obs, 50);
        let start = *m.start.get_or_insert(lid);
        let q1_start = *m.q1_start.get_or_insert(arm1.quat);
        let axis = col(&rot(&hq), 2);
        let mut u = [axis[0], axis[1], 0.0];
        if norm(u) < 1e-9 {
            // Handle upright: any horizontal direction will do.
            u = [1.0, 0.0, 0.0];
        }
        let u = scale_to(u, 1.0);
        let hyaw = u[1].atan2(u[0]);
        let tyaw = if matches!(
            m.stage,
            Stage::Side | Stage::Approach | Stage::Close | Stage::Held
        ) {
            // Across robot1's approach, whichever way is nearer the handle's yaw.
            let az = col(&rot(&arm1.quat), 2);
            let ay = az[1].atan2(az[0]);
            let c = [ay + FRAC_PI_2, ay - FRAC_PI_2];
            if wrap(c[0] - hyaw, 2.0 * PI).abs() <= wrap(c[1] - hyaw, 2.0 * PI).abs() {
                c[0]
            } else {
                c[1]
            }
        } else if wrap(hyaw, 2.0 * PI).abs() < FRAC_PI_2 {
            0.0
        } else {
            PI
        };
        let s = Scene {
            hammer,
            u,
            uz: axis[2],
            low: hammer[2] - 0.13 * axis[2].abs() - 0.02,
            hyaw,
            tyaw,
            hammer_in: obs[39] > 0.5,
            held0: 0.01 < arm0.gap
                && arm0.gap < CLOSED
                && seg(arm0.eef, hammer, u) < 0.05
                && hammer[2] > 0.86,
        };
        let lid_home = (lid[0] - start[0]).hypot(lid[1] - start[1]) < 0.28 && lid[2] > 0.95;
        let a0 = if lid_home {
            robot0_lid(&arm0, lid, &obs[17..21])
        } else {
            robot0_hammer(&arm0, &s, m)
        };
        let a1 = robot1(obs, &arm1, &s, q1_start, m);
        let mut out = [0.0; 14];
        out[..7].copy_from_slice(&a0);
        out[7..].copy_from_slice(&a1);
        out
    }
}

/// robot0 lifts the lid off across its handle and drops it off the table in +x.
fn robot0_lid(arm: &Arm, lid: [f64; 3], lid_quat: &[f64]) -> [f64; 7] {
    let e = arm.eef;
    let held = arm.gap < 0.03 && norm(sub(lid, e)) < 0.05 && lid[2] > 0.985;
    if held {
        let d = [LID_DROP[0] - lid[0], LID_DROP[1] - lid[1]];
        if lid[0] > LID_DROP[0] - 0.07 {
            return [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0];
        }
        if lid[2] < 1.0 {
            return [0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
        }
        return [p(d[0]), p(d[1]), p(1.08 - lid[2]), 0.0, 0.0, 0.0, 1.0];
    }
    let g = Grip {
        closed: 0.03,
        lift: 0.0,
        zat: 0.015,
    };
    grasp(arm, lid, yaw(lid_quat) + FRAC_PI_2, PI, g)
}

/// robot0 with the lid gone: grasp the hammer, lift it (sliding away from the wall), turn
/// it, present it, and let go once robot1 holds it.
fn robot0_hammer(arm: &Arm, s: &Scene, m: &mut TransportMemory) -> [f64; 7] {
    let e = arm.eef;
    if m.released || s.hammer_in || m.stage == Stage::Held {
        m.released = true;
        // Open in place, then straight up: moving towards −y first would drag the fingers
        // into the head, which is on this side of the grasp.
        if arm.gap < 0.06 {
            return [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0];
        }
        if e[2] < 1.2 {
            return [0.0, 0.0, 1.0, 0.0, 0.0, 0.0, -1.0];
        }
        return toward([0.0 - e[0], -0.45 - e[1], 1.2 - e[2]], -1.0);
    }
    let h = s.hammer;
    if s.held0 {
        if s.low < 0.97 {
            let to = *m
                .lift_to
                .get_or_insert([h[0] - AWAY * s.u[0], h[1] - AWAY * s.u[1]]);
            return [p(to[0] - h[0]), p(to[1] - h[1]), 0.5, 0.0, 0.0, 0.0, 1.0];
        }
        let err = wrap(s.tyaw - s.hyaw, 2.0 * PI);
        if err.abs() > 0.2 {
            let mut a = [0.0, 0.0, p(1.10 - h[2]), 0.0, 0.0, 0.0, 1.0];
            if s.low > 1.0 {
                a[5] = turn(err);
            }
            return a;
        }
        let mut a = carry(h, HANDOVER, 1.0);
        a[5] = turn(err);
        return a;
    }
    let target = [
        h[0] + GRASP0 * s.u[0],
        h[1] + GRASP0 * s.u[1],
        h[2] + GRASP0 * s.u[2],
    ];
    let g = Grip {
        closed: CLOSED,
        lift: 0.003,
        zat: 0.006,
    };
    grasp(arm, target, s.hyaw, PI, g)
}

/// `rot` (3 rotation actions) into an action with translation `t` and gripper `grip`.
fn with_rot(t: [f64; 3], r: [f64; 3], grip: f64) -> [f64; 7] {
    [t[0], t[1], t[2], r[0], r[1], r[2], grip]
}

/// robot1: the trash first, then the hand-over and the drop.
fn robot1(
    obs: &[f64],
    arm: &Arm,
    s: &Scene,
    q1_start: [f64; 4],
    m: &mut TransportMemory,
) -> [f64; 7] {
    let e = arm.eef;
    let h = s.hammer;
    let trash = v3(&obs[7..10]);
    if obs[40] <= 0.5 {
        let held = arm.gap < 0.045 && norm(sub(trash, e)) < 0.03 && trash[2] > 0.86;
        if held {
            let goal = [obs[24], obs[25], 1.0];
            if (goal[0] - trash[0]).hypot(goal[1] - trash[1]) < 0.02 {
                return [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0];
            }
            return carry(trash, goal, 1.0);
        }
        let g = Grip {
            closed: 0.045,
            lift: 0.005,
            zat: 0.015,
        };
        return grasp(arm, trash, yaw(&obs[10..14]), FRAC_PI_2, g);
    }
    let wait = [
        HANDOVER[0] + WAIT[0],
        HANDOVER[1] + WAIT[1],
        HANDOVER[2] + WAIT[2],
    ];
    let stage = m.stage;
    if stage == Stage::Wait {
        let (r, left) = orient(&arm.quat, &rot(&q1_start));
        let d = sub(wait, e);
        if left < 0.15 && norm(d) < WAIT_TOL {
            m.stage = Stage::Side;
        }
        let t = toward(d, -1.0);
        return with_rot([t[0], t[1], t[2]], r, -1.0);
    }
    let sign = match m.side_sign {
        Some(s) => s,
        None => {
            let s = side_pose(&arm.quat, None).1;
            m.side_sign = Some(s);
            s
        }
    };
    let (pose, _) = side_pose(&arm.quat, Some(sign));
    let (r, left) = orient(&arm.quat, &pose);
    let az = col(&rot(&arm.quat), 2);
    let az = scale_to([az[0], az[1], 0.0], 1.0);
    if s.hammer_in {
        m.stage = Stage::Done;
        return [0.0, 0.5, 0.5, 0.0, 0.0, 0.0, -1.0];
    }
    let g1 = [
        h[0] - GRASP1 * s.u[0],
        h[1] - GRASP1 * s.u[1],
        h[2] - GRASP1 * s.u[2],
    ];
    let to = |goal: [f64; 3]| sub(goal, e);
    match stage {
        Stage::Side | Stage::Approach => {
            let presented = norm(sub(h, HANDOVER)) < 0.03;
            let ready = s.held0 && presented && wrap(s.tyaw - s.hyaw, 2.0 * PI).abs() < 0.1;
            let pre = [g1[0] - 0.10 * az[0], g1[1] - 0.10 * az[1], g1[2]];
            if !ready || left > 0.1 || stage == Stage::Side {
                let goal = if ready { pre } else { wait };
                if ready && left < 0.1 && norm(to(pre)) < 0.02 {
                    m.stage = Stage::Approach;
                }
                let t = toward(to(goal), -1.0);
                return with_rot([t[0], t[1], t[2]], r, -1.0);
            }
            // Slide in along the approach at the handle's height.
            let d = to(g1);
            if norm(d) < 0.012 {
                m.stage = Stage::Close;
            }
            let t = toward(d, -1.0);
            with_rot([t[0], t[1], t[2]], r, -1.0)
        }
        Stage::Close => {
            let d = to(g1);
            m.closed_steps = if arm.gap < 0.045 {
                m.closed_steps + 1
            } else {
                0
            };
            if m.closed_steps >= 12 && seg(e, h, s.u) < 0.035 {
                m.stage = Stage::Held;
            }
            with_rot([p(d[0]), p(d[1]), p(d[2])], r, 1.0)
        }
        Stage::Held => {
            let open0 = obs[48] - obs[49] >= 0.06;
            if !m.released || !open0 {
                return with_rot([0.0; 3], r, 1.0);
            }
            // Carry with the hammer above the walls until over the target bin, then let go.
            let goal = [obs[21], obs[22], 1.0];
            let d = sub(goal, h);
            let lowest = h[2] - 0.13 * s.uz.abs() - 0.02;
            let dist = d[0].hypot(d[1]);
            m.distances.push(dist);
            if m.distances.len() > 21 {
                m.distances.remove(0);
            }
            let stalled =
                m.distances.len() == 21 && m.distances[0] - dist < STALL_STEP && lowest >= 1.0;
            if dist < DROP_R || (stalled && dist < STALL_R) {
                m.stage = Stage::Drop;
                return with_rot([0.0; 3], r, -1.0);
            }
            if lowest < 1.0 {
                return with_rot([0.0, 0.0, 1.0], r, 1.0);
            }
            with_rot([p(d[0]), p(d[1]), p(d[2])], r, 1.0)
        }
        Stage::Drop => {
            // Open for 10 steps, then back out along the approach: in the side grasp the
            // lower finger stays under the handle when the fingers open.
            m.drop_steps += 1;
            if m.drop_steps > 10 {
                let back = *m.back.get_or_insert([
                    e[0] - 0.12 * az[0],
                    e[1] - 0.12 * az[1],
                    e[2] - 0.12 * az[2],
                ]);
                return toward(to(back), -1.0);
            }
            [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0]
        }
        Stage::Wait | Stage::Done => [0.0; 7],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A scene at rest: hammer level along +y in the start bin, trash in the target bin,
    /// lid on the start bin, both grippers open at their reset pose (pointing down).
    fn scene() -> Vec<f64> {
        let mut o = vec![0.0; 59];
        // Hammer at (0, -0.45, 0.83), handle axis along +y: the quaternion turning z to +y
        // is 90° about −x.
        let h = std::f64::consts::FRAC_1_SQRT_2;
        o[0..7].copy_from_slice(&[0.0, -0.45, 0.83, -h, 0.0, 0.0, h]);
        o[7..14].copy_from_slice(&[-0.2, 0.45, 0.83, 0.0, 0.0, 0.0, 1.0]);
        o[14..21].copy_from_slice(&[0.0, -0.45, 0.98, 0.0, 0.0, 0.0, 1.0]);
        o[21..24].copy_from_slice(&[-0.2, 0.45, 0.81]);
        o[24..27].copy_from_slice(&[0.2, 0.45, 0.81]);
        // Grippers pointing down (180° about x), 8 cm open.
        o[41..50].copy_from_slice(&[0.0, -0.3, 1.1, 1.0, 0.0, 0.0, 0.0, 0.04, -0.04]);
        o[50..59].copy_from_slice(&[0.0, 0.3, 1.1, 1.0, 0.0, 0.0, 0.0, 0.04, -0.04]);
        o
    }

    #[test]
    fn the_first_step_goes_for_the_lid_and_the_trash_and_remembers_the_start() {
        let o = scene();
        let mut m = TransportMemory::default();
        let a = TransportExpert.act(&o, &mut m);
        assert_eq!(m.start, Some([0.0, -0.45, 0.98]));
        assert_eq!(m.stage, Stage::Wait);
        // robot0 heads for the lid (in −y) with its gripper open; robot1 for the trash in
        // −x, both open.
        assert!(a[1] < -0.5 && a[6] == -1.0, "{a:?}");
        assert!(a[7] < -0.5 && a[13] == -1.0, "{a:?}");
        // Without memory the action is the first step's.
        assert_eq!(TransportExpert.action(&o), a.to_vec());
    }

    #[test]
    fn with_the_lid_off_robot0_aims_next_to_the_head() {
        let mut o = scene();
        // The lid on the floor far away; robot0 right above the grasp point 7 cm towards
        // the head (+y), turned across the handle (yaw of the handle: +90°).
        o[14..17].copy_from_slice(&[0.6, -0.45, 0.5]);
        let mut m = TransportMemory {
            start: Some([0.0, -0.45, 0.98]),
            ..TransportMemory::default()
        };
        o[41..44].copy_from_slice(&[0.0, -0.38, 0.95]);
        // Gripper down with yaw +90°: 180° about x, then 90° about z.
        let h = std::f64::consts::FRAC_1_SQRT_2;
        o[44..48].copy_from_slice(&[h, h, 0.0, 0.0]);
        assert!((wrap(yaw(&o[44..48]) - FRAC_PI_2, PI)).abs() < 1e-9);
        let a = TransportExpert.act(&o, &mut m);
        // Above it and turned: straight down, open.
        assert!(
            a[0].abs() < 1e-9 && a[1].abs() < 1e-9 && a[2] < -0.9,
            "{a:?}"
        );
        assert_eq!(a[6], -1.0);
    }

    #[test]
    fn robot1_carries_over_the_bin_and_lets_go_when_it_stalls_near_it() {
        let mut o = scene();
        o[40] = 1.0; // the trash is in its bin
        o[14..17].copy_from_slice(&[0.6, -0.45, 0.5]);
        // Hammer held by robot1 at z 1.1, 8 cm from the target bin's centre; robot0 open.
        o[0..3].copy_from_slice(&[-0.2, 0.37, 1.1]);
        o[48] = 0.04;
        o[49] = -0.04;
        o[50..53].copy_from_slice(&[-0.2, 0.32, 1.1]);
        let mut m = TransportMemory {
            start: Some([0.0, -0.45, 0.98]),
            stage: Stage::Held,
            released: true,
            side_sign: Some(1.0),
            ..TransportMemory::default()
        };
        let a = TransportExpert.act(&o, &mut m);
        assert!(
            a[8] > 0.5 && a[13] == 1.0,
            "carries towards +y, closed: {a:?}"
        );
        for _ in 0..19 {
            TransportExpert.act(&o, &mut m);
            assert_eq!(m.stage, Stage::Held);
        }
        // Twenty steps without getting nearer (21 distances), within STALL_R: let go.
        let a = TransportExpert.act(&o, &mut m);
        assert_eq!(m.stage, Stage::Drop);
        assert_eq!(a[13], -1.0);
        // Opened for ten steps, it backs out along its approach.
        for _ in 0..11 {
            TransportExpert.act(&o, &mut m);
        }
        assert!(m.back.is_some());
        // The hammer in the bin ends it.
        o[39] = 1.0;
        TransportExpert.act(&o, &mut m);
        assert_eq!(m.stage, Stage::Done);
    }

    #[test]
    fn noise_goes_on_both_arms_translations_and_memory_survives_the_wrapper() {
        use super::super::{Noisy, Recorded};
        use crate::envs::rollout::Policy;
        use rand::SeedableRng;
        let p = Noisy {
            expert: &TransportExpert,
            noise: 0.3,
            recorded: Recorded::Expert,
        };
        let o = scene();
        let mut mem = p.start_episode();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let (mut out, mut rec) = (vec![0.0; 14], vec![0.0; 14]);
        p.act_remembering(&o, &mut mem, &mut rng, &mut out, &mut rec);
        // (Saturated actions can stay at ±1.)
        let moved: Vec<usize> = (0..14).filter(|&i| out[i] != rec[i]).collect();
        assert!(
            moved.iter().all(|i| [0, 1, 2, 7, 8, 9].contains(i)),
            "{moved:?}"
        );
        assert!(moved.contains(&0) && moved.contains(&9), "{moved:?}");
        let m = mem
            .as_ref()
            .and_then(|m| m.downcast_ref::<TransportMemory>());
        assert_eq!(m.and_then(|m| m.start), Some([0.0, -0.45, 0.98]));
    }
}
