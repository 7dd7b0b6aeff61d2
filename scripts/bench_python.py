#!/usr/bin/env python3
"""The Python side of `make bench-compare`: the workloads of core/benches/workloads/ in the
stack users would otherwise pick (PyTorch on CPU, h5py, numpy/pandas, gymnasium), same
shapes and sizes. Prints one JSON line {"workload", "times", "flops"} like the Rust runner.

    .deps/venv-bench/bin/python scripts/bench_python.py --list
    .deps/venv-bench/bin/python scripts/bench_python.py WORKLOAD REPS [--data DIR] [--warmup N]

The networks follow core/src/policy/{mlp,transformer}.rs layer for layer (the U-Net and
FiLM MLP are scripts/net_vectors.py's, which the golden tests check against uapa's); the alignment
step follows core/src/align/train.rs (Diff-UAPA, count priors Beta(2, 1.5), α = 0.01,
γ = 0.99, Ā by EMA with ρ = 0.1, AdamW lr 1e-4 without weight decay).
"""
import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

H, A, TO, O = 8, 6, 2, 17
SEG, STRIDE = 64, 4
WINDOWS = (SEG - H) // STRIDE + 1
T = 100


def squared_cosine(steps=T):
    f = lambda t: math.cos((t + 0.008) / 1.008 * math.pi / 2) ** 2
    betas = [min(1 - f((i + 1) / steps) / f(i / steps), 0.999) for i in range(steps)]
    return np.cumprod(1 - np.array(betas))


def torch_parts():
    import torch
    from torch import nn
    import torch.nn.functional as F

    def step_embedding(t, dim):
        half = dim // 2
        scale = math.log(10_000) / (max(half, 2) - 1)
        f = t.double()[:, None] * torch.exp(-scale * torch.arange(half, dtype=torch.float64))[None]
        return torch.cat([f.sin(), f.cos()], 1).float()

    class EpsMlp(nn.Module):
        def __init__(self, hidden=256, layers=3, emb=64):
            super().__init__()
            dims = [H * A + TO * O + emb] + [hidden] * layers
            self.hidden = nn.ModuleList(nn.Linear(i, o) for i, o in zip(dims, dims[1:]))
            self.out = nn.Linear(hidden, H * A)
            self.emb = emb

        def forward(self, noisy, t, cond):  # [B,H,A], [B], [B,To,O] -> [B,H,A]
            b = noisy.shape[0]
            x = torch.cat([noisy.reshape(b, -1), cond.reshape(b, -1), step_embedding(t, self.emb)], 1)
            for layer in self.hidden:
                x = F.mish(layer(x))
            return self.out(x).reshape(b, H, A)

    class EpsTransformer(nn.Module):
        def __init__(self, d=256, heads=4, layers=4, ff=1024):
            super().__init__()
            self.d = d
            self.act_emb = nn.Linear(A, d)
            self.act_pos = nn.Parameter(torch.randn(1, H, d) * 0.02)
            self.obs_emb = nn.Linear(O, d)
            self.cond_pos = nn.Parameter(torch.randn(1, 1 + TO, d) * 0.02)
            self.cond_in = nn.Linear(d, 4 * d)
            self.cond_out = nn.Linear(4 * d, d)
            layer = nn.TransformerDecoderLayer(d, heads, ff, dropout=0.0, activation="gelu",
                                               batch_first=True, norm_first=True)
            self.decoder = nn.TransformerDecoder(layer, layers)
            self.norm = nn.LayerNorm(d)
            self.head = nn.Linear(d, A)
            self.register_buffer("causal", torch.triu(torch.ones(H, H, dtype=torch.bool), 1))
            s = torch.arange(1 + TO)[None, :]
            self.register_buffer("mem_mask", s > torch.arange(H)[:, None] + 1)

        def forward(self, noisy, t, cond):
            x = self.act_emb(noisy) + self.act_pos
            step = step_embedding(t, self.d)[:, None]
            memory = torch.cat([step, self.obs_emb(cond)], 1) + self.cond_pos
            memory = self.cond_out(F.mish(self.cond_in(memory)))
            y = self.decoder(x, memory, tgt_mask=self.causal, memory_mask=self.mem_mask)
            return self.head(self.norm(y))

    return torch, EpsMlp, EpsTransformer


def lcg(n, seed):
    """The Rust side's LCG is sequential; numpy's generator stands in (values do not matter)."""
    return np.random.default_rng(seed).uniform(-1, 1, n).astype(np.float32)


