"""A/B of uapa's MLP epsilon-net diffusion BC on Kitchen, in torch (issue 25; diagnostic).

NOT used by uapa. The same model as `core/src/policy/mlp.rs` + `diffusion.rs` (noisy chunk,
min-max normalised observation and a 64-wide sinusoidal step embedding concatenated, 3 Mish
layers, epsilon prediction, squared-cosine schedule of 100 steps, AdamW 1e-3 with 100 warm-up
steps and cosine decay, batch 256; DDIM 10 steps with x0 clipped), obs_steps 1, chunk H (env H,
default 4), width HID (default 256); FILM=1 swaps in FiLM conditioning of every layer with
residual connections (as Chi et al.'s U-Net conditions). After training it samples the first
action of the chunk twice (two seeds) on 1000 training states and prints its squared error
against the recorded action, the actions' variance and the squared difference of the two
samples, per action dimension (normalised units):

    .deps/venv-bench/bin/python scripts/prototypes/kitchen_diffusion_ab.py DATA.hdf5 STEPS

Measured 2026-12-22 on `uapa datasets generate kitchen --kind scripted --steps 20000 --record
expert --seed 42` (variance of the 9 dims: 0.70 0.05 0.26 0.57 0.45 0.32 0.35 1.00 1.00):
- 3000 steps: loss 0.24; error 0.56 0.07 0.27 0.47 0.45 0.43 0.30 0.51 0.50; two samples
  differ by 0.44 0.07 0.28 0.38 0.40 0.38 0.29 0.44 0.43 - uapa's Rust model (`uapa bc`, 3000
  steps, obs_steps 1, horizon 8, probed the same way) measured the same (error 0.57 0.10 0.28
  0.53 0.51 0.43 0.34 0.60 0.61; with obs_steps 2 0.62 0.11 0.28 0.54 0.50 0.46 0.36 0.62
  0.62), so the Rust implementation is not at fault: this ε-net does not learn the
  conditional (a deterministic MLP regression on the same data reaches a validation error
  of 0.16 0.03 0.07 0.12 0.12 0.11 0.07 0.09 0.09, kitchen_bc_check.py).
- HID 1024, 3000 steps: loss 0.157; error 0.52 0.06 0.18 0.37 0.38 0.33 0.20 0.45 0.45.
- 20 000 steps: loss 0.132; error 0.45 0.06 0.17 0.34 0.32 0.30 0.19 0.43 0.42.
- FILM=1, 3000 steps: loss 0.142; error 0.47 0.05 0.16 0.34 0.33 0.30 0.19 0.36 0.35.
- H=1 (one action, no chunk), 3000 steps: loss 0.160; error 0.51 0.05 0.18 0.37 0.38 0.35 0.22
  0.43 0.43; two samples differ by 0.49 0.04 0.17 0.32 0.37 0.33 0.18 0.44 0.44: not the chunk.
- PRED=x0 (the network predicts the clean chunk, diffusers' "sample" prediction), H=1, 3000
  steps: loss 0.083; error 0.40 0.04 0.13 0.27 0.26 0.24 0.13 0.24 0.24; samples differ by 0.33
  0.01 0.08 0.19 0.21 0.19 0.08 0.24 0.24. With FILM=1 too: error 0.35 0.03 0.11 0.22 0.20
  0.22 0.10 0.21 0.20, samples differ by 0.31 0.02 0.09 0.18 0.19 0.17 0.07 0.22 0.23. The
  error is then about half the samples' spread (half the squared difference of two samples)
  plus a bias close to the regression's whole error: the mean is learned about as well as
  by regression, the spread around it is what a sampled action adds.
- NORM (2026-12-22, 3000 steps, H=4, the same data regenerated): 21 of the 59 observation
  dims span under 1e-2 (untouched objects' jitter, 5e-6 to 8e-3), which min-max (`mm`, uapa's)
  stretches to [-1, 1]. Not the cause: NORM=eps1e-2 (those dims centred, unscaled) loss 0.239,
  error 0.57 0.07 0.27 0.48 0.45 0.45 0.31 0.51 0.51 (mm: 0.241, 0.56 0.07 0.27 0.47 0.45 0.43
  0.30 0.51 0.50); NORM=z (z-scored, std floor 1e-3) 0.229, 0.50 0.06 0.22 0.42 0.39 0.37 0.24
  0.42 0.42, samples differing by 0.41 0.06 0.24 0.37 0.37 0.34 0.26 0.36 0.35: a little better,
  the spread still near the variance.
The next things to try in uapa: x0 prediction and FiLM conditioning as ε-net options, and
a measured closed loop with them.
The spread of the samples stays near the actions' own variance in every variant; the
gripper's two ±1 values are drawn wrong ~10 % of the time, the failure the closed loop shows
(the hand closes early on the way to the microwave handle).
"""
import sys, os, math, h5py, numpy as np, torch
torch.manual_seed(0); np.random.seed(0); torch.set_num_threads(1)
path, steps = sys.argv[1], int(sys.argv[2]); H = int(os.environ.get('H', '4')); HID = int(os.environ.get('HID', '256'))
f = h5py.File(path); d = f['data']; keys = sorted(d.keys(), key=lambda k: int(k.split('_')[1]))
Os, As = [d[k]['obs/observation'][:].astype(np.float32) for k in keys], [d[k]['actions'][:].astype(np.float32) for k in keys]
O, A = np.concatenate(Os), np.concatenate(As)
olo, ohi = O.min(0), O.max(0); orng = np.where(ohi - olo > 1e-6, ohi - olo, np.inf)
NORM = os.environ.get('NORM', 'mm')
if NORM == 'z':  # z-scored with a 1e-3 floor on the std (kitchen_bc_check.py's default)
    mu, sd = O.mean(0), O.std(0) + 1e-3; olo, orng = mu - sd, 2 * sd
