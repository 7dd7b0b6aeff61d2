#!/usr/bin/env python3
"""Golden vectors for the U-Net and FiLM-MLP ε-networks (core/src/policy/{unet,film_mlp}.rs).

Written here in PyTorch from the networks' descriptions (Chi et al.'s ConditionalUnet1D with
cond_predict_scale and observations as global conditioning; our FiLM MLP), independently of
the Rust code. Weights come from PyTorch's own initialisation under a fixed seed; every
parameter is written in the order the Rust modules visit them (struct field order), Linear
weights transposed to burn's [in, out] layout, with its shape so the test can check the
order. Inputs and outputs are float32.

Run: .deps/venv-bench/bin/python scripts/net_vectors.py > core/tests/data/net_vectors.json
"""
import json
import math

import torch
import torch.nn as nn
import torch.nn.functional as F


def step_embedding(t, dim):
    half = dim // 2
    scale = math.log(10000.0) / (half - 1)
    f = torch.exp(torch.arange(half, dtype=torch.float64) * -scale)
    e = t.double()[:, None] * f[None, :]
    return torch.cat([e.sin(), e.cos()], dim=1).float()


class StepEncoder(nn.Module):
    def __init__(self, dim):
        super().__init__()
        self.dim = dim
        self.up = nn.Linear(dim, 4 * dim)
        self.down = nn.Linear(4 * dim, dim)

    def forward(self, t):
        return self.down(F.mish(self.up(step_embedding(t, self.dim))))


class Film(nn.Module):
    def __init__(self, cond_dim, channels):
        super().__init__()
        self.channels = channels
        self.proj = nn.Linear(cond_dim, 2 * channels)

    def forward(self, cond):
        sb = self.proj(F.mish(cond))
        return sb[:, : self.channels], sb[:, self.channels :]