def align_job(net, pairs):
    torch, EpsMlp, EpsTransformer = torch_parts()
    torch.manual_seed(1)
    theta = EpsMlp() if net == "mlp" else EpsTransformer()
    ref = EpsMlp() if net == "mlp" else EpsTransformer()
    ref.load_state_dict(theta.state_dict())
    ref.requires_grad_(False)
    opt = torch.optim.AdamW(theta.parameters(), lr=1e-4, weight_decay=0.0)
    n_seg = 2 * pairs
    x0_all = torch.from_numpy(lcg(n_seg * WINDOWS * H * A, 2)).reshape(n_seg, WINDOWS, H, A)
    cond_all = torch.from_numpy(lcg(n_seg * WINDOWS * TO * O, 1)).reshape(n_seg, WINDOWS, TO, O)
    weights_all = torch.tensor([0.99 ** (w * STRIDE) for w in range(WINDOWS)]).repeat(n_seg, 1)
    ab = torch.tensor(squared_cosine(), dtype=torch.float32)
    alpha_p = torch.full((n_seg,), 2.0)
    beta_p = torch.full((n_seg,), 1.5)
    gen = torch.Generator().manual_seed(3)
    state = {"abar": None}
    scale = 0.01 * T

    def lnbeta(a, b):
        return torch.lgamma(a) + torch.lgamma(b) - torch.lgamma(a + b)

    def step():
        idx = torch.randint(0, pairs, (pairs,), generator=gen)
        segs = torch.cat([2 * idx, 2 * idx + 1])
        n = segs.numel() * WINDOWS
        x0 = x0_all[segs].reshape(n, H, A)
        cond = cond_all[segs].reshape(n, TO, O)
        weights = weights_all[segs]
        t = torch.randint(0, T, (n,), generator=gen)
        eps = torch.randn(n, H, A, generator=gen)
        a_t = ab[t][:, None, None]
        xt = a_t.sqrt() * x0 + (1 - a_t).sqrt() * eps
        with torch.no_grad():
            ref_err = (ref(xt, t, cond) - eps).pow(2).sum((1, 2))
        err = (theta(xt, t, cond) - eps).pow(2).sum((1, 2))
        _bc = err.sum() / (n * H * A)  # computed as uapa computes it (weight 0 in Diff-UAPA)
        d = (err - ref_err).reshape(2 * pairs, WINDOWS)
        adv = -(d * weights).sum(1) * scale
        y = torch.ones(pairs)
        delta = adv[:pairs] - adv[pairs:]
        mle = -(y * F_logsig(delta) + (1 - y) * F_logsig(-delta)).mean()
        m = adv.mean()
        prev = state["abar"]
        abar = m if prev is None else m * 0.1 + 0.9 * prev
        state["abar"] = m.item() if prev is None else 0.1 * m.item() + 0.9 * prev
        x = adv - abar
        prior = -(alpha_p * F_logsig(x) + beta_p * F_logsig(-x) - lnbeta(alpha_p + 1, beta_p + 1)).mean() * 2
        total = mle + prior
        opt.zero_grad(set_to_none=True)
        total.backward()
        opt.step()
        return total.item()

    F_logsig = torch.nn.functional.logsigmoid
    fwd = mlp_flops() if net == "mlp" else transformer_flops()
    return step, 4 * fwd * 2 * pairs * WINDOWS


def field_net(name):
    """The U-Net or FiLM MLP at uapa's `[bc]` defaults, from the PyTorch modules the golden
    vectors are made with (scripts/net_vectors.py)."""
    import sys
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import net_vectors as nv
    if "unet" in name:
        return nv.Unet(A, O, TO, [32, 64, 128], k=5, groups=8, emb=128)
    return nv.FilmMlp(A, H, O, TO, hidden=256, blocks=3, emb=128)


def bc_job(net="tf"):
    torch, _, EpsTransformer = torch_parts()
    torch.manual_seed(1)
    model = EpsTransformer() if net == "tf" else field_net(net)
    opt = torch.optim.AdamW(model.parameters(), lr=1e-4)
    gen = torch.Generator().manual_seed(2)
    b = 256
    x0 = torch.randn(b, H, A, generator=gen).clamp(-1, 1)
    cond = torch.randn(b, TO, O, generator=gen)
    ab = torch.tensor(squared_cosine(), dtype=torch.float32)

    def step():
        t = torch.randint(0, T, (b,), generator=gen)
        eps = torch.randn(b, H, A, generator=gen)
        a_t = ab[t][:, None, None]
        loss = (model(a_t.sqrt() * x0 + (1 - a_t).sqrt() * eps, t, cond) - eps).pow(2).mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()

    return step, (3 * transformer_flops() * b if net == "tf" else None)


