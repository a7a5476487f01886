#!/usr/bin/env bash
# Print the name (NAME of NAME.onnx) of the model the installers make default.onnx, chosen by
# metadata: a model whose sidecar says it was trained on ArduPilot's IMU stream
# (imu = "RAW_IMU", dataset = "tlog": the autopilot's own RAW_IMU in its tlogs), preferring the
# one named in MODELS_DIR/DEFAULT. Prints nothing when no model qualifies.
# usage: scripts/default-model.sh MODELS_DIR
set -euo pipefail
dir=${1:?usage: default-model.sh MODELS_DIR}
ardupilot_stream() { # NAME: its sidecar names ArduPilot's RAW_IMU stream in tlogs
    local toml="$dir/$1.toml"
    [ -f "$dir/$1.onnx" ] && [ -f "$toml" ] &&
        grep -qE '^imu = "RAW_IMU"' "$toml" && grep -qE '^dataset = "tlog"' "$toml"
}
if [ -f "$dir/DEFAULT" ]; then
    want=$(head -n 1 "$dir/DEFAULT" | tr -d '[:space:]')
    if [ -n "$want" ] && ardupilot_stream "$want"; then
        echo "$want"
        exit 0
    fi
    echo "default-model.sh: $dir/DEFAULT names '$want', which is not a RAW_IMU tlog model; choosing by metadata" >&2
fi
shopt -s nullglob
for m in "$dir"/*.onnx; do
    name=$(basename "$m" .onnx)
    [ "$name" != default ] || continue
    if ardupilot_stream "$name"; then
        echo "$name"
        exit 0
    fi
done
