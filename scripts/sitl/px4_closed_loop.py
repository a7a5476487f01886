#!/usr/bin/env python3
"""The PX4 closed-loop harness: the daemon beside a real PX4 SITL (SIH) through a GNSS outage.

Run through `scripts/sitl/px4-closed-loop.sh` (it enters a loopback-only network namespace).
Each flight: PX4 SIH boots (../shared/tools/px4-sitl-sih); the ground station (pymavlink,
255/190 on the GCS link, udp 14550) sets EKF2_EV_CTRL and SYS_FAILURE_EN, reads the EKF2
parameters back, arms, takes off (NAV_TAKEOFF, then AUTO.LOITER holds), cuts GNSS with
MAV_CMD_INJECT_FAILURE (420: GPS, OFF), restores it (OK), lands. The daemon (release binary)
is on the onboard link (`udpin:127.0.0.1:14540`). Truth is SIH's ground truth
(HIL_STATE_QUATERNION); EKF2's fusion state comes from the PX4 shell
(`listener estimator_status_flags` / `estimator_aid_src_ev_pos`, polled about once a second).
Writes per-flight CSV, events, result.json and a table (stdout, table.md).
"""

import argparse
import bisect
import json
import math
import os
import re
import shutil
import signal
import struct
import subprocess
import sys
import threading
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import sitl_gcs as sg  # noqa: E402

PX4_DIR = os.path.join(sg.SHARED, "tools", "px4-sitl-sih")
DAEMON = (1, 197)
# PX4 main modes (custom_mode bits 16..23) and AUTO sub-modes (bits 24..31)
PX4_MAIN = {1: "MANUAL", 2: "ALTCTL", 3: "POSCTL", 4: "AUTO", 5: "ACRO", 6: "OFFBOARD",
            7: "STABILIZED"}
PX4_AUTO = {1: "READY", 2: "TAKEOFF", 3: "LOITER", 4: "MISSION", 5: "RTL", 6: "LAND"}
FAILURE_UNIT_GPS, FAILURE_OK, FAILURE_OFF = 4, 0, 1  # MAV_FAILURE_UNIT_SENSOR_GPS = 4
INT32 = 6  # MAV_PARAM_TYPE_INT32
# the EKF2 / failsafe parameters docs/px4.md names, read back from this PX4
READ_BACK = ["EKF2_EV_CTRL", "EKF2_EV_NOISE_MD", "EKF2_EVP_NOISE", "EKF2_EVP_GATE",
             "EKF2_EV_DELAY", "EKF2_EV_QMIN", "EKF2_EV_POS_X", "EKF2_GPS_CTRL", "EKF2_HGT_REF",
             "EKF2_NOAID_TOUT", "EKF2_GPS_P_GATE", "EKF2_REQ_NSATS", "COM_POS_FS_EPH",
             "SYS_FAILURE_EN", "SIM_GPS_USED",
             "MAV_1_CONFIG", "MAV_1_MODE", "MAV_1_RATE", "SER_TEL2_BAUD", "MIS_TAKEOFF_ALT"]

VARIANTS = {
    "none": "no daemon (EKF2 on GNSS, then inertial only)",
    "main": "the daemon as on main (VPE = EKF echo while GNSS is good)",
    "px4": "the daemon with the PX4 EV policy (VPE only while dead reckoning / blending)",
}


def px4_mode(custom_mode):
    main = (custom_mode >> 16) & 0xFF
    sub = (custom_mode >> 24) & 0xFF
    name = PX4_MAIN.get(main, str(main))
    return f"AUTO.{PX4_AUTO.get(sub, sub)}" if main == 4 else name


class Px4Sitl:
    """One PX4 SIH process (run-px4-sih.sh, instance 0); its console goes to px4.log."""

    def __init__(self, workdir):
        self.workdir = os.path.abspath(workdir)
        os.makedirs(self.workdir, exist_ok=True)
        self.log = open(os.path.join(self.workdir, "px4.log"), "w")
        self.proc = subprocess.Popen(["sh", os.path.join(PX4_DIR, "run-px4-sih.sh"),
                                      self.workdir, "0"], stdout=self.log,
                                     stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                     start_new_session=True)

    def listener(self, topic):
        """One `listener TOPIC -n 1` through the PX4 client; fields as a dict of strings."""
        try:
            out = subprocess.run([os.path.join(self.workdir, "pkg", "bin", "px4-listener"),
                                  topic, "-n", "1"], capture_output=True, text=True, timeout=5,
                                 cwd=os.path.join(self.workdir, "rootfs", "0")).stdout
        except (subprocess.TimeoutExpired, OSError):
            return {}
        fields = {}
        for ln in out.splitlines():
            m = re.match(r"\s*([a-z_0-9\[\]]+):\s*(.*)$", ln)
            if m:
                fields[m.group(1)] = m.group(2).strip()
        return fields

    def stop(self):
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGTERM)
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait()
        self.log.close()


