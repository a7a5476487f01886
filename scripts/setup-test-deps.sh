#!/usr/bin/env bash
# Installs what the test suite needs beyond cargo: the independent MAVLink judge (pymavlink) and
# matplotlib for the SITL closed-loop harness's plots.
# Idempotent; run by .ci/run and by a developer once after cloning.
# The pty serial test needs no external tool (openpty through tokio-serial), so no apt line.
# Tests that need pymavlink print "SKIP ..." when it is missing; with
# QUADPOSNET_REQUIRE_PYMAVLINK=1 (set it in CI) they fail instead.
set -euo pipefail
PY=${PYTHON:-python3}
if ! "$PY" -c 'import pymavlink, sys; sys.exit(0 if pymavlink.__version__ == "2.4.50" else 1)' 2>/dev/null; then
    "$PY" -m pip install --disable-pip-version-check -q "pymavlink==2.4.50" \
        || "$PY" -m pip install --disable-pip-version-check -q --break-system-packages "pymavlink==2.4.50"
fi
# matplotlib: the SITL closed-loop harness's plots (scripts/sitl/closed_loop.py)
if ! "$PY" -c 'import matplotlib, sys; sys.exit(0 if matplotlib.__version__ == "3.9.2" else 1)' 2>/dev/null; then
    "$PY" -m pip install --disable-pip-version-check -q "matplotlib==3.9.2" \
        || "$PY" -m pip install --disable-pip-version-check -q --break-system-packages "matplotlib==3.9.2"
fi
"$PY" -c 'import pymavlink; print("pymavlink", pymavlink.__version__)'
