#!/usr/bin/env python3
"""Reference trajectories from gymnasium itself, for uapa's conformance test.

Runs `<Env>-v5` (unwrapped: no wrappers that could change values) for at least STEPS steps
with actions drawn from numpy's PCG64 (seed SEED) in [-1, 1], resetting on termination, and
writes JSON: for every episode the start state and, per step, the action, observation,
reward and termination flag. Floats are written as the integer bit patterns of their IEEE
doubles, so nothing is lost in decimal conversion.

    .deps/venv-gym/bin/python scripts/gym_reference.py Hopper 1000 42 out.json
"""
import json
import struct
import sys

import gymnasium as gym
import numpy as np


def bits(x):
    return [struct.unpack("<Q", struct.pack("<d", float(v)))[0] for v in np.ravel(x)]


def main():
    name, steps, seed, out = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
    env = gym.make(f"{name}-v5").unwrapped
    rng = np.random.Generator(np.random.PCG64(seed))
    episodes, total, ep_seed = [], 0, seed
    while total < steps:
        obs, _ = env.reset(seed=ep_seed)
        ep_seed += 1
        ep = {"qpos": bits(env.data.qpos), "qvel": bits(env.data.qvel), "obs0": bits(obs),
              "actions": [], "obs": [], "rewards": [], "terminated": []}
        for _ in range(1000):
            a = rng.uniform(-1.0, 1.0, size=env.action_space.shape).astype(np.float64)
            obs, r, term, _, _ = env.step(a)
            ep["actions"].append(bits(a))
            ep["obs"].append(bits(obs))
            ep["rewards"].append(bits(r)[0])
            ep["terminated"].append(bool(term))
            total += 1
            if term:
                break
        episodes.append(ep)
    meta = {"env": name, "gymnasium": gym.__version__, "frame_skip": env.frame_skip,
            "dt": bits(env.dt)[0]}
    with open(out, "w") as f:
        json.dump({"meta": meta, "episodes": episodes}, f)


if __name__ == "__main__":
    main()
