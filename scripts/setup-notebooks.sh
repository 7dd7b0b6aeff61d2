#!/usr/bin/env bash
# What `make notebooks` needs, all under .deps (git-ignored), idempotent:
#   .deps/venv-nb      Jupyter (nbclient, nbconvert, jupyter-client) to run notebooks headless
#                      and `notebook` to open them
#   .deps/evcxr        evcxr_jupyter (the Rust kernel), `cargo install --locked`, pinned
#   .deps/jupyter      the kernelspec `uapa-rust` pointing at it, with the environment uapa-core
#                      needs inside the kernel (MuJoCo library, one evcxr build cache)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
. "$root/scripts/venv.sh"
ensure_venv "$root/.deps/venv-nb" nbclient==0.11.0 nbconvert==7.17.2 jupyter-client==8.10.0 \
  nbformat==5.11.1 notebook==7.6.5

evcxr_version=0.22.0
evcxr="$root/.deps/evcxr/bin/evcxr_jupyter"
if ! { [ -x "$evcxr" ] && [ "$(cat "$root/.deps/evcxr/.stamp" 2>/dev/null)" = "$evcxr_version" ]; }; then
  echo "setup: cargo install evcxr_jupyter $evcxr_version into .deps/evcxr (a few minutes, once)" >&2
  cargo install --locked --quiet evcxr_jupyter --version "$evcxr_version" --root "$root/.deps/evcxr"
  echo "$evcxr_version" > "$root/.deps/evcxr/.stamp"
fi

# The kernel runs notebooks from notebooks/; `:dep uapa-core = { path = "../core" }` builds the
# crate in evcxr's own cargo project (EVCXR_TMPDIR, excluded from the workspace). The kernel
# gets the MuJoCo settings through its environment, so nothing depends on cargo finding this
# repository's .cargo/config.toml from there. One fixed EVCXR_TMPDIR lets every notebook
# reuse the compiled dependencies.
spec="$root/.deps/jupyter/kernels/uapa-rust"
mkdir -p "$spec" "$root/.deps/evcxr-tmp"
mujoco="$root/.deps/mujoco/lib"
fixtures="${UAPA_FIXTURES:-$(cd "$root/.." && pwd)/shared/fixtures}"
cat > "$spec/kernel.json" <<JSON
{
  "display_name": "Rust (uapa)",
  "language": "rust",
  "interrupt_mode": "message",
  "argv": ["$evcxr", "--control_file", "{connection_file}"],
  "env": {
    "EVCXR_TMPDIR": "$root/.deps/evcxr-tmp",
    "MUJOCO_DYNAMIC_LINK_DIR": "$mujoco",
    "LD_LIBRARY_PATH": "$mujoco",
    "UAPA_ASSETS": "$root/.deps/gymnasium/assets",
    "UAPA_FIXTURES": "$fixtures",
    "UAPA_ROOT": "$root"
  }
}
JSON

# evcxr's cargo project lives in .deps/evcxr-tmp, so cargo also reads .deps/.cargo/config.toml:
# the notebooks' `:opt 0` keeps the dependency build short, and this file optimises only the
# numeric hot crates (as the dev profile in Cargo.toml does), so training in a notebook runs
# at the speed of `uapa train`.
mkdir -p "$root/.deps/.cargo"
{
  echo "# Written by scripts/setup-notebooks.sh: per-package optimisation for evcxr builds."
  for c in burn-flex burn-autodiff burn-backend gemm gemm-common gemm-f32 pulp macerator libm \
    rand rand_core rand_chacha rand_distr sha2 statrs; do
    printf '[profile.dev.package.%s]\nopt-level = 3\n' "$c"
  done
} > "$root/.deps/.cargo/config.toml"
