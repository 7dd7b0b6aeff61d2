#!/usr/bin/env bash
# The manipulation simulators for the environment workers (core/python/env_worker.py):
# robosuite 1.4.1 and gymnasium-robotics 1.4.2 on MuJoCo 3.1.6, pinned together in one
# install (newer MuJoCo releases break both), in .deps/venv-manip. State only: nothing is
# rendered, so no GL libraries are needed. Idempotent: a stamp records what was installed.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
. "$root/scripts/venv.sh"
ensure_venv "$root/.deps/venv-manip" robosuite==1.4.1 gymnasium-robotics==1.4.2 mujoco==3.1.6 numpy==2.4.6
