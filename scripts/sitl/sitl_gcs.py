"""Real ArduCopter SITL in the loop: start the autopilot, play the ground station, record truth.

Used by closed_loop.py (the closed-loop harness) and corpus.py (the training-flight grid).
Everything here runs inside a loopback-only network namespace (closed-loop.sh enters one).
The ground station is pymavlink (an independent MAVLink implementation) on SERIAL0; the
daemon, when flown, is the release binary on SERIAL1. Times: `fc` = the autopilot's boot
clock (simulated time, runs SITL_SPEEDUP times faster than the host), `host` = time.monotonic().
"""

import math
import os
import socket
import subprocess
import threading
import time

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(os.path.dirname(HERE))
SHARED = os.environ.get("QUADPOSNET_SHARED") or os.path.join(os.path.dirname(REPO), "shared")
SITL_DIR = os.path.join(SHARED, "tools", "ardupilot-sitl")

COPTER_MODES = {0: "STABILIZE", 2: "ALT_HOLD", 3: "AUTO", 4: "GUIDED", 5: "LOITER", 6: "RTL",
                9: "LAND", 16: "POSHOLD", 17: "BRAKE", 26: "SMART_RTL"}
GUIDED, LAND = 4, 9
EARTH_R_M = 6378137.0

# ExtNav on source set 2, in force from boot (ardupilot-externalnav.md section 1).
EXTNAV_PARAMS = [("VISO_TYPE", 1), ("EK3_SRC2_POSXY", 6), ("EK3_SRC2_VELXY", 0),
                 ("EK3_SRC2_POSZ", 1), ("EK3_SRC2_VELZ", 0), ("EK3_SRC2_YAW", 1),
                 ("VISO_QUAL_MIN", 0), ("VISO_DELAY_MS", 10)]
# The sensors and weather of the shared noisy flights.
NOISE_WIND_PARAMS = [("SIM_VIB_MOT_MAX", 250), ("SIM_ACC1_RND", 1.5), ("SIM_ACC2_RND", 1.5),
                     ("SIM_GYR1_RND", 3), ("SIM_GYR2_RND", 3), ("SIM_WIND_SPD", 4),
                     ("SIM_WIND_DIR", 250), ("SIM_WIND_TURB", 1.5)]
# EKF3 drag-fusion dead reckoning: the strongest thing the autopilot can do alone. ArduCopter
# stops dead reckoning after FS_DR_TIMEOUT (default 30 s, "Dead Reckoning stopped"), which
# would end it inside a 40 s outage: 90 s as in the shared drag flight.
DRAG_PARAMS = [("EK3_DRAG_BCOEF_X", 16.288), ("EK3_DRAG_BCOEF_Y", 16.288),
               ("EK3_DRAG_MCOEF", 0.209), ("FS_DR_ENABLE", 0), ("FS_DR_TIMEOUT", 90)]
# Position controller settings of the shared periodic flights (GUIDED follows fast setpoints).
GUIDED_PARAMS = [("PSC_JERK_XY", 20), ("PSC_JERK_Z", 20), ("WPNAV_ACCEL_Z", 250),
                 ("WPNAV_SPEED", 500)]


def check_namespace():
    """Refuse to run SITL outside a loopback-only network namespace."""
    links = [ln.split(":")[1].strip().split("@")[0]
             for ln in subprocess.run(["ip", "-o", "link", "show"], capture_output=True,
                                      text=True, check=True).stdout.splitlines()]
    others = [n for n in links if n != "lo"]
    if others:
        raise SystemExit(f"refusing: network namespace has non-loopback links {others}; "
                         "run through scripts/sitl/closed-loop.sh (unshare -n)")


def ne_from_latlon(lat_e7, lon_e7, origin):
    """North/east metres of a degE7 position about `origin` (lat0_e7, lon0_e7), flat earth."""
    lat0, lon0 = origin
    dn = math.radians((lat_e7 - lat0) * 1e-7) * EARTH_R_M
    de = math.radians((lon_e7 - lon0) * 1e-7) * EARTH_R_M * math.cos(math.radians(lat0 * 1e-7))
    return dn, de


