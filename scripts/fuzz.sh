#!/usr/bin/env bash
# Runs the pickle-reader fuzz target for N seconds (default 60), seeded with the real label
# pickles from the shared fixtures. Needs cargo-fuzz (installed here if missing); the stable
# toolchain is told to accept the sanitizer flags with RUSTC_BOOTSTRAP.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
secs="${1:-60}"
command -v cargo-fuzz >/dev/null || cargo install cargo-fuzz --locked
fx="${UAPA_FIXTURES:-$root/../shared/fixtures}"
corpus="$root/fuzz/corpus/pickle"
mkdir -p "$corpus"
if [ -d "$fx" ]; then
  # Seed names are content hashes: many fixtures share a base name (label_human).
  while IFS= read -r -d '' f; do
    cp "$f" "$corpus/$(sha256sum "$f" | cut -c1-16)"
  done < <(find "$fx" -type f \( -name '*.pkl' -o -name 'label_human' -o -name 'indices*' \) -size -64k -print0)
fi
cd "$root/fuzz"
RUSTC_BOOTSTRAP=1 cargo fuzz run pickle "$corpus" -- -max_total_time="$secs" -max_len=65536 -rss_limit_mb=2048
