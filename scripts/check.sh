#!/usr/bin/env bash
# The project's test command (the README's and CI's): formatting, lints, engine purity, all tests.
set -euo pipefail
cd "$(dirname "$0")/.."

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
