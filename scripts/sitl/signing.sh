#!/usr/bin/env bash
# MAVLink 2 signing against the real ArduCopter 4.5.5 SITL (scripts/sitl/signing_probe.py), in its
# own loopback-only network namespace. usage: bash scripts/sitl/signing.sh [BINARY] [--seconds N]
# Exit 77 (skip) when ../shared's SITL or unshare -n is not available.
set -euo pipefail
cd "$(dirname "$0")/../.."
SHARED=${QUADPOSNET_SHARED:-$(cd .. && pwd)/shared}
BIN=${1:-target/release/quadposnet}
shift || true
[ -x "$SHARED/tools/ardupilot-sitl/arducopter" ] || { echo "SKIP signing: no SITL at $SHARED"; exit 77; }
unshare -n true 2>/dev/null || { echo "SKIP signing: unshare -n not permitted"; exit 77; }
PYENV=$(bash scripts/setup-test-deps.sh | tail -n 1)
export PATH="$PYENV/bin:$PATH"
BIN=$(realpath "$BIN")
exec unshare -n bash -c 'ip link set lo up && exec python3 scripts/sitl/signing_probe.py "$@"' \
    signing --binary "$BIN" --shared "$SHARED" "$@"
