#!/usr/bin/env python3
"""Paired, interleaved benchmarks for scripts/bench.sh: ours against a baseline, batch by batch.

The machine is a shared VM: the speed of a core drifts (measured here: onnxruntime's time for
one model went 1183 -> 548 -> 508 us per run over three rounds minutes apart). A ratio is only
meaningful between batches measured seconds apart, so both sides stay loaded in long-lived
processes and alternate: ours (examples/bench_worker, a Rust process driven over stdin/stdout)
and the baseline (onnxruntime or pymavlink, in this process), in A-B-B-A order per round so a
linear drift cancels. Every timing is CPU time (ours: the worker thread's; Python:
process_time) beside wall time; the ratio of a round is sum(ours) / sum(baseline) over its
ABBA block, and the reported ratio is the median over rounds.

  inference --worker EXE [--rounds R] [--runs N] MODEL.onnx...
      tract (TractRegressor::run_raw) vs onnxruntime (1 intra-op and 1 inter-op thread, CPU
      provider, batch 1) on the same probe window, N runs per batch; checks both compute the same
      output. One JSON line per model and round.
  replay --worker EXE --model MODEL.onnx [--rounds R] TLOG...
      replay through the engine with the model (and, once per round, the tlog decoder with and
      without MAVLink decoding) vs pymavlink parsing the same file
      (mavutil.mavlink_connection(path, robust_parsing=True), recv_msg until the end). Ours is
      repeated to take about as long as one pymavlink parse. One JSON line per file and round.
"""

import argparse
import json
import os
import pathlib
import subprocess
import sys
import time

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))


class Worker:
    """examples/bench_worker, one command per line."""

    def __init__(self, exe):
        self.p = subprocess.Popen([exe], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)

    def __call__(self, *words):
        self.p.stdin.write(" ".join(str(w) for w in words) + "\n")
        self.p.stdin.flush()
        line = self.p.stdout.readline()
        if not line:
            raise RuntimeError(f"bench_worker ended on {words}")
        r = json.loads(line)
        if "error" in r:
            raise RuntimeError(f"bench_worker: {r['error']}")
        return r

    def close(self):
        try:
            self.p.stdin.write("quit\n")
            self.p.stdin.close()
        except OSError:
            pass
        self.p.wait(timeout=30)


def abba(ours, theirs):
    """One A-B-B-A block: (ours wall, ours cpu, theirs wall, theirs cpu), seconds, summed."""
    a1, b1, b2, a2 = ours(), theirs(), theirs(), ours()
    return (a1[0] + a2[0], a1[1] + a2[1], b1[0] + b2[0], b1[1] + b2[1])


def cmd_inference(args):
    import numpy as np
    import onnxruntime as ort
    import tomllib

    from bench_ort import fixed_inputs

    w = Worker(args.worker)
    sessions = {}
    for onnx in args.models:
        meta = tomllib.loads(pathlib.Path(onnx).with_suffix(".toml").read_text())
        so = ort.SessionOptions()
        so.intra_op_num_threads = 1
        so.inter_op_num_threads = 1
        sess = ort.InferenceSession(onnx, so, providers=["CPUExecutionProvider"])
        feeds = fixed_inputs(meta)
        y = sess.run(None, feeds)[0].ravel()
        for _ in range(100):
            sess.run(None, feeds)
        t = w("infer", onnx, 1)  # loads and warms up tract's plan
        diff = float(np.max(np.abs(np.array(t["out"], dtype=np.float32) - y)))
        sessions[onnx] = (sess, feeds, diff)
    n = args.runs
    for r in range(1, args.rounds + 1):
        for onnx, (sess, feeds, diff) in sessions.items():
            def ours():
                t = w("infer", onnx, n)
                return t["wall_ns"] * 1e-9, t["cpu_ns"] * 1e-9

            def theirs():
                t0, c0 = time.perf_counter(), time.process_time()
                for _ in range(n):
                    sess.run(None, feeds)
                return time.perf_counter() - t0, time.process_time() - c0

            ow, oc, tw, tc = abba(ours, theirs)
            k = 1e6 / (2 * n)  # seconds per 2n runs -> us per run
            print(json.dumps({"round": r, "model": pathlib.Path(onnx).stem,
                              "tract_us": ow * k, "ort_us": tw * k,
                              "tract_cpu_us": oc * k, "ort_cpu_us": tc * k,
                              "max_abs_diff": diff, "runs_per_batch": n}), flush=True)
    w.close()
    print(f"onnxruntime {ort.__version__}", file=sys.stderr)
    return 0


def cmd_replay(args):
    from bench_pymavlink import parse_once

    w = Worker(args.worker)
    reps_of = {}
    for r in range(1, args.rounds + 1):
        for tlog in args.tlogs:
            good = [0]

            def theirs():
                g, _bad, dt, dc = parse_once(tlog)
                good[0] = g
                return dt, dc

            # ours, repeated to last about as long as one pymavlink parse: sized once per file
            # by an untimed probe of each side
            if tlog not in reps_of:
                probe = w("replay", tlog, args.model)
                guess = theirs()
                reps_of[tlog] = max(1, min(50, round(guess[1] / max(probe["cpu_ns"] * 1e-9, 1e-6))))
            reps = reps_of[tlog]

            def ours(reps=reps):
                wall = cpu = 0.0
                for _ in range(reps):
                    t = w("replay", tlog, args.model)
                    wall += t["wall_ns"] * 1e-9
                    cpu += t["cpu_ns"] * 1e-9
                return wall / reps, cpu / reps

            ow, oc, tw, tc = abba(ours, theirs)
            levels = {}
            for level in ("decode", "frames"):
                t = [w(level, tlog) for _ in range(reps)]
                levels[level] = (sum(x["wall_ns"] for x in t) * 1e-9 / reps,
                                 sum(x["cpu_ns"] for x in t) * 1e-9 / reps, t[0]["records"])
            print(json.dumps({
                "round": r, "name": os.path.splitext(os.path.basename(tlog))[0], "file": tlog,
                "bytes": os.path.getsize(tlog), "records": levels["frames"][2],
                "messages": good[0], "reps": reps,
                "engine_wall_s": ow / 2, "engine_cpu_s": oc / 2,
                "py_wall_s": tw / 2, "py_cpu_s": tc / 2,
                "decode_wall_s": levels["decode"][0], "decode_cpu_s": levels["decode"][1],
                "frames_wall_s": levels["frames"][0], "frames_cpu_s": levels["frames"][1],
            }), flush=True)
    w.close()
    return 0


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    a = sub.add_parser("inference")
    a.add_argument("--worker", required=True)
    a.add_argument("--rounds", type=int, default=7)
    a.add_argument("--runs", type=int, default=200)
    a.add_argument("models", nargs="+")
    b = sub.add_parser("replay")
    b.add_argument("--worker", required=True)
    b.add_argument("--model", required=True)
    b.add_argument("--rounds", type=int, default=5)
    b.add_argument("tlogs", nargs="+")
    args = ap.parse_args()
    return cmd_inference(args) if args.cmd == "inference" else cmd_replay(args)


if __name__ == "__main__":
    sys.exit(main())
