#!/usr/bin/env bash
# Writes a small file of every manipulation task the way a user would (`uapa datasets
# generate`: scripted for every task, random for Transport and Kitchen) and loads each
# with robomimic 0.3.0's own SequenceDataset, train and valid filters, every item
# (scripts/robomimic_check.py). robomimic is installed without its dependencies beside the
# bench venv's torch (.deps/venv-bench, `make bench-compare`'s; ~5 GB with torch's CUDA
# libraries, unused here), plus the two small packages its dataset module imports.
#
#   scripts/robomimic-check.sh [OUT_DIR]       (make robomimic-check)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
out="${1:-$root/target/robomimic-check}"
"$root/scripts/setup-bench-venv.sh"
"$root/scripts/setup-manip-venv.sh"
py="$root/.deps/venv-bench/bin/python"
if ! "$py" -c 'import robomimic' 2>/dev/null; then
  "$py" -m pip install --quiet --disable-pip-version-check --no-deps robomimic==0.3.0 \
    termcolor==3.1.0 tqdm==4.67.1
fi
mkdir -p "$out"
uapa="$root/target/debug/uapa"
files=()
for t in lift can square transport kitchen; do
  "$uapa" datasets generate "$t" --kind scripted --episodes 3 --noise 0,0.5 --out "$out/$t-scripted.hdf5"
  files+=("$out/$t-scripted.hdf5")
done
for t in transport kitchen; do
  # Random data too (any task has them). Two whole episodes: a single one would be all `train` (valid_split).
  "$uapa" datasets generate "$t" --kind random --episodes 2 --out "$out/$t-random.hdf5"
  files+=("$out/$t-random.hdf5")
done
"$py" "$root/scripts/robomimic_check.py" "${files[@]}"
