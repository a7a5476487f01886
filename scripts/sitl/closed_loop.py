#!/usr/bin/env python3
"""The closed-loop harness: the daemon flying a real ArduCopter 4.5.5 SITL through a GNSS outage.

Run through `scripts/sitl/closed-loop.sh` (it enters a loopback-only network namespace).
Each flight: SITL boots with the ExternalNav parameters (and optionally the noise and wind of
the shared noisy flights); the ground station (pymavlink, 255/190 on SERIAL0) takes off in
GUIDED, starts the daemon's periodic trajectory with 31011, cuts GNSS with SIM_GPS_DISABLE for
the outage, restores it, lands. Truth is SIM_STATE. The same flight is flown without the daemon
(stock EKF3; EKF3 with drag-fusion dead reckoning), the ground station streaming the same plan
(`quadposnet fly --dry-run`). Writes a table (stdout, table.md), per-flight CSV, events, plots.
"""

import argparse
import bisect
import csv
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import sitl_gcs as sg  # noqa: E402

DAEMON = (1, 197)

# Named scenarios (issue 10 item 2). Durations are FC (simulated) seconds.
CASES = {
    # check_end_m: 18.7 m is where the stock EKF3 failsafe landing ended this outage (issue 11)
    "nominal": dict(doc="40 s outage mid-trajectory, noise and 4 m/s wind", outage_s=40,
                    check_end_m=18.7),
    "ci": dict(doc="short CI case: 15 s outage at speed-up 4, noise and wind", outage_s=15,
               speedup=4, variants=["daemon"], after_s=20, cut_at_s=20, check_end_m=15.0),
    "no-extnav-buffers": dict(doc="VISO_TYPE / EK3_SRC2_POSXY set at run time, no reboot",
                              outage_s=40, runtime_extnav=True),
    "fc-reboot": dict(doc="autopilot reboots during dead reckoning (on the ground: a reboot in "
                      "flight drops the vehicle)", ground_reboot=True),
    "gnss-glitch": dict(doc="GNSS jumps 25 m for 40 s instead of dropping out", outage_s=40,
                        glitch_m=25.0),
    "link-drop": dict(doc="daemon <-> autopilot link cut for 4 s, 10 s into the outage",
                      outage_s=40, link_drop=(10.0, 4.0)),
    "speedup4": dict(doc="the nominal flight at SITL speed-up 4 (FC time != host time)",
                     outage_s=40, speedup=4),
    "long-outage": dict(doc="120 s outage: sigma may cross the abort (10 m) and untrusted (15 m) limits",
                        outage_s=120, after_s=20),
    "sigma-limit": dict(doc="300 s outage: sigma crosses the trajectory's abort (10 m), then the "
                        "untrusted limit (15 m): hold, then hand back to the failsafe",
                        outage_s=300, after_s=20, check_end_m=1e9, variants=["daemon"]),
}


def gcs_streams(args):
    """The ground station's streams (message id: Hz). With --record-imu, gcs.tlog is also a
    training tlog (`train --tlog-train-truth`): RAW_IMU at 100 Hz, ATTITUDE and
    LOCAL_POSITION_NED at 50 Hz besides the SIM_STATE truth (the corpus's rates)."""
    rates = {108: 50, 33: 10, 32: 10, 24: 5, 193: 5, 30: 10, 49: 1, 1: 2}
    if getattr(args, "record_imu", False):
        rates.update({27: 100, 30: 50, 32: 50})
    return rates


def daemon_config(path, args, link_port, rec_dir, estimator="filter"):
    with open(path, "w") as f:
        f.write(f"""# written by scripts/sitl/closed_loop.py
[vision]
estimator = "{estimator}"
[link]
address = "tcpout:127.0.0.1:{link_port}"
[record]
dir = "{rec_dir}"
[model]
path = "{os.path.abspath(args.model)}"
[trajectory]
enabled = true
shape = "{args.shape}"
amplitude_m = {args.amplitude}
peak_to_peak_m = {args.period}
speed_mps = {args.speed}
heading_deg = {args.heading}
heading_from_vehicle = false
leg_m = {args.leg}
legs = {args.legs}
nose = "{args.nose}"
turn_s = {args.turn_s}
box_half_size_m = {args.leg + 15.0}
max_speed_mps = {max(5.0, args.speed * 1.5)}
""")


def plan(args, cfg_path, out_dir):
    """The daemon's own plan (fly --dry-run) as rows of floats, for the no-daemon flights."""
    d = os.path.join(out_dir, "plan")
    subprocess.run([args.binary, "--config", cfg_path, "fly", "--dry-run", "--out", d],
                   check=True, stdout=subprocess.DEVNULL)
    with open(os.path.join(d, "trajectory.csv")) as f:
        rows = [[float(x) for x in r] for r in list(csv.reader(f))[1:]]
    return rows


class PlanStreamer:
    """Streams the plan as SET_POSITION_TARGET_LOCAL_NED at 20 Hz of FC time from `origin`."""

    def __init__(self, rows, origin, t0_fc):
        self.rows, self.origin, self.t0 = rows, origin, t0_fc
        self.times = [r[0] for r in rows]
        self.next_fc = t0_fc
        self.active = True

    def __call__(self, g):
        if not self.active:
            return
        now = g.fc_s()
        if now < self.next_fc:
            return
        self.next_fc = now + 0.05
        i = min(bisect.bisect_left(self.times, now - self.t0), len(self.rows) - 1)
        r = self.rows[i]
        o = self.origin
        g.setpoint((o[0] + r[1], o[1] + r[2], o[2] + r[3]), r[4:7], r[7:10], r[10], int(r[11]))


