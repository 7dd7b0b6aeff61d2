"""Can plain BC learn Franka Kitchen from the scripted expert's data? (issue 25; diagnostic)

NOT used by uapa. A deterministic MLP (59 -> 512 -> 512 -> 512 -> 9, Mish, MSE, AdamW 1e-3,
cosine, batch 256, z-scored observations with a 1e-3 floor on the std) trained on Kitchen
demonstrations, evaluated closed-loop in the worker's env (horizon 280). Three steps, two
virtualenvs (torch lives in the bench venv, gymnasium-robotics in the manip venv):

    .deps/venv-manip/bin/python scripts/prototypes/kitchen_bc_check.py dart 60000 dart.npz
    .deps/venv-bench/bin/python scripts/prototypes/kitchen_bc_check.py train DATA model.npz 10000
    .deps/venv-manip/bin/python scripts/prototypes/kitchen_bc_check.py eval model.npz 20

DATA is a .npz from `dart` or a robomimic file from `uapa datasets generate kitchen`.
`dart` runs the stateless prototype expert (kitchen_stateless.py) with N(0, s^2) on the arm
actions (s cycling over SIG, default 0.1,0.2,0.3) and records the expert's own action (DART);
FLIP > 0 also inverts the gripper for 3-11 steps with that probability per step.
SEED seeds training (torch and the batches); NORM=mm uses uapa's min-max normaliser instead.

Measured 2026-12-22 (10 000 steps; p1..p4 of 20 episodes, seeds 0-19):
- executed-action data, 100 000 noiseless transitions (`--noise 0 --steps 100000`): SEED 0
  p1 90 %, p2 60 %, p3 10 %, p4 0 %; SEED 1 all 0 %; NORM=mm p1 10 % (10 episodes each). The
  policy closes the gripper a few steps early on the way to the microwave handle, and from
  there it never returns to the demonstrated states (the data hold no such states).
- DART data (this script's `dart`, 60 000 transitions, s 0.1/0.2/0.3): with FLIP 0.02 p1 100 /
  100 %, p2 100 / 95 %, p3 35 / 60 %, p4 30 / 50 % (SEED 0 / 1); FLIP 0: p1 100 / 100 %, p2 85 /
  100 %, p3 40 / 55 %, p4 25 / 45 %. The gripper flips are not needed.
- DART data from uapa (`uapa datasets generate kitchen --kind scripted --steps 20000 --record
  expert --seed 42`, levels 0/0.1/0.2/0.5): p1 100 %, p2 95 %, p3 10 %, p4 5 %; NORM=mm: p1
  100 %, p2 100 %, p3 15 %, p4 10 %.
"""
import os, sys
import numpy as np


def dart(steps, out):
    sys.path.insert(0, 'scripts/prototypes'); sys.path.insert(0, 'core/python')
    import kitchen_stateless as ks
    sig = [float(x) for x in os.environ.get('SIG', '0.1,0.2,0.3').split(',')]
    flip = float(os.environ.get('FLIP', '0.02'))
    rng = np.random.default_rng(int(os.environ.get('SEED', '7')))
    O, A, n, ep, done = [], [], 0, 0, []
    while n < steps:
        s = sig[ep % len(sig)]; o = ks.E.reset(1000 + ep); hold = 0
        for k in range(280):
            a, _ = ks.act(o); O.append(o.copy()); A.append(a.copy()); n += 1
            e = a.copy(); e[:7] = np.clip(e[:7] + rng.normal(0, s, 7), -1, 1)
            if hold == 0 and rng.random() < flip: hold = int(rng.integers(3, 12))
            if hold > 0: e[7:] = -e[7:]; hold -= 1
            o, r, term, c = ks.E.step(e)
            if term: break
        done.append(c); ep += 1
        print('episode', ep, 'sigma', s, 'tasks', c, 'rows', n, flush=True)
    np.savez(out, O=np.array(O), A=np.array(A))


