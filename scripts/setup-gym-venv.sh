#!/usr/bin/env bash
# The reference stack for the conformance tests and benchmarks: gymnasium + MuJoCo 3.17 in
# a local virtualenv (.deps/venv-gym). Idempotent: a stamp records what was installed.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
. "$root/scripts/venv.sh"
ensure_venv "$root/.deps/venv-gym" "gymnasium[mujoco]==1.4.0" mujoco==3.17.0 numpy==2.2.6 h5py==3.14.0