class Sitl:
    """One ArduCopter SITL process (run-sitl.sh), parameters from boot."""

    def __init__(self, workdir, params, speedup=1, instance=0, wipe=True):
        # absolute: run-sitl.sh changes into the work directory before it writes the pid files
        workdir = os.path.abspath(workdir)
        self.workdir = workdir
        self.speedup = speedup
        self.instance = instance
        os.makedirs(workdir, exist_ok=True)
        self.parm = os.path.join(workdir, "extra.parm")
        with open(self.parm, "w") as f:
            for name, value in params:
                f.write(f"{name} {value}\n")
        env = dict(os.environ, SITL_SPEEDUP=str(speedup), SITL_INSTANCE=str(instance),
                   SITL_WIPE="1" if wipe else "0")
        self.pidfile = os.path.join(workdir, "sitl.pid")
        subprocess.run(["bash", os.path.join(SITL_DIR, "run-sitl.sh"), workdir, self.parm,
                        self.pidfile], env=env, check=True, stdout=subprocess.DEVNULL)
        with open(self.pidfile) as f:
            self.pid = int(f.read().strip())

    def port(self, serial):
        return {0: 5760, 1: 5762, 2: 5763}[serial] + 10 * self.instance

    def alive(self):
        try:
            os.kill(self.pid, 0)
            return True
        except OSError:
            return False

    def stop(self):
        try:
            os.kill(self.pid, 15)
        except OSError:
            pass
        for _ in range(50):
            if not self.alive():
                return
            time.sleep(0.1)
        try:
            os.kill(self.pid, 9)
        except OSError:
            pass


class TcpRelay:
    """A TCP relay between the daemon and SITL's SERIAL1 that the harness can cut (link drops)."""

    def __init__(self, listen_port, target_port):
        self.target_port = target_port
        self.srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.srv.bind(("127.0.0.1", listen_port))
        self.srv.listen(4)
        self.up = True
        self.upstream = None
        self.lock = threading.Lock()
        self.conns = []
        threading.Thread(target=self._accept, daemon=True).start()

    def _accept(self):
        while True:
            try:
                c, _ = self.srv.accept()
            except OSError:
                return
            with self.lock:
                if not self.up:
                    c.close()
                    continue
                if self.upstream is None:
                    u = socket.create_connection(("127.0.0.1", self.target_port))
                    self.upstream = u
                    threading.Thread(target=self._pump_up, args=(u,), daemon=True).start()
                self.conns.append(c)
            threading.Thread(target=self._pump_down, args=(c,), daemon=True).start()

    def _pump_down(self, c):
        # daemon -> SITL
        while True:
            try:
                b = c.recv(4096)
            except OSError:
                b = b""
            if not b:
                with self.lock:
                    if c in self.conns:
                        self.conns.remove(c)
                return
            with self.lock:
                u = self.upstream if self.up else None
            if u is not None:
                try:
                    u.sendall(b)
                except OSError:
                    pass

    def _pump_up(self, u):
        # SITL -> daemon (SITL's SERIAL1 stays connected to the relay through the drop)
        while True:
            try:
                b = u.recv(4096)
            except OSError:
                return
            if not b:
                return
            with self.lock:
                conns = list(self.conns) if self.up else []
            for c in conns:
                try:
                    c.sendall(b)
                except OSError:
                    pass

    def cut(self):
        """Drop the daemon's connection and refuse new ones (a cable pulled)."""
        with self.lock:
            self.up = False
            for c in self.conns:
                try:
                    c.shutdown(socket.SHUT_RDWR)
                except OSError:
                    pass
                c.close()
            self.conns = []

    def restore(self):
        with self.lock:
            self.up = True