def train(path, out, steps):
    import h5py, torch
    torch.manual_seed(int(os.environ.get('SEED', '0'))); torch.set_num_threads(1)
    if path.endswith('.npz'):
        Z = np.load(path); O = Z['O'].astype(np.float32); A = Z['A'].astype(np.float32)
    else:
        f = h5py.File(path); d = f['data']; keys = sorted(d.keys())
        O = np.concatenate([d[k]['obs/observation'][:] for k in keys]).astype(np.float32)
        A = np.concatenate([d[k]['actions'][:] for k in keys]).astype(np.float32)
    if os.environ.get('NORM') == 'mm':
        lo, hi = O.min(0), O.max(0); r = np.where(hi - lo > 1e-6, hi - lo, np.inf); mu = (hi + lo) / 2; sd = r / 2
    else:
        mu, sd = O.mean(0), O.std(0) + 1e-3
    X = torch.tensor((O - mu) / sd); Y = torch.tensor(A)
    n = len(X); np.random.seed(int(os.environ.get('SEED', '0'))); perm = np.random.RandomState(0).permutation(n); va = perm[: n // 20]; tr = perm[n // 20:]
    net = torch.nn.Sequential(torch.nn.Linear(59, 512), torch.nn.Mish(), torch.nn.Linear(512, 512), torch.nn.Mish(),
                              torch.nn.Linear(512, 512), torch.nn.Mish(), torch.nn.Linear(512, 9))
    opt = torch.optim.AdamW(net.parameters(), 1e-3, weight_decay=1e-6)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, steps)
    for s in range(steps):
        i = tr[np.random.randint(0, len(tr), 256)]
        loss = ((net(X[i]) - Y[i]) ** 2).mean(); opt.zero_grad(); loss.backward(); opt.step(); sched.step()
        if s % 2000 == 0 or s == steps - 1:
            with torch.no_grad(): v = ((net(X[va]) - Y[va]) ** 2).mean(0)
            print(s, float(loss), 'val', v.numpy().round(4), flush=True)
    W = {f'w{j}': m.weight.detach().numpy().T for j, m in enumerate(net) if isinstance(m, torch.nn.Linear)}
    W.update({f'b{j}': m.bias.detach().numpy() for j, m in enumerate(net) if isinstance(m, torch.nn.Linear)})
    np.savez(out, mu=mu, sd=sd, **W)


def evaluate(model, episodes):
    sys.path.insert(0, 'core/python')
    import env_worker as w
    P = np.load(model); seeds = range(episodes)
    def mish(x): return x * np.tanh(np.logaddexp(0, x))
    ws = sorted([k for k in P if k.startswith('w')], key=lambda k: int(k[1:]))
    def pol(o):
        h = (o - P['mu']) / P['sd']
        for j, k in enumerate(ws):
            h = h @ P[k] + P['b' + k[1:]]
            if j < len(ws) - 1: h = mish(h)
        return np.clip(h, -1, 1)
    E = w.make('kitchen', 280); E.spec(); env = E.env
    tot = []
    for s in seeds:
        o, _ = env.reset(seed=s); done = set()
        for t in range(280):
            o, r, term, trunc, info = env.step(pol(o['observation']))
            done |= set(info.get('episode_task_completions', info.get('tasks_to_complete', [])) or [])
            if term or trunc: break
        n = len(info.get('episode_task_completions', []))
        tot.append(n); print('seed', s, 'tasks', n, 'steps', t + 1, flush=True)
    print('mean tasks', np.mean(tot), 'p1..p4', [np.mean([x >= k for x in tot]) for k in (1, 2, 3, 4)])


if __name__ == "__main__":
    cmd = sys.argv[1]
    if cmd == "dart":
        dart(int(sys.argv[2]), sys.argv[3])
    elif cmd == "train":
        train(sys.argv[2], sys.argv[3], int(sys.argv[4]))
    elif cmd == "eval":
        evaluate(sys.argv[2], int(sys.argv[3]))
    else:
        sys.exit("use dart, train or eval")
