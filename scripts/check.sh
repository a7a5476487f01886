#!/usr/bin/env bash
# The project's test command (the README's and CI's): formatting, lints, engine purity, all tests.
set -euo pipefail
cd "$(dirname "$0")/.."

# CI builds once from a clean clone: incremental caches would only take disk (several GB).
if [ -n "${CI:-}" ]; then export CARGO_INCREMENTAL=0; fi
disk() { echo "   (disk: $(df -h . | awk 'NR==2 {print $4 " free of " $2}'); target $(du -sh target 2>/dev/null | cut -f1))"; }

echo "== test dependencies (pymavlink, matplotlib) in target/pyenv"
# the judge tests run, never skip: the same here as in CI. The venv's python3 comes first on
# PATH, so every test and script that runs python3 gets the pinned packages.
PYENV=$(bash scripts/setup-test-deps.sh | tail -n 1)
export PATH="$PYENV/bin:$PATH" PYTHON="$PYENV/bin/python" QUADPOSNET_REQUIRE_PYMAVLINK=1

echo "== libfaketime (Debian package faketime) for the wall-clock-step test"
# the test steps the daemon's wall clock by ±120 s; it must run here exactly as in CI
if ! ls /usr/lib/*/faketime/libfaketimeMT.so.1 /usr/lib/faketime/libfaketimeMT.so.1 >/dev/null 2>&1; then
    SUDO=""
    [ "$(id -u)" = 0 ] || SUDO="sudo -n"
    export DEBIAN_FRONTEND=noninteractive
    $SUDO apt-get install -y -q faketime >/dev/null \
        || { $SUDO apt-get update -q >/dev/null && $SUDO apt-get install -y -q faketime >/dev/null; } \
        || { echo "cannot install the Debian package faketime (needs root): install it and re-run" >&2; exit 1; }
fi
export QUADPOSNET_REQUIRE_FAKETIME=1

echo "== cargo fmt --check"
cargo fmt --all -- --check

echo "== engine purity: the engine is its own crate (crates/engine)"
# Its Cargo.toml lists no async or I/O crate (so the compiler refuses tokio, mavlink, sockets
# from crates), and crates/engine/clippy.toml makes clippy refuse std's clocks, files, sockets,
# threads and environment (the workspace clippy below runs with -D warnings). Here: that the
# dependency list stays so.
engine_deps=$(cargo metadata --locked --format-version 1 --no-deps |
    python3 -c 'import json,sys; m=json.load(sys.stdin); print(" ".join(sorted(d["name"] for p in m["packages"] if p["name"]=="quadposnet-engine" for d in p["dependencies"] if d["kind"] is None)))')
if [ "$engine_deps" != "nalgebra serde" ]; then
    echo "crates/engine depends on: $engine_deps (allowed: nalgebra serde); the core must stay pure" >&2
    exit 1
fi

echo "== one clock (the wall clock is read only in src/io/clock.rs, once)"
if grep -rnE 'SystemTime|UNIX_EPOCH|chrono::(Utc|Local)::now' src/ crates/*/src/ | grep -v '^src/io/clock.rs:' | grep -v '^[^:]*:[0-9]*:\s*//'; then
    echo "the daemon decides on one monotonic clock (src/io/clock.rs): the lines above read the wall clock" >&2
    exit 1
fi

echo "== cargo clippy --workspace --all-targets -D warnings"
cargo clippy --workspace --all-targets --locked -- -D warnings

disk
echo "== cargo test"
cargo test --workspace --all-targets --locked

disk
echo "== training pipeline (feature train): tiny train -> ONNX export -> tract, burn/tract parity"
cargo clippy --locked --features train --lib --tests -- -D warnings
cargo test --locked --features train --test models_pipeline --test docs_commands

disk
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
if [ "$rc" = 0 ]; then
    echo "== MAVLink 2 signing against the real SITL (the release daemon, require_signing)"
    bash scripts/sitl/signing.sh target/release/quadposnet --out target/sitl/signing
fi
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

echo "== soak, 2 minutes: the release daemon against quadposnet sim (RSS, tlog count, VPE gaps)"
# scripts/soak.sh fails when a criterion fails; the 1 h figures are in docs/robustness.md
bash scripts/soak.sh --minutes 2 --out target/soak/ci

echo "== systemd watchdog: the release daemon as a Type=notify service of a real systemd, SIGSTOP, restarted"
set +e
SKIP_BUILD=1 bash scripts/watchdog-systemd.sh --out target/watchdog-systemd
rc=$?
set -e
case $rc in
    0) ;;
    77) echo "(watchdog check skipped: see the line above)" ;;
    *) echo "watchdog check failed (rc $rc): see target/watchdog-systemd/" >&2; exit "$rc" ;;
esac

disk
echo "== fuzz, 20 s per target (cargo-fuzz; skipped, with the reason, when it cannot be installed)"
# new inputs go to target/fuzz-new/, the committed corpus (fuzz/corpus/) is only read
if command -v cargo-fuzz >/dev/null 2>&1 || cargo install cargo-fuzz --locked; then
    bash scripts/fuzz.sh 20
else
    echo "(fuzz skipped: cargo install cargo-fuzz failed, see above)"
fi
