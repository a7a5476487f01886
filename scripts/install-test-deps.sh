#!/usr/bin/env bash
# Install what the tlog/replay tests need beyond cargo: pymavlink (pinned), the independent judge.
set -euo pipefail
python3 -c 'import pymavlink' 2>/dev/null && exit 0
python3 -m pip install --quiet 'pymavlink==2.4.50'
