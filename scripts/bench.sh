#!/usr/bin/env bash
# Inference benchmark: tract (criterion, benches/inference.rs) then onnxruntime (pip) on the
# same committed ONNX files in the same run; prints the ratio table.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup-bench.sh
cargo bench --bench inference
target/bench-venv/bin/python scripts/bench_ort.py
