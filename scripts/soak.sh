#!/usr/bin/env bash
# Soak (issue #15 item 8): the release daemon against `quadposnet sim` on loopback UDP for N
# minutes, 200 Hz RAW_IMU and every stream the daemon asks for, a scripted GNSS outage every
# 3 minutes and a link drop every 5 minutes; then scripts/soak_judge.py (pymavlink) checks
#   - RSS flat after warm-up: max VmRSS after warm-up ≤ VmRSS at warm-up end + 1024 kB;
#   - every frame the simulator sent is in the tlog (pymavlink's count of received records =
#     the simulator's frames_sent, none dropped by the simulator's socket);
#   - no gap between two VISION_POSITION_ESTIMATEs over 100 ms outside the link drops (a drop
#     excuses the gaps that begin between its start and its end + 4 s: GNSS came back with
#     the link, and the daemon trusts it only after [gnss] recover_hold_ms = 3 s).
# Exits non-zero when a criterion fails. Results: OUT/summary.json (+ the logs, tlogs, RSS).
#
# Usage: scripts/soak.sh [--minutes N] [--out DIR] [--bin PATH] [--model FILE] [--warmup S]
#   --minutes  run length (default 2; fractions allowed)
#   --out      output directory (default target/soak/<minutes>m)
#   --bin      daemon binary (default target/release/quadposnet, built unless SKIP_BUILD=1)
#   --model    ONNX model (default models/$(cat models/DEFAULT).onnx)
#   --warmup   seconds excluded from the RSS criterion (default 30, or 300 from 20 minutes up)
# Env: PYTHON (a python3 with pymavlink; default python3).
set -euo pipefail
cd "$(dirname "$0")/.."
minutes=2
out=""
bin=""
model=""
warmup=""
while [ $# -gt 0 ]; do
    case "$1" in
        --minutes) minutes="$2"; shift 2 ;;
        --out) out="$2"; shift 2 ;;
        --bin) bin="$2"; shift 2 ;;
        --model) model="$2"; shift 2 ;;
        --warmup) warmup="$2"; shift 2 ;;
        *) echo "soak.sh: unknown argument $1 (see the header)" >&2; exit 2 ;;
    esac
done
py="${PYTHON:-python3}"
duration_s=$(awk -v m="$minutes" 'BEGIN { printf "%d", m * 60 }')
[ "$duration_s" -ge 60 ] || { echo "soak.sh: --minutes must be at least 1" >&2; exit 2; }
if [ -z "$warmup" ]; then
    warmup=30
    [ "$duration_s" -lt 1200 ] || warmup=300
fi
out="${out:-target/soak/${minutes}m}"
model="${model:-models/$(cat models/DEFAULT).onnx}"
if [ -z "$bin" ]; then
    bin=target/release/quadposnet
    if [ -z "${SKIP_BUILD:-}" ]; then
        cargo build --release --locked --bin quadposnet
    fi
fi
rm -rf "$out"
mkdir -p "$out/tlogs"

# the schedule, simulator time (s): outages of 30 s every 180 s from 40 s, drops of 5 s every
# 300 s from 90 s, each ending at least 10 s before the end
outages=() drops=()
for ((s = 40; s + 40 <= duration_s; s += 180)); do outages+=("$s..$((s + 30))"); done
for ((s = 90; s + 15 <= duration_s; s += 300)); do drops+=("$s..$((s + 5))"); done
sim_args=(--duration "$duration_s")
for o in "${outages[@]}"; do sim_args+=(--gps-outage "$o"); done
for d in "${drops[@]}"; do sim_args+=(--silence "$d"); done

port=$("$py" -c 'import socket; s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
cleanup() {
    for p in ${sampler:-} ${sim:-} ${daemon:-}; do kill "$p" 2>/dev/null || true; done
}
trap cleanup EXIT

# The daemon runs at the service's priority (packaging/quadposnet.service: Nice=-5), and the
# simulator, which stands in for the flight controller (its own processor on a vehicle), with it:
# on a shared machine, builds at the default priority then cannot stall either of them.
nice_n=$(sed -n 's/^Nice=//p' packaging/quadposnet.service | tail -n 1)
prio=()
if [ -n "$nice_n" ] && nice -n "$nice_n" true 2>/dev/null && [ "$(nice -n "$nice_n" nice)" -lt "$(nice)" ]; then
    prio=(nice -n "$nice_n")
    echo "soak: daemon and simulator at the unit's Nice=$nice_n"
else
    echo "soak: cannot raise the priority to the unit's Nice=${nice_n:-?} (needs root): both run at niceness $(nice)"
fi
"${prio[@]}" "$bin" --log-level info run --link "udpin:127.0.0.1:$port" --imu-rate-hz 200 \
    --record-dir "$out/tlogs" --model "$model" >"$out/daemon.log" 2>&1 &
daemon=$!
# the daemon owns the port once it can no longer be bound
for _ in $(seq 100); do
    if ! "$py" -c "import socket,sys; s=socket.socket(socket.AF_INET, socket.SOCK_DGRAM); s.bind(('127.0.0.1', $port))" 2>/dev/null; then
        break
    fi
    kill -0 "$daemon" 2>/dev/null || { cat "$out/daemon.log" >&2; echo "soak.sh: the daemon exited" >&2; exit 1; }
    sleep 0.1
done

# VmRSS once a second, with seconds since the simulator started
date +%s.%N >"$out/sim_start"
(
    t0=$(cat "$out/sim_start")
    while kill -0 "$daemon" 2>/dev/null; do
        rss=$(awk '/^VmRSS:/ { print $2 }' "/proc/$daemon/status" 2>/dev/null || true)
        [ -z "$rss" ] || echo "$(awk -v a="$(date +%s.%N)" -v b="$t0" 'BEGIN { printf "%.1f", a - b }') $rss"
        sleep 1
    done
) >"$out/rss.txt" &
sampler=$!

echo "soak: ${minutes} min, daemon pid $daemon on udpin:127.0.0.1:$port, outages ${outages[*]}, link drops ${drops[*]}"
"${prio[@]}" "$bin" sim --udp-out "127.0.0.1:$port" "${sim_args[@]}" >"$out/sim.log" 2>&1 &
sim=$!
wait "$sim" || { tail -n 5 "$out/sim.log" >&2; echo "soak.sh: the simulator failed" >&2; exit 1; }
sim=""
sleep 1
kill -TERM "$daemon"
rc=0
wait "$daemon" || rc=$?
daemon=""
wait "$sampler" 2>/dev/null || true
sampler=""
[ "$rc" = 0 ] || { tail -n 5 "$out/daemon.log" >&2; echo "soak.sh: the daemon exited with $rc" >&2; exit 1; }

"$py" scripts/soak_judge.py --dir "$out" --warmup "$warmup" --duration "$duration_s" \
    --drops "${drops[*]}" --outages "${outages[*]}"
