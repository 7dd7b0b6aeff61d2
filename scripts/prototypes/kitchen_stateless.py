"""Stateless Kitchen expert, prototype (issue 25): the action from the observation alone.

NOT used by uapa: the version a Rust expert in `core/src/envs/scripted/` will be ported
from (the Rust experts are stateless: one policy serves a batch of workers and any state
is a valid start). Built from the stateful `kitchen_expert.py` (same folder). Run:

    .deps/venv-manip/bin/python scripts/prototypes/kitchen_stateless.py 0,1 [v]
    NOISE=0.1 .deps/venv-manip/bin/python scripts/prototypes/kitchen_stateless.py 0,1

(`v` prints each change of phase; NOISE adds N(0, NOISE^2) to the 7 arm actions.)

Without memory (2026-12-21):
- the task is the first unfinished one of microwave, kettle, light switch, slide cabinet;
  finished is read from the object joints, with hysteresis by engagement: the object the
  closed hand is at works to 0.1 inside the env's 0.3 threshold, the others count at 0.3,
  so a released object stays finished;
- approach phases are corridors from a pre-grasp point to the handle (3 cm wide for the
  handles, 10 cm for the push lines): inside one the hand moves in at 4 cm a step with the
  orientation weighted 0.2 (at 0.5 the hand drifts 3-6 cm sideways: joint 2 sits at its
  -1.76 limit and is dropped from the solve), outside it goes to the pre-grasp point;
- the 90 deg roll for the kettle grasp (fingers closing vertically, so the kettle cannot
  swing about the handle) is done in JOINT space, to the reset posture with joint 7 turned
  by pi/2 (`Q_KHOME`), and undone by homing to the reset posture (a Cartesian roll runs
  joints 2, 4 and 7 into their limits);
- "closed" is a finger gap under 0.07 (open 0.08; the kettle handle stops it at ~0.064,
  the door handle at ~0.04); a finished task's handle with the hand still at it: open in
  place, then back off 20 cm.
Measured (horizon 280, seeds 0-9): noiseless, all four tasks on 10 of 10 seeds, in 193-213
steps. Tasks completed per seed with noise on the arm actions: sigma 0.05: 4 1 4 4 4 4 4 2
1 1; 0.1: 3 4 1 3 4 1 4 1 4 4; 0.2: 2 4 1 4 4 2 3 2 1 3; 0.5: 1 0 2 1 1 1 1 1 1 1; 1.0: all 0.
"""
import math, os, sys
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "core", "python"))
sys.path.insert(0, "core/python")
import numpy as np, mujoco, env_worker as w

E = w.make("kitchen", 280); E.spec(); ENV = E.env; M_ = ENV.model
EE = mujoco.mj_name2id(M_, mujoco.mjtObj.mjOBJ_SITE, "end_effector")
KD = mujoco.MjData(M_)
LO, HI = M_.jnt_range[:7, 0], M_.jnt_range[:7, 1]
VMAX = float(os.environ.get("VMAX", "0.08")); KV = float(os.environ.get("KV", "0.03"))
LAM, NULL = 0.05, 0.02
MW, LS, SC = 31, 26, 28
KETTLE_GOAL = np.array([-0.23, 0.75, 1.62, 0.99, 0, 0, -0.06])
HINGE = np.array([-1.128, 0.455]); HANDLE0 = np.array([-0.642, 0.493, 1.792])
# constants read from the reset state (in Rust: sent by the worker or measured once)
o0, _ = ENV.reset(seed=0); Q_HOME = np.array(o0["observation"][:7])

def kin(o):
    KD.qpos[:9] = o[:9]; KD.qpos[9:30] = o[18:39]
    mujoco.mj_kinematics(M_, KD); mujoco.mj_comPos(M_, KD)
    jp = np.zeros((3, M_.nv)); jr = np.zeros((3, M_.nv)); mujoco.mj_jacSite(M_, KD, jp, jr, EE)
    return KD.site_xpos[EE].copy(), KD.site_xmat[EE].reshape(3, 3).copy(), jp[:, :7], jr[:, :7]

def rotvec(R):
    c = max(-1, min(1, (np.trace(R) - 1) / 2)); th = math.acos(c)
    if th < 1e-6: return np.zeros(3)
    v = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]); n = np.linalg.norm(v)
    return th * v / n if n > 1e-9 else np.zeros(3)

