#!/usr/bin/env bash
# The issue-11 judge in one command: the 40 s-outage closed loop at several speeds, headings and
# nose modes (scripts/sitl/campaign.py, FLIGHTS), each flown with the daemon, stock EKF3 and EKF3
# drag fusion on the real ArduCopter 4.5.5 SITL, pooled into OUT/campaign.md against the issue's
# targets. About 11 min a flight. E.g.
#   bash scripts/sitl/campaign.sh                          # every flight, out/campaign
#   bash scripts/sitl/campaign.sh --only fixed-nose --out out/c1
#   bash scripts/sitl/campaign.sh --report-only            # pool what out/campaign holds
# Exit 0 when every flown flight met the targets, 1 when one did not, 77 when no SITL here.
set -euo pipefail
cd "$(dirname "$0")/../.."
build=1
for a in "$@"; do
    case "$a" in --report-only | --list) build= ;; esac
done
if [ -n "$build" ] && [ -z "${SKIP_BUILD:-}" ]; then
    cargo build --release --locked --bin quadposnet
fi
exec python3 scripts/sitl/campaign.py "$@"
