#!/usr/bin/env bash
# Cross-build quadposnet for the Raspberry Pi 4/5 (aarch64-unknown-linux-gnu) and smoke-test the
# aarch64 binary under qemu-user.
#
#   scripts/build-pi.sh                 install prerequisites (apt + rustup), build, smoke test
#   scripts/build-pi.sh --no-prereqs    assume the cross toolchain and qemu are already there
#   scripts/build-pi.sh --no-smoke      build only
#   scripts/build-pi.sh --smoke-only    smoke-test an existing build
#
# Prerequisites it installs (Debian/Ubuntu host; root or sudo):
#   apt:    gcc-aarch64-linux-gnu libc6-dev-arm64-cross qemu-user-static
#   rustup: target aarch64-unknown-linux-gnu
# The linker is set in .cargo/config.toml. The build runs under `nice -n 10` so it does not
# starve other work on the machine. Output: target/aarch64-unknown-linux-gnu/release/quadposnet
#
# Smoke test (each step is skipped, with a message, if the subcommand or its input does not exist):
#   --version; check-config with config/default.toml and packaging/config.pi.toml;
#   replay of every tests/data/*.tlog (outputs compared with the x86-64 golden .expected.jsonl);
#   `run` for ~3 s on UDP against a fake ArduCopter (pymavlink, if installed), stopped by SIGTERM;
#   model check of every models/*.onnx.
# Exit status: non-zero if the build or any smoke step that ran failed.
set -euo pipefail

TARGET=aarch64-unknown-linux-gnu
ROOT=$(cd "$(dirname "$0")/.." && pwd)
cd "$ROOT"

prereqs=1 build=1 smoke=1
for arg in "$@"; do
    case "$arg" in
        --no-prereqs) prereqs=0 ;;
        --no-smoke) smoke=0 ;;
        --smoke-only) prereqs=0 build=0 ;;
        -h | --help)
            awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0"
            exit 0
            ;;
        *)
            echo "build-pi.sh: unknown option '$arg' (try --help)" >&2
            exit 2
            ;;
    esac
done

say() { printf '== %s\n' "$*"; }
die() {
    printf 'build-pi.sh: %s\n' "$*" >&2
    exit 1
}

as_root() {
    if [ "$(id -u)" -eq 0 ]; then
        "$@"
    elif command -v sudo >/dev/null 2>&1; then
        sudo "$@"
    else
        die "need root (or sudo) to run: $*"
    fi
}

# ---------------------------------------------------------------------------- prerequisites
if [ "$prereqs" -eq 1 ]; then
    need_apt=()
    command -v aarch64-linux-gnu-gcc >/dev/null 2>&1 || need_apt+=(gcc-aarch64-linux-gnu)
    [ -e /usr/aarch64-linux-gnu/include/stdio.h ] || need_apt+=(libc6-dev-arm64-cross)
    command -v qemu-aarch64-static >/dev/null 2>&1 || need_apt+=(qemu-user-static)
    if [ "${#need_apt[@]}" -gt 0 ]; then
        command -v apt-get >/dev/null 2>&1 ||
            die "apt-get not found; install ${need_apt[*]} with your package manager"
        say "apt-get install ${need_apt[*]}"
        as_root apt-get update -qq
        as_root env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${need_apt[@]}"
    else
        say "cross toolchain and qemu already installed"
    fi
    command -v rustup >/dev/null 2>&1 || die "rustup not found (https://rustup.rs)"
    if ! rustup target list --installed | grep -qx "$TARGET"; then
        say "rustup target add $TARGET"
        rustup target add "$TARGET"
    fi
fi

BIN="target/$TARGET/release/quadposnet"

# ---------------------------------------------------------------------------- build
if [ "$build" -eq 1 ]; then
    command -v aarch64-linux-gnu-gcc >/dev/null 2>&1 ||
        die "aarch64-linux-gnu-gcc missing (run without --no-prereqs, or apt-get install gcc-aarch64-linux-gnu)"
    say "cargo build --release --locked --target $TARGET (nice -n 10)"
    start=$(date +%s)
    nice -n 10 cargo build --release --locked --target "$TARGET"
    secs=$(($(date +%s) - start))
    printf '== build wall time: %dm%02ds\n' $((secs / 60)) $((secs % 60))
fi

