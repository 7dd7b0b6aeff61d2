#!/usr/bin/env python3
"""Independent test vectors for the alignment losses (core/src/align/loss.rs).

Standard library only, float64, written directly from the paper's equations:
  A(τ) diffusion  = −α·I·Σ_w γ^{s_w} d_w               (Eq. 11/12)
  A(τ) likelihood = α·Σ_w γ^{s_w} (log π_θ − log π_ref) (CPL)
  MLE  = −[y ln σ(A1 − A2) + (1 − y) ln σ(A2 − A1)]
  prior = −ln Beta(σ(A − Ā); α_τ + 1, β_τ + 1), the Beta density written out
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

print(json.dumps({
    "d": d, "log_ratio": lr, "weights": weights, "pairs": pairs, "y": y,
    "alpha_tau": a_tau, "beta_tau": b_tau, "scale": ALPHA * I, "alpha_lik": ALPHA_LIK,
    "a_diffusion": a_diff, "a_likelihood": a_lik, "abar": abar,
    "mle_diffusion": mle_diff, "mle_likelihood": mle_lik, "prior": prior, "uapa": uapa,
}, indent=1))
