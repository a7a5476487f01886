#!/usr/bin/env bash
# Trains every committed model: {d2,d3,cf} × {sh,mh,quadnet} × seeds 0..2, into models/.
# Usage: [SEEDS="0 1 2"] [DATASETS="d2 d3 cf"] [ARCHS="sh mh quadnet"] [JOBS=2] [BIN=...] scripts/train-all.sh
# Needs the shared data folder ($QUADPOSNET_SHARED/data, default ../shared/data).
# A model whose sidecar already has [metrics] is skipped (FORCE=1 retrains). JOBS workers share
# one queue (a lock directory per model). Runs niced; one summary line per model is appended
# to models/train-log.txt.
set -euo pipefail
cd "$(dirname "$0")/.."
SEEDS=${SEEDS:-"0 1 2"}
DATASETS=${DATASETS:-"d2 d3 cf"}
ARCHS=${ARCHS:-"sh mh quadnet"}
MAX_EPOCHS=${MAX_EPOCHS:-60}
PATIENCE=${PATIENCE:-10}
JOBS=${JOBS:-2}
FORCE=${FORCE:-0}
# FRAME=heading trains SH/MH on heading-frame Δp into models/<ds>-<arch>-heading-s<seed>.onnx.
FRAME=${FRAME:-ned}
# Issue 17 recipes: VARIANT is the name suffix after the frame (e.g. -cos, -aug, -cos-aug; see
# `quadposnet eval --arch`), TRAIN_ARGS the train flags that make it, e.g.
#   VARIANT=-cos TRAIN_ARGS="--lr-schedule cosine" MAX_EPOCHS=40 scripts/train-all.sh
VARIANT=${VARIANT:-}
TRAIN_ARGS=${TRAIN_ARGS:-}
# Run a private copy so rebuilding during a long run cannot swap the binary under us.
# BIN=path skips the build and trains with that binary (a copy made before, e.g. while the
# working tree has uncommitted changes that would rebuild and mark the sidecars -dirty).
if [ -z "${BIN:-}" ]; then
  nice -n 10 cargo build --release --locked --features train
  mkdir -p target/train-bin
  cp target/release/quadposnet "target/train-bin/quadposnet-$$"
  BIN="target/train-bin/quadposnet-$$"
fi
LOCKS=target/train-locks
mkdir -p "$LOCKS"
worker() {
  for seed in $SEEDS; do
    for ds in $DATASETS; do
      for arch in $ARCHS; do
        suffix=""
        if [ "$FRAME" = heading ]; then
          [ "$arch" = quadnet ] && continue
          suffix="-heading"
        fi
        name="${ds}-${arch}${suffix}${VARIANT}-s${seed}"
        out="models/${name}.onnx"
        if [ "$FORCE" != 1 ] && grep -qs '^\[metrics\]' "models/${name}.toml"; then continue; fi
        mkdir "$LOCKS/$name" 2>/dev/null || continue
        echo "== $(date -u +%H:%M:%S) worker $1 training $out"
        # shellcheck disable=SC2086 # TRAIN_ARGS is a list of flags
        nice -n 10 "$BIN" train --dataset "$ds" --arch "$arch" --seed "$seed" --out "$out" \
          --frame "$FRAME" --max-epochs "$MAX_EPOCHS" --patience "$PATIENCE" $TRAIN_ARGS --quiet \
          | grep -v '^TrainReport {' | tee -a models/train-log.txt
      done
    done
  done
}
for j in $(seq 1 "$JOBS"); do worker "$j" & done
wait
rm -rf "$LOCKS"
