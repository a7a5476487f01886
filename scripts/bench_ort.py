#!/usr/bin/env python3
"""onnxruntime side of the inference benchmark (reference only, never a runtime dependency).

Runs every committed seed-0 model (models/*-s0.onnx) under onnxruntime at batch 1 on one
thread, with the same fixed input as benches/inference.rs (normalised channel c, sample k =
sin(0.37*k + c)), checks the output against tract's (target/bench-inference/tract.json), reads
tract's criterion median (target/criterion/tract/<model>/new/estimates.json) and CPU time
(target/bench-inference/tract_cpu.json), and prints a Markdown table with the ratios (wall and
CPU time: on a shared machine CPU time leaves out waiting for a core). Run through scripts/bench.sh.
"""
import json
import pathlib
import statistics
import sys
import time
import tomllib

import numpy as np
import onnxruntime as ort

ROOT = pathlib.Path(__file__).resolve().parent.parent
CANON = ["acc_x_mps2", "acc_y_mps2", "acc_z_mps2", "gyro_x_rps", "gyro_y_rps", "gyro_z_rps"]


def fixed_inputs(meta):
    n = meta["window"]
    k = np.arange(n, dtype=np.float32)
    norm = np.stack([np.sin(np.float32(0.37) * k + np.float32(c)) for c in range(6)]).astype(np.float32)
    feeds = {}
    for spec in meta["inputs"]:
        idx = [CANON.index(ch) for ch in spec["channels"]]
        feeds[spec["name"]] = norm[idx][None, :, :].astype(np.float32)
    return feeds


def main():
    tract_out = {}
    p = ROOT / "target/bench-inference/tract.json"
    if p.exists():
        tract_out = json.loads(p.read_text())
    tract_cpu = {}
    p = ROOT / "target/bench-inference/tract_cpu.json"
    if p.exists():
        tract_cpu = json.loads(p.read_text())
    rows = []
    for onnx in sorted((ROOT / "models").glob("*-s0.onnx")):
        name = onnx.stem
        meta = tomllib.loads(onnx.with_suffix(".toml").read_text())
        so = ort.SessionOptions()
        so.intra_op_num_threads = 1
        so.inter_op_num_threads = 1
        sess = ort.InferenceSession(str(onnx), so, providers=["CPUExecutionProvider"])
        feeds = fixed_inputs(meta)
        y = sess.run(None, feeds)[0].ravel()
        for _ in range(300):
            sess.run(None, feeds)
        ts, cs = [], []
        for _ in range(30):
            t0, c0 = time.perf_counter_ns(), time.process_time_ns()
            for _ in range(100):
                sess.run(None, feeds)
            ts.append((time.perf_counter_ns() - t0) / 100)
            cs.append((time.process_time_ns() - c0) / 100)
        ort_us = statistics.median(ts) / 1000.0
        ort_cpu_us = statistics.median(cs) / 1000.0
        diff = float("nan")
        if name in tract_out:
            diff = float(np.max(np.abs(np.array(tract_out[name], dtype=np.float32) - y)))
        # criterion 0.7 names the folder of bench_function("tract/<model>") tract_<model>
        tract_us = float("nan")
        for est in (ROOT / f"target/criterion/tract_{name}/new/estimates.json",
                    ROOT / f"target/criterion/tract/{name}/new/estimates.json"):
            if est.exists():
                tract_us = json.loads(est.read_text())["median"]["point_estimate"] / 1000.0
                break
        tract_cpu_us = float(tract_cpu.get(name, {}).get("cpu_us", float("nan")))
        rows.append((name, tract_us, ort_us, tract_us / ort_us, diff, tract_cpu_us, ort_cpu_us))
    print(f"onnxruntime {ort.__version__}, 1 thread, batch 1, median of 30 batches of 100 runs; tract: criterion median;"
          " CPU = process CPU time (ort) / thread CPU time (tract) per run")
    print()
    print("| model | tract [µs] | onnxruntime [µs] | tract / ort | max |Δ output| | tract CPU [µs] | ort CPU [µs] | CPU tract / ort |")
    print("|---|---|---|---|---|---|---|---|")
    for name, t, o, r, d, tc, oc in rows:
        print(f"| {name} | {t:.1f} | {o:.1f} | {r:.2f} | {d:.1e} | {tc:.1f} | {oc:.1f} | {tc / oc:.2f} |")
    if not rows:
        print("no models/*-s0.onnx found", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
