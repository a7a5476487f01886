#!/usr/bin/env python3
"""The SITL flight corpus for training: a documented grid of flights on ArduCopter 4.5.5 SITL.

Run through `scripts/sitl/corpus.sh` (it enters a loopback-only network namespace). Issue 10
item 5. Every flight boots a fresh SITL (eeprom wiped, parameters from boot), takes off in
GUIDED and then either streams the daemon's own periodic trajectory (`quadposnet fly --dry-run`,
fed to the autopilot as SET_POSITION_TARGET_LOCAL_NED at 20 Hz of FC time by
closed_loop.PlanStreamer) or flies ALT_HOLD stick manoeuvres with RC_CHANNELS_OVERRIDE (the
style of the shared GNSS-outage flights). Some flights cut GNSS for real (SIM_GPS_DISABLE).
The ground station (sitl_gcs.Gcs, pymavlink on SERIAL0) records everything it receives to
`<out>/<name>.tlog`, with RAW_IMU at 100 Hz and SIM_STATE (truth) at 50 Hz; a timeline goes to
`<out>/<name>.events.jsonl`. The grid, the seeds and each tlog's sha256 go to a manifest that
is committed (`data/sitl-corpus/manifest.json`); the tlogs themselves stay out of git.

The grid is data (GRID below, built by `grid()`): deterministic order, one stable name per
flight that encodes its parameters, and a per-flight seed (crc32 of the grid seed and the
flight's row key) that draws its heading, wind direction and stick script. ArduPilot 4.5.5
SITL has no parameter to seed its own sensor noise or turbulence, so a re-flown flight has the
same commands but a different noise realisation (and a different sha256).

    corpus.py --list                    # the grid, planned durations, estimated host time
    corpus.py --only kin-h --limit 3    # fly a subset
    corpus.py --train-args              # train/val/test tlog lists from the manifest
    corpus.py --check-tlog FILE.tlog    # stream rates of one tlog (pymavlink)
"""

import argparse
import bisect
import hashlib
import json
import math
import os
import random
import shutil
import struct
import subprocess
import sys
import tempfile
import time
import types
import zlib

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import sitl_gcs as sg  # noqa: E402
import closed_loop as cl  # noqa: E402

GRID_SEED = 20251217
INSTANCE = 3            # SITL_INSTANCE: ports 5790/5792/5793, clear of the other harnesses
PERIODIC_ALT_M = 12.0   # take-off altitude of the periodic flights (as the shared ones, 12-18 m)
STICK_ALT_M = 20.0      # take-off altitude of the stick flights (as the shared outage flights)
PLAN_TARGET_S = 120.0   # a periodic flight's trajectory lasts at least this (FC s)
TRACK_TURN_S = 5.0      # nose = "track": hold at each leg's end while turning (the shared flights)
HEADINGS = list(range(0, 360, 15))
WIND_DIRS = list(range(0, 360, 10))

# Streams on the ground-station link. Boot: low rates (small files) until EKF3 uses GPS, as
# the shared periodic flights did; then the full rates the training loader
# (src/dataset/tlog.rs) and the truth need.
BOOT_STREAMS = {24: 1, 193: 1, 33: 1, 30: 2, 108: 1, 49: 1, 1: 1, 2: 1}
FULL_STREAMS = {27: 100,   # RAW_IMU (IMU0): the network's input
                30: 50,    # ATTITUDE: yaw of the heading frame
                108: 50,   # SIM_STATE: truth
                32: 50,    # LOCAL_POSITION_NED: the EKF labels
                24: 10,    # GPS_RAW_INT: GNSS health (SITL GPS updates at 5 Hz)
                33: 10,    # GLOBAL_POSITION_INT
                193: 5,    # EKF_STATUS_REPORT
                49: 1,     # GPS_GLOBAL_ORIGIN
                1: 1,      # SYS_STATUS
                2: 1,      # SYSTEM_TIME
                242: 0.2}  # HOME_POSITION

# Sensors of the shared noisy flights without their wind (noise "on"); "off" = SITL defaults.
NOISE_PARAMS = [(n, v) for n, v in sg.NOISE_WIND_PARAMS if not n.startswith("SIM_WIND")]
# Turbulence that goes with each grid wind speed (the shared noisy flights: 4 m/s with 1.5).
WIND_TURB = {2: 0.5, 4: 1.5, 6: 2.0}

# Kinematics of the periodic flights, per cruise speed (m/s): (amplitude m, peak-to-peak m).
# Chosen so the cruise acceleration A·(2πv/P)² stays at or under 2.5 m/s² (the daemon's default
# envelope allows 3) and the jerk under 10 m/s³: faster flights need longer periods.
KINEMATICS = {
    1: [(0.5, 4), (1, 8), (2, 12)],
    2: [(0.5, 6), (1, 8), (2, 12)],
    3: [(0.5, 10), (1, 12), (2, 20)],
    4: [(0.5, 12), (1, 16), (2, 24)],
    5: [(0.5, 14), (1, 20), (3, 36)],
}

# The stick script of the shared GNSS-outage flights (../shared/data/mavlink-logs/ardupilot-sitl/
# *.events.txt): (label, roll, pitch, yaw PWM, seconds), throttle 1500 (ALT_HOLD holds height).
SHARED_STICKS_PRE = [("forward", 1500, 1350, 1500, 6), ("brake", 1500, 1650, 1500, 4),
                     ("right", 1650, 1500, 1500, 5), ("brake", 1350, 1500, 1500, 3),
                     ("hover", 1500, 1500, 1500, 5)]
SHARED_STICKS_OUTAGE = [("forward", 1500, 1350, 1500, 8), ("brake", 1500, 1650, 1500, 4),
                        ("yaw right", 1500, 1500, 1700, 4), ("forward", 1500, 1350, 1500, 8),
                        ("left", 1350, 1500, 1500, 5), ("brake", 1650, 1650, 1500, 4),
                        ("hover", 1500, 1500, 1500, 7)]