class Px4Gcs(sg.Gcs):
    """The ArduPilot harness's ground station, speaking to PX4: PX4 mode names, ground truth
    (HIL_STATE_QUATERNION), ESTIMATOR_STATUS, parameter read-back."""

    def __init__(self, tlog_path, events):
        super().__init__(None, tlog_path, events, url="udpin:127.0.0.1:14550")
        self.gt = []         # (fc_s, lat_e7, lon_e7, alt_mm)
        self.est = []        # (fc_s, flags, pos_horiz_ratio, pos_horiz_accuracy)
        self.params = {}
        self.param_types = {}

    def _take(self, msg):
        t = msg.get_type()
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if t == "HEARTBEAT" and src == (1, 1):
            self.last[t] = msg
            mode = px4_mode(msg.custom_mode)
            armed = bool(msg.base_mode & 128)
            if mode != self.mode:
                self.modes.append((self.fc_ms / 1000.0, mode))
                self.ev("mode", mode=mode)
                self.mode = mode
            if armed != self.armed:
                self.ev("armed" if armed else "disarmed")
                self.armed = armed
            return
        super()._take(msg)
        fc = self.fc_ms / 1000.0
        if t == "HIL_STATE_QUATERNION":
            self.gt.append((fc, msg.lat, msg.lon, msg.alt))
        elif t == "ESTIMATOR_STATUS":
            if not self.est or self.est[-1][1] != msg.flags:
                self.ev("estimator_flags", flags=hex(msg.flags))
            self.est.append((fc, msg.flags, msg.pos_horiz_ratio, msg.pos_horiz_accuracy))
        elif t == "PARAM_VALUE":
            # PX4 sends integer parameters byte-wise in the float (MAV_PARAM_TYPE_INT32 = 6)
            v = msg.param_value
            if msg.param_type == INT32:
                v = struct.unpack("<i", struct.pack("<f", v))[0]
            self.params[msg.param_id] = v
            self.param_types[msg.param_id] = msg.param_type

    def set_mode_px4(self, main, sub=0):
        return self.command((1, 1), 176, 1, main, sub)

    def read_param(self, name, timeout_s=2.0):
        self.params.pop(name, None)
        for _ in range(3):
            self.m.mav.param_request_read_send(1, 1, name.encode(), -1)
            t0 = time.monotonic()
            while time.monotonic() - t0 < timeout_s / 3:
                self.pump(0.02)
                if name in self.params:
                    return self.params[name]
        return None

    def set_param_checked(self, name, value):
        if self.read_param(name) is None:
            raise RuntimeError(f"PX4 has no parameter {name}")
        ptype = self.param_types[name]
        wire = (struct.unpack("<f", struct.pack("<i", int(value)))[0] if ptype == INT32
                else float(value))
        self.m.mav.param_set_send(1, 1, name.encode(), wire, ptype)
        self.ev("param_set", name=name, value=value)
        self.pump(0.3)
        got = self.read_param(name)
        if got is None or abs(got - value) > 1e-6:
            raise RuntimeError(f"PX4 did not take {name} = {value} (reads back {got})")

    def rel_alt_m(self):
        p = self.last.get("LOCAL_POSITION_NED")
        return None if p is None else -p.z


