"""uapa environment worker, protocol version 2.

One process holds one manipulation environment (robosuite or gymnasium-robotics) and
answers one JSON object per line on stdin with one JSON object per line on stdout. The Rust
side (`uapa_core::envs::worker`) starts it, sends the requests below and reads the replies;
the format is documented in `docs/formats/env-worker.md`.

Requests: {"op": "make", "protocol": 1, "env": NAME, "horizon": H}
          {"op": "reset", "seed": S}
          {"op": "step", "action": [...]}
          {"op": "close"}
Replies:  {"ok": true, ...} or {"ok": false, "error": MESSAGE}

Only the standard library and the simulator packages are imported; nothing is rendered.
"""

import json
import os
import sys

PROTOCOL = 2

# robosuite tasks: (robosuite name, robots, extra arguments, robomimic low-dim keys). The keys
# are concatenated in sorted order, the order uapa's robomimic reader uses by default, so a
# policy trained on a robomimic file sees the worker's observations the same way.
ROBOSUITE = {
    "lift": ("Lift", "Panda", {}, ["object", "robot0_eef_pos", "robot0_eef_quat", "robot0_gripper_qpos"]),
    "can": ("PickPlaceCan", "Panda", {}, ["object", "robot0_eef_pos", "robot0_eef_quat", "robot0_gripper_qpos"]),
    "square": ("NutAssemblySquare", "Panda", {}, ["object", "robot0_eef_pos", "robot0_eef_quat", "robot0_gripper_qpos"]),
    "transport": (
        "TwoArmTransport",
        ["Panda", "Panda"],
        {"env_configuration": "single-arm-opposed"},
        [
            "object",
            "robot0_eef_pos", "robot0_eef_quat", "robot0_gripper_qpos",
            "robot1_eef_pos", "robot1_eef_quat", "robot1_gripper_qpos",
        ],
    ),
}

KITCHEN_TASKS = ["microwave", "kettle", "light switch", "slide cabinet"]