[ -x "$BIN" ] || die "$BIN not found; build it first"

# ---------------------------------------------------------------------------- what we built
bytes=$(stat -c %s "$BIN")
say "binary: $BIN"
awk -v b="$bytes" 'BEGIN { printf "   size: %d bytes (%.1f MiB)\n", b, b / 1048576 }'
if command -v aarch64-linux-gnu-readelf >/dev/null 2>&1; then
    machine=$(aarch64-linux-gnu-readelf -h "$BIN" | sed -n 's/^ *Machine: *//p')
    printf '   machine: %s\n' "$machine"
    [ "$machine" = "AArch64" ] || die "$BIN is not an AArch64 binary"
    if aarch64-linux-gnu-readelf -S "$BIN" | grep -q '\.symtab'; then
        echo "   stripped: NO (.symtab present; profile.release.strip should be true)"
    else
        echo "   stripped: yes"
    fi
    glibc=$(aarch64-linux-gnu-readelf -V "$BIN" | grep -o 'GLIBC_[0-9.]*' | sort -uV | tail -1)
    printf '   needs: %s or newer (Raspberry Pi OS bookworm has 2.36)\n' "$glibc"
fi

[ "$smoke" -eq 1 ] || exit 0

# ---------------------------------------------------------------------------- qemu smoke test
command -v qemu-aarch64-static >/dev/null 2>&1 ||
    die "qemu-aarch64-static missing (apt-get install qemu-user-static)"
QEMU=(qemu-aarch64-static -L /usr/aarch64-linux-gnu)
SMOKE_TMP=$(mktemp -d)
trap 'rm -rf "$SMOKE_TMP"' EXIT
passed=0 failed=0 skipped=0
declare -a SKIPPED=() FAILED=()

# run NAME CMD...: run the aarch64 binary under qemu, show the first lines, count the result.
run() {
    local name=$1
    shift
    local log="$SMOKE_TMP/out"
    if "${QEMU[@]}" "$BIN" "$@" >"$log" 2>&1; then
        printf '   PASS  %s\n' "$name"
        sed -n '1,6p' "$log" | sed 's/^/         | /'
        passed=$((passed + 1))
    else
        local rc=$?
        printf '   FAIL  %s (exit %d)\n' "$name" "$rc"
        sed -n '1,20p' "$log" | sed 's/^/         | /'
        failed=$((failed + 1))
        FAILED+=("$name")
    fi
}
skip() {
    printf '   SKIP  %s\n' "$1"
    skipped=$((skipped + 1))
    SKIPPED+=("$1")
}

# The subcommands this build has, from `--help` ("Commands:" section).
help=$("${QEMU[@]}" "$BIN" --help 2>&1) || die "the aarch64 binary does not run under qemu: $help"
subcommands=$(printf '%s\n' "$help" | awk '/^Commands:/{on=1; next} on && /^[^ ]/{on=0} on && NF {print $1}')
has() { printf '%s\n' "$subcommands" | grep -qx "$1"; }
say "qemu smoke test ($("${QEMU[@]}" --version | head -1))"
echo "   subcommands: $(printf '%s\n' "$subcommands" | grep -vx help | tr '\n' ' ')"

run "--version" --version

if has check-config; then
    run "check-config (config/default.toml)" --config config/default.toml check-config
    if [ -f packaging/config.pi.toml ]; then
        run "check-config (packaging/config.pi.toml)" --config packaging/config.pi.toml check-config
    fi
else
    skip "check-config: no such subcommand in this build"
fi

