#!/usr/bin/env bash
# The embedded default job: generate a Hopper medium-replay dataset in MuJoCo with the
# committed behaviour policies, label it with 4 scripted annotator groups over 4 rounds
# (the paper's 20 % / 50 % reversal), and diagnose the preference uncertainty; then inspect
# the real crowd labels of the shared fixtures the same way. Outputs go to reports/demo/.
# A diffusion reference policy is then trained by BC on the generated data and evaluated in
# MuJoCo. (Alignment joins this pipeline when it lands.)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
uapa=target/debug/uapa
fx="${UAPA_FIXTURES:-../shared/fixtures}"
out=reports/demo
mkdir -p "$out"

echo "== 1. generate hopper medium-replay (20 000 transitions) in MuJoCo"
"$uapa" datasets generate hopper --kind medium-replay --steps 20000 --seed 42 --out "$out/hopper-medium-replay-uapa.hdf5"
"$uapa" inspect "$out/hopper-medium-replay-uapa.hdf5"
echo; echo "== 2. label it: 4 groups x 4 rounds x 3 voters, reversal 20 % / 50 %"
"$uapa" label "$out/hopper-medium-replay-uapa.hdf5" --groups 4 --rounds 4 --noise reversal:0.2:0.5 --seed 42 -o "$out/hopper-scripted.prefs.json"
echo; echo "== 3. diagnose"
"$uapa" diagnose "$out/hopper-scripted.prefs.json" --dataset "$out/hopper-medium-replay-uapa.hdf5" --out "$out/diagnose-scripted" --top 5

echo; echo "== 4. reference policy: diffusion BC on the generated data (quick preset), evaluated in MuJoCo"
"$uapa" bc --dataset "$out/hopper-medium-replay-uapa.hdf5" --env hopper --steps 500 --eval-episodes 5 --out "$out/runs/hopper-bc"

if [ ! -d "$fx" ]; then
  echo; echo "demo: the shared fixtures are not at $fx (set UAPA_FIXTURES); skipping the real-label part"
  exit 0
fi
echo

crowd="$fx/clean_offline_rlhf/crowdsource_human_labels/hopper-medium-replay-v2_human_labels"
scripted="$fx/clean_offline_rlhf/generated_fake_labels/hopper-medium-replay-v2_fake_labels"
pt="$fx/preference_transformer/human_label/hopper-medium-replay-v2"
lift="$fx/robosuite141/robosuite/models/assets/demonstrations/lift/demo.hdf5"

echo "== 5. real Uni-RLHF crowd labels"; "$uapa" inspect "$crowd"
echo; echo "== Preference Transformer labels"; "$uapa" inspect "$pt"
echo; echo "== robosuite Lift demos"; "$uapa" inspect "$lift"
echo; echo "== crowd + scripted teacher as two groups of one preference set"
"$uapa" import "$crowd" "$scripted" --out "$out/hopper-medium-replay.prefs.json"
"$uapa" diagnose "$out/hopper-medium-replay.prefs.json" --out "$out/diagnose-uni-rlhf" --top 5
echo; "$uapa" export "$out/hopper-medium-replay.prefs.json" --to "$out/votes.parquet"
"$uapa" export "$out/hopper-medium-replay.prefs.json" --to "$out/pairs.csv" --table pairs
"$uapa" export "$lift" --to "$out/lift-episodes.csv" --table episodes
echo; echo "demo outputs are in $out/"