class Poller(threading.Thread):
    """Polls EKF2's fusion flags and EV aid source through the PX4 shell, about once a second."""

    def __init__(self, sitl, gcs):
        super().__init__(daemon=True)
        self.sitl, self.gcs = sitl, gcs
        self.rows = []  # (fc_s, cs_gnss_pos, cs_ev_pos, ev fused, ev test_ratio, ev innov n, e)
        self.stop_ev = threading.Event()

    def run(self):
        while not self.stop_ev.is_set():
            fl = self.sitl.listener("estimator_status_flags")
            ev = self.sitl.listener("estimator_aid_src_ev_pos")
            fc = self.gcs.fc_s()

            def flag(*names):
                for n in names:
                    if n in fl:
                        return fl[n] == "True"
                return None
            inn = re.findall(r"-?[\d.]+(?:e-?\d+)?", ev.get("innovation", ""))
            tr = re.findall(r"-?[\d.]+(?:e-?\d+)?", ev.get("test_ratio", ""))
            self.rows.append((round(fc, 2), flag("cs_gnss_pos", "cs_gps"), flag("cs_ev_pos"),
                              ev.get("fused") == "True",
                              float(tr[0]) if tr else None,
                              float(inn[0]) if len(inn) > 0 else None,
                              float(inn[1]) if len(inn) > 1 else None))
            self.stop_ev.wait(0.7)


class NoGnssBeforeCut(RuntimeError):
    """PX4's own GNSS was gone before the harness cut it: the flight is flown again."""


def cut_gnss(gcs, off):
    """GNSS off / back. MAV_CMD_INJECT_FAILURE (GPS, OFF / OK) first; in this PX4 (main
    02e73e3b, SIH) nothing handles it for the simulated GPS (no ACK, the fix stays: the handler
    is simulator_mavlink's), so SIM_GPS_USED does the cut: below 4 satellites sensor_gps_sim
    publishes fix_type 0, as a receiver that lost its fix would."""
    r = gcs.command((1, 1), 420, FAILURE_UNIT_GPS, FAILURE_OFF if off else FAILURE_OK, 0,
                    ack_timeout_s=1.0)
    gcs.set_param_checked("SIM_GPS_USED", 0 if off else 10)
    gcs.ev("gnss_cut" if off else "gnss_restored", inject_failure_ack=r)


def daemon_config(path, args, rec_dir):
    with open(path, "w") as f:
        f.write(f"""# written by scripts/sitl/px4_closed_loop.py
[link]
address = "udpin:127.0.0.1:14540"
[record]
dir = "{rec_dir}"
[model]
path = "{os.path.abspath(args.model)}"
[switching]
recovery = "{args.recovery}"
""")


def binary_for(variant, args):
    return {"main": args.main_binary, "px4": args.binary}.get(variant)


