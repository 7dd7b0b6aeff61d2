#!/usr/bin/env python3
"""Times gymnasium on the workload of core/benches/rollout.rs: 1000 steps of uniform random
actions, resetting when terminated; 21 repetitions. Writes a JSON of per-repetition seconds.

    .deps/venv-gym/bin/python scripts/gym_speed.py target/gym-speed.json
"""
import json
import sys
import time

import gymnasium as gym
import numpy as np


def main():
    out = {}
    for name, key in (("HalfCheetah", "halfcheetah"), ("Hopper", "hopper")):
        env = gym.make(f"{name}-v5").unwrapped
        rng = np.random.default_rng(42)
        actions = rng.uniform(-1, 1, size=(1000,) + env.action_space.shape)
        times = []
        for rep in range(21):
            env.reset(seed=rep)
            t = time.perf_counter()
            for a in actions:
                _, _, term, _, _ = env.step(a)
                if term:
                    env.reset()
            times.append(time.perf_counter() - t)
        out[f"gymnasium/{key}_1000_steps"] = times[1:]  # first repetition warms up
    with open(sys.argv[1], "w") as f:
        json.dump(out, f)


if __name__ == "__main__":
    main()
