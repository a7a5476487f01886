#!/usr/bin/env python3
"""pymavlink baselines for scripts/bench.sh (reference only; the daemon never uses Python).

  parse FILE.tlog... [--repeats N]
      Reads every message of each tlog with mavutil.mavlink_connection(path,
      robust_parsing=True) and recv_msg() until the end, timed with perf_counter (wall; process CPU time too); prints
      one JSON line per file: messages (good), bad (BAD_DATA), median seconds of N runs, msgs/s.

  daemon --listen 127.0.0.1:PORT [--vpe-hz 30]
      The same job as the daemon's live loop, minus the model: receive the FC's streams on
      UDP (pymavlink parser), stamp each datagram on arrival (UNIX us), and on the input that
      crosses a 30 Hz schedule aligned to the period send VISION_POSITION_ESTIMATE with
      usec = that stamp, plus HEARTBEAT at 1 Hz, to the last sender. Runs until SIGTERM.
      Used by examples/bench_live.rs as the CPU / RSS / latency baseline.

pymavlink is pinned by scripts/bench.sh (pip, in target/bench-venv).
"""

import argparse
import json
import os
import signal
import socket
import statistics
import sys
import time

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mav  # noqa: E402


def parse_once(path):
    conn = mavutil.mavlink_connection(path, robust_parsing=True)
    good = bad = 0
    t0, c0 = time.perf_counter(), time.process_time()
    while True:
        m = conn.recv_msg()
        if m is None:
            break
        if m.get_type() == "BAD_DATA":
            bad += 1
        else:
            good += 1
    dt, dc = time.perf_counter() - t0, time.process_time() - c0
    conn.close()
    return good, bad, dt, dc


def cmd_parse(args):
    for path in args.files:
        runs = [parse_once(path) for _ in range(args.repeats)]
        good, bad = runs[0][0], runs[0][1]
        secs = statistics.median(r[2] for r in runs)
        cpu = statistics.median(r[3] for r in runs)
        print(json.dumps({
            "file": path, "name": os.path.splitext(os.path.basename(path))[0],
            "messages": good, "bad": bad, "repeats": args.repeats,
            "seconds_median": secs, "cpu_seconds_median": cpu, "msgs_per_s": good / secs,
        }), flush=True)
    return 0


def cmd_daemon(args):
    host, _, port = args.listen.rpartition(":")
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind((host, int(port)))
    sock.settimeout(0.1)
    out = mav.MAVLink(None, srcSystem=1, srcComponent=197)
    parser = mav.MAVLink(None)
    parser.robust_parsing = True
    period_us = int(round(1e6 / args.vpe_hz))
    next_vpe_us = None
    next_hb_us = None
    peer = None
    running = [True]

    def stop(*_):
        running[0] = False

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    pos = [0.0, 0.0, -10.0]
    while running[0]:
        try:
            data, peer = sock.recvfrom(65536)
        except socket.timeout:
            continue
        t_us = time.time_ns() // 1000
        for m in parser.parse_buffer(data) or []:
            if m.get_type() == "LOCAL_POSITION_NED":
                pos = [m.x, m.y, m.z]
            if next_vpe_us is None or t_us >= next_vpe_us:
                next_vpe_us = (t_us // period_us + 1) * period_us
                msg = out.vision_position_estimate_encode(t_us, pos[0], pos[1], pos[2], 0.0, 0.0, 0.0)
                sock.sendto(msg.pack(out), peer)
            if next_hb_us is None or t_us >= next_hb_us:
                next_hb_us = (t_us // 1_000_000 + 1) * 1_000_000
                hb = out.heartbeat_encode(mav.MAV_TYPE_ONBOARD_CONTROLLER, mav.MAV_AUTOPILOT_INVALID, 0, 0,
                                          mav.MAV_STATE_STANDBY)
                sock.sendto(hb.pack(out), peer)
    return 0


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("parse")
    p.add_argument("files", nargs="+")
    p.add_argument("--repeats", type=int, default=3)
    d = sub.add_parser("daemon")
    d.add_argument("--listen", required=True)
    d.add_argument("--vpe-hz", type=float, default=30.0)
    args = ap.parse_args()
    return cmd_parse(args) if args.cmd == "parse" else cmd_daemon(args)


if __name__ == "__main__":
    sys.exit(main())
