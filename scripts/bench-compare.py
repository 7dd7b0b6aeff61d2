#!/usr/bin/env python3
"""`make bench-compare`: uapa against the Python stack users would otherwise pick, on the
same workloads (core/benches/workloads/), in one run on this machine.

For every workload it runs pairs — uapa's runner (core/benches/compare.rs, bench profile)
and scripts/bench_python.py (PyTorch on CPU, h5py, numpy/pandas, gymnasium), alternating
which goes first — and before each pair waits for a quiet machine (the machines are
shared). A pair whose repetitions spread widely (p90/p10 above --max-spread on either
side) is discarded and run again. Writes reports/bench-compare.md and
target/bench-compare.json. Standard library only; the Python stack lives in
.deps/venv-bench (scripts/setup-bench-venv.sh).
"""
import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

root = Path(__file__).resolve().parent.parent
target = Path(os.environ.get("CARGO_TARGET_DIR", root / "target"))
python = root / ".deps" / "venv-bench" / "bin" / "python"

# (workload, repetitions per side, goal as uapa's speed-up over Python, or an absolute
# bound on uapa's median in seconds).
WORKLOADS = [
    ("quick_step", 30, ("speedup", 1.5)),
    ("medium_step", 5, ("speedup", 1.0)),
    ("bc_step", 5, ("speedup", 1.0)),
    ("bc_step_unet", 5, ("speedup", 1.0)),
    ("bc_step_film", 20, ("speedup", 1.0)),
    ("sample_mlp_b1", 200, ("speedup", 2.0)),
    ("sample_mlp_b64", 40, ("speedup", 0.9)),
    ("sample_tf_b1", 30, ("speedup", 2.0)),
    ("sample_tf_b64", 5, ("speedup", 1.0)),
    ("sample_unet_b1", 30, ("speedup", 2.0)),
    ("sample_unet_b64", 5, ("speedup", 1.0)),
    ("sample_film_b1", 100, ("speedup", 2.0)),
    ("sample_film_b64", 20, ("speedup", 1.0)),
    ("diagnostics_1m", 3, ("seconds", 1.0)),
    ("load_1m", 20, ("speedup", 1.0)),
    ("rollout_halfcheetah", 20, ("speedup", 1.8)),
    ("rollout_hopper", 20, ("speedup", 1.8)),
    ("gemm_1024_1t", 30, None),
    ("gemm_1024_2t", 30, None),
]


def log(msg):
    print(f"bench-compare: {msg}", file=sys.stderr, flush=True)


def cpu_busy(interval=1.0):
    """Share of all CPUs busy over `interval` seconds (from /proc/stat)."""

    def read():
        f = Path("/proc/stat").read_text().splitlines()[0].split()[1:]
        v = list(map(int, f))
        idle = v[3] + v[4]
        return sum(v), idle

    t0, i0 = read()
    time.sleep(interval)
    t1, i1 = read()
    return 1.0 - (i1 - i0) / max(t1 - t0, 1)


def wait_quiet(threshold, patience):
    """Waits until the machine is quiet (busy share below `threshold` over one second);
    returns (busy share seen, whether it was quiet) after at most `patience` seconds."""
    start = time.time()
    while True:
        busy = cpu_busy()
        if busy < threshold:
            return busy, True
        if time.time() - start > patience:
            return busy, False
        log(f"machine busy ({busy:.0%} of {os.cpu_count()} CPUs); waiting")


def build_runner():
    log("building uapa's runner (bench profile; ~8 min cold on 2 cores)")
    # cargo's progress goes to the terminal (stderr); stdout carries the JSON messages.
    out = subprocess.run(
        ["cargo", "bench", "-p", "uapa-core", "--bench", "compare", "--no-run", "--message-format=json"],
        cwd=root, check=True, stdout=subprocess.PIPE, text=True,
    ).stdout
    for line in out.splitlines():
        m = json.loads(line)
        if m.get("reason") == "compiler-artifact" and m["target"]["name"] == "compare" and m.get("executable"):
            return m["executable"]
    sys.exit("bench-compare: cargo did not report the compare runner's executable")