def fly(case, variant, args, out_dir):
    """One flight; returns its raw record (the Gcs) and the key times."""
    c = CASES[case]
    speedup = c.get("speedup", args.speedup)
    params = list(sg.GUIDED_PARAMS)
    is_daemon = variant.startswith("daemon")
    if args.noise:
        params += sg.NOISE_WIND_PARAMS
    if is_daemon and not c.get("runtime_extnav"):
        params += sg.EXTNAV_PARAMS
    if variant == "drag":
        params += sg.DRAG_PARAMS
    os.makedirs(out_dir, exist_ok=True)
    events = []
    sitl = sg.Sitl(os.path.join(out_dir, "sitl"), params, speedup=speedup,
                   instance=args.instance)
    gcs = None
    daemon = None
    relay = None
    times = {}
    try:
        gcs = sg.Gcs(sitl.port(0), os.path.join(out_dir, "gcs.tlog"), events)
        gcs.speedup_hint = float(speedup)
        gcs.wait(lambda g: g.mode is not None, 60, "the autopilot's HEARTBEAT")
        gcs.request_streams(gcs_streams(args))
        cfg_path = os.path.join(out_dir, "daemon.toml")
        link_port = sitl.port(1)
        if c.get("link_drop"):
            link_port = 15762 + args.instance
            relay = sg.TcpRelay(link_port, sitl.port(1))
        daemon_config(cfg_path, args, link_port, os.path.join(out_dir, "daemon-tlogs"),
                      "chain" if variant == "daemon-chain" else "filter")
        if is_daemon:
            daemon = sg.start_daemon(args.binary, cfg_path, os.path.join(out_dir, "daemon.log"))
        gcs.wait(lambda g: g.ekf_uses_gps(), 150, "EKF3 using GPS (flags 0x33f, 3D fix, origin)")
        gcs.request_streams(gcs_streams(args))
        gcs.ev("ekf_ready")
        if c.get("ground_reboot"):
            return gcs, fly_ground_reboot(gcs, sitl, times), sitl, daemon
        if c.get("runtime_extnav"):
            pass  # set after arming below: VisOdom would fail the pre-arm checks otherwise
        if is_daemon:
            gcs.wait(lambda g: any(n[1] == "QPN_SIG" for n in g.named), 30,
                     "the daemon's telemetry (NAMED_VALUE_FLOAT via the autopilot)")
            # the daemon trusts GNSS only after its hysteresis (host time: longer in FC time
            # at a speed-up)
            gcs.wait(lambda g: any("GNSS healthy" in t[3] for t in g.texts if t[1] == "1/197"),
                     120, "the daemon to trust GNSS ('QPN: GNSS healthy')")
        arm_and_takeoff(gcs, args.alt)
        if c.get("runtime_extnav"):
            for name, value in sg.EXTNAV_PARAMS:
                gcs.set_param(name, value)
                gcs.pump(0.05)
        gcs.wait_fc(3.0)
        start = gcs.last["LOCAL_POSITION_NED"]
        origin = (start.x, start.y, start.z)
        times["traj_start"] = gcs.fc_s()
        streamer = None
        if is_daemon:
            r = gcs.command(DAEMON, 31011, 1)
            gcs.ev("traj_command", result=r)
            if r != 0:
                raise RuntimeError(f"the daemon refused 31011 (result {r})")
        else:
            streamer = PlanStreamer(plan(args, cfg_path, out_dir), origin, times["traj_start"])
            gcs.on_tick = streamer
        gcs.wait_fc(c.get("cut_at_s", args.cut_at))
        times["cut"] = gcs.fc_s()
        if c.get("glitch_m"):
            # SIM_GPS_GLITCH_X/Y are latitude/longitude offsets in degrees
            gcs.set_param("SIM_GPS_GLITCH_X", c["glitch_m"] / 111320.0)
            gcs.ev("gnss_glitch_on", m=c["glitch_m"])
        else:
            gcs.set_param("SIM_GPS_DISABLE", 1)
            gcs.ev("gnss_cut")
        outage = c.get("outage_s", args.outage)
        if c.get("link_drop") and relay is not None:
            at, dur = c["link_drop"]
            gcs.wait_fc(at)
            relay.cut()
            times["link_cut"] = gcs.fc_s()
            gcs.ev("link_cut")
            gcs.wait_fc(dur)
            relay.restore()
            times["link_restored"] = gcs.fc_s()
            gcs.ev("link_restored")
            gcs.wait_fc(outage - at - dur)
        else:
            gcs.wait_fc(outage)
        times["restore"] = gcs.fc_s()
        if c.get("glitch_m"):
            gcs.set_param("SIM_GPS_GLITCH_X", 0)
        else:
            gcs.set_param("SIM_GPS_DISABLE", 0)
        gcs.ev("gnss_restore")
        gcs.wait_fc(c.get("after_s", args.after))
        # the message clock (not the extrapolated one): every report after the command is later
        times["land"] = gcs.fc_ms / 1000.0
        if streamer is not None:
            streamer.active = False
        if is_daemon:
            gcs.command(DAEMON, 31011, 0)
        gcs.set_mode(sg.LAND)
        gcs.ev("land_command")
        try:
            gcs.wait(lambda g: not g.armed, 90, "disarm after LAND")
        except TimeoutError as e:
            gcs.ev("land_timeout", error=str(e))
        times["end"] = gcs.fc_s()
        return gcs, times, sitl, daemon
    finally:
        if gcs is not None:
            gcs.on_tick = None
            gcs.close()
        sg.stop_daemon(daemon)
        sitl.stop()
        if relay is not None:
            relay.cut()
        with open(os.path.join(out_dir, "events.jsonl"), "w") as f:
            for e in events:
                f.write(json.dumps(e) + "\n")
        with open(os.path.join(out_dir, "times.json"), "w") as f:
            json.dump(times, f, indent=1)