def sample_job(net, batch):
    torch, EpsMlp, EpsTransformer = torch_parts()
    torch.manual_seed(1)
    model = {"mlp": EpsMlp, "tf": EpsTransformer}.get(net, lambda: field_net(net))().eval()
    ab = squared_cosine()
    ts = list(range(90, -1, -10))
    cond = torch.full((batch, TO, O), 0.1)

    def run():
        with torch.inference_mode():
            gen = torch.Generator().manual_seed(3)
            x = torch.randn(batch, H, A, generator=gen)
            for i, t in enumerate(ts):
                a = ab[t]
                eps = model(x, torch.full((batch,), t), cond)
                x0 = ((x - eps * math.sqrt(1 - a)) / math.sqrt(a)).clamp(-1, 1)
                eps = (x - x0 * math.sqrt(a)) / math.sqrt(1 - a)
                a_prev = ab[ts[i + 1]] if i + 1 < len(ts) else 1.0
                x = x0 * math.sqrt(a_prev) + eps * math.sqrt(1 - a_prev)
            return x.numpy()

    fwd = {"mlp": mlp_flops, "tf": transformer_flops}.get(net)
    return run, (10 * batch * fwd() if fwd else None)


def mlp_flops():
    dims = [H * A + TO * O + 64, 256, 256, 256, H * A]
    return sum(2 * i * o for i, o in zip(dims, dims[1:]))


def transformer_flops():
    d, ff, layers, h, m = 256, 1024, 4, H, 1 + TO
    lin = lambda rows, i, o: 2 * rows * i * o
    embed = lin(h, A, d) + lin(TO, O, d)
    memory = lin(m, d, 4 * d) + lin(m, 4 * d, d)
    self_attn = lin(h, d, 3 * d) + 2 * (2 * h * h * d) + lin(h, d, d)
    cross = lin(h, d, d) + lin(m, d, 2 * d) + 2 * (2 * h * m * d) + lin(h, d, d)
    feed = lin(h, d, ff) + lin(h, ff, d)
    return embed + memory + layers * (self_attn + cross + feed) + lin(h, d, A)


def diagnostics_job(data):
    """Per-pair counts, majority, majority share, vote entropy, Beta posterior, dissenting
    groups, rounds and Fleiss' κ; per-segment Beta posteriors (as uapa's diagnostics)."""
    import pandas as pd

    codes = np.fromfile(Path(data) / "votes-1m-x4.u8", dtype=np.uint8)
    groups = 4
    pairs = codes.size // groups
    pair = np.repeat(np.arange(pairs), groups)
    df = pd.DataFrame({"pair": pair, "a": 2 * pair, "b": 2 * pair + 1,
                       "group": np.tile(np.arange(groups), pairs), "round": 0, "vote": codes})

    def run():
        counts = pd.crosstab(df["pair"], df["vote"]).reindex(columns=[0, 1, 2], fill_value=0)
        counts.columns = ["first", "second", "tie"]
        n = counts.sum(axis=1)
        shares = counts.div(n, axis=0)
        majority = counts[["first", "second", "tie"]].idxmax(axis=1)
        share = shares.max(axis=1)
        logs = np.log2(shares.where(shares > 0, 1.0))
        entropy = -(shares * logs).sum(axis=1)
        alpha = 1 + counts["first"] + 0.5 * counts["tie"]
        beta = 1 + counts["second"] + 0.5 * counts["tie"]
        mean = alpha / (alpha + beta)
        var = alpha * beta / ((alpha + beta) ** 2 * (alpha + beta + 1))
        decisive = np.where(counts["first"] > counts["second"], 0,
                            np.where(counts["second"] > counts["first"], 1, -1))
        # One vote per group and pair here, so a group's majority on a pair is its vote.
        g = df.set_index(["pair", "group"])["vote"]
        overall = pd.Series(decisive, index=counts.index).reindex(g.index.get_level_values(0)).to_numpy()
        dissent = ((g.to_numpy() < 2) & (overall >= 0) & (g.to_numpy() != overall))
        dissenting = pd.Series(dissent).groupby(g.index.get_level_values(0)).sum()
        rounds = df.groupby("pair")["round"].nunique()
        # Fleiss' κ over (first, second, tie).
        m = counts.to_numpy(dtype=np.float64)
        nn = m.sum(1)
        p_j = m.sum(0) / nn.sum()
        p_i = ((m * (m - 1)).sum(1)) / (nn * (nn - 1))
        kappa = (p_i.mean() - (p_j ** 2).sum()) / (1 - (p_j ** 2).sum())
        # Segment posteriors: wins and losses of each segment over its pairs.
        won = pd.concat([pd.Series(counts["first"].to_numpy() + 0.5 * counts["tie"].to_numpy(), index=2 * counts.index),
                         pd.Series(counts["second"].to_numpy() + 0.5 * counts["tie"].to_numpy(), index=2 * counts.index + 1)])
        lost = pd.concat([pd.Series(counts["second"].to_numpy() + 0.5 * counts["tie"].to_numpy(), index=2 * counts.index),
                          pd.Series(counts["first"].to_numpy() + 0.5 * counts["tie"].to_numpy(), index=2 * counts.index + 1)])
        seg = pd.DataFrame({"won": won.groupby(level=0).sum(), "lost": lost.groupby(level=0).sum()})
        seg["mean"] = (1 + seg["won"]) / (2 + seg["won"] + seg["lost"])
        return len(seg), len(counts), kappa, float(entropy.mean()), float(var.mean()), int(dissenting.sum()), int(rounds.sum()), majority.size, share.size, mean.size

    return run, None


