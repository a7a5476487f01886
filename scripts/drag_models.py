#!/usr/bin/env python3
"""Offline comparison of rotor-drag models for drag-only dead reckoning (issue 12, models/README.md
"Rotor drag fitted in flight").

For each corpus flight of the chosen splits: `quadposnet replay --csv-dir` writes the RAW_IMU,
ATTITUDE, LOCAL_POSITION_NED and SIM_STATE streams as CSV; the body x/y specific force is averaged
in 0.2 s blocks (as the engine does). At simulated outage starts every 25 s from 20 s after
take-off (airborne: 2.5 m above the EKF height at the start), each model is fitted to the airborne
blocks before the start (weights 0.995^age, the EKF's velocity, the same priors as the engine),
then the velocity it reads from the force over the next 30 / 60 s is integrated and compared with
SIM_STATE truth. Models (per body axis a = air velocity along it):
  lin   f = -mu (v - w)                          (the engine's model before)
  iso   f = -(mu + beta |v - w|) (v - w)         (quadratic in the airspeed's magnitude)
  axis  f_k = -(mu + beta |a_k|) a_k per body axis (the engine's model now, as EKF3 / SITL)
With --drift (issue 11 item 6): the engine's drift sigma instead -- for each outage start, the
RMS difference of adjacent --segment-s means of the fitted model's velocity residual (drag-read
minus the EKF's) over the fit's memory (its last 600 blocks), times each of --drift-scales, as a
velocity-bias sigma; printed is the share of per-axis drag-only errors 10-40 s into 40 s outages
within 1 and 2 sigma (hypot(0.2 m, scale * drift * t)), overall and per wind group.
With --shifts (issue 11, "The EKF velocity a drag block is fitted against"): the EKF velocity each
block is paired with is interpolated on the autopilot's clock (LOCAL_POSITION_NED time_boot_ms
against RAW_IMU time_usec) at each shift from the block's middle (s, negative = before it); per
shift the force residual RMS of a fit over each whole airborne flight (mean over flights) and
drag-only 40 s outages (median / p90 / mean). With --closed-loop RUN_DIR (a closed_loop.py
variant directory: its daemon-tlogs/ and track.csv) the same for that one flight: the fit on the
last 600 airborne blocks before the cut, drag-only dead reckoning over the outage against the
harness's truth.
Usage: scripts/drag_models.py [--bin target/release/quadposnet] [--split train,val]
Needs numpy (scripts/setup-test-deps.sh's venv has it) and the corpus (data/sitl-corpus/README.md).
"""
import argparse, json, os, subprocess, sys, tempfile
import numpy as np

PRIORS = {
    "lin": dict(mu=(0.3, 0.3), beta=(0.0, 1e-6), w=(0.0, 4.0)),
    "iso": dict(mu=(0.25, 0.15), beta=(0.03, 0.03), w=(0.0, 4.0)),
    "axis": dict(mu=(0.25, 0.15), beta=(0.03, 0.03), w=(0.0, 4.0)),
    "axis-weak-prior": dict(mu=(0.3, 0.3), beta=(0.0, 0.05), w=(0.0, 4.0)),
    "axis-thrust": dict(mu=(0.25, 0.15), beta=(0.03, 0.03), w=(0.0, 4.0)),
}
KIND = {"lin": "lin", "iso": "iso", "axis": "axis", "axis-weak-prior": "axis", "axis-thrust": "axis-thrust"}


def csv(d, n):
    return np.genfromtxt(f"{d}/{n}.csv", delimiter=",", names=True, dtype=None, encoding=None)