def arm_and_takeoff(gcs, alt_m):
    """GUIDED, arm (retrying while pre-arm checks settle), NAV_TAKEOFF, climb."""
    gcs.wait(lambda g: g.set_mode(sg.GUIDED) == 0, 60, "GUIDED accepted")
    t0 = gcs.fc_s()
    while True:
        if gcs.command((1, 1), 400, 1) == 0:
            break
        if gcs.fc_s() - t0 > 90:
            pre = [t[3] for t in gcs.texts if "PreArm" in t[3]][-3:]
            raise RuntimeError(f"arming refused for 90 s: {pre}")
        gcs.wait_fc(2.0)
    gcs.ev("armed_ok")
    if gcs.command((1, 1), 22, 0, 0, 0, 0, 0, 0, alt_m) != 0:
        raise RuntimeError("NAV_TAKEOFF refused")
    gcs.wait(lambda g: (g.rel_alt_m() or 0) >= alt_m * 0.95, 60, f"climb to {alt_m} m")


def fly_ground_reboot(gcs, sitl, times):
    """GNSS cut on the ground (the daemon dead-reckons, EKF on ExtNav), then the autopilot
    reboots: it comes back without GNSS, on source set 1, with no position of its own.

    FC times after the reboot are on the new boot clock; `times` keeps both ("*_new" keys)."""
    gcs.wait_fc(5.0)
    times["cut"] = gcs.fc_s()
    gcs.set_param("SIM_GPS_DISABLE", 1)
    gcs.ev("gnss_cut")
    n0 = len(gcs.texts)
    gcs.wait(lambda g: any("EKF on ExtNav" in t[3] and t[1] == "1/197" for t in g.texts[n0:]),
             30, "the daemon to put the EKF on ExtNav ('QPN: EKF on ExtNav')")
    times["extnav"] = gcs.fc_s()
    gcs.wait_fc(5.0)
    times["reboot"] = gcs.fc_s()
    n_pre = len(gcs.lpn)
    n1 = len(gcs.texts)
    gcs.ev("reboot_command", result=gcs.command((1, 1), 246, 1, ack_timeout_s=2.0))
    host_reboot = time.monotonic()
    # the re-exec'd autopilot streams only its defaults: no timed messages until asked again
    gcs.wait(lambda g: any(t[1] == "1/1" and "ArduPilot Ready" in t[3] for t in g.texts[n1:]),
             60, "the rebooted autopilot ('ArduPilot Ready')")
    gcs.request_streams(gcs_streams(None))
    gcs.wait(lambda g: any(e["kind"] == "fc_clock_reset" for e in g.events), 30,
             "the new boot clock")
    times["rebooted_host_s"] = round(time.monotonic() - host_reboot, 2)
    times["rebooted_new"] = gcs.fc_s()
    wait_daemon_text(gcs, "EKF on ExtNav", n1, 60, times, "reselected_new")
    gcs.wait_fc(15.0)
    times["restore_new"] = gcs.fc_s()
    gcs.set_param("SIM_GPS_DISABLE", 0)
    gcs.ev("gnss_restore")
    wait_daemon_text(gcs, "EKF on GPS", len(gcs.texts), 120, times, "back_on_gps_new")
    gcs.wait_fc(5.0)
    times["end_new"] = gcs.fc_s()
    times["_lpn_before"] = gcs.lpn[n_pre - 1] if n_pre else None
    times["_texts_from"] = n1
    return times


def wait_daemon_text(gcs, needle, since, timeout_s, times, key):
    """Wait for a daemon STATUSTEXT containing `needle` after text `since`; note its FC time
    in times[key], or the timeout as an event."""
    try:
        gcs.wait(lambda g: any(needle in t[3] and t[1] == "1/197" for t in g.texts[since:]),
                 timeout_s, f"the daemon's '{needle}'")
        times[key] = gcs.fc_s()
    except TimeoutError as e:
        gcs.ev(f"{key}_timeout", error=str(e))


def analyse_ground_reboot(gcs, times, variant):
    """What the rebooted EKF did with the daemon's VPE (FC seconds of each boot)."""
    r = {"variant": variant,
         "t_extnav_after_cut": round(times["extnav"] - times["cut"], 2),
         "reboot_host_s": times.get("rebooted_host_s")}
    before = times.pop("_lpn_before", None)
    n_texts = times.pop("_texts_from", 0)
    t_new = times.get("rebooted_new")
    if "reselected_new" in times and t_new is not None:
        r["t_reselected_after_back"] = round(times["reselected_new"] - t_new, 2)
    else:
        r["error"] = "the daemon did not put the rebooted EKF on ExtNav"
    after = [row for row in gcs.lpn if t_new is not None and row[0] >= t_new
             and row[0] <= times.get("restore_new", 1e9)]
    r["lpn_after_reboot"] = len(after)
    if before is not None and after:
        # on the ground the vehicle does not move: the new EKF should sit where the old one was
        r["ekf_step_m"] = round(math.hypot(after[-1][1] - before[1], after[-1][2] - before[2]), 2)
    vpe_after = [v for v in gcs.vpe if t_new is not None and v[0] >= t_new]
    if after and vpe_after:
        last = after[-1]
        v = min(vpe_after, key=lambda v: abs(v[0] - last[0]))
        r["ekf_minus_vpe_m"] = round(math.hypot(last[1] - v[1], last[2] - v[2]), 2)
    if "back_on_gps_new" in times:
        r["t_back_on_gps_after_restore"] = round(times["back_on_gps_new"] -
                                                 times["restore_new"], 2)
    r["daemon_texts_after_reboot"] = [f"{t[0]:.1f} {t[3]}" for t in gcs.texts[n_texts:]
                                      if t[1] == "1/197"][:12]
    r["modes"] = [m[1] for m in gcs.modes]
    return r


