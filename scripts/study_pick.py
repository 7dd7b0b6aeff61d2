#!/usr/bin/env python3
"""Picks each method's setting from a tuning experiment (presets/study-*-tune.toml).

Reads <experiment>/results.csv (one row per finished cell, written by `uapa experiment`) and,
per method, ranks the variants by the mean final return over the tuning seeds (success rate
for manipulation); prints the table and each method's best variant. Standard library only.

  python3 scripts/study_pick.py runs/study-hopper-tune
"""
import csv
import math
import sys
from collections import defaultdict


def main(folder):
    rows = list(csv.DictReader(open(f"{folder}/results.csv")))
    manip = any(r["success"] not in ("", "NaN", "nan") and not math.isnan(float(r["success"]))
                for r in rows)
    key = "success" if manip else "return"
    # Success is stored as a share: print it in %, as the results tables do.
    scale, unit = (100.0, " %") if manip else (1.0, "")
    by = defaultdict(list)
    refs = defaultdict(list)
    for r in rows:
        by[(r["method"], r["variant"])].append(float(r[key]))
        ref = "reference_success" if manip else "reference_return"
        refs[(r["method"], r["variant"])].append(float(r[ref]))
    print(f"| method | variant | seeds | mean final {key} | mean reference | mean difference |")
    print("|---|---|---|---|---|---|")
    best = {}
    for (m, v), xs in sorted(by.items()):
        mean = sum(xs) / len(xs)
        ref = sum(refs[(m, v)]) / len(xs)
        print(f"| {m} | {v} | {len(xs)} | {scale * mean:.1f}{unit} | {scale * ref:.1f}{unit} "
              f"| {scale * (mean - ref):+.1f} |")
        # Ties keep the first variant in name order.
        if m not in best or mean > best[m][1]:
            best[m] = (v, mean)
    print()
    for m, (v, mean) in sorted(best.items()):
        print(f"{m}: {v} (mean final {key} {scale * mean:.1f}{unit})")


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    main(sys.argv[1])
