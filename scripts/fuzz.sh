#!/usr/bin/env bash
# Runs the fuzz targets (fuzz/fuzz_targets/) for SECONDS each (default 60), seeded with the
# corpus of scripts/fuzz_seeds.py (regenerated at every run, from small valid files of each
# format and the shared fixtures' real label files) plus what earlier runs found
# (fuzz/corpus/<target>, git-ignored). Prints one summary line per target: executions, time,
# peak RSS, crashes; a crash leaves its input in fuzz/artifacts/<target>/ and fails the run.
#
#   scripts/fuzz.sh [SECONDS] [TARGET...]      (make fuzz FUZZ_SECONDS=…)
#
# Needs cargo-fuzz (installed here if missing); the stable toolchain is told to accept the
# sanitizer flags with RUSTC_BOOTSTRAP. Targets build in the dev profile (`--dev`): a release
# build of uapa-core's dependencies takes 30–40 min on 2 cores.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
secs="${1:-60}"
shift || true
all=(pickle prefset config labels d4rl robomimic worker_reply)
targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=("${all[@]}")
# The RSS bound every run is held to (libFuzzer stops with a crash report above it), and
# the largest input: the seeds are a few KB, real label files are cut to 50 queries.
rss_mb="${FUZZ_RSS_MB:-2048}"
max_len=65536

command -v cargo-fuzz >/dev/null || cargo install cargo-fuzz --locked
"$root/scripts/setup-gym-venv.sh"
fx="${UAPA_FIXTURES:-$root/../shared/fixtures}"
seeds="$root/fuzz/seeds"
rm -rf "$seeds"
"$root/.deps/venv-gym/bin/python" "$root/scripts/fuzz_seeds.py" "$seeds" "$fx"

cd "$root/fuzz"
# cargo-fuzz sets RUSTFLAGS, which replaces the rpath of .cargo/config.toml: say where
# libmujoco.so is instead.
export LD_LIBRARY_PATH="$root/.deps/mujoco/lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
export RUSTC_BOOTSTRAP=1
cargo fuzz build --dev
status=0
for t in "${targets[@]}"; do
  mkdir -p "corpus/$t" "artifacts/$t"
  log="$(mktemp)"
  set +e
  cargo fuzz run --dev "$t" "corpus/$t" "$seeds/$t" -- \
    -max_total_time="$secs" -max_len="$max_len" -rss_limit_mb="$rss_mb" -malloc_limit_mb="$rss_mb" \
    -timeout=20 -print_final_stats=1 -artifact_prefix="artifacts/$t/" >"$log" 2>&1
  rc=$?
  set -e
  execs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' || echo 0)
  rss=$(grep -o 'stat::peak_rss_mb: *[0-9]*' "$log" | grep -o '[0-9]*$' || echo '?')
  cov=$(grep -o 'cov: [0-9]*' "$log" | tail -1 | grep -o '[0-9]*' || echo '?')
  crashes=$(find "artifacts/$t" -type f | wc -l)
  printf '%-13s %6ss  %10s execs  cov %6s  peak RSS %5s MB  exit %s  artifacts %s\n' \
    "$t" "$secs" "$execs" "$cov" "$rss" "$rc" "$crashes"
  if [ "$rc" -ne 0 ]; then
    status=1
    grep -E 'panicked|ERROR|SUMMARY|Test unit written' "$log" | head -8 || true
  fi
  rm -f "$log"
done
exit $status