# ------------------------------------------------------------------------------- analysis
def interp(series, t, idx=(1, 2)):
    """Linear interpolation of columns `idx` of a time-sorted series at time t."""
    ts = [s[0] for s in series]
    i = bisect.bisect_left(ts, t)
    if i <= 0:
        return tuple(series[0][k] for k in idx)
    if i >= len(series):
        return tuple(series[-1][k] for k in idx)
    a, b = series[i - 1], series[i]
    w = 0.0 if b[0] == a[0] else (t - a[0]) / (b[0] - a[0])
    return tuple(a[k] + w * (b[k] - a[k]) for k in idx)


def daemon_tlog_commands(out_dir):
    """42007 requests the daemon sent, as (fc_s, set), from its own recording."""
    d = os.path.join(out_dir, "daemon-tlogs")
    if not os.path.isdir(d):
        return []
    recs = []
    for name in sorted(os.listdir(d)):
        if name.endswith(".tlog"):
            recs += sg.read_tlog(os.path.join(d, name))
    fc_of_unix = []  # (unix_s, fc_s) from the autopilot's timestamped messages
    sent = []
    for unix_s, msg in recs:
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        tb = getattr(msg, "time_boot_ms", None)
        if src == (1, 1) and tb:
            fc_of_unix.append((unix_s, tb / 1000.0))
        if msg.get_type() == "COMMAND_LONG" and msg.command == 42007 and src == DAEMON:
            sent.append((unix_s, int(msg.param1)))
    out = []
    keys = [u for u, _ in fc_of_unix]
    for unix_s, s in sent:
        i = min(bisect.bisect_left(keys, unix_s), len(keys) - 1)
        if i < 0 or not keys:
            continue
        out.append((fc_of_unix[i][1] - (keys[i] - unix_s), s))
    return out


