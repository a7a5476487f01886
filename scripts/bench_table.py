#!/usr/bin/env python3
"""Turns one scripts/bench.sh run into ONE Markdown table of ratios (stdout).

Reads, from the run's results directory (argument 1, default target/bench-results):
  machine.txt            the machine line (nproc, CPU model, rustc, load average)
  inference_pairs.jsonl  scripts/bench_paired.py inference: per round and model, tract and
                         onnxruntime from one A-B-B-A block of batches
  replay_pairs.jsonl     scripts/bench_paired.py replay: per round and tlog, ours (engine +
                         model, decoder, bare framing) and pymavlink parsing, paired the same way
  live_ours.json, live_pymavlink.json   examples/bench_live output
Every ratio compares numbers measured seconds apart in the same run; rows say which baseline. Missing inputs give "n/a" rows.
Standard library only (runs under the system python3).
"""

import json
import pathlib
import statistics
import sys

ROOT = pathlib.Path(__file__).resolve().parent.parent


def load_json(p):
    try:
        return json.loads(pathlib.Path(p).read_text())
    except (OSError, ValueError):
        return None


def load_jsonl(p):
    out = []
    try:
        for line in pathlib.Path(p).read_text().splitlines():
            line = line.strip()
            if line.startswith("{"):
                out.append(json.loads(line))
    except OSError:
        pass
    return out


def fmt(x, unit="", nd=1):
    if x is None or x != x:
        return "n/a"
    if unit == "µs" and abs(x) >= 1000:
        return f"{x / 1000:.1f} ms"
    if abs(x) >= 1e6:
        return f"{x / 1e6:.2f} M{unit}"
    if abs(x) >= 1e4:
        return f"{x / 1e3:.0f} k{unit}"
    return f"{x:.{nd}f}{(' ' + unit) if unit else ''}"


def ratio(a, b):
    if a is None or b is None or b == 0 or a != a or b != b:
        return None
    return a / b


def verdict(ok):
    return "n/a" if ok is None else ("yes" if ok else "**no**")


def rows_inference(res):
    rows = []
    pairs = load_jsonl(res / "inference_pairs.jsonl")
    models = sorted({p["model"] for p in pairs})
    for m in models:
        ps = [p for p in pairs if p["model"] == m]
        def med(vals):
            vals = [v for v in vals if v == v]  # rounds without a value (NaN) are left out
            return statistics.median(vals) if vals else float("nan")
        t, o = med(p["tract_us"] for p in ps), med(p["ort_us"] for p in ps)
        tc, oc = med(p["tract_cpu_us"] for p in ps), med(p["ort_cpu_us"] for p in ps)
        r_wall = med(p["tract_us"] / p["ort_us"] for p in ps)
        r_cpu = med(p["tract_cpu_us"] / p["ort_cpu_us"] for p in ps)
        rs = [p["tract_cpu_us"] / p["ort_cpu_us"] for p in ps]
        d = max(p.get("max_abs_diff", float("nan")) for p in ps)
        rows.append((f"inference `{m}` per window (1 thread, batch 1)",
                     f"{fmt(tc, 'µs')} CPU ({fmt(t, 'µs')} wall)",
                     f"onnxruntime {fmt(oc, 'µs')} CPU ({fmt(o, 'µs')} wall)",
                     f"**{r_cpu:.2f}×** time (wall {r_wall:.2f}×; rounds {min(rs):.2f}–{max(rs):.2f}×)",
                     "≤ 1.0×", verdict(r_cpu <= 1.0),
                     f"median of {len(ps)} paired rounds (A-B-B-A, {ps[0].get('runs_per_batch', '?')} runs a batch); outputs agree to {d:.1e}"))
    return rows


def rows_replay(res):
    rows = []
    pairs = load_jsonl(res / "replay_pairs.jsonl")
    for name in dict.fromkeys(p["name"] for p in pairs):
        ps = [p for p in pairs if p["name"] == name]
        f = ps[0]
        med = statistics.median
        py_cpu, py_wall = med(p["py_cpu_s"] for p in ps), med(p["py_wall_s"] for p in ps)
        for key, what, targeted in (("engine", "replay through the engine + model", True),
                                    ("decode", "tlog decoder + MAVLink decode", False),
                                    ("frames", "bare tlog decoder (framing, CRC)", False)):
            # per round: pymavlink CPU time / ours, from batches seconds apart; median of rounds
            r_cpu = med(p["py_cpu_s"] / p[f"{key}_cpu_s"] for p in ps)
            r_wall = med(p["py_wall_s"] / p[f"{key}_wall_s"] for p in ps)
            cpu_s = med(p[f"{key}_cpu_s"] for p in ps)
            rows.append((f"{what}: `{name}` ({f['bytes'] / 1e6:.2f} MB, {f['records']} records)",
                         f"{fmt(f['records'] / cpu_s, 'rec/s')} per CPU-s",
                         f"pymavlink {fmt(f['messages'] / py_cpu, 'msg/s')} per CPU-s",
                         f"**{r_cpu:.0f}×** faster (wall {r_wall:.0f}×; rounds "
                         f"{min(p['py_cpu_s'] / p[f'{key}_cpu_s'] for p in ps):.0f}–"
                         f"{max(p['py_cpu_s'] / p[f'{key}_cpu_s'] for p in ps):.0f}×)",
                         "≥ 20×" if targeted else "—",
                         verdict(r_cpu >= 20) if targeted else "—",
                         f"median of {len(ps)} paired rounds" + (
                             f" (A-B-B-A, ours ×{f['reps']} per slot)" if targeted else "")))
    return rows