SHARED_SQUARE_M = 40.0  # the GUIDED square (N, E, S, W legs) flown before the sticks

# Which whole row groups are held out (a row = one `row` value of the grid, see grid()).
SPLIT = {
    "val": ["kin-h-v2", "kin-v-v4", "wind-w4-v2"],
    "test": ["kin-h-v3", "kin-v-v3", "wind-w6-v4", "track-v3", "outage", "stick"],
}

# Measured on this 2-core machine (README), for --list: host seconds per flight beyond FC time
# / speed-up (SITL start and stop, the tlog's sha256 and frame count), and the FC seconds a
# flight spends outside its trajectory or stick script (boot to EKF3 on GPS 42 s, 5 s on the
# ground, take-off, landing and disarm).
HOST_OVERHEAD_S = 1.0
FC_OVERHEAD_S = {"periodic": 88.0, "stick": 97.0}


# ----------------------------------------------------------------------------------- grid
def flight_seed(row_key):
    """The per-flight seed: stable for a row key, independent of the flight's grid position."""
    return zlib.crc32(f"{GRID_SEED}/{row_key}".encode()) % 100000


def env_tag(env):
    """`clean`, `noise`, `w4d250` or `w4d250-noise`."""
    parts = []
    if env["wind_mps"]:
        parts.append(f"w{env['wind_mps']:g}d{env['wind_dir_deg']:03d}")
    if env["noise"]:
        parts.append("noise")
    return "-".join(parts) or "clean"


def sim_params(env):
    """SIM_* (and EKF) parameters of one flight's environment, from boot."""
    p = []
    if env["noise"]:
        p += NOISE_PARAMS
    if env["wind_mps"]:
        # SIM_WIND_T 1: the same wind at every height (the default, 0, scales it by
        # sqrt(alt/60 m): only 45 % of SIM_WIND_SPD at 12 m)
        p += [("SIM_WIND_SPD", env["wind_mps"]), ("SIM_WIND_DIR", env["wind_dir_deg"]),
              ("SIM_WIND_TURB", env["wind_turb_mps"]), ("SIM_WIND_T", 1)]
    if env.get("ekf") == "drag":
        # FS_DR_TIMEOUT: ArduCopter ends EKF3 dead reckoning 30 s (its default) after it starts
        # ("Dead Reckoning timeout", then the EKF failsafe lands); the shared drag flight used 90
        p += list(sg.DRAG_PARAMS) + [("FS_DR_TIMEOUT", 90)]
    return p


def leg_and_legs(v, period, min_plan_s):
    """A whole number of periods per leg (every leg starts and ends on the centre line), and an
    even number of legs (the flight ends where it started) lasting at least `min_plan_s`."""
    target = min(max(12.0 * v + 24.0, 30.0), 84.0)
    leg = period * max(1, round(target / period))
    leg_s = leg / v + 2.0 * v  # cruise plus about the ramps
    legs = max(2, 2 * math.ceil(min_plan_s / (2.0 * leg_s)))
    return float(leg), legs


def periodic(group, row, shape, a, p, v, env, rng_key, min_plan_s=PLAN_TARGET_S, outage=None,
             nose="fixed"):
    seed = flight_seed(rng_key)
    rng = random.Random(seed)
    heading = rng.choice(HEADINGS)
    if env.get("wind_mps") and env.get("wind_dir_deg") is None:
        env = dict(env, wind_dir_deg=rng.choice(WIND_DIRS))
    leg, legs = leg_and_legs(v, p, min_plan_s)
    traj = dict(shape=shape, amplitude_m=float(a), peak_to_peak_m=float(p), speed_mps=float(v),
                heading_deg=float(heading), heading_from_vehicle=False, leg_m=leg, legs=legs,
                nose=nose)
    if nose == "track":
        traj["turn_s"] = TRACK_TURN_S
    name = f"{group}-{shape[0]}-A{a:g}-P{p:g}-v{v:g}-h{heading:03d}-{env_tag(env)}"
    if outage:
        name += f"-gps{outage['cut_after_s']:g}+{outage['outage_s']:g}-{env['ekf']}"
    return dict(name=f"{name}-s{seed}", group=group, row=row, kind="periodic", seed=seed,
                trajectory=traj, env=env, outage=outage, alt_m=PERIODIC_ALT_M)