def run_side(cmd):
    out = subprocess.run(cmd, cwd=root, check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def quantile(xs, q):
    xs = sorted(xs)
    k = (len(xs) - 1) * q
    lo, hi = int(k), min(int(k) + 1, len(xs) - 1)
    return xs[lo] + (xs[hi] - xs[lo]) * (k - lo)


def spread(times):
    return quantile(times, 0.9) / max(quantile(times, 0.1), 1e-12)


def fmt(s):
    for unit, f in (("s", 1.0), ("ms", 1e-3), ("µs", 1e-6)):
        if s >= f:
            return f"{s / f:.3g} {unit}"
    return f"{s * 1e9:.3g} ns"


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--pairs", type=int, default=3, help="kept pairs per workload (default 3)")
    p.add_argument("--max-spread", type=float, default=1.25, help="discard a pair whose p90/p10 exceeds this (default 1.25)")
    p.add_argument("--quiet", type=float, default=0.10, help="busy share of all CPUs that counts as quiet (default 0.10)")
    p.add_argument("--patience", type=float, default=120, help="seconds to wait for a quiet machine before a pair (default 120)")
    p.add_argument("--attempts", type=int, default=6, help="pairs tried per workload at most (default 6)")
    p.add_argument("--only", nargs="*", help="run only these workloads, keeping the other results of the last run")
    args = p.parse_args()
    if not python.exists():
        sys.exit("bench-compare: .deps/venv-bench is missing; run scripts/setup-bench-venv.sh (make bench-compare does)")
    runner = build_runner()
    data = target / "bench-data"
    subprocess.run([runner, "--prepare", str(data)], cwd=root, check=True)
    out_json = target / "bench-compare.json"
    # --only reruns some workloads and keeps the others' results from the last run.
    results = json.loads(out_json.read_text()) if args.only and out_json.exists() else {}
    for name, reps, goal in WORKLOADS:
        if args.only and name not in args.only:
            continue
        kept, discarded, loud = [], 0, 0
        for attempt in range(args.attempts):
            if len(kept) == args.pairs:
                break
            busy, quiet = wait_quiet(args.quiet, args.patience)
            loud += not quiet
            ours_cmd = [runner, name, str(reps), "--data", str(data)]
            py_cmd = [str(python), "scripts/bench_python.py", name, str(reps), "--data", str(data)]
            first_ours = attempt % 2 == 0
            sides = {}
            for side, cmd in ((("uapa", ours_cmd), ("python", py_cmd)) if first_ours else (("python", py_cmd), ("uapa", ours_cmd))):
                sides[side] = run_side(cmd)
            s_u, s_p = spread(sides["uapa"]["times"]), spread(sides["python"]["times"])
            if max(s_u, s_p) > args.max_spread:
                discarded += 1
                log(f"{name}: pair {attempt + 1} discarded (p90/p10 uapa {s_u:.2f}, python {s_p:.2f})")
                continue
            m_u = statistics.median(sides["uapa"]["times"])
            m_p = statistics.median(sides["python"]["times"])
            kept.append({"uapa": sides["uapa"]["times"], "python": sides["python"]["times"],
                         "ratio": m_p / m_u, "busy_before": busy, "uapa_first": first_ours})
            log(f"{name}: uapa {fmt(m_u)}, python {fmt(m_p)} → ×{m_p / m_u:.2f} (machine {busy:.0%} busy before)")
        if not kept:
            log(f"{name}: no pair within the spread limit; keeping none")
        results[name] = {"pairs": kept, "discarded": discarded, "not_quiet": loud, "goal": goal,
                         "flops": (sides["uapa"].get("flops") if kept else None)}
    order = [w[0] for w in WORKLOADS]
    results = {k: results[k] for k in order if k in results}
    out_json.write_text(json.dumps(results, indent=1))
    write_report(results, args)
    log(f"wrote reports/bench-compare.md and {out_json.relative_to(root) if out_json.is_relative_to(root) else out_json}")


def summary(pairs, side):
    all_t = [t for p in pairs for t in p[side]]
    med = statistics.median(statistics.median(p[side]) for p in pairs)
    return med, quantile(all_t, 0.1), quantile(all_t, 0.9)


def write_report(results, args):
    cpu = "unknown"
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("model name"):
            cpu = line.split(":", 1)[1].strip()
            break
    freeze = root / ".deps" / "venv-bench" / "freeze.txt"
    versions = {}
    if freeze.exists():
        for line in freeze.read_text().splitlines():
            if "==" in line:
                k, v = line.split("==", 1)
                versions[k.lower()] = v
    rustc = subprocess.run(["rustc", "--version"], capture_output=True, text=True).stdout.strip()
    stack = ", ".join(f"{k} {versions[k]}" for k in ("torch", "numpy", "pandas", "h5py", "gymnasium", "mujoco") if k in versions)
    peak = {}
    for side in ("uapa", "python"):
        for t in ("1t", "2t"):
            r = results.get(f"gemm_1024_{t}")
            if r and r["pairs"]:
                peak[(side, t)] = 2 * 1024 ** 3 / summary(r["pairs"], side)[0] / 1e9
    machine_peak = max((v for (s, t), v in peak.items() if t == "2t"), default=None)
    lines = [
        "# uapa vs the Python stack",
        "",
        f"Machine: {cpu}, {os.cpu_count()} logical cores, {platform.system()} {platform.release()}; {rustc}; Python {platform.python_version()}: {stack}.",
        f"One `make bench-compare` run: for each workload {args.pairs} kept pairs (uapa and Python back to back, alternating which goes first), each after the machine was quiet (< {args.quiet:.0%} of all CPUs busy over 1 s); pairs whose repetitions spread beyond p90/p10 = {args.max_spread} were discarded and rerun.",
        "Times: median of the pairs' medians (p10–p90 over all repetitions). Speed-up = Python median / uapa median per pair, median over pairs (> 1: uapa faster).",
        "",
        "| workload | uapa | Python | speed-up | goal | met |",
        "|---|---|---|---|---|---|",
    ]
    for name, r in results.items():
        if not r["pairs"]:
            lines.append(f"| `{name}` | – | – | – | | no pair kept |")
            continue
        mu, u10, u90 = summary(r["pairs"], "uapa")
        mp, p10, p90 = summary(r["pairs"], "python")
        ratio = statistics.median(p["ratio"] for p in r["pairs"])
        goal, met = "", ""
        if r["goal"]:
            kind, v = r["goal"]
            if kind == "speedup":
                goal, met = f"≥ {v}×", "yes" if ratio >= v else "**no**"
            else:
                goal, met = f"< {v:g} s", "yes" if mu < v else "**no**"
        extra = f" ({r['discarded']} discarded)" if r["discarded"] else ""
        lines.append(f"| `{name}`{extra} | {fmt(mu)} ({fmt(u10)}–{fmt(u90)}) | {fmt(mp)} ({fmt(p10)}–{fmt(p90)}) | {ratio:.2f}× | {goal} | {met} |")
    tui = target / "criterion" / "tui" / "frame_1m_trajectories_200x60" / "new" / "sample.json"
    if tui.exists():
        d = json.loads(tui.read_text())
        per = [t / i * 1e-9 for t, i in zip(d["times"], d["iters"])]
        m = statistics.median(per)
        lines += ["", f"TUI frame with 1 M trajectories (200 × 60, from `make bench`'s criterion run): {fmt(m)} (goal < 16 ms: {'met' if m < 0.016 else 'missed'})."]
    if peak:
        lines += ["", "## Matrix-multiply peak and the training steps' share of it", "",
                  "float32 GEMM, n = 1024 (2n³ FLOP / median): " + "; ".join(
                      f"{'uapa (gemm crate)' if s == 'uapa' else 'PyTorch (MKL)'} {t[0]} thread{'s' if t[0] != '1' else ''}: {v:.0f} GFLOP/s" for (s, t), v in sorted(peak.items())) + ".",
                  f"FLOPs count the matmuls and attention products only (`workloads::flops`); a step is θ's forward + backward (3 × forward) plus the frozen reference's forward where there is one. Share = achieved GFLOP/s ÷ the best 2-thread peak measured here ({machine_peak:.0f} GFLOP/s).",
                  "", "| workload | GFLOP per call | uapa GFLOP/s | share | PyTorch GFLOP/s | share |", "|---|---|---|---|---|---|"]
        for name, r in results.items():
            if not r["pairs"] or not r["flops"] or name.startswith("gemm"):
                continue
            f = r["flops"]
            gu = f / summary(r["pairs"], "uapa")[0] / 1e9
            gp = f / summary(r["pairs"], "python")[0] / 1e9
            lines.append(f"| `{name}` | {f / 1e9:.3g} | {gu:.0f} | {gu / machine_peak:.0%} | {gp:.0f} | {gp / machine_peak:.0%} |")
    (root / "reports").mkdir(exist_ok=True)
    (root / "reports" / "bench-compare.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
