#!/usr/bin/env bash
# The SITL closed-loop harness, one command: the release daemon flying a real ArduCopter 4.5.5
# SITL (../shared/tools/ardupilot-sitl) through a GNSS outage, against the same flight without
# the daemon (stock EKF3, EKF3 drag fusion). Runs everything in its own loopback-only network
# namespace (unshare -n). Arguments go to closed_loop.py; e.g.
#   bash scripts/sitl/closed-loop.sh                       # case nominal: daemon, stock, drag
#   bash scripts/sitl/closed-loop.sh --case ci --check     # the short CI case
#   bash scripts/sitl/closed-loop.sh --list                # the named cases
#   bash scripts/sitl/closed-loop.sh --case ci --rerun     # + OUT/CASE/VARIANT/flight.rrd (Rerun)
# Exit 77 (skip) when ../shared's SITL or unshare -n is not available here.
set -euo pipefail
cd "$(dirname "$0")/../.."
SHARED=${QUADPOSNET_SHARED:-$(cd .. && pwd)/shared}
if [ "${1:-}" = "--list" ]; then
    python3 - <<'PY'
import sys
sys.path.insert(0, "scripts/sitl")
import closed_loop
for name, case in closed_loop.CASES.items():
    print(name.ljust(20), case["doc"])
PY
    exit 0
fi
if [ ! -x "$SHARED/tools/ardupilot-sitl/arducopter" ]; then
    echo "SKIP closed loop: no ArduCopter SITL at $SHARED/tools/ardupilot-sitl (set QUADPOSNET_SHARED)"
    exit 77
fi
if ! unshare -n true 2>/dev/null; then
    echo "SKIP closed loop: unshare -n is not permitted here (needs root or user namespaces)"
    exit 77
fi
# pymavlink and matplotlib, pinned, in the project's venv (target/pyenv)
PYENV=$(bash scripts/setup-test-deps.sh | tail -n 1)
export PATH="$PYENV/bin:$PATH"
# --rerun: the recording is written by `replay --rerun`, which needs the `rerun` feature
FEATURES=()
for a in "$@"; do
    if [ "$a" = "--rerun" ]; then
        FEATURES=(--features rerun)
    fi
done
if [ -z "${SKIP_BUILD:-}" ]; then
    cargo build --release --locked --bin quadposnet ${FEATURES[@]+"${FEATURES[@]}"}
fi
export QUADPOSNET_SHARED=$SHARED
exec unshare -n bash -c 'ip link set lo up && exec python3 scripts/sitl/closed_loop.py "$@"' closed-loop "$@"
