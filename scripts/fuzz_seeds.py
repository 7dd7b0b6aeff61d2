#!/usr/bin/env python3
"""Writes the seed corpus of every fuzz target (fuzz/fuzz_targets/) into DIR/<target>/.

The seeds are small valid inputs of each format, written independently of uapa's own
writers (h5py and pickle here), in the variants real files come in; the fuzzer mutates them.
Re-running the script rewrites the same files (content-named), so the corpus is
regenerable: `scripts/fuzz.sh` runs this first. Needs numpy and h5py (.deps/venv-gym).

Usage: fuzz_seeds.py DIR [FIXTURES]
"""

import hashlib
import io
import json
import os
import pickle
import sys
from pathlib import Path

import h5py
import numpy as np

SEP = b"\n--8<--\n"  # fuzz_targets/common.rs SEPARATOR


def put(out: Path, target: str, data: bytes) -> None:
    d = out / target
    d.mkdir(parents=True, exist_ok=True)
    (d / hashlib.sha256(data).hexdigest()[:16]).write_bytes(data)


def h5_bytes(build) -> bytes:
    """An HDF5 file built in memory by `build(f)`."""
    buf = io.BytesIO()
    with h5py.File(buf, "w") as f:
        build(f)
    return buf.getvalue()


def d4rl_seeds(out: Path) -> None:
    rng = np.random.default_rng(0)
    n, o, a = 12, 3, 2

    def make(f64=False, flags="bool", column=False, timeouts=True, meta=True, infos=False,
             chunks=False):
        ft = np.float64 if f64 else np.float32

        def col(x):
            return x.reshape(-1, 1) if column else x

        def build(f):
            kw = {"chunks": True, "compression": "gzip"} if chunks else {}
            f.create_dataset("observations", data=rng.normal(size=(n, o)).astype(ft), **kw)
            f.create_dataset("actions", data=rng.uniform(-1, 1, size=(n, a)).astype(ft), **kw)
            f.create_dataset("next_observations", data=rng.normal(size=(n, o)).astype(ft))
            f.create_dataset("rewards", data=col(rng.normal(size=n).astype(ft)))
            term = np.zeros(n, dtype=bool)
            term[5] = True
            tmo = np.zeros(n, dtype=bool)
            tmo[-1] = True
            cast = {"bool": bool, "uint8": np.uint8, "float": np.float32, "int": np.int64}[flags]
            f.create_dataset("terminals", data=col(term.astype(cast)))
            if timeouts:
                f.create_dataset("timeouts", data=col(tmo.astype(cast)))
            if meta:
                g = f.create_group("metadata")
                g.create_dataset("algorithm", data=np.bytes_("SAC"))
                g.create_dataset("seed", data=np.int64(3))
                g.create_group("policy").create_dataset("nonlinearity", data=np.bytes_("relu"))
            if infos:
                g = f.create_group("infos")
                g.create_dataset("qpos", data=rng.normal(size=(n, 4)))
                g.create_dataset("qvel", data=rng.normal(size=(n, 3)))

        return h5_bytes(build)

    put(out, "d4rl", make())
    put(out, "d4rl", make(f64=True, flags="float", column=True))
    put(out, "d4rl", make(flags="uint8", timeouts=False, meta=False))
    put(out, "d4rl", make(flags="int", infos=True))
    put(out, "d4rl", make(chunks=True))


