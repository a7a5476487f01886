#!/usr/bin/env bash
# Installs what the test suite needs beyond cargo, into a venv of the project's own
# (target/pyenv, pinned): the independent MAVLink judge (pymavlink) and matplotlib for the SITL
# closed-loop harness's plots. Idempotent; scripts/check.sh runs it itself, so nothing needs
# installing by hand but Rust and python3 with its venv module (Debian/Ubuntu: python3-venv;
# installed here with apt-get when missing and run as root).
# Prints the venv's directory on its last line. The pty serial test needs no external tool.
set -euo pipefail
cd "$(dirname "$0")/.."
VENV=${QUADPOSNET_PYENV:-$PWD/target/pyenv}
PY=${PYTHON_FOR_VENV:-python3}
have() {
    [ -x "$VENV/bin/python" ] && "$VENV/bin/python" -c '
import sys, pymavlink, matplotlib
sys.exit(0 if (pymavlink.__version__, matplotlib.__version__) == ("2.4.50", "3.9.2") else 1)' \
        2>/dev/null
}
if ! have; then
    if ! [ -x "$VENV/bin/python" ]; then
        mkdir -p "$(dirname "$VENV")"
        if ! "$PY" -m venv "$VENV" >/dev/null 2>&1; then
            rm -rf "$VENV"
            if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
                echo "python3 has no venv module: installing python3-venv (apt-get)" >&2
                apt-get update -qq && apt-get install -y -qq python3-venv >/dev/null
                "$PY" -m venv "$VENV"
            else
                echo "error: '$PY -m venv' failed: install python3-venv (Debian/Ubuntu) and re-run" >&2
                exit 1
            fi
        fi
    fi
    echo "installing the pinned test dependencies into $VENV (pip, PyPI)" >&2
    "$VENV/bin/python" -m pip install --disable-pip-version-check -q \
        "pymavlink==2.4.50" "matplotlib==3.9.2"
    have || { echo "error: $VENV lacks pymavlink 2.4.50 / matplotlib 3.9.2 after pip" >&2; exit 1; }
fi
"$VENV/bin/python" -c 'import pymavlink; print("pymavlink", pymavlink.__version__)' >&2
echo "$VENV"
