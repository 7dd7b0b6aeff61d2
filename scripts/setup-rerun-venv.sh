#!/usr/bin/env bash
# The rerun viewer and reader matching the `rerun` crate uapa is built with (Cargo.toml):
# rerun-sdk in a local virtualenv (.deps/venv-rerun), so `.deps/venv-rerun/bin/rerun
# file.rrd` opens a recording and the recording test can read one back. Idempotent.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$root/.deps/venv-rerun"
want="rerun-sdk==0.36.3"
if [ -f "$venv/.stamp" ] && [ "$(cat "$venv/.stamp")" = "$want" ]; then
  exit 0
fi
echo "setup: creating $venv with $want" >&2
rm -rf "$venv"
python3 -m venv "$venv"
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check $want
"$venv/bin/python" -m pip freeze > "$venv/freeze.txt"
echo "$want" > "$venv/.stamp"