def analyse(gcs, times, variant, out_dir, plan_max_speed):
    """The flight's numbers over the outage, and its CSV."""
    res = {"variant": variant}
    if gcs.origin is None or not gcs.truth:
        res["error"] = "no origin or no truth"
        return res
    o = gcs.origin
    truth = [(t, *sg.ne_from_latlon(la, lo, o), vn, ve) for t, la, lo, _a, vn, ve, _vd
             in gcs.truth]
    # GLOBAL_POSITION_INT is 0/0 until the EKF has an origin
    ekf = [(t, *sg.ne_from_latlon(la, lo, o)) for t, la, lo, _ in gcs.ekf if la != 0 or lo != 0]
    t_cut, t_res = times.get("cut"), times.get("restore")
    if t_cut is None or t_res is None:
        res["error"] = "no outage flown"
        return res
    win = [e for e in ekf if t_cut <= e[0] <= t_res]
    errs = [(e[0], math.dist(e[1:3], interp(truth, e[0]))) for e in win]
    if errs:
        res["end_m"] = errs[-1][1]
        res["rmse_m"] = math.sqrt(sum(e * e for _, e in errs) / len(errs))
        res["max_m"] = max(e for _, e in errs)
    tw = [s for s in truth if t_cut <= s[0] <= t_res]
    res["flown_m"] = sum(math.dist(a[1:3], b[1:3]) for a, b in zip(tw, tw[1:]))
    res["away_m"] = math.dist(tw[0][1:3], tw[-1][1:3]) if tw else 0.0
    res["max_speed_mps"] = max((math.hypot(s[3], s[4]) for s in tw), default=0.0)
    res["plan_max_speed_mps"] = plan_max_speed
    tilt = [max(abs(r), abs(p)) for t, r, p in gcs.att if t_cut <= t <= t_res]
    res["max_tilt_deg"] = math.degrees(max(tilt, default=0.0))
    # modes from take-off to our LAND command
    t_land = times.get("land", times.get("end", t_res))
    flight_modes = [m for t, m in gcs.modes if times.get("traj_start", 0) <= t < t_land]
    res["modes"] = sorted(set(flight_modes) | {gcs_mode_at(gcs, times.get("traj_start", 0))})
    res["stayed_guided"] = all(m == "GUIDED" for m in res["modes"])
    failsafe = [t for t, m in gcs.modes if m == "LAND" and t_cut <= t < t_land]
    res["failsafe_land_s"] = (failsafe[0] - t_cut) if failsafe else None
    # the daemon's VPE, as forwarded by the autopilot
    vpe = [v for v in gcs.vpe if t_cut <= v[0] <= t_res]
    if vpe:
        verr = [math.dist(v[1:3], interp(truth, v[0])) for v in vpe]
        res["vpe_end_m"] = verr[-1]
        res["vpe_rmse_m"] = math.sqrt(sum(e * e for e in verr) / len(verr))
    sig = {t: v for t, n, v in gcs.named if n == "QPN_SIG"}
    if vpe and sig:
        st = sorted(sig.items())
        inside1 = inside2 = total = 0
        # per axis (north, east), as the covariance states it: an honest σ covers 68 % / 95 %
        for v in vpe:
            s = interp(st, v[0], idx=(1,))[0]
            tn, te = interp(truth, v[0])
            for e in (abs(v[1] - tn), abs(v[2] - te)):
                total += 1
                inside1 += e <= s
                inside2 += e <= 2 * s
        res["sigma_cover_1"] = inside1 / total
        res["sigma_cover_2"] = inside2 / total
    # timeline, s after the cut
    lost = [t for t, fix, _ in gcs.gps if t >= t_cut and fix < 3]
    res["t_fix_lost"] = lost[0] - t_cut if lost else None
    dtexts = [(t, x) for t, src, _s, x in gcs.texts if src == "1/197" and t >= t_cut]
    declared = [t for t, x in dtexts if "GNSS lost" in x]
    res["t_loss_declared"] = declared[0] - t_cut if declared else None
    cmds = daemon_tlog_commands(out_dir)
    s2 = [t for t, s in cmds if s == 2 and t >= t_cut - 0.5]
    res["t_set2_sent"] = s2[0] - t_cut if s2 else None
    conf = [t for t, x in dtexts if "ExtNav (set 2)" in x]
    res["t_extnav_confirmed"] = conf[0] - t_cut if conf else None
    fails = [(t - t_cut, x) for t, x in dtexts
             if "not on set 2" in x or "set 2 refused" in x or "not confirmed" in x]
    res["switch_failed"] = fails[0] if fails else None
    healthy = [t for t, fix, _ in gcs.gps if t >= t_res and fix >= 3]
    res["t_gnss_back"] = healthy[0] - t_res if healthy else None
    # the daemon's own "GNSS healthy" after the return: its recover hold over, it blends/switches
    judged = [t for t, x in dtexts if "GNSS back, ofs" in x and t >= t_res]
    res["t_gnss_healthy"] = judged[0] - t_res if judged else None
    s1 = [t for t, s in cmds if s == 1 and t >= t_res]
    res["t_set1_sent"] = s1[0] - t_res if s1 else None
    back = [t for t, x in dtexts if "on GPS (set 1)" in x and t >= t_res]
    res["t_set1_confirmed"] = back[0] - t_res if back else None
    # step of the EKF against truth across the switch back (or the GNSS return)
    t_sw = back[0] if back else (healthy[0] if healthy else None)
    if t_sw is not None:
        before = [e for e in ekf if t_sw - 1.0 <= e[0] <= t_sw]
        after = [e for e in ekf if t_sw < e[0] <= t_sw + 3.0]
        if before and after:
            def off(e):
                tr = interp(truth, e[0])
                return (e[1] - tr[0], e[2] - tr[1])
            ob = off(before[-1])
            res["switch_back_step_m"] = max(math.dist(ob, off(a)) for a in after)
        aft = [s for s in truth if t_sw <= s[0] <= t_sw + 15.0]
        res["speed_after_switch_back_mps"] = max((math.hypot(s[3], s[4]) for s in aft),
                                                 default=0.0)
        # the whole return: the blend back to GNSS (before the switch) included
        ret = [s for s in truth if t_res <= s[0] <= t_sw + 15.0]
        res["max_speed_return_mps"] = max((math.hypot(s[3], s[4]) for s in ret), default=0.0)
    again = [t for t, x in dtexts if "lost again" in x and t >= t_res]
    res["lost_again_after_return"] = len(again)
    untrusted = [t for t, x in dtexts if "DR untrusted" in x and t <= t_res]
    res["t_untrusted"] = untrusted[0] - t_cut if untrusted else None
    write_csv(out_dir, truth, ekf, gcs, t_cut, t_res)
    return res


def gcs_mode_at(gcs, t):
    m = None
    for tm, name in gcs.modes:
        if tm <= t:
            m = name
    return m or "?"


def write_csv(out_dir, truth, ekf, gcs, t_cut, t_res):
    sig = sorted((t, v) for t, n, v in gcs.named if n == "QPN_SIG")
    with open(os.path.join(out_dir, "track.csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["fc_s", "t_from_cut_s", "in_outage", "truth_n_m", "truth_e_m", "ekf_n_m",
                    "ekf_e_m", "ekf_err_m", "vpe_n_m", "vpe_e_m", "vpe_err_m", "sigma_m"])
        vpe = gcs.vpe
        for e in ekf:
            tr = interp(truth, e[0])
            row = [f"{e[0]:.3f}", f"{e[0] - t_cut:.3f}", int(t_cut <= e[0] <= t_res),
                   f"{tr[0]:.3f}", f"{tr[1]:.3f}", f"{e[1]:.3f}", f"{e[2]:.3f}",
                   f"{math.dist(e[1:3], tr):.3f}"]
            if vpe:
                v = interp(vpe, e[0])
                row += [f"{v[0]:.3f}", f"{v[1]:.3f}", f"{math.dist(v, tr):.3f}"]
            else:
                row += ["", "", ""]
            row.append(f"{interp(sig, e[0], idx=(1,))[0]:.3f}" if sig else "")
            w.writerow(row)


def fmt(v, unit="", nd=1):
    if v is None:
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "**no**"
    if isinstance(v, float):
        return f"{v:.{nd}f}{unit}"
    return str(v)


LABELS = {"daemon": "with the daemon", "daemon-chain": "with the daemon, chain estimator",
          "stock": "no daemon: stock EKF3",
          "drag": "no daemon: EKF3 drag fusion"}