def load_job(data):
    import h5py

    path = Path(data) / "d4rl-1m.hdf5"

    def run():
        with h5py.File(path, "r") as f:
            out = {k: f[k][:] for k in ("observations", "actions", "rewards", "terminals", "timeouts")}
        ends = np.flatnonzero(out["terminals"] | out["timeouts"])
        return len(out["actions"]), len(ends)

    return run, None


def rollout_job(name):
    import gymnasium as gym

    env = gym.make(f"{name}-v5").unwrapped
    rng = np.random.default_rng(42)
    actions = rng.uniform(-1, 1, size=(1000,) + env.action_space.shape)
    env.reset(seed=0)

    def run():
        env.reset()
        ret = 0.0
        for a in actions:
            _, r, term, _, _ = env.step(a)
            ret += r
            if term:
                env.reset()
        return ret

    return run, None


def gemm_job(threads):
    import torch

    torch.set_num_threads(threads)
    a = torch.randn(1024, 1024)
    b = torch.randn(1024, 1024)
    return (lambda: torch.mm(a, b)), 2.0 * 1024 ** 3


JOBS = {
    "quick_step": lambda d: align_job("mlp", 32),
    "medium_step": lambda d: align_job("tf", 8),
    "bc_step": lambda d: bc_job(),
    "bc_step_unet": lambda d: bc_job("unet"),
    "bc_step_film": lambda d: bc_job("film"),
    "sample_unet_b1": lambda d: sample_job("unet", 1),
    "sample_unet_b64": lambda d: sample_job("unet", 64),
    "sample_film_b1": lambda d: sample_job("film", 1),
    "sample_film_b64": lambda d: sample_job("film", 64),
    "sample_mlp_b1": lambda d: sample_job("mlp", 1),
    "sample_mlp_b64": lambda d: sample_job("mlp", 64),
    "sample_tf_b1": lambda d: sample_job("tf", 1),
    "sample_tf_b64": lambda d: sample_job("tf", 64),
    "diagnostics_1m": diagnostics_job,
    "load_1m": load_job,
    "rollout_halfcheetah": lambda d: rollout_job("HalfCheetah"),
    "rollout_hopper": lambda d: rollout_job("Hopper"),
    "gemm_1024_1t": lambda d: gemm_job(1),
    "gemm_1024_2t": lambda d: gemm_job(2),
}


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("workload", nargs="?")
    p.add_argument("reps", nargs="?", type=int, default=10)
    p.add_argument("--data", default="target/bench-data")
    p.add_argument("--warmup", type=int, default=2)
    p.add_argument("--list", action="store_true")
    args = p.parse_args()
    if args.list or not args.workload:
        print("\n".join(JOBS))
        return
    run, flops = JOBS[args.workload](args.data)
    for _ in range(args.warmup):
        run()
    times = []
    for _ in range(args.reps):
        t = time.perf_counter()
        run()
        times.append(time.perf_counter() - t)
    print(json.dumps({"workload": args.workload, "times": times, "flops": flops}))


if __name__ == "__main__":
    main()
