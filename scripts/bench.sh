#!/usr/bin/env bash
# All benchmarks in one run: builds release, measures ours and each baseline in the same run
# (the machine may be shared, so only same-run ratios mean anything), and prints ONE Markdown
# table of ratios with the machine it ran on. About 8-10 min once built.
#
#   bash scripts/bench.sh                 # everything
#   ROUNDS=1 LIVE_SECONDS=20 bash scripts/bench.sh   # a quicker, noisier pass
#   PHASES="live" bash scripts/bench.sh       # some phases only (inference replay live), results
#                                             # kept in target/bench-results, table from all
#   SKIP_BUILD=1 ...                          # use what target/release already holds
#
# 1. inference: benches/inference.rs (tract, criterion) and scripts/bench_ort.py (onnxruntime,
#    pinned by scripts/setup-bench.sh), interleaved ROUNDS times, medians;
# 2. replay: benches/replay.rs (criterion) and scripts/bench_pymavlink.py parse on the same tlogs;
# 3+4. live: examples/bench_live.rs (fake FC on 127.0.0.1) against the release daemon with a
#    committed model, then against the pymavlink daemon baseline, LIVE_SECONDS each.
# Raw results: target/bench-results/; the table also goes to target/bench-results/table.md.
set -euo pipefail
cd "$(dirname "$0")/.."
RES=target/bench-results
VENV=${VENV:-target/bench-venv}
ROUNDS=${ROUNDS:-3}
LIVE_SECONDS=${LIVE_SECONDS:-60}
MODEL=${BENCH_MODEL:-models/d3-mh-s0.onnx}
PHASES=${PHASES:-inference replay live}
has() { [[ " $PHASES " == *" $1 "* ]]; }
# a criterion bench: through cargo, or with SKIP_BUILD the newest built executable directly
run_bench() {
  if [ -n "${SKIP_BUILD:-}" ]; then
    local exe
    exe=$(ls -t target/release/deps/"$1"-* 2>/dev/null | grep -v '\.d$' | head -1)
    "$exe" --bench
  else
    cargo bench --profile release --bench "$1"
  fi
}
if [ "$PHASES" = "inference replay live" ]; then rm -rf "$RES"; fi
mkdir -p "$RES"
log() { echo "[bench $(date -u +%H:%M:%S)] $*" >&2; }

# baselines (pip, pinned): onnxruntime + numpy via setup-bench.sh, pymavlink here
VENV=$VENV bash scripts/setup-bench.sh >&2
"$VENV/bin/pip" install --quiet --disable-pip-version-check "pymavlink==2.4.50" >&2
PY=$VENV/bin/python

cpu=$(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2- | sed 's/^ *//')
echo "$(nproc) cores, ${cpu:-unknown CPU}, $(rustc -V), $(uname -sr); phases [$PHASES] from $(date -u +%Y-%m-%dT%H:%MZ), load average $(cut -d' ' -f1-3 /proc/loadavg); git $(git rev-parse --short HEAD 2>/dev/null || echo '?')" >>"$RES/machine.txt"

# the criterion benches run with the release profile so they share its compiled dependencies
if [ -z "${SKIP_BUILD:-}" ]; then
  log "building release (daemon, live harness, benches)"
  cargo build --release --bin quadposnet --example bench_live >&2
  if has inference || has replay; then
    cargo bench --profile release --no-run --bench inference --bench replay >&2
  fi
fi

# 1. inference, interleaved rounds
if has inference; then
rm -f "$RES/inference_pairs.jsonl"
for r in $(seq 1 "$ROUNDS"); do
  log "inference round $r/$ROUNDS: tract (criterion)"
  run_bench inference >"$RES/inference_tract_$r.log" 2>&1
  log "inference round $r/$ROUNDS: onnxruntime"
  "$PY" scripts/bench_ort.py >"$RES/inference_ort_$r.md"
  "$PY" -c '
import json, sys
r = int(sys.argv[1])
for line in open(sys.argv[2]):
    c = [x.strip() for x in line.strip().strip("|").split("|")]
    if len(c) >= 7 and c[0] != "model" and not c[0].startswith("-"):
        try:
            print(json.dumps({"round": r, "model": c[0], "tract_us": float(c[1]), "ort_us": float(c[2]),
                              "max_abs_diff": float(c[4]), "tract_cpu_us": float(c[5]), "ort_cpu_us": float(c[6])}))
        except ValueError:
            pass
' "$r" "$RES/inference_ort_$r.md" >>"$RES/inference_pairs.jsonl"
done
fi

# 2. replay throughput: ours (criterion) then pymavlink on the same files
if has replay; then
log "replay: criterion (engine + model, decoder, bare framing)"
run_bench replay >"$RES/replay.log" 2>&1
mapfile -t TLOGS < <("$PY" -c 'import json; [print(v["path"]) for v in json.load(open("target/bench-replay/files.json")).values()]')
log "replay: pymavlink parse of ${#TLOGS[@]} tlogs"
"$PY" scripts/bench_pymavlink.py parse --repeats 3 "${TLOGS[@]}" >"$RES/pymavlink_parse.jsonl"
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