elif NORM.startswith('eps'):  # min-max, dims whose range is under EPS left unscaled (centred only)
    eps = float(NORM[3:]); small = ohi - olo < eps
    olo = np.where(small, (ohi + olo) / 2 - 1, olo); orng = np.where(small, 2.0, orng)
alo, ahi = A.min(0), A.max(0); arng = np.where(ahi - alo > 1e-6, ahi - alo, np.inf)
no = lambda x: 2 * (x - olo) / orng - 1; na = lambda x: 2 * (x - alo) / arng - 1
C, X = [], []
for o, a in zip(Os, As):
    for s in range(len(o)):
        C.append(no(o[s])); X.append(np.stack([na(a[min(s + k, len(a) - 1)]) for k in range(H)]))
C = torch.tensor(np.array(C)); X = torch.tensor(np.array(X)); N, AD = len(C), X.shape[2]
X0 = os.environ.get('PRED') == 'x0'  # predict the clean chunk instead of the noise
T = 100; sc = 0.008
ab = torch.tensor([math.cos(((t / T) + sc) / (1 + sc) * math.pi / 2) ** 2 for t in range(T + 1)], dtype=torch.float64)
betas = torch.clamp(1 - ab[1:] / ab[:-1], max=0.999); abar = torch.cumprod(1 - betas, 0).float()
def emb(t, dim=64):
    half = dim // 2; fr = torch.exp(-math.log(10000) * torch.arange(half) / (half - 1))
    a = t.float()[:, None] * fr[None]; return torch.cat([a.sin(), a.cos()], 1)
if os.environ.get('FILM') == '1':
    # FiLM: the condition (obs, step embedding) scales and shifts every hidden layer, as Chi et al.'s U-Net does.
    class Film(torch.nn.Module):
        def __init__(s):
            super().__init__(); s.inp = torch.nn.Linear(H * AD, HID); s.hs = torch.nn.ModuleList([torch.nn.Linear(HID, HID) for _ in range(3)])
            s.cond = torch.nn.Sequential(torch.nn.Linear(59 + 64, HID), torch.nn.Mish(), torch.nn.Linear(HID, 2 * HID * 4)); s.out = torch.nn.Linear(HID, H * AD)
        def forward(s, x, c):
            g = s.cond(c).reshape(len(c), 4, 2, HID); h = x
            h = torch.nn.functional.mish(s.inp(h) * (1 + g[:, 0, 0]) + g[:, 0, 1])
            for j, l in enumerate(s.hs): h = h + torch.nn.functional.mish(l(h) * (1 + g[:, j + 1, 0]) + g[:, j + 1, 1])
            return s.out(h)
    net = Film()
    eps_net = lambda x, t, c: net(x.reshape(len(x), -1), torch.cat([c, emb(t)], 1)).reshape(len(x), H, AD)
else:
    net = torch.nn.Sequential(torch.nn.Linear(H * AD + 59 + 64, HID), torch.nn.Mish(), torch.nn.Linear(HID, HID), torch.nn.Mish(),
                              torch.nn.Linear(HID, HID), torch.nn.Mish(), torch.nn.Linear(HID, H * AD))
    eps_net = lambda x, t, c: net(torch.cat([x.reshape(len(x), -1), c, emb(t)], 1)).reshape(len(x), H, AD)
opt = torch.optim.AdamW(net.parameters(), 1e-3, weight_decay=1e-6)
lr = lambda s: 1e-3 * (s + 1) / 100 if s < 100 else 1e-3 * 0.5 * (1 + math.cos(math.pi * (s - 100) / max(1, steps - 100)))
for s in range(steps):
    for g in opt.param_groups: g['lr'] = lr(s)
    i = torch.randint(0, N, (256,)); x0 = X[i]; c = C[i]; t = torch.randint(0, T, (256,)); e = torch.randn_like(x0)
    a_ = abar[t][:, None, None]; xt = a_.sqrt() * x0 + (1 - a_).sqrt() * e
    target = x0 if X0 else e
    loss = ((eps_net(xt, t, c) - target) ** 2).mean(); opt.zero_grad(); loss.backward(); opt.step()
    if s % 1000 == 0 or s == steps - 1: print(s, float(loss), flush=True)
@torch.no_grad()
def ddim(c, k=10, seed=7):
    g = torch.Generator().manual_seed(seed); x = torch.randn(len(c), H, AD, generator=g)
    ts = [int(v) for v in np.linspace(T - 1, 0, k).round()]
    for j, t in enumerate(ts):
        a_ = abar[t]; out = eps_net(x, torch.full((len(c),), t), c)
        x0 = (out if X0 else (x - (1 - a_).sqrt() * out) / a_.sqrt()).clamp(-1, 1); e = (x - a_.sqrt() * x0) / (1 - a_).sqrt()
        ap = abar[ts[j + 1]] if j + 1 < len(ts) else torch.tensor(1.0); x = ap.sqrt() * x0 + (1 - ap).sqrt() * e
    return x
rows = torch.arange(0, N, N // 1000); s1 = ddim(C[rows], seed=7)[:, 0]; s2 = ddim(C[rows], seed=8)[:, 0]; y = X[rows][:, 0]
print('mse first action', ((s1 - y) ** 2).mean(0).numpy().round(3)); print('var', y.var(0).numpy().round(3)); print('sample-sample', ((s1 - s2) ** 2).mean(0).numpy().round(3))
