#!/usr/bin/env bash
# Reproduces the committed table: evaluates all committed models (tract, release build) on the
# test split, writes models/results.md and SVG plots to models/plots/, then runs the full
# reproduction test. Needs the shared data ($QUADPOSNET_SHARED/data, default ../shared/data).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release
target/release/quadposnet eval --dataset d2,d3,cf --arch quadnet,sh,mh --seeds 3 \
  --out models/plots
mv models/plots/results.md models/results.md
# PNG copies of the SVG plots, when librsvg's converter is installed (apt-get install librsvg2-bin).
if command -v rsvg-convert >/dev/null; then
  for f in models/plots/*.svg; do rsvg-convert -w 900 "$f" -o "${f%.svg}.png"; done
else
  echo "rsvg-convert not found (apt-get install librsvg2-bin): SVG plots only"
fi
cargo test --release --test models models_shared:: -- --include-ignored
