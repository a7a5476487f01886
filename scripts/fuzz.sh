#!/usr/bin/env bash
# Fuzz the MAVLink frame decoder and the tlog decoder, each for a bounded time.
#
# Usage: scripts/fuzz.sh [SECONDS_PER_TARGET]   (default 60)
# Env:   FUZZ_SANITIZER=none|address (default none: the decoders are safe Rust, and no
#        sanitizer builds much faster); FUZZ_JOBS (default 1).
# Needs nightly-only rustc flags; with a stable toolchain RUSTC_BOOTSTRAP=1 allows them.
# Seeds: tests/data/*.tlog cut into 4 KiB pieces. Crashes land in fuzz/artifacts/<target>/.
set -euo pipefail
secs="${1:-60}"
sanitizer="${FUZZ_SANITIZER:-none}"
jobs="${FUZZ_JOBS:-1}"
cd "$(dirname "$0")/.."
command -v cargo-fuzz >/dev/null 2>&1 || cargo install cargo-fuzz --locked
export RUSTC_BOOTSTRAP=1
for t in frame_decoder tlog_decoder; do
    corpus="fuzz/corpus/$t"
    mkdir -p "$corpus"
    if [ -z "$(ls -A "$corpus")" ]; then
        for f in tests/data/*.tlog; do
            split -b 4096 -d -a 4 "$f" "$corpus/seed-$(basename "$f" .tlog)-"
        done
    fi
done
status=0
for t in frame_decoder tlog_decoder; do
    echo "== fuzzing $t for ${secs}s (sanitizer: $sanitizer)"
    par=()
    if [ "$jobs" -gt 1 ]; then par=(-jobs="$jobs" -workers="$jobs"); fi
    if ! cargo fuzz run --sanitizer "$sanitizer" "$t" "fuzz/corpus/$t" -- \
        -max_total_time="$secs" -max_len=16384 -print_final_stats=1 "${par[@]}"; then
        echo "!! $t found a failure: see fuzz/artifacts/$t/" >&2
        status=1
    fi
done
exit $status
