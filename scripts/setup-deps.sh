#!/usr/bin/env bash
# Installs what uapa needs that cargo cannot: system packages (apt) and the MuJoCo
# shared library, taken from the official `mujoco` wheel on PyPI. Idempotent and
# quick when everything is already there (no network access then).
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
mujoco_version="3.17.0"   # pinned by mujoco-rs =7.0.0 (its version says +mj-3.17.0)
mujoco_dir="$root/.deps/mujoco/lib"

say() { printf 'setup: %s\n' "$*" >&2; }

# --- apt packages -----------------------------------------------------------
# fonts-dejavu-core: the TTF font report figures are rendered with (PNG text).
# slurm-wlm: the single-node Slurm the grid test starts (scripts/slurm-local.sh).
# tmux: the real terminal the TUI test drives (tests/tests/tui.rs).
apt_pkgs=(libhdf5-dev pkg-config fonts-dejavu-core slurm-wlm tmux)
missing=()
for p in "${apt_pkgs[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((${#missing[@]})); then
  sudo=""
  if [ "$(id -u)" -ne 0 ]; then
    command -v sudo >/dev/null || { say "need root or sudo to install: ${missing[*]}"; exit 1; }
    sudo="sudo"
  fi
  say "installing apt packages: ${missing[*]}"
  $sudo apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

# --- MuJoCo shared library ----------------------------------------------------
if [ ! -e "$mujoco_dir/libmujoco.so.$mujoco_version" ] || [ ! -L "$mujoco_dir/libmujoco.so" ]; then
  command -v python3 >/dev/null || { say "python3 (with pip) is needed to fetch the MuJoCo wheel"; exit 1; }
  tmp="$(mktemp -d)"
  trap 'rm -rf "$tmp"' EXIT
  say "downloading the mujoco==$mujoco_version wheel (binary only, no dependencies)"
  python3 -m pip download --quiet --no-deps --only-binary=:all: "mujoco==$mujoco_version" -d "$tmp"
  wheel="$(ls "$tmp"/mujoco-"$mujoco_version"-*.whl | head -n1)"
  mkdir -p "$mujoco_dir"
  python3 - "$wheel" "$mujoco_dir" "$mujoco_version" <<'PY'
import sys, zipfile, os
wheel, out, ver = sys.argv[1:]
name = f"mujoco/libmujoco.so.{ver}"
with zipfile.ZipFile(wheel) as z:
    data = z.read(name)
tmp = os.path.join(out, f".libmujoco.so.{ver}.part")
with open(tmp, "wb") as f:
    f.write(data)
os.chmod(tmp, 0o755)
os.replace(tmp, os.path.join(out, f"libmujoco.so.{ver}"))
PY
  ln -sfn "libmujoco.so.$mujoco_version" "$mujoco_dir/libmujoco.so"
  say "MuJoCo $mujoco_version library in .deps/mujoco/lib"
fi

# --- gymnasium model files ------------------------------------------------------
# The MJCF files of the locomotion environments come from the gymnasium wheel, as the
# MuJoCo library comes from its wheel: nothing third-party is copied into the repo.
gym_version="1.4.0"
assets="$root/.deps/gymnasium/assets"
if [ ! -f "$assets/VERSION" ] || [ "$(cat "$assets/VERSION")" != "$gym_version" ]; then
  tmp2="$(mktemp -d)"
  say "downloading the gymnasium==$gym_version wheel for its MuJoCo model files"
  python3 -m pip download --quiet --no-deps --only-binary=:all: "gymnasium==$gym_version" -d "$tmp2"
  mkdir -p "$assets"
  python3 - "$(ls "$tmp2"/gymnasium-*.whl | head -n1)" "$assets" "$gym_version" <<'PY'
import os, sys, zipfile
wheel, out, ver = sys.argv[1:]
prefix = "gymnasium/envs/mujoco/assets/"
with zipfile.ZipFile(wheel) as z:
    for name in z.namelist():
        if name.startswith(prefix) and name.endswith(".xml"):
            with open(os.path.join(out, os.path.basename(name)), "wb") as f:
                f.write(z.read(name))
with open(os.path.join(out, "VERSION"), "w") as f:
    f.write(ver)
PY
  rm -rf "$tmp2"
  say "gymnasium $gym_version model files in .deps/gymnasium/assets"
fi