class Robosuite:
    """A robosuite task with robomimic's settings: OSC_POSE, 20 Hz, state observations."""

    def __init__(self, name, horizon):
        import robosuite.macros as macros

        # Numba's first-call compile takes minutes and gains nothing for single steps.
        macros.ENABLE_NUMBA = False
        import robosuite
        from robosuite.controllers import load_controller_config

        import numpy as np

        self.np = np
        task, robots, extra, keys = ROBOSUITE[name]
        # Model construction draws from numpy's global RNG too (Lift's cube size): fix it so
        # every worker of a task simulates the same model.
        np.random.seed(0)
        self.keys = keys
        self.env = robosuite.make(
            task,
            robots=robots,
            controller_configs=load_controller_config(default_controller="OSC_POSE"),
            has_renderer=False,
            has_offscreen_renderer=False,
            use_camera_obs=False,
            use_object_obs=True,
            reward_shaping=True,
            control_freq=20,
            horizon=horizon,
            ignore_done=True,
            hard_reset=False,
            **extra,
        )
        self.obs = None
        self.env_args = {
            "env_name": task,
            "type": 1,
            "env_kwargs": {
                "robots": robots if isinstance(robots, list) else [robots],
                "controller_configs": load_controller_config(default_controller="OSC_POSE"),
                "has_renderer": False,
                "has_offscreen_renderer": False,
                "use_camera_obs": False,
                "use_object_obs": True,
                "reward_shaping": True,
                "control_freq": 20,
                "ignore_done": True,
                **extra,
            },
        }

    def spec(self):
        obs = self.env.reset()
        lo, hi = self.env.action_spec
        m = self.env.sim.model
        return {
            "obs_keys": [[k, int(self.np.asarray(obs[self.key(k)]).size)] for k in self.keys],
            "act_dim": int(len(lo)),
            "tasks": 1,
            "env_args": self.env_args,
            "bodies": [m.body_id2name(i) or f"body{i}" for i in range(m.nbody)],
            "parents": [int(p) for p in m.body_parentid],
            "privileged": self.privileged(),
        }

    def privileged(self):
        """Scene constants the scripted experts need and the observation lacks (protocol 2).

        Read from the built simulator, so they follow robosuite's arena, not a copy of it.
        """
        env, out = self.env, {}
        if hasattr(env, "target_bin_placements"):
            # PickPlace's `not_in_bin`: the can's quadrant of bin 2 (x and y ranges) and the
            # height under which an object counts as in the bin.
            i = env.object_to_id["can"]
            x0 = env.bin2_pos[0] if i in (1, 3) else env.bin2_pos[0] - env.bin_size[0] / 2
            y0 = env.bin2_pos[1] if i in (2, 3) else env.bin2_pos[1] - env.bin_size[1] / 2
            out["can_bin"] = [float(x0), float(x0 + env.bin_size[0] / 2),
                              float(y0), float(y0 + env.bin_size[1] / 2),
                              float(env.bin2_pos[2] + 0.1)]
        if hasattr(env, "peg1_body_id"):
            # The square nut's peg, and how far its handle site sits from its centre.
            d, m = env.sim.data, env.sim.model
            out["square_peg"] = [float(v) for v in d.body_xpos[env.peg1_body_id]]
            h = d.site_xpos[m.site_name2id("SquareNut_handle_site")]
            c = d.site_xpos[m.site_name2id("SquareNut_center_site")]
            out["square_handle"] = [float(self.np.linalg.norm(h[:2] - c[:2]))]
        return out

    def xpos(self):
        return self.env.sim.data.xpos.ravel()

    @staticmethod
    def key(k):
        return "object-state" if k == "object" else k

    def flat(self, obs):
        return self.np.concatenate([self.np.asarray(obs[self.key(k)], dtype=float).ravel() for k in self.keys])

    def state(self):
        return self.env.sim.get_state().flatten()

    def reset(self, seed):
        # robosuite's placement samplers and controller noise draw from numpy's global RNG.
        self.np.random.seed(seed % (2**32))
        obs = self.env.reset()
        if hasattr(self.env, "transport"):
            t = self.env.transport
            self.lid_start = self.np.array(t.lid_handle_pos)
            self.hammer_start = self.np.linalg.norm(
                self.np.array(t.payload_pos)[:2] - self.np.array(t.target_bin_pos)[:2])
        return self.flat(obs)

    def transport_stages(self):
        """TwoArmTransport's staged reward (uapa's, robosuite has none for this task).

        TwoArmTransport ignores `reward_shaping=True` (its reward is 1 on success only), so
        returns would not rank episodes and preference labels by return would be ties.
        Four stages of 0.25 each, so a success scores 1 as robosuite's sparse reward does:
        the lid is off the start bin (its handle 28 cm from where it started, or below its
        resting height 0.95 m); the trash is in the trash bin; the hammer's progress
        towards the target bin, 1 - (its xy distance to the bin's centre) / (the distance
        at reset), clipped to [0, 1] (1 once it is in the bin); the hammer is in the target
        bin.
        """
        np, t = self.np, self.env.transport
        lid = np.array(t.lid_handle_pos)
        lid_off = np.linalg.norm(lid[:2] - self.lid_start[:2]) > 0.28 or lid[2] < 0.95
        d = np.linalg.norm(np.array(t.payload_pos)[:2] - np.array(t.target_bin_pos)[:2])
        progress = min(1.0, max(0.0, 1.0 - d / max(self.hammer_start, 1e-6)))
        if t.payload_in_target_bin:
            progress = 1.0
        return 0.25 * (float(lid_off) + float(t.trash_in_trash_bin) + progress
                       + float(t.payload_in_target_bin))

    def step(self, action):
        obs, reward, _, _ = self.env.step(self.np.asarray(action, dtype=float))
        done = int(bool(self.env._check_success()))
        if hasattr(self.env, "transport"):
            reward = self.transport_stages()
        return self.flat(obs), float(reward), False, done