KD.qpos[:9] = Q_HOME.tolist() + list(o0["observation"][7:9]); KD.qpos[9:30] = o0["observation"][18:39]
mujoco.mj_kinematics(M_, KD); R0 = KD.site_xmat[EE].reshape(3, 3).copy()
RK = np.array([[0, 0, -1.0], [0, 1.0, 0], [1.0, 0, 0]]) @ R0   # rolled 90 deg: fingers close vertically
# The rolled home posture: joint 7 turns the hand about its approach axis; the sign whose
# orientation is RK.
def _r_at(q7):
    KD.qpos[:7] = q7; mujoco.mj_kinematics(M_, KD); return KD.site_xmat[EE].reshape(3, 3).copy()
Q_KHOME = min((Q_HOME + np.array([0, 0, 0, 0, 0, 0, s * math.pi / 2]) for s in (1, -1)),
              key=lambda q: np.linalg.norm(rotvec(RK @ _r_at(q).T)) if LO[6] < q[6] < HI[6] else 9.0)

def servo(o, target, Rt, grip, vmax=VMAX, wrot=0.5):
    p, R, jp, jr = kin(o)
    dp = target - p; n = np.linalg.norm(dp)
    if n > vmax: dp = dp * vmax / n
    J = np.vstack([jp, wrot * jr]); err = np.concatenate([dp, wrot * 0.5 * rotvec(Rt @ R.T)])
    q = o[:7]; free = (q > LO + 0.03) & (q < HI - 0.03)
    Jf = J[:, free]; Jp = Jf.T @ np.linalg.inv(Jf @ Jf.T + LAM**2 * np.eye(6))
    dq = np.zeros(7); dq[free] = Jp @ err
    dn = NULL * ((LO + HI) / 2 - q) / ((HI - LO) / 2) ** 2
    dq[free] += (np.eye(int(free.sum())) - Jp @ Jf) @ dn[free]
    a = np.zeros(9); a[:7] = np.clip(2 * dq / 0.16, -1, 1); a[7:] = -grip
    return a

def home(o, grip, q=None):
    q = Q_HOME if q is None else q
    a = np.zeros(9); a[:7] = np.clip(2 * 0.5 * (q - o[:7]) / 0.16, -1, 1); a[7:] = -grip
    return a

def kettle_dist(o): return float(np.linalg.norm(o[32:39] - KETTLE_GOAL))
def handle_pos(o):
    ang = o[MW]; r = np.hypot(*(HANDLE0[:2] - HINGE)); a0 = math.atan2(HANDLE0[1] - HINGE[1], HANDLE0[0] - HINGE[0])
    return np.array([HINGE[0] + r * math.cos(a0 + ang), HINGE[1] + r * math.sin(a0 + ang), HANDLE0[2]]), r, a0
def kettle_handle(o):
    # the handle's centre in the kettle's frame, turned by its quaternion (w, x, y, z)
    qw, qx, qy, qz = o[35:39] / np.linalg.norm(o[35:39])
    Rq = np.array([[1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qz * qw), 2 * (qx * qz + qy * qw)],
                   [2 * (qx * qy + qz * qw), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qx * qw)],
                   [2 * (qx * qz - qy * qw), 2 * (qy * qz + qx * qw), 1 - 2 * (qx * qx + qy * qy)]])
    return o[32:35] + Rq @ np.array([-0.004, -0.002, 0.259])
