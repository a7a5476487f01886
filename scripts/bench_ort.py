#!/usr/bin/env python3
"""onnxruntime side of the inference benchmark (reference only, never a runtime dependency).

The probe window both sides feed a model: normalised channel c, sample k = sin(0.37*k + c)
(`ModelMeta::probe_window` in src/nn/meta.rs builds the same in SI units). Used by
scripts/bench_paired.py, which times onnxruntime against tract batch by batch.

  python3 scripts/bench_ort.py MODEL.onnx...   prints each model's onnxruntime output on it
"""
import pathlib
import sys
import tomllib

import numpy as np

CANON = ["acc_x_mps2", "acc_y_mps2", "acc_z_mps2", "gyro_x_rps", "gyro_y_rps", "gyro_z_rps"]


def fixed_inputs(meta):
    """The probe window as onnxruntime feeds ({input name: [1, channels, n] float32})."""
    n = meta["window"]
    k = np.arange(n, dtype=np.float32)
    norm = np.stack([np.sin(np.float32(0.37) * k + np.float32(c)) for c in range(6)]).astype(np.float32)
    feeds = {}
    for spec in meta["inputs"]:
        idx = [CANON.index(ch) for ch in spec["channels"]]
        feeds[spec["name"]] = norm[idx][None, :, :].astype(np.float32)
    return feeds


def main(paths):
    import onnxruntime as ort

    for onnx in paths:
        meta = tomllib.loads(pathlib.Path(onnx).with_suffix(".toml").read_text())
        sess = ort.InferenceSession(onnx, providers=["CPUExecutionProvider"])
        print(onnx, sess.run(None, fixed_inputs(meta))[0].ravel().tolist())
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