def rows_live(res):
    rows = []
    ours = load_json(res / "live_ours.json")
    py = load_json(res / "live_pymavlink.json")
    if not ours:
        return [("live benchmark", "n/a", "n/a", "n/a", "—", "n/a", "live_ours.json missing")]
    g = lambda d, k: (d or {}).get(k)  # noqa: E731
    n = f"{ours.get('vpe')} VPE in {ours.get('wall_s'):.0f} s, {ours.get('imu_rate_hz'):.0f} Hz IMU"
    if ours.get("kernel_rx_stamps"):
        n += "; FC receive = kernel stamp"
    for p in ("p50", "p99"):
        rtt = g(ours, f"rtt_{p}_us")
        for kind, label in (("rx", "receive stamp"), ("send", "FC send")):
            v = g(ours, f"lat_{kind}_{p}_us")
            r = ratio(v, rtt)
            rows.append((f"IMU-to-VPE latency {p}, from the triggering frame's {label}",
                         fmt(v, "µs"), f"loopback UDP RTT {fmt(rtt, 'µs')}",
                         f"{r:.1f}× RTT" if r else "n/a",
                         "p99 ≤ 1000 µs" if p == "p99" else "—",
                         verdict(v <= 1000 if v is not None else None) if p == "p99" else "—",
                         n))
        v, b = g(ours, f"lat_send_{p}_us"), g(py, f"lat_send_{p}_us")
        r = ratio(v, b)
        rows.append((f"IMU-to-VPE latency {p} vs pymavlink daemon (from FC send)",
                     fmt(v, "µs"), f"pymavlink {fmt(b, 'µs')}", f"{r:.2f}× time" if r else "n/a",
                     "—", "—", "pymavlink daemon runs no model"))
    wake, wake_b = g(ours, "fc_wake_p99_us"), g(py, "fc_wake_p99_us")
    if wake is not None:
        u, u_b = g(ours, "lat_send_user_p99_us"), g(py, "lat_send_user_p99_us")
        rows.append(("IMU-to-VPE p99 from FC send, stamped by the FC receiver thread instead "
                     "(the pre-fix harness method)", fmt(u, "µs"), f"pymavlink {fmt(u_b, 'µs')}",
                     "—", "—", "—",
                     f"includes the fake FC thread's own wake-up: p99 {fmt(wake, 'µs')} "
                     f"(max {fmt(g(ours, 'fc_wake_max_us'), 'µs')}), pymavlink run "
                     f"{fmt(wake_b, 'µs')}"))
    fr, fr_b = g(ours, "lat_send_le_1ms_frac"), g(py, "lat_send_le_1ms_frac")
    if fr is not None:
        rows.append(("share of VPEs within 1 ms of the FC's send", f"{100 * fr:.1f} %",
                     f"pymavlink {100 * fr_b:.1f} %" if fr_b is not None else "n/a",
                     "—", "—", "—", f"p90 {fmt(g(ours, 'lat_send_p90_us'), 'µs')}, "
                     f"pymavlink p90 {fmt(g(py, 'lat_send_p90_us'), 'µs')}"))
    cpu, cpu_b = g(ours, "cpu_pct"), g(py, "cpu_pct")
    r = ratio(cpu, cpu_b)
    rows.append((f"daemon CPU (% of one core, {ours.get('wall_s'):.0f} s at 200 Hz IMU + 30 Hz VPE)",
                 fmt(cpu, "%", 2), f"pymavlink {fmt(cpu_b, '%', 2)}", f"{r:.2f}×" if r else "n/a",
                 f"≤ 2 % ({fmt(ratio(cpu, 2.0), '', 2)}× target)",
                 verdict(cpu <= 2.0 if cpu is not None else None),
                 f"utime+stime / wall, all threads ({g(ours, 'threads')} threads, "
                 f"{fmt(g(ours, 'ctx_switches_per_s'), '/s', 0)} wake-ups; pymavlink "
                 f"{fmt(g(py, 'ctx_switches_per_s'), '/s', 0)})"))
    hwm, hwm_b = g(ours, "vmhwm_kb"), g(py, "vmhwm_kb")
    mb = hwm / 1024 if hwm else None
    mb_b = hwm_b / 1024 if hwm_b else None
    r = ratio(mb, mb_b)
    rows.append(("daemon peak RSS (VmHWM, MB)", fmt(mb, "MB"), f"pymavlink {fmt(mb_b, 'MB')}",
                 f"{r:.2f}×" if r else "n/a", f"≤ 25 MB ({fmt(ratio(mb, 25.0), '', 2)}× target)",
                 verdict(mb <= 25.0 if mb is not None else None), "whole run incl. model load"))
    return rows


def main():
    res = pathlib.Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "target/bench-results"
    mt = res / "machine.txt"
    machine = " / ".join(mt.read_text().split("\n")).strip(" /") if mt.exists() else "unknown"
    rows = rows_inference(res) + rows_replay(res) + rows_live(res)
    print(f"Machine: {machine}")
    print()
    print("| measurement | ours | baseline (same run) | ratio | target | met | notes |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print("| " + " | ".join(r) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
