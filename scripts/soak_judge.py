#!/usr/bin/env python3
"""Judge a soak run (scripts/soak.sh): pymavlink reads the daemon's tlogs, independent of our
own tlog reader.

Usage: soak_judge.py --dir OUT --warmup S --duration S --drops "A..B ..." --outages "A..B ..."
OUT holds tlogs/*.tlog, sim.log (the simulator's last line: "N frames sent, M received,
K dropped"), rss.txt ("seconds-since-sim-start VmRSS-kB" lines) and gets summary.json.
Criteria (exit 1 when one fails):
  rss:    max VmRSS after the warm-up <= VmRSS at the warm-up's end + 1024 kB
  frames: records received (not from our 1:197) = frames the simulator sent, none dropped by
          the simulator and no BAD_DATA in the tlog
  vpe:    no gap between consecutive VISION_POSITION_ESTIMATEs over 100 ms while the simulator
          sends, except gaps that begin inside a link drop (found in the tlog as a silence of
          the received frames over 1 s; there must be one per scripted drop) or within 4 s after
          it: the drop lost GNSS too (silence), and the daemon trusts a returning GNSS only
          after [gnss] recover_hold_ms = 3 s (+ 1 s for the source switch back)
"""
import argparse
import glob
import json
import os
import re
import sys

from pymavlink_counts import messages  # the same reading as the tlog-count judge

OURS = (1, 197)
RSS_SLACK_KB = 1024
MAX_VPE_GAP_S = 0.100
DROP_MIN_S = 1.0
DROP_RECOVERY_S = 4.0


def intervals(s):
    return [tuple(float(x) for x in i.split("..")) for i in s.split()]


def read_tlogs(paths):
    rx_t, vpe_t, rx_types = [], [], {}
    bad = 0
    for path in paths:
        for msg in messages(path):
            t = msg.get_type()
            if t == "BAD_DATA":
                bad += 1
                continue
            ts = msg._timestamp
            if (msg.get_srcSystem(), msg.get_srcComponent()) == OURS:
                if t == "VISION_POSITION_ESTIMATE":
                    vpe_t.append(ts)
            else:
                rx_t.append(ts)
                rx_types[t] = rx_types.get(t, 0) + 1
    return rx_t, vpe_t, rx_types, bad


def sim_counts(path):
    with open(path) as f:
        text = f.read()
    m = re.search(r"(\d+) frames sent, (\d+) received, (\d+) dropped", text)
    if not m:
        sys.exit(f"soak_judge: no final counts in {path}")
    return tuple(int(x) for x in m.groups())


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--dir", required=True)
    ap.add_argument("--warmup", type=float, required=True)
    ap.add_argument("--duration", type=float, required=True)
    ap.add_argument("--drops", default="")
    ap.add_argument("--outages", default="")
    a = ap.parse_args()
    drops = intervals(a.drops)
    paths = sorted(glob.glob(os.path.join(a.dir, "tlogs", "*.tlog")))
    rx_t, vpe_t, rx_types, bad = read_tlogs(paths)
    sent, sim_received, sim_dropped = sim_counts(os.path.join(a.dir, "sim.log"))

    rss = []
    with open(os.path.join(a.dir, "rss.txt")) as f:
        for line in f:
            t, kb = line.split()
            rss.append((float(t), int(kb)))
    before = [kb for t, kb in rss if t <= a.warmup]
    after = [kb for t, kb in rss if t > a.warmup]
    rss_base = before[-1] if before else None
    rss_max = max(after) if after else None

    # link drops as the tlog shows them: silences of the received frames
    silences = [(p, q) for p, q in zip(rx_t, rx_t[1:]) if q - p > DROP_MIN_S]
    # while the simulator sends: not the daemon's last second alone after it stopped
    last_rx = rx_t[-1] if rx_t else 0.0
    pairs = [(p, q) for p, q in zip(vpe_t, vpe_t[1:]) if q <= last_rx]
    gaps = [(p, q) for p, q in pairs if q - p > MAX_VPE_GAP_S]

    def excused(g):
        return any(s0 - MAX_VPE_GAP_S <= g[0] <= s1 + DROP_RECOVERY_S for s0, s1 in silences)

    bad_gaps = [g for g in gaps if not excused(g)]
    t0 = rx_t[0] if rx_t else 0.0
    longest = max((q - p for p, q in pairs), default=None)
    longest_unexcused = max((q - p for p, q in pairs if not excused((p, q))), default=None)
    summary = {
        "duration_s": a.duration,
        "outages_s": a.outages.split(),
        "drops_s": a.drops.split(),
        "tlog_files": [os.path.basename(p) for p in paths],
        "frames_sent_by_sim": sent,
        "frames_dropped_by_sim": sim_dropped,
        "frames_received_by_sim": sim_received,
        "rx_records_in_tlog": len(rx_t),
        "rx_by_type": rx_types,
        "bad_data_in_tlog": bad,
        "rx_silences_s": [[round(p - t0, 2), round(q - t0, 2)] for p, q in silences],
        "vpe_count": len(vpe_t),
        "vpe_gaps_over_100ms": len(gaps),
        "vpe_gaps_unexcused": [[round(p - t0, 3), round(q - p, 3)] for p, q in bad_gaps],
        "vpe_gaps_excused_by_drops": [[round(p - t0, 3), round(q - p, 3)] for p, q in gaps
                                      if excused((p, q))],
        "vpe_longest_gap_s": longest and round(longest, 3),
        "vpe_longest_gap_outside_drops_s": longest_unexcused and round(longest_unexcused, 3),
        "rss_samples": len(rss),
        "rss_first_kb": rss[0][1] if rss else None,
        "rss_at_warmup_end_kb": rss_base,
        "rss_max_after_warmup_kb": rss_max,
        "rss_last_kb": rss[-1][1] if rss else None,
        "warmup_s": a.warmup,
    }
    fails = []
    if rss_base is None or rss_max is None:
        fails.append("rss: no samples before and after the warm-up")
    elif rss_max > rss_base + RSS_SLACK_KB:
        fails.append(f"rss: {rss_max} kB after the warm-up > {rss_base} + {RSS_SLACK_KB} kB")
    if sim_dropped:
        fails.append(f"frames: the simulator dropped {sim_dropped}")
    if len(rx_t) != sent:
        fails.append(f"frames: {len(rx_t)} received in the tlog != {sent} sent")
    if bad:
        fails.append(f"frames: {bad} BAD_DATA in the tlog")
    if len(silences) != len(drops):
        fails.append(f"drops: {len(silences)} silences in the tlog, {len(drops)} scripted")
    if not vpe_t:
        fails.append("vpe: none sent")
    if bad_gaps:
        fails.append(f"vpe: {len(bad_gaps)} gaps over 100 ms outside the link drops")
    summary["failures"] = fails
    with open(os.path.join(a.dir, "summary.json"), "w") as f:
        json.dump(summary, f, indent=1, sort_keys=True)
    print(json.dumps({k: v for k, v in summary.items() if k != "rx_by_type"}, sort_keys=True))
    for x in fails:
        print("FAIL", x, file=sys.stderr)
    print("soak: " + ("FAILED" if fails else "passed"), file=sys.stderr)
    return 1 if fails else 0


if __name__ == "__main__":
    sys.exit(main())