class Gcs:
    """The ground station: pymavlink on SERIAL0 as 255/190, recording everything it receives."""

    def __init__(self, port, tlog_path, events, url=None):
        """`url` replaces the default `tcp:127.0.0.1:PORT` (PX4: `udpin:127.0.0.1:14550`)."""
        self.events = events
        self.m = None
        deadline = time.monotonic() + 30
        while self.m is None:
            try:
                self.m = mavutil.mavlink_connection(url or f"tcp:127.0.0.1:{port}",
                                                    source_system=255,
                                                    source_component=190, autoreconnect=True)
            except OSError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.2)
        self.m.setup_logfile(tlog_path, "wb")
        self.fc_ms = 0
        self.fc_host = time.monotonic()
        self.speedup_hint = 1.0
        self.mode = None
        self.armed = False
        self.last = {}
        self.origin = None  # EKF origin (lat_e7, lon_e7)
        self.truth = []     # (fc_s, lat_e7, lon_e7, alt_m, vn, ve, vd)
        self.ekf = []       # (fc_s, lat_e7, lon_e7, rel_alt_m)
        self.lpn = []       # (fc_s, x, y, z, vx, vy)
        self.vpe = []       # (fc_s, x, y, z)
        self.gps = []       # (fc_s, fix, sats)
        self.ekf_flags = []  # (fc_s, flags, pos_horiz_variance)
        self.named = []     # (fc_s, name, value) from the daemon
        self.texts = []     # (fc_s, src, severity, text)
        self.modes = []     # (fc_s, mode name)
        self.acks = []      # (fc_s, src, command, result)
        self.att = []       # (fc_s, roll, pitch)
        self.on_tick = None
        self.last_hb = 0.0

    def close(self):
        """Flush and close the tlog and the link (pymavlink may have dropped the socket)."""
        try:
            if getattr(self.m, "logfile", None) is not None:
                self.m.logfile.close()
                self.m.logfile = None
            self.m.close()
        except (AttributeError, OSError):
            pass

    # --- clocks -------------------------------------------------------------------------
    def fc_s(self):
        """The autopilot's boot clock now, s (last time_boot_ms, advanced by host time)."""
        return self.fc_ms / 1000.0 + (time.monotonic() - self.fc_host) * self.speedup_hint

    def ev(self, kind, **kw):
        kw.update(kind=kind, fc=round(self.fc_s(), 3), host=round(time.monotonic(), 3))
        self.events.append(kw)

    # --- receive ------------------------------------------------------------------------
    def pump(self, duration_s=0.0):
        """Read everything available for `duration_s` host seconds; heartbeat at 1 Hz."""
        end = time.monotonic() + duration_s
        while True:
            now = time.monotonic()
            if now - self.last_hb >= 1.0:
                self.m.mav.heartbeat_send(6, 8, 0, 0, 4)  # GCS, invalid autopilot, active
                self.last_hb = now
            msg = self.m.recv_match(blocking=True, timeout=0.005)
            while msg is not None:
                self._take(msg)
                msg = self.m.recv_match(blocking=False)
            if self.on_tick is not None:
                self.on_tick(self)
            if time.monotonic() >= end:
                return

    def _take(self, msg):
        t = msg.get_type()
        if t == "BAD_DATA":
            return
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        tb = getattr(msg, "time_boot_ms", None)
        if src == (1, 1) and tb is not None and tb > 0:
            if tb < self.fc_ms - 5000:
                self.ev("fc_clock_reset", prev_ms=self.fc_ms, now_ms=tb)
            self.fc_ms = tb
            self.fc_host = time.monotonic()
        fc = self.fc_ms / 1000.0
        self.last[t] = msg
        if t == "HEARTBEAT" and src == (1, 1):
            mode = COPTER_MODES.get(msg.custom_mode, str(msg.custom_mode))
            armed = bool(msg.base_mode & 128)
            if mode != self.mode:
                self.modes.append((fc, mode))
                self.ev("mode", mode=mode)
                self.mode = mode
            if armed != self.armed:
                self.ev("armed" if armed else "disarmed")
                self.armed = armed
        elif t == "SIM_STATE":
            self.truth.append((fc, msg.lat_int, msg.lon_int, msg.alt, msg.vn, msg.ve, msg.vd))
        elif t == "GLOBAL_POSITION_INT" and src == (1, 1):
            self.ekf.append((fc, msg.lat, msg.lon, msg.relative_alt / 1000.0))
        elif t == "LOCAL_POSITION_NED" and src == (1, 1):
            self.lpn.append((fc, msg.x, msg.y, msg.z, msg.vx, msg.vy))
        elif t == "VISION_POSITION_ESTIMATE":
            self.vpe.append((fc, msg.x, msg.y, msg.z))
        elif t == "GPS_RAW_INT" and src == (1, 1):
            if not self.gps or self.gps[-1][1] != msg.fix_type:
                self.ev("gps_fix", fix=msg.fix_type, sats=msg.satellites_visible)
            self.gps.append((fc, msg.fix_type, msg.satellites_visible))
        elif t == "EKF_STATUS_REPORT":
            if not self.ekf_flags or self.ekf_flags[-1][1] != msg.flags:
                self.ev("ekf_flags", flags=hex(msg.flags))
            self.ekf_flags.append((fc, msg.flags, msg.pos_horiz_variance))
        elif t == "GPS_GLOBAL_ORIGIN":
            if self.origin is None:
                self.ev("origin", lat=msg.latitude, lon=msg.longitude)
            self.origin = (msg.latitude, msg.longitude)
        elif t == "NAMED_VALUE_FLOAT" and src[1] == 197:
            self.named.append((fc, msg.name, msg.value))
        elif t == "STATUSTEXT":
            self.texts.append((fc, f"{src[0]}/{src[1]}", msg.severity, msg.text))
            self.ev("statustext", src=f"{src[0]}/{src[1]}", sev=msg.severity, text=msg.text)
        elif t == "COMMAND_ACK":
            self.acks.append((fc, f"{src[0]}/{src[1]}", msg.command, msg.result))
            self.ev("command_ack", src=f"{src[0]}/{src[1]}", command=msg.command,
                    result=msg.result)
        elif t == "ATTITUDE" and src == (1, 1):
            self.att.append((fc, msg.roll, msg.pitch))

    def wait(self, pred, timeout_fc_s, what):
        """Pump until pred(self) or `timeout_fc_s` seconds of FC time; raise with `what`."""
        t0_fc, t0_host = self.fc_s(), time.monotonic()
        while not pred(self):
            self.pump(0.02)
            host_limit = timeout_fc_s / max(self.speedup_hint, 1.0) * 3 + 30
            if self.fc_s() - t0_fc > timeout_fc_s or time.monotonic() - t0_host > host_limit:
                raise TimeoutError(f"timed out after {timeout_fc_s} s (FC) waiting for {what}")

    def wait_fc(self, seconds):
        """Let `seconds` of FC time pass."""
        t0 = self.fc_s()
        self.wait(lambda g: g.fc_s() - t0 >= seconds, seconds + 60, f"{seconds} s of FC time")

    # --- send ---------------------------------------------------------------------------
    def command(self, target, cmd, *params, ack_timeout_s=3.0, want=(0,)):
        """COMMAND_LONG to (sys, comp); wait for its ACK; return the result (or None)."""
        p = list(params) + [0.0] * (7 - len(params))
        n0 = len(self.acks)
        for _attempt in range(3):
            self.m.mav.command_long_send(target[0], target[1], cmd, 0, *p)
            t0 = time.monotonic()
            while time.monotonic() - t0 < ack_timeout_s:
                self.pump(0.02)
                for a in self.acks[n0:]:
                    if a[2] == cmd and a[1] == f"{target[0]}/{target[1]}":
                        return a[3]
        return None

    def set_param(self, name, value):
        self.m.mav.param_set_send(1, 1, name.encode(), float(value),
                                  mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
        self.ev("param_set", name=name, value=value)

    def request_streams(self, rates_hz):
        for msg_id, hz in rates_hz.items():
            self.m.mav.command_long_send(1, 1, 511, 0, msg_id, 1e6 / hz, 0, 0, 0, 0, 0)
            self.pump(0.01)

    def set_mode(self, mode):
        return self.command((1, 1), 176, 1, mode)

    def setpoint(self, pos, vel, acc, yaw, type_mask):
        self.m.mav.set_position_target_local_ned_send(
            int(self.fc_ms) & 0xFFFFFFFF, 1, 1, 1, type_mask, pos[0], pos[1], pos[2],
            vel[0], vel[1], vel[2], acc[0], acc[1], acc[2], yaw, 0.0)

    # --- derived ------------------------------------------------------------------------
    def ekf_uses_gps(self):
        f = self.last.get("EKF_STATUS_REPORT")
        g = self.last.get("GPS_RAW_INT")
        return (f is not None and (f.flags & 0x33F) == 0x33F and g is not None
                and g.fix_type >= 3 and self.origin is not None)

    def rel_alt_m(self):
        g = self.last.get("GLOBAL_POSITION_INT")
        return None if g is None else g.relative_alt / 1000.0


def start_daemon(binary, config_path, log_path, extra_args=()):
    """The release daemon with `config_path`; its stderr/stdout go to `log_path`."""
    log = open(log_path, "w")
    env = dict(os.environ, RUST_LOG=os.environ.get("QPN_RUST_LOG", "info"), NO_COLOR="1")
    return subprocess.Popen([binary, "--config", config_path, "run", *extra_args],
                            stdout=log, stderr=subprocess.STDOUT, env=env)


def stop_daemon(proc):
    if proc is None or proc.poll() is not None:
        return
    proc.terminate()
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def read_tlog(path, want=None):
    """Messages of a tlog as (unix_s, msg); `want` restricts to message type names."""
    out = []
    if not os.path.exists(path):
        return out
    m = mavutil.mavlink_connection(path, dialect="ardupilotmega")
    while True:
        msg = m.recv_match(type=want)
        if msg is None:
            break
        if msg.get_type() == "BAD_DATA":
            continue
        out.append((getattr(msg, "_timestamp", 0.0), msg))
    return out
