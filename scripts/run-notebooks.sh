#!/usr/bin/env bash
# Executes notebooks headless with the evcxr kernel (scripts/setup-notebooks.sh), writing
# their outputs back into the .ipynb files; fails on the first cell error.
# Usage: scripts/run-notebooks.sh [notebook.ipynb ...]   (default: every notebook)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export JUPYTER_PATH="$root/.deps/jupyter"
export JUPYTER_DATA_DIR="$root/.deps/jupyter"
# The kernel (and the cargo it runs) must not wait for anything interactive.
export CARGO_TERM_COLOR=never
nbs=("$@")
if [ ${#nbs[@]} -eq 0 ]; then
  nbs=("$root"/notebooks/*.ipynb)
fi
# NOTEBOOK_OUT=<dir> writes the executed copies there instead (make test: the committed
# notebooks stay as they are).
if [ -n "${NOTEBOOK_OUT:-}" ]; then
  mkdir -p "$NOTEBOOK_OUT"
  where=(--output-dir "$NOTEBOOK_OUT")
else
  where=(--inplace)
fi
fixtures="${UAPA_FIXTURES:-$(cd "$root/.." && pwd)/shared/fixtures}"
for nb in "${nbs[@]}"; do
  # Studies of the shared fixtures skip, saying why, when they are absent (as the tests do).
  if grep -q 'UAPA_FIXTURES' "$nb" && [ ! -d "$fixtures" ]; then
    echo "notebooks: SKIP $(basename "$nb"): fixtures folder $fixtures not found (set UAPA_FIXTURES)" >&2
    continue
  fi
  start=$(date +%s)
  echo "notebooks: executing $(basename "$nb")" >&2
  "$root/.deps/venv-nb/bin/jupyter" nbconvert --to notebook --execute "${where[@]}" \
    --ExecutePreprocessor.kernel_name=uapa-rust \
    --ExecutePreprocessor.timeout=3600 \
    "$nb"
  echo "notebooks: $(basename "$nb") took $(( $(date +%s) - start )) s" >&2
done
