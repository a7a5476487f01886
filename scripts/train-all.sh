#!/usr/bin/env bash
# Trains every committed model: {d2,d3,cf} × {sh,mh,quadnet} × seeds 0..2, into models/.
# Usage: scripts/train-all.sh [SEEDS="0 1 2"] [DATASETS="d2 d3 cf"] [ARCHS="sh mh quadnet"]
# Needs the shared data folder ($QUADPOSNET_SHARED/data, default ../shared/data).
# Runs niced (the machine is shared); logs one line per model to models/train-log.txt.
set -euo pipefail
cd "$(dirname "$0")/.."
SEEDS=${SEEDS:-"0 1 2"}
DATASETS=${DATASETS:-"d2 d3 cf"}
ARCHS=${ARCHS:-"sh mh quadnet"}
MAX_EPOCHS=${MAX_EPOCHS:-60}
PATIENCE=${PATIENCE:-10}
cargo build --release --features train --example models_cli
BIN=target/release/examples/models_cli
for seed in $SEEDS; do
  for ds in $DATASETS; do
    for arch in $ARCHS; do
      out="models/${ds}-${arch}-s${seed}.onnx"
      echo "== $(date -u +%H:%M:%S) training $out"
      nice -n 10 "$BIN" train --dataset "$ds" --arch "$arch" --seed "$seed" --out "$out" \
        --max-epochs "$MAX_EPOCHS" --patience "$PATIENCE" --quiet | tee -a models/train-log.txt
    done
  done
done
