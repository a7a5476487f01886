#!/usr/bin/env bash
# Reproduces the committed table: evaluates all committed models (tract, release build) on the
# test split, writes models/results.md and SVG plots to models/plots/, then runs the full
# reproduction test. Needs the shared data ($QUADPOSNET_SHARED/data, default ../shared/data).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --example models_cli
target/release/examples/models_cli eval --dataset d2,d3,cf --arch quadnet,sh,mh --seeds 3 \
  --out models/plots
cp models/plots/results.md models/results.md
cargo test --release --test models_shared -- --include-ignored