def blocks(d):
    imu, att, ss, lp = csv(d, "imu"), csv(d, "attitude"), csv(d, "sim_state"), csv(d, "local_position")
    m = (imu["acc_z_mps2"] != 0) & (imu["source"] == imu["source"][0])
    t = imu["t_us"][m].astype(float)
    st = imu["sensor_t_us"][m].astype(float) * 1e-6
    yaw = np.interp(t, att["t_us"].astype(float), np.unwrap(att["yaw_rad"]))
    at = lambda s, c: np.interp(t, s["t_us"].astype(float), s[c])
    b = np.floor((st - st[0]) / 0.2).astype(int)
    cnt = np.bincount(b)
    mean = lambda x: np.bincount(b, weights=x) / np.maximum(cnt, 1)
    B = dict(T=mean(st), fx=mean(imu["acc_x_mps2"][m]), fy=mean(imu["acc_y_mps2"][m]),
             fz=mean(imu["acc_z_mps2"][m]),
             c=mean(np.cos(yaw)), s=mean(np.sin(yaw)),
             vn=mean(at(lp, "vx_ned_mps")), ve=mean(at(lp, "vy_ned_mps")),
             tn=mean(at(ss, "vn_mps")), te=mean(at(ss, "ve_mps")), z=mean(at(lp, "z_ned_m")))
    keep = cnt > 3
    B = {k: v[keep] for k, v in B.items()}
    n = np.hypot(B["c"], B["s"])
    B["c"], B["s"] = B["c"] / n, B["s"] / n
    B["air"] = B["z"] < np.median(B["z"][:20]) - 2.5
    return B


def body(c, s, n, e):
    return c * n + s * e, -s * n + c * e


def model(p, kind, vn, ve, c, s, k_thrust=1.0):
    """Body x/y force of the model at ground velocity (vn, ve), yaw (c, s); `k_thrust` scales
    the momentum drag (axis-thrust: sqrt(|f_z| / g), momentum theory's mass flow)."""
    an, ae = vn - p[2], ve - p[3]
    ax, ay = body(c, s, an, ae)
    if kind == "lin":
        return -p[0] * ax, -p[0] * ay
    if kind == "iso":
        k = p[0] + p[1] * np.hypot(an, ae)
        return -k * ax, -k * ay
    mu = p[0] * k_thrust
    return -(mu + p[1] * np.abs(ax)) * ax, -(mu + p[1] * np.abs(ay)) * ay


def thrust_scale(B, sel, kind):
    return np.sqrt(np.abs(B["fz"][sel]) / 9.80665) if kind == "axis-thrust" else 1.0


def fit(B, sel, wt, name):
    kind, pri = KIND[name], PRIORS[name]
    G = np.concatenate([B["fx"][sel], B["fy"][sel]])
    W = np.concatenate([wt, wt])
    m0 = np.array([pri["mu"][0], pri["beta"][0], 0.0, 0.0])
    s0 = np.array([pri["mu"][1], pri["beta"][1], pri["w"][1], pri["w"][1]])
    p, rv = m0.copy(), 0.05
    kt = thrust_scale(B, sel, kind)
    h = lambda q: np.concatenate(model(q, kind, B["vn"][sel], B["ve"][sel], B["c"][sel], B["s"][sel], kt))
    for _ in range(15):
        r = G - h(p)
        J = np.stack([(h(p + dp) - h(p)) / 1e-6 for dp in np.eye(4) * 1e-6], axis=1)
        A = (J * W[:, None]).T @ J / rv + np.diag(1 / s0**2)
        p = p + np.linalg.solve(A, (J * W[:, None]).T @ r / rv + (m0 - p) / s0**2)
        p[0], p[1] = max(p[0], 0.05), max(p[1], 0.0)
        r = G - h(p)
        rv = max(np.sum(W * r * r) / max(W.sum() - 4, 1), 1e-4)
    return p


def velocity(p, kind, fx, fy, c, s, k_thrust=1.0):
    mu, beta = p[0] * k_thrust, p[1]
    speed = lambda m: 2 * m / (mu + np.sqrt(mu * mu + 4 * beta * m))
    if kind in ("axis", "axis-thrust"):
        ax, ay = -np.sign(fx) * speed(np.abs(fx)), -np.sign(fy) * speed(np.abs(fy))
    else:
        m = np.hypot(fx, fy)
        u = np.where(m > 1e-9, speed(m) / np.maximum(m, 1e-12), 1 / mu)
        ax, ay = -fx * u, -fy * u
    return p[2] + c * ax - s * ay, p[3] + s * ax + c * ay