def fly(variant, args, out_dir):
    """One flight; returns the ground station's record, the poller and the key times."""
    os.makedirs(out_dir, exist_ok=True)
    events, times = [], {}
    sitl = Px4Sitl(os.path.join(out_dir, "px4"))
    gcs, daemon, poller = None, None, None
    try:
        gcs = Px4Gcs(os.path.join(out_dir, "gcs.tlog"), events)
        gcs.wait(lambda g: g.mode is not None, 60, "PX4's HEARTBEAT")
        # truth 10 Hz, estimator status 5 Hz, LPN 10 Hz, GPS 5 Hz, origin
        gcs.request_streams({115: 10, 230: 5, 32: 10, 24: 5, 33: 10})
        gcs.command((1, 1), 512, 49)
        gcs.wait(lambda g: "GPS_RAW_INT" in g.last and g.last["GPS_RAW_INT"].fix_type >= 3
                 and "LOCAL_POSITION_NED" in g.last, 60, "a GPS fix and a local position")
        defaults = {n: gcs.read_param(n) for n in ("EKF2_EV_CTRL", "SYS_FAILURE_EN")}
        gcs.ev("param_defaults", **defaults)
        gcs.set_param_checked("SYS_FAILURE_EN", 1)
        gcs.set_param_checked("EKF2_EV_CTRL", args.ev_ctrl)
        gcs.set_param_checked("MIS_TAKEOFF_ALT", args.alt)
        params = {n: gcs.read_param(n) for n in READ_BACK}
        params.update({f"{k} (before the harness set it)": v for k, v in defaults.items()})
        gcs.ev("params", **{k: v for k, v in params.items()})
        poller = Poller(sitl, gcs)
        poller.start()
        b = binary_for(variant, args)
        if b is not None:
            cfg = os.path.join(out_dir, "daemon.toml")
            daemon_config(cfg, args, os.path.join(out_dir, "daemon-tlogs"))
            daemon = sg.start_daemon(b, cfg, os.path.join(out_dir, "daemon.log"))
            gcs.wait(lambda g: any("GNSS healthy" in t[3] for t in g.texts if t[1] == "1/197")
                     or any(n[1] == "QPN_SIG" for n in g.named), 60, "the daemon's telemetry")
        if gcs.origin is None:
            gcs.command((1, 1), 512, 49)
        t0 = gcs.fc_s()
        while gcs.command((1, 1), 400, 1) != 0:
            if gcs.fc_s() - t0 > 60:
                raise RuntimeError(f"arming refused: {[t[3] for t in gcs.texts][-3:]}")
            gcs.wait_fc(2.0)
        gcs.ev("armed_ok")
        if gcs.command((1, 1), 22, 0, 0, 0, float("nan"), float("nan"), float("nan"),
                       float("nan")) != 0:
            raise RuntimeError("NAV_TAKEOFF refused")
        gcs.wait(lambda g: (g.rel_alt_m() or 0) >= args.alt * 0.9, 60, f"climb to {args.alt} m")
        gcs.wait(lambda g: g.mode == "AUTO.LOITER", 30, "AUTO.LOITER after the takeoff")
        times["hold"] = gcs.fc_s()
        gcs.wait_fc(args.cut_at)
        fix = gcs.last["GPS_RAW_INT"].fix_type if "GPS_RAW_INT" in gcs.last else None
        if fix is None or fix < 3:
            # PX4 SIH's simulated GPS sometimes stops by itself (fix_type 0, "no GPS", from
            # seconds after the harness saw a fix to the end): such a flight tests nothing
            raise NoGnssBeforeCut(f"PX4's GPS had no fix before the cut (fix_type {fix})")
        # the fix can drop (and the daemon see it) while cut_gnss still waits for its answers
        times["cut_cmd"] = gcs.fc_s()
        cut_gnss(gcs, True)
        times["cut"] = gcs.fc_s()
        gcs.wait_fc(args.outage)
        cut_gnss(gcs, False)
        times["restore"] = gcs.fc_s()
        gcs.wait_fc(args.after)
        times["end"] = gcs.fc_s()
        gcs.command((1, 1), 21)  # NAV_LAND
        gcs.pump(1.0)
        return gcs, poller, times, params
    finally:
        if poller is not None:
            poller.stop_ev.set()
        sg.stop_daemon(daemon)
        if gcs is not None:
            gcs.close()
        sitl.stop()
        with open(os.path.join(out_dir, "events.jsonl"), "w") as f:
            for e in events:
                f.write(json.dumps(e, default=str) + "\n")


def interp(series, t):
    """Linear interpolation of [(t, value...)] at t (None outside)."""
    ts = [s[0] for s in series]
    i = bisect.bisect_left(ts, t)
    if i == 0 or i >= len(series):
        return None
    a, b = series[i - 1], series[i]
    if b[0] - a[0] > 1.0:
        return None
    w = (t - a[0]) / (b[0] - a[0]) if b[0] > a[0] else 0.0
    return [x + (y - x) * w for x, y in zip(a[1:], b[1:])]


