#!/usr/bin/env bash
# Runs the fuzz targets (fuzz/fuzz_targets/) for SECONDS each (default 60), seeded with the
# corpus of scripts/fuzz_seeds.py (regenerated at every run, from small valid files of each
# format and the shared fixtures' real label files) plus what earlier runs found
# (fuzz/corpus/<target>, git-ignored). Prints one summary line per target: executions, time,
# peak RSS, artifacts. Each crash, time-out or out-of-memory leaves its input in
# fuzz/artifacts/<target>/; scripts/fuzz_triage.py sorts them, and the run fails if one
# fails in uapa's code (libhdf5's own bugs are listed, see fuzz/README.md).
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
# Seconds one input may run before it counts as a time-out (libhdf5's endless loops cost
# this much each; the slowest valid seed takes well under a second).
timeout="${FUZZ_TIMEOUT:-20}"

command -v cargo-fuzz >/dev/null || cargo install cargo-fuzz --locked
"$root/scripts/setup-gym-venv.sh"
fx="${UAPA_FIXTURES:-$root/../shared/fixtures}"
seeds="$root/fuzz/seeds"
# FUZZ_KEEP_SEEDS=1: use fuzz/seeds as it is (for runs side by side, which would otherwise
# rewrite it under each other).
if [ -z "${FUZZ_KEEP_SEEDS:-}" ] || [ ! -d "$seeds" ]; then
  rm -rf "$seeds"
  "$root/.deps/venv-gym/bin/python" "$root/scripts/fuzz_seeds.py" "$seeds" "$fx"
fi

cd "$root/fuzz"
# cargo-fuzz sets RUSTFLAGS, which replaces the rpath of .cargo/config.toml: say where
# libmujoco.so is instead.
export LD_LIBRARY_PATH="$root/.deps/mujoco/lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
export RUSTC_BOOTSTRAP=1
cargo fuzz build --dev
status=0
bin="$root/fuzz/target/x86_64-unknown-linux-gnu/debug"
for t in "${targets[@]}"; do
  mkdir -p "corpus/$t" "artifacts/$t"
  # Each run's libFuzzer output is kept (git-ignored) for a look at what it did.
  mkdir -p logs
  log="logs/$t-$(date -u +%Y%m%dT%H%M%S).log"
  set +e
  # Fork mode: libFuzzer runs the target in child processes and goes on after a crash,
  # timeout or out-of-memory (each leaves an artifact), so a known libhdf5 bug does not
  # end the run; fuzz_triage.py then sorts the artifacts into libhdf5's and ours.
  # libhdf5 allocates buffers of sizes read from the file; for an impossible size the
  # system allocator returns NULL and libhdf5 reports "memory allocation failed", which
  # allocator_may_return_null reproduces (ASan would abort instead). What memory is really
  # used stays bounded by -rss_limit_mb (per child; /usr/bin/time reports the largest).
  # libhdf5's own small leaks on error paths are suppressed (fuzz/lsan.supp).
  ASAN_OPTIONS="allocator_may_return_null=1${ASAN_OPTIONS:+:$ASAN_OPTIONS}" \
  LSAN_OPTIONS="suppressions=$root/fuzz/lsan.supp${LSAN_OPTIONS:+:$LSAN_OPTIONS}" \
  /usr/bin/time -f 'maxrss_kb %M' -o "$log.rss" \
  cargo fuzz run --dev "$t" "corpus/$t" "$seeds/$t" -- \
    -fork=1 -ignore_crashes=1 -ignore_timeouts=1 -ignore_ooms=1 \
    -max_total_time="$secs" -max_len="$max_len" -rss_limit_mb="$rss_mb" -malloc_limit_mb=1048576 \
    -timeout="$timeout" -artifact_prefix="artifacts/$t/" >"$log" 2>&1
  rc=$?
  set -e
  last=$(grep -E '^#[0-9]+:' "$log" | tail -1)
  execs=$(sed -E 's/^#([0-9]+):.*/\1/' <<<"$last")
  cov=$(grep -oE 'cov: [0-9]+' <<<"$last" | grep -oE '[0-9]+' || echo '?')
  rss=$(( $(grep -oE '[0-9]+' "$log.rss" | tail -1) / 1024 ))
  n=$(find "artifacts/$t" -type f | wc -l)
  printf '%-13s %6ss  %10s execs  cov %6s  peak RSS %5s MB  exit %s  artifacts %s\n' \
    "$t" "$secs" "${execs:-0}" "$cov" "$rss" "$rc" "$n"
  # In fork mode libFuzzer ends with the exit status of the last job that crashed
  # ("INFO: exiting: 1"), so a run that found anything exits non-zero by design: the
  # triage below decides. Any other non-zero exit (no such line) is a failure of the run.
  if [ "$rc" -ne 0 ] && ! grep -q '^INFO: exiting: ' "$log"; then
    status=1
    grep -v '^ *[0-9]*: \|^ *at ' "$log" | tail -5
  fi
  if [ "$n" -gt 0 ]; then
    ASAN_OPTIONS="allocator_may_return_null=1" LSAN_OPTIONS="suppressions=$root/fuzz/lsan.supp" \
      python3 "$root/scripts/fuzz_triage.py" "$bin/$t" "artifacts/$t" | sed 's/^/    /' || status=1
  fi
  rm -f "$log.rss"
done
exit $status
