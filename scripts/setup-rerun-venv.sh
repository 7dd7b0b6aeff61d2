#!/usr/bin/env bash
# The rerun viewer and reader matching the `rerun` crate uapa is built with (Cargo.toml):
# rerun-sdk in a local virtualenv (.deps/venv-rerun), so `.deps/venv-rerun/bin/rerun
# file.rrd` opens a recording and the recording test can read one back. Idempotent.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
. "$root/scripts/venv.sh"
ensure_venv "$root/.deps/venv-rerun" rerun-sdk==0.36.3
