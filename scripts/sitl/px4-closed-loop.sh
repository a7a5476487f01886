#!/usr/bin/env bash
# The PX4 closed-loop harness, one command: the release daemon beside a real PX4 SITL (SIH,
# ../shared/tools/px4-sitl-sih) through a GNSS outage made by PX4's failure injection, against
# the same flight without the daemon and with main's daemon. Runs everything in its own
# loopback-only network namespace (unshare -n). Arguments go to px4_closed_loop.py; e.g.
#   bash scripts/sitl/px4-closed-loop.sh                          # variants none, main, px4
#   bash scripts/sitl/px4-closed-loop.sh --variants px4 --outage 60
# Variant "main" flies ../main/target/release/quadposnet (--main-binary to change it).
# Exit 77 (skip) when ../shared's PX4 SITL or unshare -n is not available here.
set -euo pipefail
cd "$(dirname "$0")/../.."
SHARED=${QUADPOSNET_SHARED:-$(cd .. && pwd)/shared}
if [ ! -x "$SHARED/tools/px4-sitl-sih/bin/px4" ]; then
    echo "SKIP px4 closed loop: no PX4 SITL at $SHARED/tools/px4-sitl-sih (set QUADPOSNET_SHARED)"
    exit 77
fi
if ! unshare -n true 2>/dev/null; then
    echo "SKIP px4 closed loop: unshare -n is not permitted here (needs root or user namespaces)"
    exit 77
fi
# pymavlink, pinned, in the project's venv (target/pyenv)
PYENV=${QPN_PYENV:-$(bash scripts/setup-test-deps.sh | tail -n 1)}
export PATH="$PYENV/bin:$PATH"
if [ -z "${SKIP_BUILD:-}" ]; then
    nice -n 10 cargo build --release --locked --bin quadposnet
fi
export QUADPOSNET_SHARED=$SHARED
# PX4 leaves its lock and client socket in /tmp; the namespace does not stop a second instance 0
exec unshare -n bash -c 'ip link set lo up && exec python3 scripts/sitl/px4_closed_loop.py "$@"' px4-closed-loop "$@"
