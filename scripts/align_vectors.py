#!/usr/bin/env python3
"""Independent test vectors for the alignment losses (core/src/align/loss.rs).

Standard library only, float64, written directly from the paper's equations:
  A(τ) diffusion  = −α·I·Σ_w γ^{s_w} d_w               (Eq. 11/12)
  A(τ) likelihood = α·Σ_w γ^{s_w} (log π_θ − log π_ref) (CPL)
  MLE  = −[y ln σ(A1 − A2) + (1 − y) ln σ(A2 − A1)]
  prior = −ln Beta(σ(A − Ā); α_τ + 1, β_τ + 1), the Beta density written out
  MLE with loser weight κ = −[y ln σ(A1 − κ A2) + (1 − y) ln σ(A2 − κ A1)]
  prior scaling (core/src/align/scaling.rs): range:LO:HI and total:K, from their definitions
Run: python3 scripts/align_vectors.py > core/tests/data/align_vectors.json
"""
import json
import math

N, W, STRIDE, GAMMA = 4, 5, 4, 0.99
ALPHA, I = 0.05, 100
ALPHA_LIK = 0.5

d = [[0.3 * math.sin(1.7 * n + 0.9 * w) for w in range(W)] for n in range(N)]
lr = [[0.2 * math.cos(0.6 * n - 1.1 * w) for w in range(W)] for n in range(N)]
weights = [[GAMMA ** (STRIDE * w) for w in range(W)] for _ in range(N)]
weights[3][3] = weights[3][4] = 0.0  # a shorter segment: padded windows
pairs = [(0, 1), (2, 3), (1, 2)]
y = [1.0, 0.5, 0.25]
a_tau = [1.0, 3.5, 0.2, 7.0]
b_tau = [2.0, 0.5, 4.0, 1.0]

a_diff = [-ALPHA * I * sum(wt * x for wt, x in zip(weights[n], d[n])) for n in range(N)]
a_lik = [ALPHA_LIK * sum(wt * x for wt, x in zip(weights[n], lr[n])) for n in range(N)]


def sigmoid(x):
    return 1.0 / (1.0 + math.exp(-x))


def mle(a, b, yy):
    p = sigmoid(a - b)
    return -(yy * math.log(p) + (1.0 - yy) * math.log(1.0 - p))


def beta_logpdf(x, a, b):
    lnb = math.lgamma(a) + math.lgamma(b) - math.lgamma(a + b)
    return (a - 1.0) * math.log(x) + (b - 1.0) * math.log(1.0 - x) - lnb


abar = sum(a_diff) / N
prior = [-beta_logpdf(sigmoid(a_diff[n] - abar), a_tau[n] + 1.0, b_tau[n] + 1.0) for n in range(N)]
mle_diff = [mle(a_diff[i], a_diff[j], yy) for (i, j), yy in zip(pairs, y)]
mle_lik = [mle(a_lik[i], a_lik[j], yy) for (i, j), yy in zip(pairs, y)]
# Diff-UAPA (Eq. 16) per pair: MLE + prior(first) + prior(second), prior weight 1.
uapa = [mle_diff[k] + prior[i] + prior[j] for k, (i, j) in enumerate(pairs)]

KAPPA = 0.5


def mle_kappa(a, b, yy, k):
    return -(yy * math.log(sigmoid(a - k * b)) + (1.0 - yy) * math.log(sigmoid(b - k * a)))


mle_kappa_diff = [mle_kappa(a_diff[i], a_diff[j], yy, KAPPA) for (i, j), yy in zip(pairs, y)]

# Prior scaling on a small set of fitted priors (one of them far out, to hit the clamp).
fitted = [(15.0, 3.0), (2.0, 9.0), (0.5, 0.5), (7.0, 7.0), (120.0, 1.0), (4.0, 0.0), (1.0, 1.0),
          (2.0, 2.0), (3.0, 1.0), (1.0, 3.0), (0.0, 0.0), (2.0, 1.0), (60.0, 1.0)]
RANGE_LO, RANGE_HI, TOTAL = 1.0, 3.0, 4.0
pool = [v + 1.0 for ab in fitted for v in ab]
mean = sum(pool) / len(pool)
sd = math.sqrt(sum((v - mean) ** 2 for v in pool) / (len(pool) - 1))
cap = mean + 3.0 * sd
lo_v = min(min(v, cap) for v in pool)
hi_v = max(min(v, cap) for v in pool)


def squash(v):
    return RANGE_LO + (min(v + 1.0, cap) - lo_v) * (RANGE_HI - RANGE_LO) / (hi_v - lo_v) - 1.0


scaled_range = [(squash(a), squash(b)) for a, b in fitted]
scaled_total = [(a * TOTAL / (a + b), b * TOTAL / (a + b)) if a + b > TOTAL else (a, b)
                for a, b in fitted]

print(json.dumps({
    "d": d, "log_ratio": lr, "weights": weights, "pairs": pairs, "y": y,
    "alpha_tau": a_tau, "beta_tau": b_tau, "scale": ALPHA * I, "alpha_lik": ALPHA_LIK,
    "a_diffusion": a_diff, "a_likelihood": a_lik, "abar": abar,
    "mle_diffusion": mle_diff, "mle_likelihood": mle_lik, "prior": prior, "uapa": uapa,
    "kappa": KAPPA, "mle_kappa_diffusion": mle_kappa_diff,
    "fitted_priors": fitted, "range": [RANGE_LO, RANGE_HI], "total": TOTAL,
    "scaled_range": scaled_range, "scaled_total": scaled_total,
}, indent=1))