def robomimic_seeds(out: Path) -> None:
    rng = np.random.default_rng(1)

    def make(masks=True, obs=True, rewards=True, states=True, demos=3):
        def build(f):
            data = f.create_group("data")
            total = 0
            for i in range(demos):
                t = 4 + i
                g = data.create_group(f"demo_{i}")
                # robomimic writes int64 attributes (h5py's default for a Python int).
                g.attrs["num_samples"] = np.int64(t)
                g.create_dataset("actions", data=rng.uniform(-1, 1, size=(t, 7)))
                if states:
                    g.create_dataset("states", data=rng.normal(size=(t, 9)))
                if rewards:
                    g.create_dataset("rewards", data=(np.arange(t) == t - 1).astype(np.float64))
                    g.create_dataset("dones", data=(np.arange(t) == t - 1).astype(np.int64))
                if obs:
                    for grp in ["obs", "next_obs"]:
                        og = g.create_group(grp)
                        og.create_dataset("object", data=rng.normal(size=(t, 10)))
                        og.create_dataset("robot0_eef_pos", data=rng.normal(size=(t, 3)))
                        og.create_dataset("agentview_image", data=np.zeros((t, 2, 2, 3), np.uint8))
                total += t
            data.attrs["total"] = np.int64(total)
            data.attrs["env_args"] = json.dumps(
                {"env_name": "Lift", "type": 1, "env_kwargs": {"control_freq": 20}})
            if masks:
                m = f.create_group("mask")
                names = [f"demo_{i}" for i in range(demos)]
                m.create_dataset("train", data=np.array(names[:-1], dtype="S"))
                m.create_dataset("valid", data=np.array(names[-1:], dtype="S"))

        return h5_bytes(build)

    put(out, "robomimic", make())
    put(out, "robomimic", make(masks=False, rewards=True))
    put(out, "robomimic", make(masks=False, obs=False, rewards=False))
    put(out, "robomimic", make(demos=1, states=False))


def prefset_seeds(out: Path) -> None:
    def pset(n_pairs=3, groups=2, rounds=2):
        segs = [{"start": 10 * i, "len": 5} for i in range(n_pairs + 1)]
        pairs = [{"a": i, "b": i + 1} for i in range(n_pairs)]
        gs = [{"name": f"g{k}", "kind": ["human", "scripted", "simulated"][k % 3],
               "sources": [{"path": "labels.pkl", "sha256": "00" * 32}]} for k in range(groups)]
        votes = [{"pair": p, "group": g, "round": r, "first": (p + g) % 3, "second": r + 1,
                  "tie": p % 2} for p in range(n_pairs) for g in range(groups)
                 for r in range(rounds)]
        return json.dumps({"format": "uapa.prefset", "version": 1, "env": "hopper-medium-v2",
                           "index_space": "raw", "segments": segs, "pairs": pairs,
                           "groups": gs, "votes": votes,
                           "metadata": {"segment_len": "5"}}, indent=1).encode()

    put(out, "prefset", pset())
    put(out, "prefset", pset(1, 1, 1))
    put(out, "prefset", pset(6, 3, 4).replace(b'"raw"', b'"d4rl-qlearning"'))
    journal = b"".join(
        json.dumps({"v": 1, "session": "s-1", "seq": i, "op": op, "pair": pair,
                    "group": "me", "round": 1, "vote": v}).encode() + b"\n"
        for i, (op, pair, v) in enumerate([("vote", 0, "first"), ("vote", 1, "second"),
                                           ("undo", 1, "second"), ("vote", 2, "tie")]))
    put(out, "prefset", pset() + SEP + journal)
    put(out, "prefset", pset() + SEP + journal[:-7])  # a torn last line


def config_seeds(out: Path, root: Path) -> None:
    for p in sorted((root / "presets").glob("*.toml")):
        put(out, "config", p.read_bytes())
    put(out, "config", b'[data]\nenv = "hopper"\n[bc]\nsteps = 10\nlr = 1\n[align]\nmethod = "diff-cpl"\n')