if has replay; then
    shopt -s nullglob
    tlogs=(tests/data/*.tlog)
    shopt -u nullglob
    if [ "${#tlogs[@]}" -eq 0 ]; then
        skip "replay: no tests/data/*.tlog fixture"
    fi
    replay_help=$("${QEMU[@]}" "$BIN" replay --help 2>&1 || true)
    extra=()
    if printf '%s\n' "$replay_help" | grep -q -- '--score-dir'; then
        extra+=(--score-dir "$SMOKE_TMP/score") # keep the checkout clean
    fi
    for t in "${tlogs[@]}"; do
        golden=${t%.tlog}.expected.jsonl
        if [ -f "$golden" ] && printf '%s\n' "$replay_help" | grep -q -- '--outputs'; then
            # The engine is deterministic: the aarch64 outputs must equal the x86-64 golden file.
            run "replay $t" --config config/default.toml replay "$t" "${extra[@]}" \
                --outputs "$SMOKE_TMP/outputs.jsonl"
            if [ -f "$SMOKE_TMP/outputs.jsonl" ] && cmp -s "$golden" "$SMOKE_TMP/outputs.jsonl"; then
                printf '   PASS  replay outputs identical to %s (%d lines)\n' "$golden" "$(wc -l <"$golden")"
                passed=$((passed + 1))
            else
                printf '   FAIL  replay outputs differ from %s\n' "$golden"
                diff "$golden" "$SMOKE_TMP/outputs.jsonl" 2>&1 | sed -n '1,6p' | sed 's/^/         | /'
                failed=$((failed + 1))
                FAILED+=("replay outputs of $t")
            fi
            rm -f "$SMOKE_TMP/outputs.jsonl"
        else
            run "replay $t" --config config/default.toml replay "$t" "${extra[@]}"
        fi
    done
else
    skip "replay: no such subcommand in this build (lands with the tlog work)"
fi

if has run; then
    # The live daemon under qemu for ~3 s on UDP; with pymavlink a fake ArduCopter sends HEARTBEAT
    # and RAW_IMU, and the daemon must detect it. SIGTERM must stop it cleanly.
    port=14597
    NO_COLOR=1 "${QEMU[@]}" "$BIN" --config config/default.toml run --link "udpin:127.0.0.1:$port" --no-record \
        >"$SMOKE_TMP/run.log" 2>&1 &
    qpid=$!
    want="live mode starting"
    if command -v python3 >/dev/null 2>&1 && python3 -c 'import pymavlink' 2>/dev/null; then
        want="vehicle connected: ArduPilot"
        sleep 1
        python3 - "$port" <<'PY' || true
import socket, sys, time
from pymavlink.dialects.v20 import ardupilotmega as m
mav = m.MAVLink(None, srcSystem=1, srcComponent=1)
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
t0, n = time.time(), 0
while time.time() - t0 < 2.0:
    us = int((time.time() - t0) * 1e6)
    s.sendto(mav.raw_imu_encode(us, 0, 0, -1000, 0, 0, 0, 0, 0, 0).pack(mav), ("127.0.0.1", int(sys.argv[1])))
    if n % 20 == 0:
        s.sendto(mav.heartbeat_encode(2, 3, 81, 0, 3).pack(mav), ("127.0.0.1", int(sys.argv[1])))
    n += 1
    time.sleep(0.01)
PY
    else
        sleep 3
    fi
    kill -TERM "$qpid" 2>/dev/null || true
    rc=0
    wait "$qpid" || rc=$?
    if grep -q "$want" "$SMOKE_TMP/run.log" && [ "$rc" -eq 0 ]; then
        printf '   PASS  run on udpin under qemu (%s; clean exit on SIGTERM)\n' "$want"
        passed=$((passed + 1))
    else
        printf '   FAIL  run on udpin under qemu (exit %d, wanted "%s")\n' "$rc" "$want"
        sed -n '1,12p' "$SMOKE_TMP/run.log" | sed 's/^/         | /'
        failed=$((failed + 1))
        FAILED+=("run under qemu")
    fi
else
    skip "run: no such subcommand in this build"
fi

if has model; then
    model_help=$("${QEMU[@]}" "$BIN" model --help 2>&1 || true)
    if printf '%s\n' "$model_help" | awk '/^Commands:/{on=1; next} on && /^[^ ]/{on=0} on && NF {print $1}' | grep -qx check; then
        shopt -s nullglob
        models=(models/*.onnx)
        shopt -u nullglob
        if [ "${#models[@]}" -eq 0 ]; then
            skip "model check: no models/*.onnx committed"
        fi
        for m in "${models[@]}"; do
            run "model check $m" --config config/default.toml model check "$m"
        done
    else
        skip "model check: 'model' has no 'check' subcommand in this build"
    fi
else
    skip "model check: no 'model' subcommand in this build (lands with the model work)"
fi

say "smoke: $passed passed, $failed failed, $skipped skipped"
for s in "${SKIPPED[@]}"; do echo "   skipped: $s"; done
for f in "${FAILED[@]}"; do echo "   failed:  $f"; done
[ "$failed" -eq 0 ]