def analyse(gcs, poller, times, params, variant, out_dir):
    """Errors of EKF2's LOCAL_POSITION_NED against SIH truth by phase; EV fusion by phase."""
    cut, restore, end = times["cut"], times["restore"], times["end"]
    origin = gcs.origin
    r = {"variant": variant, "params": params, "outage_s": round(restore - cut, 1)}
    if origin is None or not gcs.gt:
        r["error"] = "no origin or no ground truth (HIL_STATE_QUATERNION)"
        return r
    truth = [(t, *sg.ne_from_latlon(la, lo, origin)) for t, la, lo, _ in gcs.gt]
    rows = []
    for t, x, y, _z, _vx, _vy in gcs.lpn:
        tr = interp(truth, t)
        if tr is None:
            continue
        rows.append((t, x, y, tr[0], tr[1], math.hypot(x - tr[0], y - tr[1])))
    vpe_t = [v[0] for v in gcs.vpe]
    vpe_err = []
    for t, x, y, _z in gcs.vpe:
        tr = interp(truth, t)
        if tr is not None:
            vpe_err.append((t, math.hypot(x - tr[0], y - tr[1])))
    with open(os.path.join(out_dir, "track.csv"), "w") as f:
        f.write("fc_s,t_from_cut_s,ekf_n_m,ekf_e_m,truth_n_m,truth_e_m,ekf_err_m\n")
        for t, x, y, tn, te, e in rows:
            f.write(f"{t:.3f},{t - cut:.3f},{x:.3f},{y:.3f},{tn:.3f},{te:.3f},{e:.3f}\n")
    with open(os.path.join(out_dir, "ekf2.csv"), "w") as f:
        f.write("fc_s,cs_gnss_pos,cs_ev_pos,ev_fused,ev_test_ratio,ev_innov_n_m,ev_innov_e_m\n")
        for p in poller.rows:
            f.write(",".join("" if v is None else str(v) for v in p) + "\n")

    def phase(a, b):
        e = [x[5] for x in rows if a <= x[0] < b]
        return (round(max(e), 2), round(sum(e) / len(e), 2)) if e else (None, None)
    r["before_cut_max_mean_m"] = phase(times["hold"], cut)
    r["outage_max_mean_m"] = phase(cut, restore)
    r["at_restore_m"] = phase(restore - 1.0, restore)[1]
    for name, (a, b) in {"tracking": (times["hold"], cut), "outage": (cut, restore)}.items():
        e = [x[1] for x in vpe_err if a <= x[0] < b]
        r[f"vpe_err_{name}_max_mean_m"] = ((round(max(e), 2), round(sum(e) / len(e), 2))
                                           if e else None)
    e10 = [x[1] for x in vpe_err if cut <= x[0] < cut + 10.0]
    r["vpe_err_at_cut_plus_10s_m"] = round(e10[-1], 2) if e10 else None
    lp10 = [x[5] for x in rows if cut <= x[0] < cut + 10.0]
    r["ekf_err_at_cut_plus_10s_m"] = round(lp10[-1], 2) if lp10 else None
    r["after_restore_max_mean_m"] = phase(restore, end)
    r["last_10s_mean_m"] = phase(end - 10.0, end)[1]
    # the largest step of the EKF position between two LPN samples (a reset), by phase
    steps = []
    for a, b in zip(gcs.lpn, gcs.lpn[1:]):
        dt = b[0] - a[0]
        if 0 < dt < 0.5:
            pred = (a[1] + a[4] * dt, a[2] + a[5] * dt)
            steps.append((b[0], math.hypot(b[1] - pred[0], b[2] - pred[1])))

    def max_step(a, b):
        s = [x for x in steps if a <= x[0] < b]
        return max(s, key=lambda x: x[1]) if s else None
    for name, (a, b) in {"step_at_cut": (cut, cut + 10.0),
                         "step_at_restore": (restore, restore + 15.0)}.items():
        s = max_step(a, b)
        r[name] = None if s is None else {"m": round(s[1], 2), "t_s": round(s[0] - cut, 2)}
    # how far the vehicle really moved in the 15 s after the restore (flying back to the held
    # point after EKF2's position reset, or staying put)
    t_a, t_b = interp(truth, restore), interp(truth, min(restore + 15.0, end - 0.5))
    r["truth_moved_after_restore_m"] = (round(math.hypot(t_b[0] - t_a[0], t_b[1] - t_a[1]), 2)
                                        if t_a and t_b else None)
    # EV fusion from the PX4 shell, by phase
    pol = poller.rows

    def frac(a, b, idx):
        v = [p[idx] for p in pol if a <= p[0] < b and p[idx] is not None]
        return f"{sum(1 for x in v if x)}/{len(v)}" if v else None
    for name, (a, b) in {"tracking": (times["hold"], cut), "outage": (cut + 3.0, restore),
                         "after": (restore + 15.0, end)}.items():
        r[f"cs_ev_pos_{name}"] = frac(a, b, 2)
        r[f"cs_gnss_pos_{name}"] = frac(a, b, 1)
        tr = [p[4] for p in pol if a <= p[0] < b and p[4] is not None and p[3]]
        r[f"ev_test_ratio_max_{name}"] = round(max(tr), 3) if tr else None
    ev_on = [p[0] for p in pol if p[2]]
    r["cs_ev_pos_first_after_cut_s"] = next(
        (round(t - cut, 2) for t in ev_on if t >= cut), None)
    ev_off = [p[0] for p in pol if p[0] > restore and p[2] is False]
    r["cs_ev_pos_off_after_restore_s"] = round(ev_off[0] - restore, 2) if ev_off else None
    r["vpe_on_gcs_link"] = {
        "tracking": sum(1 for t in vpe_t if times["hold"] <= t < times.get("cut_cmd", cut)),
        "outage": sum(1 for t in vpe_t if cut <= t < restore),
        "after": sum(1 for t in vpe_t if restore <= t < end)}
    r["vpe_last_after_restore_s"] = (round(vpe_t[-1] - restore, 2)
                                     if vpe_t and vpe_t[-1] > restore else None)
    gn = [(t, f) for t, f, _, _ in gcs.est]
    r["modes"] = [m for _, m in gcs.modes]
    # up to 1 s before our own NAV_LAND: a mode is stamped with the FC time of the last
    # message before its HEARTBEAT, so the LAND we command at `end` can carry a stamp at `end`
    # (seen: 41.38 s after the cut with end at 41.4 s); a failsafe comes at the cut or restore
    hold_end = end - 1.0
    r["stayed_in_hold"] = all(m == "AUTO.LOITER" for t, m in gcs.modes if cut <= t < hold_end)
    r["first_mode_change_after_cut_s"] = next(
        (round(t - cut, 2) for t, m in gcs.modes
         if cut <= t < hold_end and m != "AUTO.LOITER"), None)
    r["dr_untrusted_after_cut_s"] = next(
        (round(t[0] - cut, 2) for t in gcs.texts
         if t[1] == "1/197" and "DR untrusted" in t[3] and t[0] >= cut), None)
    r["px4_texts"] = sorted({t[3] for t in gcs.texts if t[1] == "1/1" and cut - 1 <= t[0] <= end})
    r["daemon_texts"] = [f"{round(t[0] - cut, 1)} {t[3]}" for t in gcs.texts if t[1] == "1/197"]
    r["estimator_flags_seen"] = sorted({hex(f) for t, f in gn if cut <= t < end})
    return r