def outages(B, names, durations=(30, 60), step_s=25.0):
    T, air = B["T"], np.where(B["air"])[0]
    if len(air) < 200:
        return
    t_air, t_end = T[air[0]], T[air[-1]]
    for dur in durations:
        t0 = t_air + 20
        while t0 + dur <= t_end:
            fs = B["air"] & (T < t0)
            wt = 0.995 ** (fs.sum() - 1 - np.arange(fs.sum()))
            ds = (T >= t0) & (T < t0 + dur)
            errs = {}
            for n in names:
                p = fit(B, fs, wt, n)
                vn, ve = velocity(p, KIND[n], B["fx"][ds], B["fy"][ds], B["c"][ds], B["s"][ds],
                                  thrust_scale(B, ds, KIND[n]))
                errs[n] = (float(np.hypot(np.sum((vn - B["tn"][ds]) * 0.2), np.sum((ve - B["te"][ds]) * 0.2))), p)
            yield dur, t0 - t_air, errs
            t0 += step_s


def drift_sigma(en, ee, n):
    """RMS difference of adjacent n-block means of the residuals, per axis (DragFit::drift_sigma_mps)."""
    d = []
    for e in (en, ee):
        m = e[: len(e) // n * n].reshape(-1, n).mean(1)
        d.append(np.diff(m) ** 2)
    return float(np.sqrt(np.mean(np.concatenate(d)))) if len(d[0]) else float("nan")


def drift_rows(B, segment_s, dur=40.0, step_s=25.0):
    """(drift sigma, {t: per-axis errors}) at outage starts as in `outages`, axis-thrust model."""
    T, air = B["T"], np.where(B["air"])[0]
    if len(air) < 200:
        return
    t0, t_end = T[air[0]] + 20, T[air[-1]]
    kt = np.sqrt(np.abs(B["fz"]) / 9.80665)
    while t0 + dur <= t_end:
        idx = np.where(B["air"] & (T < t0))[0][-600:]
        sel = np.zeros(len(T), dtype=bool)
        sel[idx] = True
        p = fit(B, sel, 0.995 ** (sel.sum() - 1 - np.arange(sel.sum())), "axis-thrust")
        vn, ve = velocity(p, "axis-thrust", B["fx"], B["fy"], B["c"], B["s"], kt)
        n = max(int(round(segment_s / 0.2)), 1)
        if sel.sum() >= 3 * n:
            d = drift_sigma(vn[sel] - B["vn"][sel], ve[sel] - B["ve"][sel], n)
            errs = {}
            for tau in (10, 20, 30, 40):
                w = (T >= t0) & (T < t0 + tau)
                errs[tau] = (np.sum((vn[w] - B["tn"][w]) * 0.2), np.sum((ve[w] - B["te"][w]) * 0.2))
            yield d, errs
        t0 += step_s


def wind_group(name):
    import re
    m = re.search(r"-w(\d+)d\d+", name)
    return f"wind {m.group(1)} m/s" if m else "calm"


def drift_report(per_flight, scales, segment_s):
    print(f"drift sigma over {segment_s:g} s segments; share of per-axis drag-only errors within 1 / 2 sigma")
    groups = sorted({g for g, _ in per_flight})
    print("| scale | 10 s | 20 s | 30 s | 40 s | " + " | ".join(f"40 s, {g}" for g in groups) + " |")
    print("|---" * (5 + len(groups)) + "|")
    for k in scales:
        cell = lambda z: f"{100 * np.mean(z <= 1):.0f} / {100 * np.mean(z <= 2):.0f}"
        cells = []
        for tau in (10, 20, 30, 40):
            z = np.array([abs(e) / np.hypot(0.2, k * d * tau) for _, (d, errs) in per_flight for e in errs[tau]])
            cells.append(cell(z))
        for g in groups:
            z = np.array([abs(e) / np.hypot(0.2, k * d * 40) for gg, (d, errs) in per_flight if gg == g for e in errs[40]])
            cells.append(cell(z) + f" ({len(z)})")
        print(f"| {k:g} | " + " | ".join(cells) + " |")
    for g in groups:
        d = [d for gg, (d, _) in per_flight if gg == g]
        print(f"{g}: drift sigma median {np.median(d):.3f} m/s ({min(d):.3f}-{max(d):.3f}), {len(d)} outage starts")


def shifted(B, L, shift_s):
    """Blocks `B` with the EKF velocity at the block's middle + shift_s on the autopilot's clock."""
    lb = L["boot_t_us"] * 1e-6
    return dict(B, vn=np.interp(B["T"] + shift_s, lb, L["vx_ned_mps"]),
                ve=np.interp(B["T"] + shift_s, lb, L["vy_ned_mps"]))


def residual_rms(B, sel, p):
    kt = np.sqrt(np.abs(B["fz"][sel]) / 9.80665)
    fx, fy = model(p, "axis", B["vn"][sel], B["ve"][sel], B["c"][sel], B["s"][sel], kt)
    return float(np.sqrt(np.mean((B["fx"][sel] - fx) ** 2 + (B["fy"][sel] - fy) ** 2) / 2))


def shift_report(a, flights, shifts):
    res = {k: ([], []) for k in shifts}
    with tempfile.TemporaryDirectory() as tmp:
        for f in flights:
            d = os.path.join(tmp, f["name"])
            os.makedirs(d)
            replay_csv(a.bin, os.path.join(a.corpus, f["tlog"]), d)
            B0, L = blocks(d), csv(d, "local_position")
            for k in shifts:
                B = shifted(B0, L, k)
                sel = B["air"]
                res[k][0].append(residual_rms(B, sel, fit(B, sel, np.ones(sel.sum()), "axis-thrust")))
                res[k][1].extend(e["axis-thrust"][0] for _, _, e in outages(B, ["axis-thrust"], durations=(40,)))
    print(f"{len(flights)} flights; EKF velocity at the block's middle + shift (autopilot clock)")
    print("| shift | force residual RMS, mean of flights | drag-only error after 40 s, median / p90 / mean (n) |")
    print("|---|---|---|")
    for k in shifts:
        e = np.array(res[k][1])
        print(f"| {k * 1000:+.0f} ms | {np.mean(res[k][0]):.4f} m/s² | {np.median(e):.2f} / {np.percentile(e, 90):.2f} / {e.mean():.2f} m ({len(e)}) |")


def closed_loop_shift_report(a, run, shifts):
    import csv as csvmod, glob
    rows = list(csvmod.DictReader(open(os.path.join(run, "track.csv"))))
    fc = np.array([float(r["fc_s"]) for r in rows])
    fc, i = np.unique(fc, return_index=True)
    tn = np.array([float(r["truth_n_m"]) for r in rows])[i]
    te = np.array([float(r["truth_e_m"]) for r in rows])[i]
    out = [float(r["fc_s"]) for r in rows if r["in_outage"] == "1"]
    t_cut, t_res = out[0], out[-1]
    tlog = sorted(glob.glob(os.path.join(run, "daemon-tlogs", "*.tlog")))[0]
    with tempfile.TemporaryDirectory() as d:
        replay_csv(a.bin, tlog, d)
        # the daemon's link carries no SIM_STATE: truth from the harness's track, on the FC clock
        imu = csv(d, "imu")
        m = imu["acc_z_mps2"] != 0
        vt_n, vt_e = np.gradient(tn, fc), np.gradient(te, fc)
        with open(os.path.join(d, "sim_state.csv"), "w") as f:
            f.write("t_us,vn_mps,ve_mps\n")
            for th, st in zip(imu["t_us"][m][::10], imu["sensor_t_us"][m][::10] * 1e-6):
                f.write(f"{int(th)},{np.interp(st, fc, vt_n)},{np.interp(st, fc, vt_e)}\n")
        B0, L = blocks(d), csv(d, "local_position")
    T = B0["T"]
    idx = np.where(B0["air"] & (T < t_cut))[0][-600:]
    sel = np.zeros(len(T), dtype=bool)
    sel[idx] = True
    ds = (T >= t_cut) & (T < t_res)
    print(f"{run}: fit on {sel.sum()} airborne blocks before the cut, drag-only over the {t_res - t_cut:.0f} s outage")
    print("| shift | force residual RMS | error after 40 s (north, east) |")
    print("|---|---|---|")
    for k in shifts:
        B = shifted(B0, L, k)
        p = fit(B, sel, 0.995 ** (sel.sum() - 1 - np.arange(sel.sum())), "axis-thrust")
        kt = np.sqrt(np.abs(B["fz"]) / 9.80665)
        vn, ve = velocity(p, "axis-thrust", B["fx"], B["fy"], B["c"], B["s"], kt)
        en, ee = np.sum((vn[ds] - B["tn"][ds]) * 0.2), np.sum((ve[ds] - B["te"][ds]) * 0.2)
        print(f"| {k * 1000:+.0f} ms | {residual_rms(B, sel, p):.4f} m/s² | {np.hypot(en, ee):.2f} m ({en:+.2f}, {ee:+.2f}) |")


def replay_csv(bin_path, tlog, d):
    r = subprocess.run([bin_path, "replay", tlog, "--csv-dir", d, "--no-score"], capture_output=True, text=True)
    if r.returncode != 0:
        sys.exit(f"error: replay {tlog}: {r.stderr.strip()}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--bin", default="target/release/quadposnet")
    ap.add_argument("--manifest", default="data/sitl-corpus/manifest.json")
    ap.add_argument("--corpus", default="out/corpus")
    ap.add_argument("--split", default="train,val")
    ap.add_argument("--models", default="lin,iso,axis,axis-weak-prior")
    ap.add_argument("--verbose", action="store_true")
    ap.add_argument("--drift", action="store_true", help="the drift-sigma report instead")
    ap.add_argument("--drift-scales", default="0.5,0.7,1.0")
    ap.add_argument("--segment-s", type=float, default=5.0)
    ap.add_argument("--shifts", default=None,
                    help="the velocity-pairing report at these shifts from the block's middle, s (e.g. -0.1,-0.05,0,0.05)")
    ap.add_argument("--closed-loop", dest="closed_loop", default=None, metavar="RUN_DIR",
                    help="with --shifts: one closed-loop flight's directory instead of the corpus")
    a = ap.parse_args()
    names = a.models.split(",")
    splits = a.split.split(",")
    flights = [f for f in json.load(open(a.manifest))["flights"] if f["split"] in splits and f["status"] == "ok"]
    if a.shifts:
        shifts = [float(k) for k in a.shifts.split(",")]
        if a.closed_loop:
            return closed_loop_shift_report(a, a.closed_loop, shifts)
        return shift_report(a, flights, shifts)
    res = {n: {} for n in names}
    per_flight = []
    with tempfile.TemporaryDirectory() as tmp:
        for f in flights:
            d = os.path.join(tmp, f["name"])
            os.makedirs(d)
            tlog = os.path.join(a.corpus, f["tlog"])
            r = subprocess.run([a.bin, "replay", tlog, "--csv-dir", d], capture_output=True, text=True)
            if r.returncode != 0:
                sys.exit(f"error: replay {tlog}: {r.stderr.strip()}")
            if a.drift:
                per_flight += [(wind_group(f["name"]), r) for r in drift_rows(blocks(d), a.segment_s)]
                continue
            for dur, start, errs in outages(blocks(d), names):
                key = (dur, "20 s after take-off" if start < 30 else "later")
                for n in names:
                    res[n].setdefault(key, []).append(errs[n][0])
                if a.verbose:
                    print(f["name"], dur, round(start), " ".join(f"{n} {e:.2f}" for n, (e, _) in errs.items()), flush=True)
    if a.drift:
        print(f"{len(flights)} flights ({a.split}); {len(per_flight)} outage starts")
        return drift_report(per_flight, [float(k) for k in a.drift_scales.split(",")], a.segment_s)
    print(f"{len(flights)} flights ({a.split}); drag-only dead reckoning, final error [m] median / p90 / worst (n)")
    keys = sorted({k for n in names for k in res[n]})
    print("| model | " + " | ".join(f"{d} s, {w}" for d, w in keys) + " | all 30 s | all 60 s |")
    print("|---" * (len(keys) + 3) + "|")
    for n in names:
        cells = []
        for k in keys:
            e = np.array(res[n][k])
            cells.append(f"{np.median(e):.2f} / {np.percentile(e, 90):.2f} / {e.max():.1f} ({len(e)})")
        for dur in (30, 60):
            e = np.concatenate([res[n][k] for k in keys if k[0] == dur])
            cells.append(f"{np.median(e):.2f} / {np.percentile(e, 90):.2f} / {e.max():.1f} ({len(e)})")
        print(f"| {n} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