class Kitchen:
    """gymnasium-robotics' FrankaKitchen-v1 with the paper's four tasks."""

    def __init__(self, name, horizon):
        import gymnasium
        import gymnasium_robotics
        import numpy as np

        self.np = np
        gymnasium.register_envs(gymnasium_robotics)
        self.env = gymnasium.make(
            "FrankaKitchen-v1",
            tasks_to_complete=KITCHEN_TASKS,
            max_episode_steps=horizon,
            disable_env_checker=True,
        ).unwrapped
        self.completed = 0
        self.env_args = {"env_name": "FrankaKitchen-v1", "type": 3, "env_kwargs": {"tasks_to_complete": KITCHEN_TASKS}}

    def spec(self):
        import mujoco

        obs, _ = self.env.reset(seed=0)
        m = self.env.model
        return {
            "obs_keys": [["observation", int(obs["observation"].size)]],
            "act_dim": int(self.env.action_space.shape[0]),
            "tasks": len(KITCHEN_TASKS),
            "env_args": self.env_args,
            "bodies": [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, i) or f"body{i}" for i in range(m.nbody)],
            "parents": [int(p) for p in m.body_parentid],
            "privileged": self.privileged(),
            # The MJCF file the simulator was built from: the scripted expert loads it for
            # the arm's kinematics.
            "model_file": os.path.abspath(self.env.robot_env.fullpath),
        }

    def privileged(self):
        """The task constants the scripted expert needs (gymnasium-robotics' goals)."""
        from gymnasium_robotics.envs.franka_kitchen import kitchen_env as ke

        out = {f"kitchen_goal_{t.replace(' ', '_')}": [float(x) for x in ke.OBS_ELEMENT_GOALS[t]]
               for t in KITCHEN_TASKS}
        out["kitchen_threshold"] = [float(ke.BONUS_THRESH)]
        # The arm's posture after a reset (spec() resets with seed 0 first), noise-free.
        out["kitchen_home"] = [float(x) for x in self.env.data.qpos[:9]]
        return out

    def xpos(self):
        return self.env.data.xpos.ravel()

    def state(self):
        d = self.env.data
        return self.np.concatenate([d.qpos, d.qvel])

    def reset(self, seed):
        obs, _ = self.env.reset(seed=seed % (2**32))
        self.completed = 0
        return self.np.array(obs["observation"], dtype=float)

    def step(self, action):
        obs, reward, terminated, _, info = self.env.step(self.np.asarray(action, dtype=float))
        self.completed += len(info.get("step_task_completions", []))
        return self.np.array(obs["observation"], dtype=float), float(reward), bool(terminated), self.completed


def make(name, horizon):
    if name in ROBOSUITE:
        return Robosuite(name, horizon)
    if name == "kitchen":
        return Kitchen(name, horizon)
    raise ValueError(f"unknown environment {name!r}: use lift, can, square, transport or kitchen")


def floats(x):
    return [float(v) for v in x]


def main():
    out = sys.stdout
    # Simulator packages print warnings to stdout; keep the protocol channel clean.
    sys.stdout = sys.stderr
    env = None
    for line in sys.stdin:
        if not line.strip():
            continue
        try:
            req = json.loads(line)
            op = req.get("op")
            if op == "make":
                if req.get("protocol") != PROTOCOL:
                    raise ValueError(f"protocol {req.get('protocol')} asked, this worker speaks {PROTOCOL}")
                env = make(req["env"], int(req["horizon"]))
                rep = {"ok": True, "protocol": PROTOCOL, "pid": os.getpid(), **env.spec()}
                rep["state_dim"] = int(len(env.state()))
            elif op == "close":
                out.write(json.dumps({"ok": True}) + "\n")
                out.flush()
                return
            elif env is None:
                raise ValueError("send `make` first")
            elif op == "reset":
                obs = env.reset(int(req["seed"]))
                rep = {"ok": True, "obs": floats(obs), "state": floats(env.state()), "xpos": floats(env.xpos())}
            elif op == "step":
                obs, reward, terminated, done = env.step(req["action"])
                rep = {"ok": True, "obs": floats(obs), "reward": reward, "terminated": terminated,
                       "tasks_done": done, "state": floats(env.state()), "xpos": floats(env.xpos())}
            else:
                raise ValueError(f"unknown op {op!r}")
        except Exception as e:  # the Rust side turns this into a named error
            rep = {"ok": False, "error": f"{type(e).__name__}: {e}"}
        out.write(json.dumps(rep) + "\n")
        out.flush()


if __name__ == "__main__":
    main()
