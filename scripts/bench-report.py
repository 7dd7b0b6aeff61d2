#!/usr/bin/env python3
"""Writes reports/bench.md from criterion's results in target/criterion/.

Median, p10 and p90 of the per-iteration time over criterion's samples, plus the machine.
Standard library only."""
import json
import os
import platform
import statistics
import subprocess
import sys
from pathlib import Path

root = Path(__file__).resolve().parent.parent
crit = Path(os.environ.get("CARGO_TARGET_DIR", root / "target")) / "criterion"
out = root / "reports" / "bench.md"


def fmt(s):
    for unit, f in (("s", 1.0), ("ms", 1e-3), ("µs", 1e-6), ("ns", 1e-9)):
        if s >= f:
            return f"{s / f:.3g} {unit}"
    return f"{s:.3g} s"


def quantile(xs, q):
    xs = sorted(xs)
    k = (len(xs) - 1) * q
    lo, hi = int(k), min(int(k) + 1, len(xs) - 1)
    return xs[lo] + (xs[hi] - xs[lo]) * (k - lo)


rows = []
# criterion keeps results of benchmarks that no longer exist (renamed ones); a result more
# than an hour older than the newest of its group is such a leftover and is left out.
samples = sorted(crit.glob("*/*/new/sample.json"))
newest = {}
for sample in samples:
    g = sample.parts[-4]
    newest[g] = max(newest.get(g, 0.0), sample.stat().st_mtime)
samples = [x for x in samples if x.stat().st_mtime > newest[x.parts[-4]] - 3600]
for sample in samples:
    d = json.loads(sample.read_text())
    per = [t / i * 1e-9 for t, i in zip(d["times"], d["iters"])]
    group, name = sample.parts[-4], sample.parts[-3]
    rows.append((f"{group}/{name}", statistics.median(per), quantile(per, 0.1), quantile(per, 0.9), len(per)))

params_file = Path(os.environ.get("CARGO_TARGET_DIR", root / "target")) / "policy-params.json"
params = json.loads(params_file.read_text()) if params_file.exists() else {}

# Reference timings from other stacks, measured in the same `make bench` run.
gym = Path(os.environ.get("CARGO_TARGET_DIR", root / "target")) / "gym-speed.json"
ours = {n: m for n, m, *_ in rows}
extra = []
if gym.exists():
    for name, per in json.loads(gym.read_text()).items():
        rows.append((name, statistics.median(per), quantile(per, 0.1), quantile(per, 0.9), len(per)))
        mine = ours.get(name.replace("gymnasium/", "rollout/"))
        if mine:
            extra.append(f"- `{name.split('/')[1]}`: uapa is {statistics.median(per) / mine:.2f}× as fast as gymnasium (ratio of medians).")

cpu = "unknown"
try:
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("model name"):
            cpu = line.split(":", 1)[1].strip()
            break
except OSError:
    pass
rustc = subprocess.run(["rustc", "--version"], capture_output=True, text=True).stdout.strip()
lines = [
    "# uapa benchmarks",
    "",
    f"Machine: {cpu}, {os.cpu_count()} logical cores, {platform.system()} {platform.release()}; {rustc}.",
    "Profile: `bench` (uapa crates, burn (front end, flex backend, autodiff), gemm, macerator, the RNG crates, libm, sha2, statrs and criterion at opt-level 3; other dependencies unoptimised). `make bench-compare` sets these workloads against PyTorch, h5py, pandas and gymnasium.",
    "",
    "| benchmark | median | p10 | p90 | samples |",
    "|---|---|---|---|---|",
]
lines += [f"| `{n}` | {fmt(m)} | {fmt(a)} | {fmt(b)} | {k} |" for n, m, a, b, k in rows]
if params:
    lines += ["", "Parameters of the benchmarked ε-networks: " + ", ".join(f"`{k}` {v:,}" for k, v in params.items()) + "."]
if extra:
    lines += ["", "gymnasium 1.4.0 + mujoco 3.17.0 (Python) on the same workload, same run:", ""] + extra
# The float32 matrix-multiply peak (gemm_f32/n<N>_<T>t: C = A·B, 2N³ flops).
peak = []
for n_, m, *_ in rows:
    if n_.startswith("gemm_f32/n"):
        size, threads = n_.split("/")[1][1:].split("_")
        peak.append(f"`n = {size}`, {threads[:-1]} thread(s): {2 * int(size) ** 3 / m / 1e9:.1f} GFLOP/s")
if peak:
    lines += ["", "float32 GEMM (the `gemm` kernel burn's CPU backend uses; 2n³ / median): " + "; ".join(peak) + "."]
out.parent.mkdir(exist_ok=True)
out.write_text("\n".join(lines) + "\n")
print(out.read_text())
if not rows:
    sys.exit("no criterion results found: run `cargo bench` first")
