#!/usr/bin/env python3
"""pymavlink as an independent judge of the frames quadposnet sends.

Binds a UDP socket (--listen HOST:PORT, port 0 picks one), prints {"port": N} on the first
stdout line, then decodes every datagram with pymavlink's MAVLink 2 ardupilotmega dialect
(CRC and CRC_EXTRA checked) and prints one JSON line per message:
  {"type": ..., "src_system": ..., "src_component": ..., "seq": ..., "version": 1|2,
   "fields": {...}}
NaN and infinities are written as the strings "NaN", "Infinity", "-Infinity" (JSON has no
such numbers). Frames pymavlink rejects are printed as {"type": "BAD_DATA", "reason": ...}.
Exits after --count messages or --timeout seconds. Needs pymavlink (pinned in
scripts/setup-test-deps.sh).
"""

import argparse
import json
import math
import os
import socket
import sys
import time

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mav  # noqa: E402


def clean(v):
    if isinstance(v, float) and not math.isfinite(v):
        return "NaN" if math.isnan(v) else ("Infinity" if v > 0 else "-Infinity")
    if isinstance(v, (list, tuple)):
        return [clean(x) for x in v]
    if isinstance(v, bytes):
        return v.decode("utf-8", "replace")
    return v


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--listen", default="127.0.0.1:0")
    ap.add_argument("--count", type=int, required=True)
    ap.add_argument("--timeout", type=float, default=20.0)
    args = ap.parse_args()
    host, _, port = args.listen.rpartition(":")
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind((host, int(port)))
    sock.settimeout(0.2)
    print(json.dumps({"port": sock.getsockname()[1]}), flush=True)
    parser = mav.MAVLink(None)
    parser.robust_parsing = True
    n = 0
    deadline = time.monotonic() + args.timeout
    while n < args.count and time.monotonic() < deadline:
        try:
            data, _ = sock.recvfrom(65536)
        except socket.timeout:
            continue
        version = 2 if data[:1] == b"\xfd" else 1 if data[:1] == b"\xfe" else 0
        try:
            msgs = parser.parse_buffer(data) or []
        except mav.MAVError as e:
            print(json.dumps({"type": "BAD_DATA", "reason": str(e)}), flush=True)
            n += 1
            continue
        for m in msgs:
            if m.get_type() == "BAD_DATA":
                out = {"type": "BAD_DATA", "reason": getattr(m, "reason", "")}
            else:
                fields = {k: clean(v) for k, v in m.to_dict().items() if k != "mavpackettype"}
                out = {"type": m.get_type(), "src_system": m.get_srcSystem(),
                       "src_component": m.get_srcComponent(), "seq": m.get_seq(),
                       "version": version, "fields": fields}
            print(json.dumps(out, sort_keys=True), flush=True)
            n += 1
    return 0 if n >= args.count else 1


if __name__ == "__main__":
    sys.exit(main())
