#!/usr/bin/env python3
"""Independent reference values for uapa's preference diagnostics.

Pure Python standard library: its own regularised incomplete beta (continued fraction),
quantiles by bisection, numerical integration by composite Simpson, pairwise
enumeration for Krippendorff's alpha, and its own Dawid-Skene EM. None of it shares code
with the Rust implementation (which uses statrs). Run:

    python3 core/tests/reference/diagnostics_ref.py > core/tests/reference/diagnostics_ref.json
"""
import json
import math


def log_beta(a, b):
    return math.lgamma(a) + math.lgamma(b) - math.lgamma(a + b)


def betacf(a, b, x, itmax=10000, eps=1e-16):
    """Continued fraction for the incomplete beta (modified Lentz)."""
    tiny = 1e-300
    qab, qap, qam = a + b, a + 1.0, a - 1.0
    c, d = 1.0, 1.0 - qab * x / qap
    d = 1.0 / (d if abs(d) > tiny else tiny)
    h = d
    for m in range(1, itmax + 1):
        m2 = 2 * m
        aa = m * (b - m) * x / ((qam + m2) * (a + m2))
        d = 1.0 + aa * d
        d = 1.0 / (d if abs(d) > tiny else tiny)
        c = 1.0 + aa / c
        c = c if abs(c) > tiny else tiny
        h *= d * c
        aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2))
        d = 1.0 + aa * d
        d = 1.0 / (d if abs(d) > tiny else tiny)
        c = 1.0 + aa / c
        c = c if abs(c) > tiny else tiny
        de = d * c
        h *= de
        if abs(de - 1.0) < eps:
            break
    return h


def beta_cdf(x, a, b):
    if x <= 0:
        return 0.0
    if x >= 1:
        return 1.0
    front = math.exp(a * math.log(x) + b * math.log1p(-x) - log_beta(a, b))
    if x < (a + 1) / (a + b + 2):
        return front * betacf(a, b, x) / a
    return 1.0 - front * betacf(b, a, 1.0 - x) / b


def beta_pdf(x, a, b):
    if x <= 0 or x >= 1:
        return 0.0
    return math.exp((a - 1) * math.log(x) + (b - 1) * math.log1p(-x) - log_beta(a, b))


def beta_ppf(p, a, b):
    lo, hi = 0.0, 1.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if beta_cdf(mid, a, b) < p:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def hpd(a, b, mass):
    """Shortest interval of the given mass: golden-section search on the lower tail."""
    g = (math.sqrt(5) - 1) / 2
    lo, hi = 0.0, 1.0 - mass
    width = lambda p: beta_ppf(p + mass, a, b) - beta_ppf(p, a, b)
    x1, x2 = hi - g * (hi - lo), lo + g * (hi - lo)
    f1, f2 = width(x1), width(x2)
    for _ in range(100):
        if f1 < f2:
            hi, x2, f2 = x2, x1, f1
            x1 = hi - g * (hi - lo)
            f1 = width(x1)
        else:
            lo, x1, f1 = x1, x2, f2
            x2 = lo + g * (hi - lo)
            f2 = width(x2)
    p = 0.5 * (lo + hi)
    return beta_ppf(p, a, b), beta_ppf(p + mass, a, b)


def simpson(f, lo, hi, n=20000):
    h = (hi - lo) / n
    s = f(lo) + f(hi)
    for i in range(1, n):
        s += (4 if i % 2 else 2) * f(lo + i * h)
    return s * h / 3


def binary_entropy(p):
    if p <= 0 or p >= 1:
        return 0.0
    return -(p * math.log(p) + (1 - p) * math.log(1 - p))


def eig(a, b):
    """Mutual information (nats) between theta ~ Beta(a,b) and one Bernoulli(theta) vote."""
    m = a / (a + b)
    cond = simpson(lambda x: beta_pdf(x, a, b) * binary_entropy(x), 0.0, 1.0)
    return binary_entropy(m) - cond


def p_greater(a1, b1, a2, b2):
    """P(X > Y) for X ~ Beta(a1,b1), Y ~ Beta(a2,b2) independent."""
    return simpson(lambda x: beta_pdf(x, a1, b1) * beta_cdf(x, a2, b2), 0.0, 1.0)


def fleiss(table):
    """Fleiss' kappa; rows are items, columns category counts (raters may vary per item)."""
    items = [r for r in table if sum(r) >= 2]
    total = sum(sum(r) for r in items)
    k = len(items[0])
    p = [sum(r[j] for r in items) / total for j in range(k)]
    pe = sum(x * x for x in p)
    pbar = sum((sum(c * c for c in r) - sum(r)) / (sum(r) * (sum(r) - 1)) for r in items) / len(items)
    return (pbar - pe) / (1 - pe)


def krippendorff_nominal(units):
    """units: list of lists of category labels. Pairwise definition."""
    units = [u for u in units if len(u) >= 2]
    n = sum(len(u) for u in units)
    do = 0.0
    for u in units:
        m = len(u)
        dis = sum(1 for i in range(m) for j in range(m) if i != j and u[i] != u[j])
        do += dis / (m - 1)
    do /= n
    allv = [v for u in units for v in u]
    de = sum(1 for i in range(n) for j in range(n) if i != j and allv[i] != allv[j]) / (n * (n - 1))
    return 1.0 - do / de


