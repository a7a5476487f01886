#!/usr/bin/env python3
"""How much do the four Xsens DOTs of one ANSFL flight differ? The levels of the training
augmentation (`train --augment-rot-deg/--augment-acc-bias/--augment-gyro-bias-dps`, issue 17)
are read off this. Training runs of models/split.toml only (never validation or test runs),
every run that has IMU_2..4: per run and DOT k, the difference of the run means IMU_1 − IMU_k
per axis (bias plus the mean effect of misalignment; the flight is the same, so the motion
cancels) and the angle between the two mean specific-force vectors (gravity-dominated: the
roll/pitch misalignment). Prints the RMS over runs and DOTs.

Usage: python3 models/imu-differences.py [shared data folder, default ../shared/data]"""
import csv
import math
import pathlib
import sys
import tomllib

ROOT = pathlib.Path(__file__).resolve().parent.parent
data = pathlib.Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT.parent / "shared" / "data"
split = tomllib.loads((ROOT / "models" / "split.toml").read_text())


COLS = ["Acc_X", "Acc_Y", "Acc_Z", "Gyr_X", "Gyr_Y", "Gyr_Z"]


def load(f):
    with open(f) as fh:
        return [[float(r[c]) for c in COLS] for r in csv.DictReader(fh)]


def means(rows):
    return [sum(r[c] for r in rows) / len(rows) for c in range(6)]


diff = {c: [] for c in range(6)}
angles = []
resid = []  # per pair and axis: RMS of the per-sample difference about its run mean
runs = 0
for ds in ("d2", "d3"):
    s = split[ds]
    fit = [n for n in s["train"] if n not in s.get("val", [])]
    for n in fit:
        d = data / s["root"] / n
        if not (d / "IMU_2.csv").is_file():
            continue
        runs += 1
        s1 = load(d / "IMU_1.csv")
        m1 = means(s1)
        for k in (2, 3, 4):
            f = d / f"IMU_{k}.csv"
            if not f.is_file():
                continue
            sk = load(f)
            mk = means(sk)
            n = min(len(s1), len(sk))
            for c in range(6):
                diff[c].append(m1[c] - mk[c])
                dm = m1[c] - mk[c]
                resid.append(math.sqrt(sum((s1[i][c] - sk[i][c] - dm) ** 2 for i in range(n)) / n))
            dot = sum(m1[i] * mk[i] for i in range(3))
            na = math.sqrt(sum(v * v for v in m1[:3]))
            nb = math.sqrt(sum(v * v for v in mk[:3]))
            angles.append(math.degrees(math.acos(min(1.0, dot / (na * nb)))))

rms = lambda v: math.sqrt(sum(x * x for x in v) / len(v))
print(f"{runs} training runs with 4 DOTs, {len(angles)} DOT pairs (IMU_1 against IMU_2..4)")
print("mean acc difference RMS per axis [m/s²]: " + ", ".join(f"{rms(diff[c]):.3f}" for c in range(3)))
print("mean gyro difference RMS per axis [deg/s]: " + ", ".join(f"{rms(diff[c]):.3f}" for c in range(3, 6)))
print(f"RMS over the three axes: acc {rms(diff[0] + diff[1] + diff[2]):.3f} m/s², gyro {rms(diff[3] + diff[4] + diff[5]):.3f} deg/s")
print(f"angle between the mean specific forces [deg]: RMS {rms(angles):.2f}, min {min(angles):.2f}, max {max(angles):.2f}")
print(f"per-sample difference about the run mean, RMS per pair and axis (m/s², deg/s): {min(resid):.2f} - {max(resid):.2f}")
print(f"per-axis rotation std that gives this tilt RMS (two axes): {rms(angles) / math.sqrt(2):.2f} deg")
