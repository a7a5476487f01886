#!/usr/bin/env bash
# Install what the integration tests need beyond cargo: pymavlink (the independent judge).
# The pty serial test needs no external tool (it uses openpty through tokio-serial).
# Usage: scripts/setup-test-deps.sh      (CI: then export QUADPOSNET_REQUIRE_PYMAVLINK=1 so a
# missing pymavlink fails the pymavlink tests instead of skipping them)
set -euo pipefail
PYTHON="${PYTHON:-python3}"
PYMAVLINK_VERSION="2.4.50"
if "$PYTHON" -c "import pymavlink, sys; sys.exit(0 if pymavlink.__version__ == '$PYMAVLINK_VERSION' else 1)" 2>/dev/null; then
    echo "pymavlink $PYMAVLINK_VERSION already installed"
    exit 0
fi
"$PYTHON" -m pip install --quiet "pymavlink==$PYMAVLINK_VERSION" \
    || "$PYTHON" -m pip install --quiet --break-system-packages "pymavlink==$PYMAVLINK_VERSION"
"$PYTHON" -c "import pymavlink; print('pymavlink', pymavlink.__version__)"