def random_sticks(rng, seconds):
    """A random stick script of about `seconds`: translations and yaw, each translation braked
    by half-length opposite stick, hovers between."""
    script, total = [], 0.0
    while total < seconds:
        kind = rng.choice(["forward", "back", "left", "right", "diagonal", "yaw left",
                           "yaw right"])
        d = rng.choice([100, 150, 200])
        dur = rng.choice([3, 4, 5, 6, 8])
        roll = {"left": -d, "right": d, "diagonal": d // 2 * rng.choice([-1, 1])}.get(kind, 0)
        pitch = {"forward": -d, "back": d, "diagonal": -d // 2}.get(kind, 0)
        yaw = {"yaw left": -d, "yaw right": d}.get(kind, 0)
        script.append((kind, 1500 + roll, 1500 + pitch, 1500 + yaw, dur))
        total += dur
        if roll or pitch:
            b = max(2, dur // 2)
            script.append(("brake", 1500 - roll, 1500 - pitch, 1500, b))
            total += b
        h = rng.choice([1, 2, 3])
        script.append(("hover", 1500, 1500, 1500, h))
        total += h
    return script


def stick(script_kind, env, outage_s, rng_key):
    seed = flight_seed(rng_key)
    rng = random.Random(seed)
    if env.get("wind_mps") and env.get("wind_dir_deg") is None:
        env = dict(env, wind_dir_deg=rng.choice(WIND_DIRS))
    if script_kind == "shared":
        pre, main = SHARED_STICKS_PRE, SHARED_STICKS_OUTAGE
    else:
        pre, main = random_sticks(rng, 25), random_sticks(rng, 60)
    outage = None
    if outage_s:
        outage = dict(cut_after_s=float(sum(s[4] for s in pre)), outage_s=float(outage_s))
    name = f"stick-{script_kind}-{env_tag(env)}"
    if outage:
        name += f"-gps{outage['cut_after_s']:g}+{outage['outage_s']:g}"
    return dict(name=f"{name}-s{seed}", group="stick", row="stick", kind="stick", seed=seed,
                sticks=[list(s) for s in pre + main], square=script_kind == "shared",
                env=env, outage=outage, alt_m=STICK_ALT_M)


def grid():
    """The whole grid, in flying order."""
    clean = dict(noise=False, wind_mps=0, wind_dir_deg=None, wind_turb_mps=0)
    out = []
    # 1. kinematics: both shapes x speeds 1..5 x three amplitude/period pairs; no wind; noise
    #    alternates so every (shape, speed) row has clean and noisy flights
    for si, shape in enumerate(["horizontal", "vertical"]):
        for v, pairs in KINEMATICS.items():
            for k, (a, p) in enumerate(pairs):
                env = dict(clean, noise=(si + v + k) % 2 == 1)
                out.append(periodic("kin", f"kin-{shape[0]}-v{v}", shape, a, p, v, env,
                                    f"kin/{shape}/{a}/{p}/{v}"))
    # 2. wind: 2, 4, 6 m/s from drawn directions x both shapes x 2 and 4 m/s; noise on at 4 m/s
    for ws in (2, 4, 6):
        for v in (2, 4):
            a, p = KINEMATICS[v][1]
            for shape in ("horizontal", "vertical"):
                env = dict(noise=v == 4, wind_mps=ws, wind_dir_deg=None,
                           wind_turb_mps=WIND_TURB[ws])
                out.append(periodic("wind", f"wind-w{ws}-v{v}", shape, a, p, v, env,
                                    f"wind/{shape}/{ws}/{v}"))
    # 2b. nose "track" (every leg nose first, turning at each leg's end, as the shared SITL
    #     periodic flights and the sitl-* models); the other groups fly the default "fixed"
    #     nose (return legs backwards)
    for v in (1, 3, 5):
        a, p = KINEMATICS[v][1]
        for si, shape in enumerate(["horizontal", "vertical"]):
            env = dict(clean, noise=si == 1)
            out.append(periodic("track", f"track-v{v}", shape, a, p, v, env,
                                f"track/{shape}/{a}/{p}/{v}", nose="track"))
    # 3. real GNSS outages mid-trajectory. drag: EKF3 drag-fusion dead reckoning keeps GUIDED
    #    (the vehicle keeps flying the sine in a drifting frame); default: the EKF failsafe lands
    noisy4 = dict(noise=True, wind_mps=4, wind_dir_deg=None, wind_turb_mps=1.5)
    for shape, (a, p, v), env, cut, dur, ekf in [
            ("horizontal", (1, 8, 2), noisy4, 25, 40, "drag"),
            ("vertical", (1, 12, 3), noisy4, 30, 60, "drag"),
            ("horizontal", (2, 24, 4), clean, 25, 30, "drag"),
            ("vertical", (1, 8, 2), noisy4, 30, 40, "default")]:
        env = dict(env, ekf=ekf)
        outage = dict(cut_after_s=float(cut), outage_s=float(dur))
        out.append(periodic("outage", "outage", shape, a, p, v, env,
                            f"outage/{shape}/{a}/{p}/{v}/{cut}/{dur}/{ekf}",
                            min_plan_s=cut + dur + 30.0, outage=outage))
    # 4. ALT_HOLD stick manoeuvres: the shared script (clean, and with the shared noise and
    #    wind), and seeded random scripts over noise / wind / outage
    shared_nw = dict(noise=True, wind_mps=4, wind_dir_deg=250, wind_turb_mps=1.5)
    out.append(stick("shared", clean, 40, "stick/shared/clean"))
    out.append(stick("shared", shared_nw, 40, "stick/shared/noise-wind"))
    for i, (env, outage_s) in enumerate([
            (clean, 0),
            (dict(noise=True, wind_mps=2, wind_dir_deg=None, wind_turb_mps=0.5), 0),
            (dict(noise=True, wind_mps=6, wind_dir_deg=None, wind_turb_mps=2.0), 30),
            (dict(clean, noise=True), 60)]):
        out.append(stick("rand", env, outage_s, f"stick/rand/{i}"))
    for f in out:
        f["split"] = next((s for s, rows in SPLIT.items() if f["row"] in rows), "train")
        f["sim_params"] = [[n, v] for n, v in sim_params(f["env"])]
    names = [f["name"] for f in out]
    assert len(set(names)) == len(names), "grid names must be unique"
    return out


# ----------------------------------------------------------------------------------- plans
def plan_config(path, traj):
    """A config with only the [trajectory] section (no daemon runs in these flights), with an
    envelope wide enough for the grid: the path runs from the start to leg_m ahead, so the box
    half-size must exceed leg_m (closed_loop.daemon_config's leg/2 + 45 m refuses legs > 90 m)."""
    a, v = traj["amplitude_m"], traj["speed_mps"]
    with open(path, "w") as f:
        f.write("# written by scripts/sitl/corpus.py (for `fly --dry-run` only)\n[trajectory]\n"
                "enabled = true\n")
        for k in ("shape", "amplitude_m", "peak_to_peak_m", "speed_mps", "heading_deg",
                  "heading_from_vehicle", "leg_m", "legs", "nose", "turn_s"):
            if k not in traj:
                continue
            val = traj[k]
            f.write(f"{k} = " + (f'"{val}"' if isinstance(val, str) else
                                 str(val).lower() if isinstance(val, bool) else
                                 f"{val}") + "\n")
        f.write(f"box_half_size_m = {traj['leg_m'] + a + 10.0}\n"
                f"min_rel_alt_m = {-(a + 1.0)}\nmax_rel_alt_m = {max(5.0, a + 1.0)}\n"
                f"max_speed_mps = {max(5.0, 1.6 * v)}\n")


def make_plan(binary, flight, work):
    """The daemon's own plan for a periodic flight (closed_loop.plan: `fly --dry-run`)."""
    os.makedirs(work, exist_ok=True)
    cfg = os.path.join(work, "plan.toml")
    plan_config(cfg, flight["trajectory"])
    try:
        rows = cl.plan(types.SimpleNamespace(binary=binary), cfg, work)
    except subprocess.CalledProcessError as e:
        raise RuntimeError(f"{binary} refused the plan of {flight['name']} ({cfg}; a build "
                           "older than the `nose` key refuses every plan)") from e
    return rows, os.path.join(work, "plan", "trajectory.csv")


def plan_summary(rows):
    return dict(duration_s=round(rows[-1][0], 2),
                peak_speed_mps=round(max(math.sqrt(r[4] ** 2 + r[5] ** 2 + r[6] ** 2)
                                         for r in rows), 2),
                peak_accel_mps2=round(max(math.sqrt(r[7] ** 2 + r[8] ** 2 + r[9] ** 2)
                                          for r in rows), 2))


def planned_fc_s(flight, plan_s):
    """The FC seconds a flight takes (estimate for --list; the manifest holds the measured)."""
    if flight["kind"] == "stick":
        body = sum(s[4] for s in flight["sticks"]) + (4 * 10 if flight["square"] else 0)
        return FC_OVERHEAD_S["stick"] + body
    return FC_OVERHEAD_S["periodic"] + (plan_s or 0.0)


# ----------------------------------------------------------------------------------- flying
class Ticks:
    """Several per-pump callbacks on the one Gcs.on_tick hook."""

    def __init__(self, *fns):
        self.fns = list(fns)

    def __call__(self, g):
        for f in self.fns:
            f(g)


class Sticks:
    """RC_CHANNELS_OVERRIDE (roll, pitch, throttle, yaw) at 10 Hz of FC time while active."""

    def __init__(self):
        self.pwm = (1500, 1500, 1500, 1500)
        self.next_fc = 0.0
        self.active = True

    def __call__(self, g):
        if not self.active or g.fc_s() < self.next_fc:
            return
        self.next_fc = g.fc_s() + 0.1
        r, p, t, y = self.pwm
        # channels 5-8 UINT16_MAX: not overridden
        g.m.mav.rc_channels_override_send(1, 1, r, p, t, y, 65535, 65535, 65535, 65535)


class Goto:
    """A position-only GUIDED setpoint at 5 Hz of FC time (the shared flights' square)."""

    def __init__(self):
        self.target = None
        self.next_fc = 0.0

    def __call__(self, g):
        if self.target is None or g.fc_s() < self.next_fc:
            return
        self.next_fc = g.fc_s() + 0.2
        g.setpoint(self.target, (0, 0, 0), (0, 0, 0), 0.0, 3576)  # position only, no yaw


class LandWatch:
    """Disarms by force once the vehicle has sat on the ground (truth) for 2 s in LAND: with
    SIM_VIB_MOT_MAX vibration the land detector never fires and the armed vehicle hops about,
    as in the tail of the shared noisy flight. Also catches a failsafe LAND mid-flight."""

    def __init__(self, ground_amsl_m):
        self.ground = ground_amsl_m
        self.down_since = None
        self.next_fc = 0.0

    def agl(self, g):
        return g.truth[-1][3] - self.ground if g.truth and self.ground is not None else None

    def __call__(self, g):
        h = self.agl(g)
        if not g.armed or g.mode != "LAND" or h is None or h >= 0.3:
            self.down_since = None
            return
        now = g.fc_s()
        if self.down_since is None:
            self.down_since = now
        if now - self.down_since > 2.0 and now >= self.next_fc:
            self.next_fc = now + 1.0  # (re)send once a second of FC time until disarmed
            g.ev("touchdown_force_disarm", agl_m=round(h, 2))
            g.m.mav.command_long_send(1, 1, 400, 0, 0, 21196, 0, 0, 0, 0, 0)


def ground_alt(g):
    return g.truth[-1][3] if g.truth else None


def land(g, timeout_fc_s=90.0):
    """LAND and wait for the disarm (LandWatch, on the tick hook, forces it after touchdown)."""
    if g.armed:
        if g.mode != "LAND":
            g.set_mode(sg.LAND)
            g.ev("land_command")
        try:
            g.wait(lambda x: not x.armed, timeout_fc_s, "disarm after LAND")
        except TimeoutError as e:
            g.ev("disarm_timeout", error=str(e))
    g.wait_fc(2.0)


def cut_gnss(g, times):
    g.set_param("SIM_GPS_DISABLE", 1)
    times["gnss_cut"] = g.fc_s()
    g.ev("gnss_cut")


def restore_gnss(g, times):
    g.set_param("SIM_GPS_DISABLE", 0)
    times["gnss_restore"] = g.fc_s()
    g.ev("gnss_restore")


def fly_periodic(g, flight, rows, times):
    o = flight["outage"]
    g.wait_fc(3.0)
    lpn = g.last["LOCAL_POSITION_NED"]
    origin = (lpn.x, lpn.y, lpn.z)
    times["traj_start"] = g.fc_s()
    g.ev("traj_start", origin=[round(x, 3) for x in origin], t0_fc=round(times["traj_start"], 3),
         plan_s=rows[-1][0])
    streamer = cl.PlanStreamer(rows, origin, times["traj_start"])
    g.on_tick.fns.append(streamer)
    plan_s = rows[-1][0]
    if o:
        g.wait_fc(o["cut_after_s"])
        cut_gnss(g, times)
        g.wait_fc(o["outage_s"])
        restore_gnss(g, times)
    # the end of the plan, or earlier when a failsafe has landed and disarmed the vehicle
    g.wait(lambda x: x.fc_s() - times["traj_start"] >= plan_s + 3.0 or not x.armed,
           plan_s + 60, "the end of the trajectory")
    streamer.active = False
    times["traj_end"] = g.fc_s()
    g.ev("traj_end")
    return origin


def fly_sticks(g, flight, times):
    sticks = Sticks()
    goto = Goto()
    g.on_tick.fns += [sticks, goto]
    g.wait_fc(2.0)
    if flight["square"]:
        lpn = g.last["LOCAL_POSITION_NED"]
        n0, e0, d0 = lpn.x, lpn.y, lpn.z
        s = SHARED_SQUARE_M
        for dn, de in [(s, 0), (s, s), (0, s), (0, 0)]:
            goto.target = (n0 + dn, e0 + de, d0)
            g.wait(lambda x: math.dist((x.last["LOCAL_POSITION_NED"].x,
                                        x.last["LOCAL_POSITION_NED"].y),
                                       goto.target[:2]) < 1.0, 60,
                   f"goto N={dn} E={de}")
            g.ev("goto_reached", n=dn, e=de)
        goto.target = None
    if g.set_mode(2) != 0:  # ALT_HOLD; the neutral overrides (throttle 1500) are already on
        raise RuntimeError("ALT_HOLD refused")
    times["sticks_start"] = g.fc_s()
    o = flight["outage"]
    t = 0.0
    for label, roll, pitch, yaw, secs in flight["sticks"]:
        if o and "gnss_cut" not in times and t >= o["cut_after_s"] - 1e-6:
            cut_gnss(g, times)
        sticks.pwm = (roll, pitch, 1500, yaw)
        g.ev("stick", label=label, roll=roll, pitch=pitch, yaw=yaw, s=secs)
        end = times["sticks_start"] + t + secs
        while g.fc_s() < end:
            g.pump(0.02)
            if o and "gnss_cut" in times and "gnss_restore" not in times and \
                    g.fc_s() - times["gnss_cut"] >= o["outage_s"]:
                restore_gnss(g, times)
        t += secs
    sticks.pwm = (1500, 1500, 1500, 1500)
    if o and "gnss_restore" not in times:
        g.wait(lambda x: x.fc_s() - times["gnss_cut"] >= o["outage_s"], o["outage_s"] + 30,
               "the end of the outage")
        restore_gnss(g, times)
    g.wait_fc(5.0)
    times["sticks_end"] = g.fc_s()
    g.ev("sticks_end")


def fly(flight, args, work, tlog_path, times):
    """One flight, its key FC times into `times`; returns a summary. Always stops SITL and
    closes the tlog, also on errors."""
    events = []
    params = list(sg.GUIDED_PARAMS) + [tuple(p) for p in flight["sim_params"]]
    rows = None
    if flight["kind"] == "periodic":
        rows, plan_csv = make_plan(args.binary, flight, work)
        shutil.copy(plan_csv, os.path.join(args.out, f"{flight['name']}.plan.csv"))
    host0 = time.monotonic()
    sitl = None
    g = None
    try:
        sitl = sg.Sitl(os.path.join(work, "sitl"), params, speedup=args.speedup,
                       instance=INSTANCE)
        g = sg.Gcs(sitl.port(0), tlog_path, events)
        g.speedup_hint = float(args.speedup)
        g.ev("flight", name=flight["name"], speedup=args.speedup)
        g.wait(lambda x: x.mode is not None, 60, "the autopilot's HEARTBEAT")
        g.request_streams(BOOT_STREAMS)
        g.wait(lambda x: x.ekf_uses_gps(), 150, "EKF3 using GPS (flags 0x33f, 3D fix, origin)")
        g.ev("ekf_ready")
        times["ekf_ready"] = g.fc_s()
        g.request_streams(FULL_STREAMS)
        g.ev("streams_full", rates={str(k): v for k, v in FULL_STREAMS.items()})
        g.wait_fc(5.0)  # on the ground at full rates before arming, as the shared flights
        ground = ground_alt(g)
        rate0 = (time.monotonic(), g.fc_ms)
        g.on_tick = Ticks(LandWatch(ground))
        cl.arm_and_takeoff(g, flight["alt_m"])
        times["airborne"] = g.fc_s()
        origin = None
        if flight["kind"] == "periodic":
            origin = fly_periodic(g, flight, rows, times)
        else:
            fly_sticks(g, flight, times)
        land(g)
        times["end"] = g.fc_s()
        rate1 = (time.monotonic(), g.fc_ms)
        times["fc_per_host_s"] = round((rate1[1] - rate0[1]) / 1000.0
                                       / max(rate1[0] - rate0[0], 1e-6), 3)
        g.ev("speedup_measured", fc_per_host_s=times["fc_per_host_s"])
        summary = dict(modes=[[round(t, 2), m] for t, m in g.modes], **motion(g, times))
        if origin is not None:
            summary.update(tracking(g, rows, times, origin))
        return summary
    except Exception as e:
        if sitl is not None and not sitl.alive():
            raise RuntimeError(f"SITL exited during the flight ({type(e).__name__}: {e}); "
                               f"see {os.path.join(work, 'sitl', 'sitl.log')}") from e
        raise
    finally:
        times["host_s"] = round(time.monotonic() - host0, 1)
        if g is not None:
            g.on_tick = None
        if sitl is not None:
            sitl.stop()
        if g is not None:
            close_gcs(g)
        with open(os.path.join(args.out, f"{flight['name']}.events.jsonl"), "w") as f:
            f.write(json.dumps({"kind": "header", "flight": flight}) + "\n")
            for e in events:
                f.write(json.dumps(e, default=str) + "\n")
        if not args.keep_work:
            shutil.rmtree(os.path.join(work, "sitl", "logs"), ignore_errors=True)
            shutil.rmtree(os.path.join(work, "sitl", "terrain"), ignore_errors=True)


def motion(g, times):
    """What the vehicle really did while airborne (SIM_STATE truth): path, speed, tilt."""
    t0, t1 = times.get("airborne"), times.get("end")
    tr = [x for x in g.truth if t0 <= x[0] <= t1] if t0 and t1 else []
    if not tr:
        return {}
    o = (tr[0][1], tr[0][2])
    ne = [sg.ne_from_latlon(x[1], x[2], o) for x in tr]
    tilt = [max(abs(r), abs(p)) for t, r, p in g.att if t0 <= t <= t1]
    return dict(truth_path_m=round(sum(math.dist(a, b) for a, b in zip(ne, ne[1:])), 1),
                truth_max_ground_speed_mps=round(max(math.hypot(x[4], x[5]) for x in tr), 2),
                max_tilt_deg=round(math.degrees(max(tilt, default=0.0)), 1))


def tracking(g, rows, times, origin):
    """How closely the EKF position (LOCAL_POSITION_NED) followed the plan while GNSS was
    healthy (from 10 s after a restore) and the vehicle in GUIDED: RMS and max of the 3-D
    distance to the plan, m."""
    t0 = times.get("traj_start")
    if t0 is None or not g.lpn:
        return {}
    plan_t = [r[0] for r in rows]
    cut, back = times.get("gnss_cut", math.inf), times.get("gnss_restore", math.inf) + 10.0
    left = next((t for t, m in g.modes if t > t0 and m != "GUIDED"), math.inf)
    err = []
    for t, x, y, z, _vx, _vy in g.lpn:
        if t < t0 or t > min(t0 + plan_t[-1], left) or cut <= t <= back:
            continue
        r = rows[min(bisect.bisect_left(plan_t, t - t0), len(rows) - 1)]
        err.append(math.dist((x - origin[0], y - origin[1], z - origin[2]), (r[1], r[2], r[3])))
    if not err:
        return {}
    return dict(plan_tracking_rms_m=round(math.sqrt(sum(e * e for e in err) / len(err)), 3),
                plan_tracking_max_m=round(max(err), 3))


def close_gcs(g):
    """Flush and close the tlog and the TCP link (sitl_gcs.Gcs has no close of its own).
    After a lost link pymavlink's autoreconnect may have left no socket at all."""
    try:
        if g.m.logfile is not None:
            g.m.logfile.close()
    except OSError:
        pass
    try:
        g.m.close()
    except (OSError, AttributeError):
        pass


# ----------------------------------------------------------------------------------- tlogs
def sha256(path):
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def tlog_stats(path):
    """Frames per message name, MAVLink sequence gaps of the vehicle, FC span and the RAW_IMU
    rate in FC time, from the tlog's raw records (fast; no CRC check: see --check-tlog)."""
    from pymavlink.dialects.v20 import ardupilotmega as mav
    data = open(path, "rb").read()
    counts, i, last_seq, lost = {}, 0, None, 0
    imu_t, att_t = [], []
    while i + 8 + 8 <= len(data):
        j = i + 8
        stx = data[j]
        if stx == 0xFD:
            ln, incompat, seq, sysid, comp = data[j + 1], data[j + 2], data[j + 4], \
                data[j + 5], data[j + 6]
            msgid = data[j + 7] | data[j + 8] << 8 | data[j + 9] << 16
            hdr = 10
            size = hdr + ln + 2 + (13 if incompat & 1 else 0)
        elif stx == 0xFE:
            ln, seq, sysid, comp, msgid = data[j + 1], data[j + 2], data[j + 3], data[j + 4], \
                data[j + 5]
            hdr = 6
            size = hdr + ln + 2
        else:
            raise ValueError(f"{path}: no MAVLink frame at byte {j}")
        payload = data[j + hdr:j + hdr + ln]
        name = mav.mavlink_map[msgid].msgname if msgid in mav.mavlink_map else str(msgid)
        counts[name] = counts.get(name, 0) + 1
        if (sysid, comp) == (1, 1):
            if last_seq is not None:
                lost += (seq - last_seq - 1) % 256
            last_seq = seq
            if msgid == 27:
                imu_t.append(struct.unpack("<Q", (payload + bytes(8))[:8])[0])
            elif msgid == 30:
                att_t.append(struct.unpack("<I", (payload + bytes(4))[:4])[0])
        i = j + size
    out = dict(frames=sum(counts.values()), per_message=dict(sorted(counts.items())),
               vehicle_seq_lost=lost)
    if att_t:
        out["fc_span_s"] = [round(att_t[0] / 1000.0, 2), round(att_t[-1] / 1000.0, 2)]
    if len(imu_t) > 1:
        out["raw_imu_hz_fc"] = round((len(imu_t) - 1) / ((imu_t[-1] - imu_t[0]) / 1e6), 2)
        gaps = sorted(b - a for a, b in zip(imu_t, imu_t[1:]))
        out["raw_imu_gap_ms"] = dict(median=gaps[len(gaps) // 2] / 1000.0,
                                     max=gaps[-1] / 1000.0)
    return out


def check_tlog(path):
    """An independent look at one tlog with pymavlink (CRC-checked decode): rates in FC time."""
    from pymavlink import mavutil
    m = mavutil.mavlink_connection(path, dialect="ardupilotmega")
    t = {}
    n_bad = 0
    fc = None
    while True:
        msg = m.recv_match()
        if msg is None:
            break
        typ = msg.get_type()
        if typ == "BAD_DATA":
            n_bad += 1
            continue
        if msg.get_srcSystem() != 1 or msg.get_srcComponent() != 1:
            continue
        if hasattr(msg, "time_boot_ms"):
            fc = msg.time_boot_ms / 1000.0
        ts = msg.time_usec / 1e6 if typ == "RAW_IMU" else fc
        if ts is not None:
            t.setdefault(typ, []).append(ts)
    print(f"{path}: {sum(len(v) for v in t.values())} vehicle messages, {n_bad} bad")
    for typ in ["RAW_IMU", "ATTITUDE", "SIM_STATE", "LOCAL_POSITION_NED", "GPS_RAW_INT",
                "GLOBAL_POSITION_INT", "EKF_STATUS_REPORT"]:
        ts = t.get(typ, [])
        if typ == "RAW_IMU" and len(ts) > 1:
            print(f"  {typ:20s} {len(ts):7d}  {(len(ts) - 1) / (ts[-1] - ts[0]):7.2f} Hz "
                  f"(time_usec, {ts[0]:.1f}-{ts[-1]:.1f} s FC)")
        elif len(ts) > 1:
            # rate over the full-rate part: from the first RAW_IMU on
            t0 = t.get("RAW_IMU", [ts[0]])[0]
            tt = [x for x in ts if x >= t0]
            span = (tt[-1] - tt[0]) if len(tt) > 1 else float("nan")
            print(f"  {typ:20s} {len(ts):7d}  {(len(tt) - 1) / span:7.2f} Hz "
                  f"(time_boot_ms of the latest message, from the first RAW_IMU)")
        else:
            print(f"  {typ:20s} {len(ts):7d}  MISSING")
    ok = len(t.get("RAW_IMU", [])) > 1 and t.get("SIM_STATE") and t.get("LOCAL_POSITION_NED")
    return 0 if ok else 1


# ----------------------------------------------------------------------------------- manifest
def load_manifest(path):
    if os.path.exists(path):
        with open(path) as f:
            return json.load(f)
    return {}


def write_manifest(path, flights, results, args, run_info):
    man = {
        "what": "ArduCopter 4.5.5 SITL training-flight corpus (scripts/sitl/corpus.py); the "
                "tlogs are not in git: fly them with `bash scripts/sitl/corpus.sh` "
                "(data/sitl-corpus/README.md)",
        "grid_seed": GRID_SEED,
        "firmware": "ArduCopter V4.5.5 (142aece2), ../shared/tools/ardupilot-sitl",
        "sitl": {"model": "+", "home": "-35.363261,149.165230,584,0", "instance": INSTANCE,
                 "wipe_eeprom": True},
        "base_params": [list(p) for p in sg.GUIDED_PARAMS],
        "noise_params": [list(p) for p in NOISE_PARAMS],
        "boot_streams_hz": {str(k): v for k, v in BOOT_STREAMS.items()},
        "full_streams_hz": {str(k): v for k, v in FULL_STREAMS.items()},
        "split_rows": SPLIT,
        "runs": run_info,
        "flights": [],
    }
    for f in flights:
        e = {k: f[k] for k in ("name", "group", "row", "split", "kind", "seed", "env",
                               "sim_params", "outage", "alt_m")}
        if f["kind"] == "periodic":
            e["trajectory"] = f["trajectory"]
            e["plan"] = f.get("plan")
        else:
            e["sticks"] = f["sticks"]
            e["square_m"] = SHARED_SQUARE_M if f["square"] else None
        e["tlog"] = f"{f['name']}.tlog"
        e.update(results.get(f["name"], {"status": "not flown"}))
        man["flights"].append(e)
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    tmp = path + ".tmp"
    with open(tmp, "w") as fh:
        json.dump(man, fh, indent=1)
        fh.write("\n")
    os.replace(tmp, path)


RESULT_KEYS = ("status", "error", "sha256", "size_bytes", "frames", "per_message",
               "vehicle_seq_lost", "fc_span_s", "raw_imu_hz_fc", "raw_imu_gap_ms", "duration_fc_s",
               "host_s", "fc_per_host_s", "speedup", "times_fc_s", "modes", "flown_at",
               "truth_path_m", "truth_max_ground_speed_mps", "max_tilt_deg",
               "plan_tracking_rms_m", "plan_tracking_max_m", "warning")


def train_args(manifest, out_dir):
    lists = {"train": [], "val": [], "test": []}
    for f in manifest.get("flights", []):
        if f.get("status") == "ok":
            lists[f["split"]].append(os.path.join(out_dir, f["tlog"]))
    return ("cargo run --release --features train -- train --dataset tlog "
            f"--tlog-train {','.join(lists['train'])} --tlog-val {','.join(lists['val'])} "
            f"--tlog-test {','.join(lists['test'])} --arch mh --frame heading --seed 0 "
            "--out models/sitl-corpus-mh-heading-s0.onnx")


# ----------------------------------------------------------------------------------- main
def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=os.path.join(sg.REPO, "out", "corpus"))
    ap.add_argument("--binary", default=os.path.join(sg.REPO, "target", "release", "quadposnet"),
                    help="quadposnet binary for the `fly --dry-run` plans")
    ap.add_argument("--speedup", type=int, default=8)
    ap.add_argument("--only", default=None, help="fly only flights whose name contains this")
    ap.add_argument("--limit", type=int, default=None, help="fly at most N flights")
    ap.add_argument("--list", action="store_true", help="print the grid and the estimated time")
    ap.add_argument("--manifest", default=os.path.join(sg.REPO, "data", "sitl-corpus",
                                                       "manifest.json"))
    ap.add_argument("--skip-done", action="store_true",
                    help="skip flights the manifest has as ok with their tlog present")
    ap.add_argument("--keep-work", action="store_true",
                    help="keep each flight's SITL work dir with its DataFlash logs")
    ap.add_argument("--train-args", action="store_true",
                    help="print the train command with the manifest's train/val/test tlogs")
    ap.add_argument("--check-tlog", metavar="TLOG", help="stream rates of one tlog (pymavlink)")
    args = ap.parse_args()
    args.out = os.path.abspath(args.out)
    if args.check_tlog:
        return check_tlog(args.check_tlog)
    if args.train_args:
        print(train_args(load_manifest(args.manifest), os.path.relpath(args.out, sg.REPO)))
        return 0
    flights = grid()
    chosen = [f for f in flights if args.only is None or args.only in f["name"]]
    old = load_manifest(args.manifest)
    results = {e["name"]: {k: e[k] for k in RESULT_KEYS if k in e}
               for e in old.get("flights", []) if e.get("status", "not flown") != "not flown"}
    if args.skip_done:
        chosen = [f for f in chosen if not (results.get(f["name"], {}).get("status") == "ok"
                                            and os.path.exists(os.path.join(args.out,
                                                                            f"{f['name']}.tlog")))]
    if args.limit is not None:
        chosen = chosen[:args.limit]
    # plans (fast: ~10 ms each) for every flight, so the manifest always holds the whole grid
    have_binary = os.access(args.binary, os.X_OK)
    with tempfile.TemporaryDirectory() as tmp:
        for f in flights:
            if f["kind"] == "periodic" and have_binary:
                try:
                    rows, _ = make_plan(args.binary, f, os.path.join(tmp, f["name"]))
                except RuntimeError as e:
                    raise SystemExit(f"corpus: {e}") from None
                f["plan"] = plan_summary(rows)
    if args.list:
        tot_fc = 0.0
        print(f"{'name':62s} {'split':5s} {'plan s':>7s} {'flight s':>8s}")
        for f in flights:
            plan_s = (f.get("plan") or {}).get("duration_s")
            fc = planned_fc_s(f, plan_s)
            tot_fc += fc
            print(f"{f['name']:62s} {f['split']:5s} {plan_s or '':>7} {fc:8.0f}")
        n = len(flights)
        host = tot_fc / args.speedup + n * HOST_OVERHEAD_S
        print(f"{n} flights, {tot_fc / 60:.0f} min of FC time; at speed-up {args.speedup}: "
              f"about {host / 60:.0f} min of host time (measured overhead, see README)")
        if not have_binary:
            print(f"note: no binary at {args.binary}: trajectory durations unknown")
        return 0
    sg.check_namespace()
    if not have_binary:
        raise SystemExit(f"no quadposnet binary at {args.binary} (--binary)")
    os.makedirs(args.out, exist_ok=True)
    work_root = os.path.join(args.out, "work")
    run_info = old.get("runs", [])
    run = dict(started=time.strftime("%Y-%m-%dT%H:%M:%S%z"), speedup=args.speedup,
               host=os.uname().nodename, cpus=os.cpu_count(), flights=[])
    run_info.append(run)
    t_run = time.monotonic()
    for k, f in enumerate(chosen):
        print(f"== [{k + 1}/{len(chosen)}] {f['name']} ({f['split']})", flush=True)
        tlog = os.path.join(args.out, f"{f['name']}.tlog")
        work = os.path.join(work_root, f["name"])
        shutil.rmtree(work, ignore_errors=True)
        res = dict(speedup=args.speedup, flown_at=time.strftime("%Y-%m-%dT%H:%M:%S%z"))
        times = {}
        try:
            summary = fly(f, args, work, tlog + ".part", times)
            os.replace(tlog + ".part", tlog)
            res.update(status="ok", **summary)
        except KeyboardInterrupt:
            res.update(status="failed", error="interrupted")
            results[f["name"]] = res
            write_manifest(args.manifest, flights, results, args, run_info)
            raise
        except Exception as e:  # noqa: BLE001 - a failed flight is recorded, the next one flies
            res.update(status="failed", error=f"{type(e).__name__}: {e}")
            if os.path.exists(tlog + ".part"):
                os.replace(tlog + ".part", os.path.join(work, "failed.tlog"))
            if os.path.exists(tlog):
                os.remove(tlog)  # an older ok tlog of this name no longer matches the manifest
        res["host_s"] = times.pop("host_s", None)
        res["fc_per_host_s"] = times.pop("fc_per_host_s", None)
        res["times_fc_s"] = {k2: round(v, 2) for k2, v in times.items()}
        if res["status"] == "ok":
            res.update(sha256=sha256(tlog), size_bytes=os.path.getsize(tlog))
            st = tlog_stats(tlog)
            res.update(st)
            if "fc_span_s" in st:
                res["duration_fc_s"] = round(st["fc_span_s"][1] - st["fc_span_s"][0], 1)
            if not args.keep_work:
                shutil.rmtree(work, ignore_errors=True)
        if res["fc_per_host_s"] and res["fc_per_host_s"] < 0.85 * args.speedup:
            res["warning"] = (f"SITL did not keep up: {res['fc_per_host_s']} FC s per host s "
                              f"at speed-up {args.speedup}; try a lower --speedup")
            print(f"WARNING {f['name']}: {res['warning']}", flush=True)
        results[f["name"]] = res
        run["flights"].append(f["name"])
        run["host_s"] = round(time.monotonic() - t_run, 1)
        write_manifest(args.manifest, flights, results, args, run_info)
        print(json.dumps({k2: res.get(k2) for k2 in ("status", "error", "host_s", "fc_per_host_s",
                                                     "duration_fc_s", "frames", "raw_imu_hz_fc",
                                                     "vehicle_seq_lost")}), flush=True)
    if os.path.isdir(work_root) and not os.listdir(work_root):
        os.rmdir(work_root)
    bad = [f["name"] for f in chosen if results[f["name"]]["status"] != "ok"]
    print(f"{len(chosen) - len(bad)}/{len(chosen)} flights ok in "
          f"{(time.monotonic() - t_run) / 60:.1f} min; manifest {args.manifest}")
    for b in bad:
        print(f"FAILED {b}: {results[b].get('error')}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
