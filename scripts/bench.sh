#!/usr/bin/env bash
# All benchmarks in one run: builds release, measures ours and each baseline in the same run
# (the machine may be shared, so only same-run ratios mean anything), and prints ONE Markdown
# table of ratios with the machine it ran on. About 11 min once built.
#
#   bash scripts/bench.sh                 # everything
#   ROUNDS=1 LIVE_SECONDS=20 bash scripts/bench.sh   # a quicker, noisier pass
#   PHASES="live" bash scripts/bench.sh       # some phases only (inference replay live), results
#                                             # kept in target/bench-results, table from all
#   SKIP_BUILD=1 ...                          # use what target/release already holds
#
# 1+2. inference and replay: scripts/bench_paired.py alternates our examples/bench_worker with
#    the baseline in its own long-lived process (onnxruntime pinned by scripts/setup-bench.sh;
#    pymavlink parsing the same tlogs), batch by batch in A-B-B-A order, ROUNDS rounds, medians
#    (a shared VM's core speed drifts 2x over minutes: only batches seconds apart compare).
#    `cargo bench` runs the same work under criterion (benches/inference.rs, benches/replay.rs)
#    for its own reports, without the baselines;
# 3+4. live: examples/bench_live.rs (fake FC on 127.0.0.1) against the release daemon with a
#    committed model, then against the pymavlink daemon baseline, LIVE_SECONDS each.
# Raw results: target/bench-results/; the table also goes to target/bench-results/table.md.
set -euo pipefail
cd "$(dirname "$0")/.."
RES=target/bench-results
VENV=${VENV:-target/bench-venv}
ROUNDS=${ROUNDS:-5}
LIVE_SECONDS=${LIVE_SECONDS:-60}
MODEL=${BENCH_MODEL:-models/d3-mh-s0.onnx}
PHASES=${PHASES:-inference replay live}
has() { [[ " $PHASES " == *" $1 "* ]]; }
if [ "$PHASES" = "inference replay live" ]; then rm -rf "$RES"; fi
mkdir -p "$RES"
log() { echo "[bench $(date -u +%H:%M:%S)] $*" >&2; }

# baselines (pip, pinned): onnxruntime + numpy via setup-bench.sh, pymavlink here
VENV=$VENV bash scripts/setup-bench.sh >&2
"$VENV/bin/pip" install --quiet --disable-pip-version-check "pymavlink==2.4.50" >&2
PY=$VENV/bin/python

cpu=$(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2- | sed 's/^ *//')
echo "$(nproc) cores, ${cpu:-unknown CPU}, $(rustc -V), $(uname -sr); phases [$PHASES] from $(date -u +%Y-%m-%dT%H:%MZ), load average $(cut -d' ' -f1-3 /proc/loadavg); git $(git rev-parse --short HEAD 2>/dev/null || echo '?')" >>"$RES/machine.txt"

if [ -z "${SKIP_BUILD:-}" ]; then
  log "building release (daemon, live harness, bench worker)"
  cargo build --release --bin quadposnet --example bench_live --example bench_worker >&2
fi

# 1. inference: tract vs onnxruntime, batch by batch (A-B-B-A), every committed seed-0 model
if has inference; then
log "inference: tract vs onnxruntime, $ROUNDS paired rounds"
"$PY" scripts/bench_paired.py inference --worker target/release/examples/bench_worker \
  --rounds "$ROUNDS" models/*-s0.onnx >"$RES/inference_pairs.jsonl"
fi

# 2. replay throughput: ours vs pymavlink parsing the same files, paired the same way
if has replay; then
TLOGS=(tests/data/*.tlog)
SHARED_SITL=${QUADPOSNET_SHARED:-../shared}/data/mavlink-logs/ardupilot-sitl
if [ -d "$SHARED_SITL" ]; then TLOGS+=("$SHARED_SITL"/*.tlog); else log "no $SHARED_SITL: fixtures only"; fi
log "replay: engine + model vs pymavlink on ${#TLOGS[@]} tlogs, $ROUNDS paired rounds"
"$PY" scripts/bench_paired.py replay --worker target/release/examples/bench_worker \
  --model "$MODEL" --rounds "$ROUNDS" "${TLOGS[@]}" >"$RES/replay_pairs.jsonl"
fi

# 3+4. live: latency, CPU, RSS (127.0.0.1 only)
if has live; then
log "live: our daemon, ${LIVE_SECONDS} s"
target/release/examples/bench_live --label ours --seconds "$LIVE_SECONDS" --log "$RES/live_ours.log" -- \
  target/release/quadposnet run --link 'udpin:127.0.0.1:{port}' --model "$MODEL" --no-record \
  >"$RES/live_ours.json"
log "live: pymavlink daemon baseline, ${LIVE_SECONDS} s"
target/release/examples/bench_live --label pymavlink --seconds "$LIVE_SECONDS" --log "$RES/live_pymavlink.log" -- \
  "$PY" scripts/bench_pymavlink.py daemon --listen '127.0.0.1:{port}' \
  >"$RES/live_pymavlink.json"
fi

echo "phases [$PHASES] ended $(date -u +%H:%MZ), load average $(cut -d' ' -f1-3 /proc/loadavg)" >>"$RES/machine.txt"
python3 scripts/bench_table.py "$RES" | tee "$RES/table.md"
echo
echo "Command: bash scripts/bench.sh (ROUNDS=$ROUNDS LIVE_SECONDS=$LIVE_SECONDS BENCH_MODEL=$MODEL); raw results in $RES/"
