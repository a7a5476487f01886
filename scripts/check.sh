#!/usr/bin/env bash
# The project's test command (the README's and CI's): formatting, lints, engine purity, all tests.
set -euo pipefail
cd "$(dirname "$0")/.."

echo "== test dependencies (pymavlink, matplotlib) in target/pyenv"
# the judge tests run, never skip: the same here as in CI. The venv's python3 comes first on
# PATH, so every test and script that runs python3 gets the pinned packages.
PYENV=$(bash scripts/setup-test-deps.sh | tail -n 1)
export PATH="$PYENV/bin:$PATH" PYTHON="$PYENV/bin/python" QUADPOSNET_REQUIRE_PYMAVLINK=1

echo "== cargo fmt --check"
cargo fmt --all -- --check

echo "== engine purity (no tokio, sockets, files or clocks in src/engine/)"
if grep -rnE '^\s*(use|extern crate) .*(tokio|mavlink)|std::net|std::fs|Instant::|SystemTime|std::thread|tokio::' src/engine/ | grep -v '^[^:]*:[0-9]*:\s*//'; then
    echo "src/engine/ must stay pure: the lines above break the rule" >&2
    exit 1
fi

echo "== cargo clippy --all-targets -D warnings"
cargo clippy --all-targets --locked -- -D warnings

echo "== cargo test"
cargo test --all-targets --locked

echo "== training pipeline (feature train): tiny train -> ONNX export -> tract, burn/tract parity"
cargo clippy --locked --features train --lib --tests -- -D warnings
cargo test --locked --features train --test models_pipeline

echo "== SITL closed loop: the release daemon flying a real ArduCopter 4.5.5 SITL (needs ../shared)"
# The short case (15 s outage at speed-up 4) everywhere; on a developer machine (CI unset) also
# the nominal 40 s outage. Skipped, with the reason, where ../shared's SITL or unshare -n is missing.
set +e
bash scripts/sitl/closed-loop.sh --case ci --check --out target/sitl
rc=$?
set -e
case $rc in
    0) ;;
    77) echo "(closed loop skipped: see the line above)" ;;
    *) echo "closed loop failed (rc $rc): see target/sitl/ci/" >&2; exit "$rc" ;;
esac
if [ "$rc" = 0 ] && [ -z "${CI:-}" ]; then
    SKIP_BUILD=1 bash scripts/sitl/closed-loop.sh --case nominal --variants daemon --speedup 4 \
        --check --out target/sitl
fi

echo "== PX4 SITL (SIH): the release daemon beside a real PX4 through a GNSS cut (needs ../shared)"
# EKF2 must fuse no EV while GNSS is good, EV within 2.5 s of the cut, none after the return,
# and keep AUTO.LOITER (about 1.5 min). Skipped, with the reason, where PX4 SITL is missing.
set +e
bash scripts/sitl/px4-closed-loop.sh --variants px4 --outage 8 --check --out target/px4-sitl
rc=$?
set -e
case $rc in
    0) ;;
    77) echo "(px4 closed loop skipped: see the line above)" ;;
    *) echo "px4 closed loop failed (rc $rc): see target/px4-sitl/" >&2; exit "$rc" ;;
esac
