#!/usr/bin/env bash
# The systemd watchdog, shown with a real systemd (issue #15 item 1): the release daemon runs as
# a Type=notify service with the supervision settings of packaging/quadposnet.service
# (WatchdogSec, Restart, RestartSec, ...); it is stopped with SIGSTOP; systemd must find the
# watchdog silent, kill it and start it again, and the new daemon must say READY=1.
#
# systemd is not PID 1 in a container, so this runs systemd's own service manager as a user
# instance (`systemd --user`, the same binary and unit logic as PID 1) in a private mount
# namespace where /run/systemd/system exists (what systemd checks to believe it was booted with
# systemd). The unit's sandboxing and User= need the system instance and are left out; every
# key that decides supervision is copied from the packaged unit, not restated here.
#
# Usage: scripts/watchdog-systemd.sh [--bin PATH] [--out DIR]
#   --bin  daemon binary (default target/release/quadposnet, built unless SKIP_BUILD=1)
#   --out  results (default target/watchdog-systemd): result.txt, states.txt, daemon.log
# Exit: 0 shown; 1 failed; 77 cannot run here (no root, no unshare, no systemd), with the reason.
set -euo pipefail
cd "$(dirname "$0")/.."
bin=""
out=target/watchdog-systemd
while [ $# -gt 0 ]; do
    case "$1" in
        --bin) bin="$2"; shift 2 ;;
        --out) out="$2"; shift 2 ;;
        --inside) inside=1; shift ;;
        *) echo "watchdog-systemd.sh: unknown argument $1 (see the header)" >&2; exit 2 ;;
    esac
done
systemd_bin=/usr/lib/systemd/systemd
if [ -z "${inside:-}" ]; then
    [ -x "$systemd_bin" ] || { echo "watchdog-systemd: skipped: no $systemd_bin (Debian package systemd)"; exit 77; }
    command -v systemctl >/dev/null || { echo "watchdog-systemd: skipped: no systemctl"; exit 77; }
    [ "$(id -u)" = 0 ] || { echo "watchdog-systemd: skipped: needs root (a private mount namespace)"; exit 77; }
    unshare -m true 2>/dev/null || { echo "watchdog-systemd: skipped: unshare -m is not permitted here"; exit 77; }
    if [ -z "$bin" ]; then
        bin=target/release/quadposnet
        [ -n "${SKIP_BUILD:-}" ] || cargo build --release --locked --bin quadposnet
    fi
    rm -rf "$out"
    mkdir -p "$out"
    exec unshare -m --propagation private bash "$0" --inside --bin "$(realpath "$bin")" --out "$(realpath "$out")"
fi

# ---- inside the private mount namespace ----
mount -t tmpfs tmpfs /run/systemd 2>/dev/null || { mkdir -p /run/systemd && mount -t tmpfs tmpfs /run/systemd; }
mkdir -p /run/systemd/system
export XDG_RUNTIME_DIR="$out/run" HOME="$out/home"
mkdir -p "$XDG_RUNTIME_DIR" "$HOME/.config/systemd/user" "$out/tlogs"
chmod 700 "$XDG_RUNTIME_DIR"

# the unit: [Unit] start limits and every supervision key of [Service], from the packaged file
unit="$HOME/.config/systemd/user/quadposnet.service"
keys='Type|NotifyAccess|WatchdogSec|TimeoutStartSec|Restart|RestartSec|RestartPreventExitStatus|TimeoutStopSec'
{
    echo "[Unit]"
    echo "Description=quadposnet (watchdog check; supervision keys from packaging/quadposnet.service)"
    grep -E '^(StartLimitIntervalSec|StartLimitBurst)=' packaging/quadposnet.service
    echo "[Service]"
    grep -E "^($keys)=" packaging/quadposnet.service
    echo "ExecStart=$bin run --config $PWD/config/default.toml --link udpin:127.0.0.1:0 --record-dir $out/tlogs --log-level info"
    echo "Environment=NO_COLOR=1"
    echo "StandardOutput=append:$out/daemon.log"
    echo "StandardError=append:$out/daemon.log"
} >"$unit"
watchdog_s=$(sed -n 's/^WatchdogSec=\([0-9]*\)s$/\1/p' "$unit")
restart_s=$(sed -n 's/^RestartSec=\([0-9]*\)s$/\1/p' "$unit")
[ -n "$watchdog_s" ] && [ -n "$restart_s" ] || { echo "watchdog-systemd: WatchdogSec/RestartSec not in whole seconds in the unit" >&2; exit 1; }

