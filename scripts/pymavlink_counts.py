#!/usr/bin/env python3
"""Count the messages in a tlog with pymavlink: the independent judge for our tlog reader.

Usage: pymavlink_counts.py FILE.tlog
Prints one JSON object: {"by_type": {NAME: count}, "bad_data": n, "unknown": {ID: n},
"records": n, "first_t_us": t, "last_t_us": t}. pymavlink reports frames it cannot use as
BAD_DATA (bad CRC, garbage) and frames of ids it does not know as UNKNOWN_<id>; both are
reported apart from by_type.
"""
import json
import os
import sys

os.environ.setdefault("MAVLINK_DIALECT", "ardupilotmega")
from pymavlink import mavutil  # noqa: E402


def messages(path):
    """Every message pymavlink reads from the tlog at `path`, BAD_DATA included, in order."""
    m = mavutil.mavlink_connection(path, dialect="ardupilotmega", robust_parsing=True)
    while True:
        msg = m.recv_msg()
        if msg is None:
            return
        yield msg


def main() -> int:
    path = sys.argv[1]
    by_type, unknown = {}, {}
    bad = 0
    records = 0
    first = last = None
    for msg in messages(path):
        t = msg.get_type()
        if t == "BAD_DATA":
            bad += 1
            continue
        records += 1
        ts = int(round(msg._timestamp * 1e6))
        first = ts if first is None else first
        last = ts
        if t.startswith("UNKNOWN_"):
            unknown[t[len("UNKNOWN_"):]] = unknown.get(t[len("UNKNOWN_"):], 0) + 1
            continue
        by_type[t] = by_type.get(t, 0) + 1
    json.dump({"by_type": by_type, "bad_data": bad, "unknown": unknown, "records": records,
               "first_t_us": first, "last_t_us": last}, sys.stdout, sort_keys=True)
    print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