def dawid_skene(counts, k, smooth=0.01, tol=1e-10, max_iter=1000):
    """counts[i][g] = list of k vote counts of group g on item i.

    Initialise item posteriors from pooled vote shares, then alternate M and E steps.
    M: priors = mean posterior; confusion[g][true][obs] = (smooth + sum_i T_i[true] n_igobs)
       normalised over obs. E: T_i ∝ prior * prod_g prod_obs conf^n. Stop when the
       log-likelihood improves by less than tol * max(|ll|, 1).
    """
    n_items = len(counts)
    n_groups = len(counts[0])
    T = []
    for i in range(n_items):
        s = [sum(counts[i][g][c] for g in range(n_groups)) for c in range(k)]
        tot = sum(s)
        T.append([x / tot for x in s])
    last = -math.inf
    it = 0
    for it in range(1, max_iter + 1):
        prior = [sum(T[i][c] for i in range(n_items)) / n_items for c in range(k)]
        conf = []
        for g in range(n_groups):
            m = []
            for t in range(k):
                row = [smooth + sum(T[i][t] * counts[i][g][o] for i in range(n_items)) for o in range(k)]
                z = sum(row)
                m.append([x / z for x in row])
            conf.append(m)
        ll = 0.0
        for i in range(n_items):
            logs = []
            for t in range(k):
                v = math.log(prior[t]) if prior[t] > 0 else -math.inf
                for g in range(n_groups):
                    for o in range(k):
                        if counts[i][g][o]:
                            v += counts[i][g][o] * math.log(conf[g][t][o])
                logs.append(v)
            mx = max(logs)
            z = sum(math.exp(v - mx) for v in logs)
            ll += mx + math.log(z)
            T[i] = [math.exp(v - mx) / z for v in logs]
        if ll - last < tol * max(abs(ll), 1.0):
            break
        last = ll
    acc = [sum(prior[t] * conf[g][t][t] for t in range(k)) for g in range(n_groups)]
    return {"iterations": it, "log_likelihood": ll, "prior": prior, "accuracy": acc,
            "confusion": conf, "posterior": T}


def main():
    out = {}
    cases = [(10, 2), (6, 6), (1, 1), (3.5, 1.5), (50, 7), (2, 30), (1.5, 1.5)]
    out["beta"] = []
    for a, b in cases:
        lo, hi = beta_ppf(0.025, a, b), beta_ppf(0.975, a, b)
        hl, hh = hpd(a, b, 0.95)
        out["beta"].append({
            "alpha": a, "beta": b,
            "mean": a / (a + b),
            "var": a * b / ((a + b) ** 2 * (a + b + 1)),
            "et95": [lo, hi], "hpd95": [hl, hh],
            "cdf_half": beta_cdf(0.5, a, b),
            "eig": eig(a, b),
        })
    out["p_greater"] = [
        {"a": [10, 2], "b": [6, 6], "p": p_greater(10, 2, 6, 6)},
        {"a": [3, 4], "b": [5, 2], "p": p_greater(3, 4, 5, 2)},
        {"a": [1, 1], "b": [1, 1], "p": p_greater(1, 1, 1, 1)},
    ]
    # Fleiss' (1971) style table: 10 items, 14 raters, 5 categories (as on Wikipedia).
    fl = [[0, 0, 0, 0, 14], [0, 2, 6, 4, 2], [0, 0, 3, 5, 6], [0, 3, 9, 2, 0], [2, 2, 8, 1, 1],
          [7, 7, 0, 0, 0], [3, 2, 6, 3, 0], [2, 5, 3, 2, 2], [6, 5, 2, 1, 0], [0, 2, 2, 3, 7]]
    out["fleiss_equal"] = {"table": fl, "kappa": fleiss(fl)}
    fv = [[3, 1, 0], [0, 4, 1], [2, 2, 2], [5, 0, 0], [1, 0, 1], [0, 3, 0], [1, 1, 0]]
    out["fleiss_varying"] = {"table": fv, "kappa": fleiss(fv)}
    # Krippendorff nominal: units as category lists, built from the varying table.
    units = [[c for c, n in enumerate(r) for _ in range(n)] for r in fv]
    out["krippendorff_varying"] = {"units": units, "alpha": krippendorff_nominal(units)}
    # Dawid-Skene: 8 items, 3 groups, 3 classes (first, second, tie); group 2 is contrarian.
    ds = [
        [[3, 0, 0], [2, 0, 1], [0, 3, 0]],
        [[0, 3, 0], [0, 2, 0], [3, 0, 0]],
        [[2, 1, 0], [3, 0, 0], [0, 2, 1]],
        [[0, 2, 1], [0, 3, 0], [2, 0, 0]],
        [[1, 0, 2], [0, 0, 3], [0, 1, 2]],
        [[3, 0, 0], [3, 0, 0], [1, 2, 0]],
        [[0, 3, 0], [1, 2, 0], [2, 0, 1]],
        [[2, 0, 1], [2, 1, 0], [0, 3, 0]],
    ]
    out["dawid_skene"] = {"counts": ds, **dawid_skene(ds, 3)}
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