MARGIN = 0.1
WROT_INSERT = float(os.environ.get('WROT', '0.2'))
def act(o):
    p, R, _, _ = kin(o)
    fingers = o[7] + o[8]           # 0.08 open
    # closed on something: clearly short of fully open (0.08); the kettle's handle stops
    # the fingers at ~0.064, the door's at ~0.04
    closed = fingers < 0.07
    hp, r, a0 = handle_pos(o); kh = kettle_handle(o)
    at_door = np.linalg.norm(p - hp) < 0.03
    at_kettle = np.linalg.norm(p - kh) < (0.06 if closed else 0.04)
    # finished tasks; the one the hand is engaged with works to a tighter margin, so a
    # released object stays within the env's threshold
    done = dict(
        microwave=o[MW] < -0.45 - (MARGIN if (at_door and closed) else 0.0),
        kettle=kettle_dist(o) < 0.3 - (MARGIN if (at_kettle and closed) else 0.0),
        light=np.linalg.norm(o[26:28] - np.array([-0.69, -0.05])) < 0.3 - MARGIN,
        slide=o[SC] > 0.07 + MARGIN)
    rolled = np.linalg.norm(rotvec(RK @ R.T)) < 0.6
    # let go of a finished task's handle and back away first
    if done["microwave"] and at_door and closed: return servo(o, p, R0, -1), "release door"
    if done["kettle"] and at_kettle:
        if closed: return servo(o, p, RK, -1), "release kettle"
    if done["kettle"] and rolled and np.linalg.norm(p[:2] - kh[:2]) < 0.2 and p[1] > 0.45:
        return servo(o, np.array([p[0], p[1] - 0.2, p[2]]), RK, -1), "back off kettle"
    for task in ["microwave", "kettle", "light", "slide"]:
        if not done[task]: break
    else:
        return servo(o, p, R0, -1), "done"
    if task == "microwave":
        pre = hp + np.array([0, -0.15, 0])
        if at_door:
            if fingers > 0.045 and o[MW] > -0.05: return servo(o, hp, R0, 1), "close on door"
            tgt = o[MW] - 0.25
            return servo(o, np.array([HINGE[0] + r * math.cos(a0 + tgt), HINGE[1] + r * math.sin(a0 + tgt), hp[2]]), R0, 1), "pull door"
        # the corridor from the pre-grasp point to the handle, 3 cm wide
        line = abs(p[0] - hp[0]) < 0.03 and abs(p[2] - hp[2]) < 0.03 and pre[1] - 0.03 < p[1] < hp[1]
        if line: return servo(o, hp, R0, -1, 0.04), "insert"
        return servo(o, pre, R0, -1), "to door"
    if task == "kettle":
        hz = 1.62 + 0.259
        if at_kettle and closed:
            # carry: lift 3 cm, then to the goal above the top burner, then lower
            goal = np.array([-0.234, 0.75, hz])
            if np.hypot(*(goal[:2] - p[:2])) > 0.02:
                return servo(o, np.array([goal[0], goal[1], hz + 0.03]), RK, 1, KV), "carry"
            return servo(o, goal, RK, 1, KV), "set down"
        if at_kettle: return servo(o, kh, RK, 1), "close on kettle"
        # roll the hand in joint space, from the home posture (the Cartesian roll runs
        # joints into their limits)
        if not rolled: return home(o, -1, Q_KHOME), "rolled home"
        pre = kh + np.array([0, -0.15, 0])
        line = abs(p[0] - kh[0]) < 0.03 and abs(p[2] - kh[2]) < 0.03 and pre[1] - 0.03 < p[1] < kh[1]
        if line: return servo(o, kh + np.array([0, -0.01, 0]), RK, -1, 0.04, WROT_INSERT), "insert kettle"
        return servo(o, pre, RK, -1), "to kettle"
    if task in ("light", "slide"):
        if np.linalg.norm(rotvec(R0 @ R.T)) > 0.6: return home(o, 1), "home"
        if task == "light": start, end, z = np.array([-0.30, 0.61, 2.28]), np.array([-0.48, 0.63, 2.28]), 2.28
        else: start, end, z = np.array([-0.20, 0.60, 2.60]), np.array([0.10, 0.60, 2.60]), 2.60
        push_dir = np.sign(end[0] - start[0])
        on_line = abs(p[1] - start[1]) < 0.03 and abs(p[2] - z) < 0.03 and (p[0] - start[0]) * push_dir > -0.02
        if on_line: return servo(o, end, R0, 1, VMAX, WROT_INSERT), "push " + task
        below = np.array([start[0], 0.30 if task == "light" else 0.35, z])
        in_front = abs(p[0] - start[0]) < 0.1 and abs(p[2] - z) < 0.05 and below[1] - 0.03 < p[1] < start[1]
        if in_front: return servo(o, start, R0, 1, 0.04, WROT_INSERT), "to " + task
        return servo(o, below, R0, 1), "below " + task

if __name__ == "__main__":
    seeds = [int(x) for x in sys.argv[1].split(",")]; verbose = len(sys.argv) > 2
    NOISE = float(os.environ.get("NOISE", "0")); RNG = np.random.default_rng(0)
    for sd in seeds:
        o = E.reset(sd); last = None
        for k in range(280):
            a, why = act(o)
            if NOISE > 0: a[:7] = np.clip(a[:7] + RNG.normal(0, NOISE, 7), -1, 1)
            if verbose and why != last: print("  ", k, why, np.round(kin(o)[0], 3)); last = why
            o, r, term, n = E.step(a)
            if term: break
        print("seed", sd, "completed", n, "steps", k + 1, flush=True)
