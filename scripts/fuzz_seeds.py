#!/usr/bin/env python3
"""Seed inputs for the engine_pipeline fuzz target (fuzz/fuzz_targets/engine_pipeline.rs) from
tlogs: each record becomes `[dt u16 LE, x100 us][source u8][message id u24 LE][length u8]
[payload]` (source 0 = the autopilot 1:1, 1 = a GCS 255:190, 3 = another system), and the
stream is cut into pieces of at most MAX_BYTES.

Usage: fuzz_seeds.py OUT_DIR FILE.tlog...   (standard library only)
"""
import os
import sys

MAX_BYTES = 8192


def records(data):
    """(t_us, sys, comp, msg_id, payload) of each MAVLink record of a tlog."""
    i = 0
    while i + 8 + 8 <= len(data):
        t_us = int.from_bytes(data[i:i + 8], "big")
        b = data[i + 8:]
        if b[0] == 0xFD and len(b) >= 12:
            n = b[1]
            sig = 13 if b[2] & 1 else 0
            end = 10 + n + 2 + sig
            yield t_us, b[5], b[6], int.from_bytes(b[7:10], "little"), b[10:10 + n]
        elif b[0] == 0xFE and len(b) >= 8:
            n = b[1]
            end = 6 + n + 2
            yield t_us, b[3], b[4], b[5], b[6:6 + n]
        else:
            i += 1
            continue
        i += 8 + end


def source(sys_id, comp):
    if (sys_id, comp) == (1, 1):
        return 0
    if sys_id == 255:
        return 1 if comp == 190 else 2
    return 3


def main():
    out = sys.argv[1]
    os.makedirs(out, exist_ok=True)
    for path in sys.argv[2:]:
        with open(path, "rb") as f:
            data = f.read()
        piece, prev, k = bytearray(), None, 0
        stem = os.path.splitext(os.path.basename(path))[0]
        for t_us, s, c, msg_id, payload in records(data):
            if (s, c) == (1, 197):
                continue  # our own frames: the engine ignores its echo
            dt = 0 if prev is None else min(max(t_us - prev, 0) // 100, 0xFFFF)
            prev = t_us
            rec = dt.to_bytes(2, "little") + bytes([source(s, c)]) + msg_id.to_bytes(3, "little") \
                + bytes([len(payload)]) + bytes(payload)
            if len(piece) + len(rec) > MAX_BYTES:
                with open(os.path.join(out, f"seed-{stem}-{k:04}"), "wb") as f:
                    f.write(piece)
                piece, k = bytearray(), k + 1
            piece += rec
        if piece:
            with open(os.path.join(out, f"seed-{stem}-{k:04}"), "wb") as f:
                f.write(piece)


if __name__ == "__main__":
    main()