def table(results, case):
    lines = [f"### closed loop, case `{case}`: {CASES[case]['doc']}", "",
             "| flight | end of outage | RMSE | max | flown (away) | max speed (plan) | "
             "max tilt | modes | LAND failsafe |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in results:
        if "error" in r:
            lines.append(f"| {LABELS[r['variant']]} | {r['error']} |||||||")
            continue
        lines.append(
            f"| {LABELS[r['variant']]} | {fmt(r.get('end_m'), ' m')} | {fmt(r.get('rmse_m'), ' m')}"
            f" | {fmt(r.get('max_m'), ' m')} | {fmt(r.get('flown_m'), ' m', 0)} "
            f"({fmt(r.get('away_m'), ' m', 0)}) | {fmt(r.get('max_speed_mps'), ' m/s')} "
            f"({fmt(r.get('plan_max_speed_mps'), ' m/s')}) | {fmt(r.get('max_tilt_deg'), '°', 0)}"
            f" | {', '.join(r.get('modes', []))} | "
            f"{fmt(r.get('failsafe_land_s'), ' s after the cut')} |")
    for d in [r for r in results if r["variant"].startswith("daemon") and "error" not in r]:
        lines += ["", f"| {LABELS[d['variant']]}: timeline (FC s) | |", "|---|---|"]
        for k, label in [("t_fix_lost", "fix lost, after the cut"),
                         ("t_loss_declared", "loss declared, after the cut"),
                         ("t_set2_sent", "42007 set 2 sent, after the cut"),
                         ("t_extnav_confirmed", "EKF on ExtNav confirmed, after the cut"),
                         ("switch_failed", "switch failure said, after the cut"),
                         ("t_untrusted", "'DR untrusted' said, after the cut"),
                         ("t_gnss_back", "3D fix back, after the restore"),
                         ("t_gnss_healthy", "daemon's GNSS healthy (blend/switch), after the restore"),
                         ("t_set1_sent", "42007 set 1 sent, after the restore"),
                         ("t_set1_confirmed", "EKF on GPS confirmed, after the restore"),
                         ("switch_back_step_m", "EKF step at switch-back, m"),
                         ("speed_after_switch_back_mps", "max speed 15 s after switch-back, m/s"),
                         ("max_speed_return_mps", "max speed from the restore to 15 s after switch-back, m/s"),
                         ("lost_again_after_return", "'GNSS lost again' after the return"),
                         ("vpe_end_m", "VPE error at end of outage, m"),
                         ("vpe_rmse_m", "VPE RMSE over the outage, m"),
                         ("sigma_cover_1", "share of VPE axis errors within 1σ"),
                         ("sigma_cover_2", "share of VPE axis errors within 2σ")]:
            v = d.get(k)
            if isinstance(v, (list, tuple)):
                v = f"{v[0]:.2f} s: {v[1]}"
            lines.append(f"| {label} | {fmt(v, '', 2)} |")
    return "\n".join(lines)


COLOURS = {"daemon": "tab:blue", "daemon-chain": "tab:purple", "stock": "tab:orange",
           "drag": "tab:green"}


def plots(results_dirs, out_dir, case):
    """Error over time and the flown paths, from 20 s before the cut to 30 s after the restore."""
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("note: matplotlib not installed; no plots (bash scripts/setup-test-deps.sh)")
        return
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 4.8))
    outage_s = None
    for variant, d in results_dirs:
        p = os.path.join(d, "track.csv")
        if not os.path.exists(p):
            continue
        with open(os.path.join(d, "times.json")) as f:
            tm = json.load(f)
        if "restore" not in tm or "cut" not in tm:
            continue
        outage_s = tm["restore"] - tm["cut"]
        with open(p) as f:
            rows = [r for r in csv.DictReader(f)
                    if -20.0 <= float(r["t_from_cut_s"]) <= outage_s + 30.0]
        col = COLOURS.get(variant)
        t = [float(r["t_from_cut_s"]) for r in rows]
        ax1.plot(t, [float(r["ekf_err_m"]) for r in rows], color=col,
                 label=f"autopilot, {LABELS[variant]}")
        if variant.startswith("daemon") and rows and rows[0]["vpe_n_m"]:
            ax1.plot(t, [float(r["vpe_err_m"]) for r in rows], "--", color=col, alpha=0.6,
                     label="the daemon's VPE")
            sig = [float(r["sigma_m"]) if r["sigma_m"] else float("nan") for r in rows]
            ax1.plot(t, sig, ":", color="0.3", label="the daemon's σ")
        ax2.plot([float(r["truth_e_m"]) for r in rows], [float(r["truth_n_m"]) for r in rows],
                 color=col, label=LABELS[variant])
        cut = [r for r in rows if r["in_outage"] == "1"]
        if cut:
            ax2.plot(float(cut[0]["truth_e_m"]), float(cut[0]["truth_n_m"]), "k^")
            ax2.plot(float(cut[-1]["truth_e_m"]), float(cut[-1]["truth_n_m"]), "o", color=col)
    if outage_s is not None:
        ax1.axvspan(0, outage_s, color="0.92", label="GNSS outage")
    ax1.set_xlabel("s after the GNSS cut (autopilot time)")
    ax1.set_ylabel("horizontal error vs SIM_STATE truth, m")
    ax1.set_title(f"ArduCopter 4.5.5 SITL, case {case}")
    ax1.legend(fontsize=7)
    ax2.set_xlabel("east, m")
    ax2.set_ylabel("north, m")
    ax2.set_aspect("equal", "datalim")
    ax2.set_title("true path (▲ GNSS cut, ● end of the outage)")
    ax2.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(os.path.join(out_dir, f"closed-loop-{case}.png"), dpi=110)
    fig.savefig(os.path.join(out_dir, f"closed-loop-{case}.svg"))