"$systemd_bin" --user >"$out/systemd.log" 2>&1 &
manager=$!
trap 'kill "$manager" 2>/dev/null || true' EXIT
sctl() { systemctl --user "$@"; }
for _ in $(seq 50); do sctl is-system-running >/dev/null 2>&1 && break; [ "$(sctl is-system-running 2>/dev/null)" = degraded ] && break; sleep 0.1; done
sctl daemon-reload
prop() { sctl show -p "$1" --value quadposnet; }
fail() { echo "watchdog-systemd: FAILED: $*" | tee -a "$out/result.txt" >&2; tail -n 20 "$out/daemon.log" >&2; exit 1; }

# Type=notify: `start` returns once the daemon said READY=1
t0=$(date +%s.%N)
sctl start quadposnet || fail "the service did not start (see $out/daemon.log)"
t_ready=$(date +%s.%N)
[ "$(prop ActiveState)" = active ] || fail "not active after start: $(prop ActiveState)/$(prop SubState)"
pid1=$(prop MainPID)
[ "$(prop WatchdogUSec)" = "${watchdog_s}s" ] || echo "note: WatchdogUSec reads $(prop WatchdogUSec)"
# it must stay up while it pings: two watchdog periods
sleep $((2 * watchdog_s))
[ "$(prop MainPID)" = "$pid1" ] || fail "restarted while running normally (pid $pid1 -> $(prop MainPID))"
[ "$(prop NRestarts)" = 0 ] || fail "NRestarts $(prop NRestarts) before the stop"

kill -STOP "$pid1"
t_stop=$(date +%s.%N)
pid2=""
deadline=$((watchdog_s + restart_s + 10))
# the states systemd went through, each once, in order (e.g. running, stop-watchdog with
# Result=watchdog, auto-restart, running)
states=()
for _ in $(seq $((deadline * 20))); do
    # KEY=value lines (the order is systemd's own), values are single words
    eval "$(sctl show -p ActiveState -p SubState -p Result -p MainPID quadposnet | sed -n 's/^\([A-Za-z]*\)=\([a-z0-9-]*\)$/sd_\1=\2/p')"
    a=$sd_ActiveState sub=$sd_SubState res=$sd_Result p=$sd_MainPID
    now="$a/$sub Result=$res"
    [ ${#states[@]} -gt 0 ] && [ "${states[-1]}" = "$now" ] || states+=("$now")
    if [ "$p" != 0 ] && [ "$p" != "$pid1" ] && [ "$a" = active ] && [ "$sub" = running ]; then pid2=$p; break; fi
    sleep 0.05
done
t_back=$(date +%s.%N)
printf '  %s\n' "${states[@]}" >"$out/states.txt"
[ -n "$pid2" ] || fail "no restart within ${deadline} s of SIGSTOP: $(paste -sd';' "$out/states.txt")"
grep -q "Result=watchdog" "$out/states.txt" || fail "systemd never reported Result=watchdog: $(paste -sd';' "$out/states.txt")"
kill -0 "$pid1" 2>/dev/null && fail "the stopped daemon (pid $pid1) is still there"
restarts=$(prop NRestarts)
# the new daemon pings in turn: still the same process two periods later
sleep $((2 * watchdog_s))
[ "$(prop MainPID)" = "$pid2" ] || fail "the restarted daemon was restarted again ($pid2 -> $(prop MainPID))"
sctl stop quadposnet
[ "$(prop ActiveState)" = inactive ] || fail "not inactive after stop: $(prop ActiveState)"

awk -v a="$t0" -v b="$t_ready" -v s="$t_stop" -v c="$t_back" -v p1="$pid1" -v p2="$pid2" -v n="$restarts" \
    -v w="$watchdog_s" -v r="$restart_s" -v v="$("$systemd_bin" --version | head -n 1)" 'BEGIN {
    printf "watchdog-systemd: shown with %s\n", v;
    printf "  start -> READY=1 (active): %.2f s\n", b - a;
    printf "  SIGSTOP to pid %s -> restarted as pid %s and active again: %.2f s (WatchdogSec=%ss + RestartSec=%ss)\n", p1, p2, c - s, w, r;
    printf "  NRestarts %s; the restarted daemon kept pinging for %d s; stopped cleanly\n", n, 2 * w }' |
    tee "$out/result.txt"
echo "  unit states after SIGSTOP (ActiveState/SubState, Result):" | tee -a "$out/result.txt"
tee -a "$out/result.txt" <"$out/states.txt"