def check(r):
    """Pass criteria of a `px4` flight (this tree's daemon); returns a list of failures."""
    if "error" in r:
        return [r["error"]]

    def ratio(k):
        v = r.get(k)
        n, d = (int(x) for x in v.split("/")) if v else (0, 0)
        return n, d
    bad = []
    n, d = ratio("cs_ev_pos_tracking")
    if d == 0 or n != 0:
        bad.append(f"EKF2 fused EV while GNSS was good ({n}/{d} polls)")
    if r["vpe_on_gcs_link"]["tracking"] != 0:
        bad.append(f"{r['vpe_on_gcs_link']['tracking']} VPEs while GNSS was good")
    # once the daemon judges its dead reckoning untrusted it stops the VPE on purpose and
    # PX4's own failsafe takes over: then only what came before counts
    untrusted = r.get("dr_untrusted_after_cut_s")
    n, d = ratio("cs_ev_pos_outage")
    if untrusted is None and (d == 0 or n < d * 0.8):
        bad.append(f"EKF2 did not fuse EV in the outage ({n}/{d} polls)")
    if r.get("cs_ev_pos_first_after_cut_s") is None or r["cs_ev_pos_first_after_cut_s"] > 2.5:
        bad.append(f"EV fusion started {r.get('cs_ev_pos_first_after_cut_s')} s after the cut")
    n, d = ratio("cs_ev_pos_after")
    if n != 0:
        bad.append(f"EKF2 still fused EV 15 s after the restore ({n}/{d} polls)")
    left = r.get("first_mode_change_after_cut_s")
    if left is not None and (untrusted is None or left < untrusted):
        bad.append(f"left AUTO.LOITER {left} s after the cut with the VPE trusted: "
                   f"{r.get('modes')}")
    return bad