class ConvBlock(nn.Module):
    def __init__(self, c_in, c_out, k, groups):
        super().__init__()
        self.conv = nn.Conv1d(c_in, c_out, k, padding=k // 2)
        self.norm = nn.GroupNorm(groups, c_out)

    def forward(self, x):
        return F.mish(self.norm(self.conv(x)))


class ResBlock(nn.Module):
    def __init__(self, c_in, c_out, cond, k, groups):
        super().__init__()
        self.first = ConvBlock(c_in, c_out, k, groups)
        self.second = ConvBlock(c_out, c_out, k, groups)
        self.film = Film(cond, c_out)
        self.residual = nn.Conv1d(c_in, c_out, 1) if c_in != c_out else None

    def forward(self, x, cond):
        h = self.first(x)
        scale, bias = self.film(cond)
        h = h * scale[:, :, None] + bias[:, :, None]
        h = self.second(h)
        return h + (self.residual(x) if self.residual is not None else x)


class Unet(nn.Module):
    def __init__(self, act_dim, obs_dim, obs_steps, dims, k, groups, emb):
        super().__init__()
        cond = emb + obs_dim * obs_steps
        self.step = StepEncoder(emb)
        all_dims = [act_dim] + dims
        pairs = list(zip(all_dims[:-1], all_dims[1:]))
        self.down = nn.ModuleList()
        for i, (a, b) in enumerate(pairs):
            level = nn.Module()
            level.first = ResBlock(a, b, cond, k, groups)
            level.second = ResBlock(b, b, cond, k, groups)
            level.downsample = nn.Conv1d(b, b, 3, 2, 1) if i < len(pairs) - 1 else None
            self.down.append(level)
        self.mid = nn.ModuleList([ResBlock(dims[-1], dims[-1], cond, k, groups) for _ in range(2)])
        self.up = nn.ModuleList()
        for a, b in reversed(pairs[1:]):
            level = nn.Module()
            level.first = ResBlock(2 * b, a, cond, k, groups)
            level.second = ResBlock(a, a, cond, k, groups)
            level.upsample = nn.ConvTranspose1d(a, a, 4, 2, 1)
            self.up.append(level)
        self.final_block = ConvBlock(dims[0], dims[0], k, groups)
        self.final_conv = nn.Conv1d(dims[0], act_dim, 1)

    def forward(self, noisy, t, obs):
        b = noisy.shape[0]
        c = torch.cat([self.step(t), obs.reshape(b, -1)], dim=1)
        x = noisy.transpose(1, 2)
        skips = []
        for level in self.down:
            x = level.first(x, c)
            x = level.second(x, c)
            skips.append(x)
            if level.downsample is not None:
                x = level.downsample(x)
        for block in self.mid:
            x = block(x, c)
        for level in self.up:
            x = torch.cat([x, skips.pop()], dim=1)
            x = level.first(x, c)
            x = level.second(x, c)
            x = level.upsample(x)
        return self.final_conv(self.final_block(x)).transpose(1, 2)


class FilmBlock(nn.Module):
    def __init__(self, width, cond):
        super().__init__()
        self.first = nn.Linear(width, width)
        self.first_norm = nn.LayerNorm(width)
        self.film = Film(cond, width)
        self.second = nn.Linear(width, width)
        self.second_norm = nn.LayerNorm(width)

    def forward(self, x, c):
        h = F.mish(self.first_norm(self.first(x)))
        scale, bias = self.film(c)
        return x + F.mish(self.second_norm(self.second(h * scale + bias)))


class FilmMlp(nn.Module):
    def __init__(self, act_dim, horizon, obs_dim, obs_steps, hidden, blocks, emb):
        super().__init__()
        cond = emb + obs_dim * obs_steps
        self.step = StepEncoder(emb)
        self.input = nn.Linear(horizon * act_dim, hidden)
        self.blocks = nn.ModuleList([FilmBlock(hidden, cond) for _ in range(blocks)])
        self.out = nn.Linear(hidden, horizon * act_dim)
        self.shape = (horizon, act_dim)

    def forward(self, noisy, t, obs):
        b = noisy.shape[0]
        c = torch.cat([self.step(t), obs.reshape(b, -1)], dim=1)
        x = self.input(noisy.reshape(b, -1))
        for block in self.blocks:
            x = block(x, c)
        return self.out(x).reshape(b, *self.shape)


def params(model):
    """Parameters in registration order (= the Rust struct field order), burn's layouts."""
    out = []
    for mod_name, mod in model.named_modules():
        for p_name, p in mod.named_parameters(recurse=False):
            v = p.detach()
            if isinstance(mod, nn.Linear) and p_name == "weight":
                v = v.t()
            out.append({"name": f"{mod_name}.{p_name}", "shape": list(v.shape),
                        "values": [float(f"{float(x):.9g}") for x in v.reshape(-1)]})
    return out


def case(model, b, h, a, o, to):
    g = torch.Generator().manual_seed(7)
    noisy = torch.randn(b, h, a, generator=g)
    obs = torch.randn(b, to, o, generator=g)
    t = torch.tensor([0, 17, 63, 99][:b])
    with torch.no_grad():
        out = model(noisy, t, obs)
    flat = lambda x: [float(f"{float(v):.9g}") for v in x.reshape(-1)]
    return {"params": params(model), "noisy": flat(noisy), "cond": flat(obs),
            "t": [int(x) for x in t], "out": flat(out)}


def main():
    torch.manual_seed(0)
    b, h, a, o, to = 3, 8, 2, 3, 2
    unet = Unet(a, o, to, [4, 8, 16], k=5, groups=2, emb=8)
    film = FilmMlp(a, h, o, to, hidden=16, blocks=2, emb=8)
    print(json.dumps({
        "dims": {"batch": b, "horizon": h, "act_dim": a, "obs_dim": o, "obs_steps": to},
        "unet": {"dims": [4, 8, 16], "kernel": 5, "groups": 2, "emb_dim": 8,
                 **case(unet, b, h, a, o, to)},
        "film_mlp": {"hidden": 16, "blocks": 2, "emb_dim": 8, **case(film, b, h, a, o, to)},
        "torch": torch.__version__,
    }))


if __name__ == "__main__":
    main()
