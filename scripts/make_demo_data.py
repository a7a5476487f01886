#!/usr/bin/env python3
"""Rebuild data/demo/ (the bundled `quadposnet demo` trajectory) from the ANSFL dataset.

Usage: scripts/make_demo_data.py SHARED_DATA_DIR   (e.g. ../shared/data)

Reads mimu_qdr_outdoor/Horizontal/path_4/{IMU_1.csv,GT.csv}, keeps the columns the simulator
uses and rounds them far below the MAVLink quantisation (IMU: 1e-4 m/s^2, 1e-3 deg/s; ArduPilot
RAW_IMU steps are 9.8e-3 m/s^2 and 0.057 deg/s). Standard library only.
"""
import csv, os, sys

src = os.path.join(sys.argv[1], "mimu_qdr_outdoor", "Horizontal", "path_4")
dst = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "data", "demo")
os.makedirs(dst, exist_ok=True)

with open(os.path.join(src, "IMU_1.csv"), newline="") as f, \
        open(os.path.join(dst, "IMU_1.csv"), "w", newline="") as g:
    r = csv.DictReader(f)
    g.write("time,Acc_X,Acc_Y,Acc_Z,Gyr_X,Gyr_Y,Gyr_Z\n")
    for row in r:
        g.write("%s,%.4f,%.4f,%.4f,%.3f,%.3f,%.3f\n" % (
            row["time"].strip(),
            *(float(row[k]) for k in ("Acc_X", "Acc_Y", "Acc_Z")),
            *(float(row[k]) for k in ("Gyr_X", "Gyr_Y", "Gyr_Z"))))

with open(os.path.join(src, "GT.csv"), newline="") as f, \
        open(os.path.join(dst, "GT.csv"), "w", newline="") as g:
    r = csv.reader(f)
    head = [h.strip() for h in next(r)]
    keep = ["time", "speed(m/s)", "compass_heading(degrees)", "pitch(degrees)", "roll(degrees)",
            "height_above_takeoff(meters)", "North", "East", "Down"]
    idx = [head.index(k) for k in keep]
    g.write(",".join(keep) + "\n")
    for row in r:
        vals = [row[i].strip() for i in idx]
        vals[6:9] = ["%.4f" % float(v) for v in vals[6:9]]
        g.write(",".join(vals) + "\n")
