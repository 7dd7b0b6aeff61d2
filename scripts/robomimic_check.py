#!/usr/bin/env python3
"""Loads robomimic files with robomimic's own loader, `robomimic.utils.dataset.SequenceDataset`
(robomimic 0.3.0), and reads every item of the `train` and `valid` filters: a check that the
files uapa writes (`uapa datasets generate <task> --kind scripted|random`) are files robomimic
itself can train on. Needs torch and robomimic (`make robomimic-check` sets both up in
.deps/venv-bench).

Prints per file and filter: demonstrations, items (sequences of `--seq` steps, padded as
robomimic's BC configs do) and the shapes of the first item; exits 1 on the first failure.

Usage: robomimic_check.py FILE.hdf5 [FILE.hdf5 ...] [--seq 10]
"""

import argparse
import sys

import h5py


def low_dim_keys(path: str) -> list[str]:
    """The observation keys of the first demonstration, as robomimic's configs list them."""
    with h5py.File(path, "r") as f:
        first = sorted(f["data"].keys())[0]
        return sorted(f["data"][first]["obs"].keys())


def check(path: str, seq: int) -> None:
    import robomimic.utils.obs_utils as ObsUtils
    from robomimic.utils.dataset import SequenceDataset

    keys = low_dim_keys(path)
    ObsUtils.initialize_obs_utils_with_obs_specs({"obs": {"low_dim": keys}})
    for filt in ("train", "valid"):
        ds = SequenceDataset(
            hdf5_path=path,
            obs_keys=keys,
            dataset_keys=("actions", "rewards", "dones"),
            load_next_obs=True,
            frame_stack=1,
            seq_length=seq,
            pad_frame_stack=True,
            pad_seq_length=True,
            get_pad_mask=False,
            goal_mode=None,
            hdf5_cache_mode="all",
            hdf5_use_swmr=True,
            hdf5_normalize_obs=False,
            filter_by_attribute=filt,
        )
        n = len(ds)
        if n == 0:
            raise SystemExit(f"{path}: filter {filt!r} gives no items")
        for i in range(n):
            item = ds[i]
        first = ds[0]
        shapes = {k: tuple(first["obs"][k].shape) for k in keys}
        print(f"{path}: {filt}: {len(ds.demos)} demos, {n} items of {seq} steps; "
              f"actions {tuple(first['actions'].shape)}, obs {shapes}")
        del item


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("files", nargs="+")
    ap.add_argument("--seq", type=int, default=10)
    a = ap.parse_args()
    for f in a.files:
        try:
            check(f, a.seq)
        except SystemExit:
            raise
        except Exception as e:  # name the file, then fail
            print(f"{f}: robomimic's SequenceDataset failed: {type(e).__name__}: {e}", file=sys.stderr)
            sys.exit(1)


if __name__ == "__main__":
    main()