def check(r, case, speedup):
    """Pass criteria of a daemon flight (FC seconds); returns a list of failures."""
    bad = []
    if "error" in r:
        return [r["error"]]
    if not r.get("stayed_guided"):
        bad.append(f"left GUIDED: {r.get('modes')}")
    # the daemon's own timers run on the host clock: at speed-up N they last N times longer
    # in FC time (loss: confirmation 0.3 s; switch budget 1.9 s; back on GPS: the 3 s hold,
    # a blend of at most 4 s, the 1.9 s switch budget)
    for k, lim in [("t_loss_declared", 1.0 + 0.5 * speedup),
                   ("t_extnav_confirmed", 1.0 + 2.5 * speedup),
                   ("t_set1_confirmed", 1.0 + 9.0 * speedup)]:
        if r.get(k) is None or r[k] > lim:
            bad.append(f"{k} = {r.get(k)} (limit {lim} s)")
    if r.get("switch_failed"):
        bad.append(f"switch failed: {r['switch_failed']}")
    lim = CASES[case].get("check_end_m", 18.7)
    if r.get("end_m") is None or r["end_m"] > lim:
        bad.append(f"autopilot error at end of outage {r.get('end_m')} m (limit {lim} m)")
    if r.get("lost_again_after_return"):
        bad.append("GNSS lost again after the return")
    return bad


def write_report(results, dirs, case_dir, case):
    """The table (stdout and table.md) and the plots of one case's flights."""
    md = table(results, case)
    print(md)
    with open(os.path.join(case_dir, "table.md"), "w") as f:
        f.write(md + "\n")
    plots(dirs, case_dir, case)


