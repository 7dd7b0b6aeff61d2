#!/usr/bin/env bash
# The reference stack for the conformance tests and benchmarks: gymnasium + MuJoCo 3.17 in
# a local virtualenv (.deps/venv-gym). Idempotent: a stamp records what was installed.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$root/.deps/venv-gym"
want="gymnasium[mujoco]==1.4.0 mujoco==3.17.0 numpy==2.2.6 h5py==3.14.0"
if [ -f "$venv/.stamp" ] && [ "$(cat "$venv/.stamp")" = "$want" ]; then
  exit 0
fi
echo "setup: creating $venv with $want" >&2
rm -rf "$venv"
python3 -m venv "$venv"
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check $want
"$venv/bin/python" -m pip freeze > "$venv/freeze.txt"
echo "$want" > "$venv/.stamp"
