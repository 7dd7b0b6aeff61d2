#!/usr/bin/env python3
"""Sorts a fuzz target's artifacts by where they fail: in uapa (a bug to fix) or inside
libhdf5 (fuzz/README.md: out of our reach; uapa isolates HDF5 reads in a child process).

Each artifact is run once more through the target binary with a short time-out; the first
stack frame outside the sanitizer, libFuzzer and libc names the culprit. Prints one line per
artifact; exits 1 if any fails in uapa's code (or cannot be placed).

Usage: fuzz_triage.py TARGET_BINARY ARTIFACT_DIR
"""

import os
import re
import subprocess
import sys
from pathlib import Path

# Frames that only report the failure: the sanitizer runtime and its interceptors,
# libFuzzer, the C library, Rust's panic machinery.
SKIP = re.compile(r"compiler-rt|sanitizer|__asan|__interceptor|fuzzer::|libc\.so|libc-start|"
                  r"sysdeps/|csu/|"
                  r"std::panicking|core::panicking|rust_begin_unwind|std::sys::|__rustc::|"
                  r"libfuzzer_sys|backtrace|abort")
FRAME = re.compile(r"^\s*#\d+ 0x[0-9a-f]+ in (.*)$")


def place(out: str) -> str:
    for line in out.splitlines():
        m = FRAME.match(line)
        if m and not SKIP.search(m.group(1)):
            return m.group(1)
    return ""


def kind(out: str) -> str:
    for k, pat in [("timeout", "libFuzzer: timeout"), ("oom", "out-of-memory"),
                   ("leak", "LeakSanitizer"), ("panic", "panicked at"),
                   ("asan", "AddressSanitizer"), ("signal", "deadly signal")]:
        if pat in out:
            return k
    return "unknown"


def main() -> None:
    binary, adir = sys.argv[1], Path(sys.argv[2])
    ours = 0
    for a in sorted(p for p in adir.iterdir() if p.is_file()):
        r = subprocess.run([binary, "-timeout=5", "-rss_limit_mb=2048", "-malloc_limit_mb=1048576",
                            str(a)], capture_output=True, text=True, errors="replace",
                           env=os.environ, timeout=120)
        out = r.stdout + r.stderr
        if r.returncode == 0:
            print(f"passes now   {a.name}")
            continue
        where = place(out)
        k = kind(out)
        if "libhdf5" in where:
            fn = where.split(" (")[0]
            print(f"libhdf5 {k:<8} {a.name}  in {fn}")
        else:
            ours += 1
            print(f"UAPA    {k:<8} {a.name}  in {where or '(no frame found)'}")
    sys.exit(1 if ours else 0)


if __name__ == "__main__":
    main()
