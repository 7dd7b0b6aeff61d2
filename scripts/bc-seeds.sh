#!/usr/bin/env bash
# BC reference quality over the paper's seeds: trains the quick (MLP) diffusion policy on a
# generated `medium` dataset per environment and evaluates it in MuJoCo.
# Usage: scripts/bc-seeds.sh DATA_DIR OUT_DIR [STEPS] [EPISODES]
# DATA_DIR holds <env>-medium.hdf5 (from `uapa datasets generate`).
set -euo pipefail
data=${1:?data dir}; out=${2:?out dir}; steps=${3:-10000}; episodes=${4:-10}
uapa=${UAPA:-target/debug/uapa}
for env in hopper halfcheetah; do
  "$uapa" inspect "$data/$env-medium.hdf5" | grep -E "return"
  for seed in 42 43 44; do
    "$uapa" bc --dataset "$data/$env-medium.hdf5" --env "$env" --steps "$steps" \
      --seed "$seed" --eval-episodes "$episodes" --out "$out/$env-s$seed" | tail -2
  done
done