def binary_features(binary):
    """The optional features `binary --version` lists (`... (git X, features: rerun)`)."""
    try:
        out = subprocess.run([binary, "--version"], capture_output=True, text=True,
                             check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return set()
    if "features: " not in out:
        return set()
    return set(out.rsplit("features: ", 1)[1].strip().rstrip(")").split(",")) - {"none"}


def rerun_sources(variant, out_dir):
    """The tlog(s) a flight's recording is replayed from: the daemon's own recording (a replay
    of it reproduces what the daemon sent: VPE and sigma, plan, events), else the ground
    station's (truth, EKF, GNSS; no daemon)."""
    d = os.path.join(out_dir, "daemon-tlogs")
    if variant.startswith("daemon") and os.path.isdir(d):
        tlogs = sorted(os.path.join(d, n) for n in os.listdir(d) if n.endswith(".tlog"))
        if tlogs:
            return tlogs
    gcs = os.path.join(out_dir, "gcs.tlog")
    return [gcs] if os.path.exists(gcs) else []


def write_rerun(args, variant, out_dir):
    """`--rerun`: OUT/CASE/VARIANT/flight.rrd (flight-N.rrd when the daemon's recording was
    split into N files), by `quadposnet --config daemon.toml replay TLOG --no-score --rerun
    FILE.rrd` with the flight's own configuration and model; when TLOG is the daemon's, its
    truth is the SIM_STATE of gcs.tlog (`--rerun-truth`: the daemon's link has none). Returns
    what was written, or the reason nothing was."""
    if "rerun" not in binary_features(args.binary):
        return {"error": f"{args.binary} has no Rerun support: build it with `cargo build "
                         "--release --features rerun` (closed-loop.sh does with --rerun)"}
    tlogs = rerun_sources(variant, out_dir)
    if not tlogs:
        return {"error": f"no tlog under {out_dir} to record"}
    cfg = os.path.join(out_dir, "daemon.toml")
    gcs = os.path.join(out_dir, "gcs.tlog")
    written = []
    for i, tlog in enumerate(tlogs, 1):
        rrd = os.path.join(out_dir, "flight.rrd" if len(tlogs) == 1 else f"flight-{i}.rrd")
        cmd = [args.binary]
        if os.path.exists(cfg):
            cmd += ["--config", cfg]
        cmd += ["replay", tlog, "--no-score", "--model", os.path.abspath(args.model),
                "--rerun", rrd]
        if tlog != gcs and os.path.exists(gcs):
            cmd += ["--rerun-truth", gcs]
        p = subprocess.run(cmd, capture_output=True, text=True)
        if p.returncode != 0:
            return {"error": f"{' '.join(cmd)} failed ({p.returncode}): {p.stderr.strip()}",
                    "written": written}
        said = [ln for ln in p.stdout.splitlines() if ln.startswith("wrote ")]
        print(f"   rerun: {said[-1] if said else 'wrote ' + rrd} (from {tlog})", flush=True)
        written.append(rrd)
    return {"written": written, "from": tlogs}


def report_only(args):
    """Table and plots from flights already flown (e.g. variants flown in separate runs)."""
    case_dir = os.path.join(args.out, args.case)
    order = ["daemon", "daemon-chain", "stock", "drag"]
    results, dirs = [], []
    for v in sorted(os.listdir(case_dir), key=lambda v: order.index(v) if v in order else 9):
        p = os.path.join(case_dir, v, "result.json")
        if v in LABELS and os.path.exists(p):
            with open(p) as f:
                results.append(json.load(f))
            dirs.append((v, os.path.join(case_dir, v)))
    if not results:
        print(f"no result.json under {case_dir}")
        return 1
    write_report(results, dirs, case_dir, args.case)
    return 0


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--case", default="nominal", choices=sorted(CASES))
    ap.add_argument("--variants", default=None,
                    help="comma list of daemon,daemon-chain,stock,drag (default: daemon, "
                    "stock, drag; ci: daemon)")
    ap.add_argument("--model", default=os.path.join(sg.REPO, "models", "sitl-mh-heading-s0.onnx"))
    ap.add_argument("--binary", default=os.path.join(sg.REPO, "target", "release", "quadposnet"))
    ap.add_argument("--out", default=os.path.join(sg.REPO, "out", "sitl"))
    ap.add_argument("--speedup", type=int, default=1)
    ap.add_argument("--instance", type=int, default=0)
    ap.add_argument("--no-noise", dest="noise", action="store_false")
    ap.add_argument("--shape", default="horizontal")
    ap.add_argument("--amplitude", type=float, default=1.0)
    ap.add_argument("--period", type=float, default=8.0)
    ap.add_argument("--speed", type=float, default=2.0)
    ap.add_argument("--heading", type=float, default=0.0)
    ap.add_argument("--nose", default="track", choices=["track", "fixed"],
                    help="track: every leg nose first, as the SITL models were trained")
    ap.add_argument("--turn-s", dest="turn_s", type=float, default=5.0)
    ap.add_argument("--leg", type=float, default=60.0)
    ap.add_argument("--legs", type=int, default=6)
    ap.add_argument("--alt", type=float, default=10.0)
    ap.add_argument("--cut-at", type=float, default=35.0, help="s of trajectory before the cut")
    ap.add_argument("--outage", type=float, default=40.0)
    ap.add_argument("--after", type=float, default=25.0, help="s flown after the restore")
    ap.add_argument("--check", action="store_true", help="exit 1 if the CI criteria fail")
    ap.add_argument("--record-imu", dest="record_imu", action="store_true",
                    help="gcs.tlog with RAW_IMU 100 Hz: a training tlog (SIM_STATE labels)")
    ap.add_argument("--rerun", action="store_true",
                    help="also write OUT/CASE/VARIANT/flight.rrd, a Rerun recording of each "
                    "flight (its tlog through `quadposnet replay --rerun`); needs a binary "
                    "built with --features rerun (closed-loop.sh builds one when given --rerun)")
    ap.add_argument("--report-only", action="store_true",
                    help="fly nothing: rebuild table.md and the plots from OUT/CASE/*/result.json")
    args = ap.parse_args()
    args.out = os.path.abspath(args.out)
    if args.report_only:
        return report_only(args)
    sg.check_namespace()
    # a SIGTERM (timeout, ctrl-c in a wrapper) must still stop SITL and the daemon
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    c = CASES[args.case]
    variants = (args.variants.split(",") if args.variants
                else c.get("variants", ["daemon"] if c.get("ground_reboot") or
                           c.get("runtime_extnav") or c.get("link_drop") or
                           c.get("glitch_m") or c.get("speedup") else
                           ["daemon", "stock", "drag"]))
    case_dir = os.path.join(args.out, args.case)
    if not c.get("ground_reboot"):
        # a plan the daemon refuses (outside its envelope) fails at once, not after SITL's boot
        os.makedirs(case_dir, exist_ok=True)
        probe = os.path.join(case_dir, "plan-check")
        os.makedirs(probe, exist_ok=True)
        daemon_config(os.path.join(probe, "daemon.toml"), args, 5760,
                      os.path.join(probe, "daemon-tlogs"))
        try:
            plan(args, os.path.join(probe, "daemon.toml"), probe)
        except subprocess.CalledProcessError:
            print(f"closed loop {args.case}: the daemon refuses this plan (`fly --dry-run` with "
                  f"{probe}/daemon.toml says why)")
            return 2
    results, dirs = [], []
    for v in variants:
        d = os.path.join(case_dir, v)
        shutil.rmtree(d, ignore_errors=True)
        t0 = time.monotonic()
        print(f"== {args.case}/{v}: flying (speed-up {c.get('speedup', args.speedup)})",
              flush=True)
        try:
            gcs, times, _sitl, _d = fly(args.case, v, args, d)
            if c.get("ground_reboot"):
                r = analyse_ground_reboot(gcs, times, v)
            else:
                rows = plan(args, os.path.join(d, "daemon.toml"), d)
                plan_vmax = max(math.hypot(r_[4], r_[5]) for r_ in rows)
                r = analyse(gcs, times, v, d, plan_vmax)
        except (RuntimeError, TimeoutError) as e:
            r = {"variant": v, "error": f"flight failed: {e}"}
        r["host_s"] = round(time.monotonic() - t0, 1)
        if args.rerun:
            r["rerun"] = write_rerun(args, v, d)
            if "error" in r["rerun"]:
                print(f"   rerun: NOT WRITTEN: {r['rerun']['error']}", flush=True)
        print(json.dumps(r, default=str), flush=True)
        with open(os.path.join(d, "result.json"), "w") as f:
            json.dump(r, f, indent=1, default=str)
        results.append(r)
        dirs.append((v, d))
    if c.get("ground_reboot"):
        print(json.dumps(results, indent=1))
        bad = [f"{r['variant']}: {r['error']}" for r in results if "error" in r]
        for r in results:
            if r.get("ekf_minus_vpe_m") is None or r["ekf_minus_vpe_m"] > 1.0:
                bad.append(f"{r['variant']}: the rebooted EKF does not follow the VPE "
                           f"({r.get('ekf_minus_vpe_m')} m)")
        for b in bad:
            print("FAIL", b)
        return 1 if (bad and args.check) else 0
    write_report(results, dirs, case_dir, args.case)
    if args.check:
        sp = c.get("speedup", args.speedup)
        bad = [f"{r['variant']}: {b}" for r in results if r["variant"].startswith("daemon")
               for b in check(r, args.case, sp)]
        for b in bad:
            print("FAIL", b)
        print(f"closed loop {args.case}: {'FAILED' if bad else 'passed'}")
        return 1 if bad else 0
    return 0


if __name__ == "__main__":
    sys.exit(main())
