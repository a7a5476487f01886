#!/usr/bin/env bash
# Installs the onnxruntime baseline for scripts/bench.sh into a venv (pip, pinned).
# onnxruntime is only a benchmark reference; the daemon never uses it.
set -euo pipefail
cd "$(dirname "$0")/.."
VENV=${VENV:-target/bench-venv}
if [ ! -x "$VENV/bin/python" ]; then
  python3 -m venv "$VENV" || { apt-get update && apt-get install -y python3-venv && python3 -m venv "$VENV"; }
fi
"$VENV/bin/pip" install --quiet "onnxruntime==1.32.0" "numpy==2.3.5"
"$VENV/bin/python" -c "import onnxruntime, numpy; print('onnxruntime', onnxruntime.__version__, 'numpy', numpy.__version__)"
