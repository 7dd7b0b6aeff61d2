#!/usr/bin/env bash
# The embedded default job. Until the training pipeline exists, it inspects the real data
# in the shared fixtures, merges two annotator groups into one preference set, and exports
# tables into reports/demo/.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
uapa=target/debug/uapa
fx="${UAPA_FIXTURES:-../shared/fixtures}"
out=reports/demo
mkdir -p "$out"

if [ ! -d "$fx" ]; then
  echo "demo: the shared fixtures are not at $fx; set UAPA_FIXTURES to their folder" >&2
  exit 1
fi

crowd="$fx/clean_offline_rlhf/crowdsource_human_labels/hopper-medium-replay-v2_human_labels"
scripted="$fx/clean_offline_rlhf/generated_fake_labels/hopper-medium-replay-v2_fake_labels"
pt="$fx/preference_transformer/human_label/hopper-medium-replay-v2"
lift="$fx/robosuite141/robosuite/models/assets/demonstrations/lift/demo.hdf5"

echo "== Uni-RLHF crowd labels"; "$uapa" inspect "$crowd"
echo; echo "== Preference Transformer labels"; "$uapa" inspect "$pt"
echo; echo "== robosuite Lift demos"; "$uapa" inspect "$lift"
echo; echo "== crowd + scripted teacher as two groups of one preference set"
"$uapa" import "$crowd" "$scripted" --out "$out/hopper-medium-replay.prefs.json"
echo; "$uapa" export "$out/hopper-medium-replay.prefs.json" --to "$out/votes.parquet"
"$uapa" export "$out/hopper-medium-replay.prefs.json" --to "$out/pairs.csv" --table pairs
"$uapa" export "$lift" --to "$out/lift-episodes.csv" --table episodes
echo; echo "demo outputs are in $out/"
