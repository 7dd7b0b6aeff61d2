#!/usr/bin/env bash
# The Python stack `make bench-compare` measures against: PyTorch (CPU; the PyPI wheel pulls
# its CUDA libraries too, ~5 GB, unused here), h5py, numpy/pandas and gymnasium + MuJoCo, in a
# local virtualenv (.deps/venv-bench). Idempotent: a stamp records what was installed.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
. "$root/scripts/venv.sh"
PIP_NO_CACHE_DIR=1 ensure_venv "$root/.deps/venv-bench" torch==2.15.0 numpy==2.2.6 pandas==3.1.2 \
  h5py==3.14.0 "gymnasium[mujoco]==1.4.0" mujoco==3.17.0