def labels_seeds(out: Path, fixtures: Path) -> None:
    def pk(x) -> bytes:
        return pickle.dumps(x, protocol=4)

    n = 6
    i1 = np.arange(n, dtype=np.int64) * 7
    i2 = i1 + 3
    human = np.array([0, 1, -1, 0, 1, 0], dtype=np.int64)
    fake = np.array([[1, 0], [0, 1], [0.5, 0.5], [1, 0], [0, 1], [1, 0]], dtype=np.float32)
    # Byte 0 picks the format (labels.rs): 0 Uni-RLHF crowd, 1 scripted, 2 PT; bits 2+ the
    # segment length.
    put(out, "labels", bytes([0 | 4 * 5]) + pk(human) + SEP + pk(i1) + SEP + pk(i2))
    put(out, "labels", bytes([1 | 4 * 5]) + pk(fake) + SEP + pk(i1) + SEP + pk(i2))
    put(out, "labels", bytes([2 | 4 * 5]) + pk(list(map(int, human))) + SEP + pk(i1) + SEP
        + pk(np.concatenate([i2, i2])))
    put(out, "labels", bytes([2]) + pickle.dumps([0, 1, 1], protocol=2) + SEP
        + pickle.dumps(i1[:3], protocol=2) + SEP + pickle.dumps(i2[:3], protocol=2))
    # The real files, cut to their first queries where they are large.
    for d in sorted(fixtures.rglob("*")):
        if not d.is_file() or not d.name.startswith(("human_label", "fake_label")):
            continue
        tail = d.name.split("_domain_", 1)[1]
        f1, f2 = d.with_name("indices_1_domain_" + tail), d.with_name("indices_2_domain_" + tail)
        if f1.exists() and f2.exists():
            fmt = 0 if d.name.startswith("human") else 1
            parts = [pickle.loads(p.read_bytes())[:50] for p in (d, f1, f2)]
            put(out, "labels", bytes([fmt | 4 * 7]) + SEP.join(pk(p) for p in parts))
    for lh in sorted(fixtures.rglob("label_human")):
        idx = sorted(lh.parent.glob("indices_num*")), sorted(lh.parent.glob("indices_2_num*"))
        if idx[0] and idx[1]:
            parts = [pickle.loads(p.read_bytes())[:50] for p in (lh, idx[0][0], idx[1][0])]
            put(out, "labels", bytes([2 | 4 * 9]) + SEP.join(pk(p) for p in parts))


def pickle_seeds(out: Path, fixtures: Path) -> None:
    for x in [np.arange(5, dtype=np.int64), np.zeros((3, 2), np.float32), [0, 1, -1],
              {"a": (1, 2.5, None, True, "s", b"b")}, np.array([1, 2], dtype=">i4")]:
        for proto in (2, 4, 5):
            put(out, "pickle", pickle.dumps(x, protocol=proto))
    for f in sorted(fixtures.rglob("*")):
        if (f.is_file() and (f.suffix == ".pkl" or f.name == "label_human"
                             or f.name.startswith("indices")) and f.stat().st_size < 65536):
            put(out, "pickle", f.read_bytes())


def worker_seeds(out: Path) -> None:
    make = {"ok": True, "protocol": 2, "pid": 7, "obs_keys": [["object", 3], ["robot0_eef_pos", 3]],
            "act_dim": 7, "tasks": 1, "state_dim": 5, "env_args": {"env_name": "Lift"},
            "bodies": ["world", "base", "cube"], "parents": [0, 0, 1],
            "privileged": {"square_peg": [0.23, 0.1, 0.85], "square_handle": [0.054]}}
    reset = {"ok": True, "obs": [0.1] * 6, "state": [0.0] * 5, "xpos": [0.0] * 9}
    step = {"ok": True, "obs": [0.2] * 6, "reward": 0.25, "terminated": False, "tasks_done": 0,
            "state": [0.0] * 5, "xpos": [1.0] * 9}
    err = {"ok": False, "error": "ValueError: bad action"}
    lines = [make, reset, step, dict(step, tasks_done=1, reward=1.0), err]
    put(out, "worker_reply", "\n".join(json.dumps(x) for x in lines).encode())
    kitchen = dict(make, obs_keys=[["observation", 4]], act_dim=9, tasks=4, state_dim=2,
                   bodies=[], parents=[])
    put(out, "worker_reply", "\n".join(json.dumps(x) for x in [
        kitchen, {"ok": True, "obs": [0, 1, 2, 3], "state": [1, 2]},
        {"ok": True, "obs": [0, 1, 2, 3], "reward": 0, "terminated": True, "tasks_done": 3,
         "state": [1, 2]}]).encode())
    put(out, "worker_reply", b'{"ok": true, "obs": [NaN], "reward": Infinity}')


def main() -> None:
    out = Path(sys.argv[1])
    root = Path(__file__).resolve().parent.parent
    fixtures = Path(sys.argv[2]) if len(sys.argv) > 2 else root.parent / "shared" / "fixtures"
    d4rl_seeds(out)
    robomimic_seeds(out)
    prefset_seeds(out)
    config_seeds(out, root)
    labels_seeds(out, fixtures)
    pickle_seeds(out, fixtures)
    worker_seeds(out)
    for t in sorted(os.listdir(out)):
        print(f"{t}: {len(os.listdir(out / t))} seeds")


if __name__ == "__main__":
    main()
