#!/usr/bin/env bash
# The SITL training-flight corpus, one command: flies the documented grid of scripts/sitl/corpus.py
# on a real ArduCopter 4.5.5 SITL (../shared/tools/ardupilot-sitl) and records one tlog per
# flight under out/corpus/ (gitignored); the manifest (grid, seeds, sha256) goes to
# data/sitl-corpus/manifest.json. Runs everything in its own loopback-only network namespace
# (unshare -n). Arguments go to corpus.py; e.g.
#   bash scripts/sitl/corpus.sh --list                  # the grid and the estimated host time
#   bash scripts/sitl/corpus.sh                         # fly all of it (about half an hour)
#   bash scripts/sitl/corpus.sh --only stick- --limit 2 # a subset
# Builds nothing: give --binary (default target/release/quadposnet) for the `fly --dry-run`
# plans. Exit 77 (skip) when ../shared's SITL or unshare -n is not available here.
set -euo pipefail
cd "$(dirname "$0")/../.."
SHARED=${QUADPOSNET_SHARED:-$(cd .. && pwd)/shared}
export QUADPOSNET_SHARED=$SHARED
for a in "$@"; do
    case "$a" in --list|--train-args|--check-tlog|-h|--help)
        exec python3 scripts/sitl/corpus.py "$@";;
    esac
done
if [ ! -x "$SHARED/tools/ardupilot-sitl/arducopter" ]; then
    echo "SKIP corpus: no ArduCopter SITL at $SHARED/tools/ardupilot-sitl (set QUADPOSNET_SHARED)"
    exit 77
fi
if ! unshare -n true 2>/dev/null; then
    echo "SKIP corpus: unshare -n is not permitted here (needs root or user namespaces)"
    exit 77
fi
# pymavlink and matplotlib, pinned, in the project's venv (target/pyenv)
PYENV=$(bash scripts/setup-test-deps.sh | tail -n 1)
export PATH="$PYENV/bin:$PATH"
exec unshare -n bash -c 'ip link set lo up && exec python3 scripts/sitl/corpus.py "$@"' corpus "$@"