def table(results):
    keys = [("before_cut_max_mean_m", "EKF2 err before cut max/mean m"),
            ("outage_max_mean_m", "outage max/mean m"), ("at_restore_m", "at restore m"),
            ("after_restore_max_mean_m", "after restore max/mean m"),
            ("ekf_err_at_cut_plus_10s_m", "EKF2 err 10 s after cut m"),
            ("vpe_err_at_cut_plus_10s_m", "VPE err 10 s after cut m"),
            ("vpe_err_tracking_max_mean_m", "VPE err while GNSS good max/mean m"),
            ("step_at_cut", "largest EKF step after cut"),
            ("step_at_restore", "largest EKF step after restore"),
            ("truth_moved_after_restore_m", "vehicle moved in 15 s after restore m"),
            ("cs_ev_pos_tracking", "cs_ev_pos while GNSS good"),
            ("cs_ev_pos_outage", "cs_ev_pos in outage"),
            ("cs_ev_pos_after", "cs_ev_pos 15 s after restore"),
            ("cs_gnss_pos_after", "cs_gnss_pos 15 s after restore"),
            ("vpe_on_gcs_link", "VPE seen (tracking/outage/after)"),
            ("stayed_in_hold", "stayed in AUTO.LOITER")]
    head = "| | " + " | ".join(r["variant"] for r in results) + " |"
    lines = [head, "|---" * (len(results) + 1) + "|"]
    for k, label in keys:
        cells = []
        for r in results:
            v = r.get(k, r.get("error", ""))
            if isinstance(v, dict) and "m" in v:
                v = f"{v['m']} m at {v['t_s']} s"
            elif isinstance(v, dict):
                v = "/".join(str(x) for x in v.values())
            elif isinstance(v, (list, tuple)):
                v = "/".join(str(x) for x in v)
            cells.append(str(v))
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--variants", default="none,main,px4",
                    help="comma list of " + ", ".join(f"{k} ({v})" for k, v in VARIANTS.items()))
    ap.add_argument("--model", default=os.path.join(sg.REPO, "models", "sitl-mh-heading-s0.onnx"))
    ap.add_argument("--binary", default=os.path.join(sg.REPO, "target", "release", "quadposnet"),
                    help="the daemon for variant px4 (this tree)")
    ap.add_argument("--main-binary", default=os.path.join(os.path.dirname(sg.REPO), "main",
                                                          "target", "release", "quadposnet"),
                    help="the daemon for variant main")
    ap.add_argument("--out", default=os.path.join(sg.REPO, "out", "px4-sitl"))
    ap.add_argument("--ev-ctrl", type=int, default=1, help="EKF2_EV_CTRL (1: horizontal pos)")
    ap.add_argument("--alt", type=float, default=5.0)
    ap.add_argument("--cut-at", type=float, default=15.0, help="s of hold before the cut")
    ap.add_argument("--outage", type=float, default=30.0)
    ap.add_argument("--after", type=float, default=30.0, help="s of hold after the restore")
    ap.add_argument("--recovery", default="blend", choices=["blend", "immediate", "hold"],
                    help="the daemon's [switching] recovery (hold: VPE until command 31012, "
                    "which the harness never sends: EKF2 meets GNSS again with EV still on)")
    ap.add_argument("--check", action="store_true",
                    help="exit 1 unless the px4 flight passes: no EV while GNSS good, EV in the "
                    "outage within 2.5 s, none 15 s after the restore, no failsafe while the daemon "
                    "trusts its dead reckoning")
    args = ap.parse_args()
    args.out = os.path.abspath(args.out)
    sg.check_namespace()
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    results = []
    for v in args.variants.split(","):
        if v not in VARIANTS:
            raise SystemExit(f"unknown variant {v}")
        d = os.path.join(args.out, v)
        shutil.rmtree(d, ignore_errors=True)
        t0 = time.monotonic()
        print(f"== px4/{v}: flying", flush=True)
        retried = None
        for attempt in (1, 2):
            try:
                gcs, poller, times, params = fly(v, args, d)
                r = analyse(gcs, poller, times, params, v, d)
            except NoGnssBeforeCut as e:
                r = {"variant": v, "error": f"flight failed: {e}"}
                if attempt == 1:
                    retried = str(e)
                    print(f"== px4/{v}: {e}; flying it once more", flush=True)
                    shutil.rmtree(d, ignore_errors=True)
                    continue
            except (RuntimeError, TimeoutError) as e:
                r = {"variant": v, "error": f"flight failed: {e}"}
            break
        if retried is not None:
            r["retried_because"] = retried
        r["host_s"] = round(time.monotonic() - t0, 1)
        print(json.dumps(r, default=str), flush=True)
        with open(os.path.join(d, "result.json"), "w") as f:
            json.dump(r, f, indent=1, default=str)
        results.append(r)
    md = table(results)
    print(md)
    with open(os.path.join(args.out, "table.md"), "w") as f:
        f.write(md + "\n")
    if args.check:
        bad = [f"{r['variant']}: {b}" for r in results if r["variant"] == "px4" for b in check(r)]
        for b in bad:
            print("FAIL", b)
        print(f"px4 closed loop: {'FAILED' if bad else 'passed'}")
        return 1 if bad else 0
    return 0


if __name__ == "__main__":
    sys.exit(main())
