#!/usr/bin/env python3
"""A pymavlink fake flight controller on UDP, an independent judge for quadposnet's live mode.

It behaves like an autopilot's MAVLink channel, as far as the daemon can tell:
  * sends HEARTBEAT at 1 Hz as ArduCopter (autopilot 3, type 2) or PX4 (--autopilot px4);
  * streams nothing else until asked: MAV_CMD_SET_MESSAGE_INTERVAL (511) starts a stream at
    the requested interval (µs; -1 stops it, 0 = the default 10 Hz) and is answered with
    COMMAND_ACK addressed to the requester (--refuse ID refuses any id). As ArduPilot
    without AP_MAVLINK_MSG_HIGHRES_IMU, it refuses HIGHRES_IMU with MAV_RESULT_FAILED unless
    --autopilot px4 (or --allow-highres);
  * streamable: RAW_IMU, SCALED_IMU, HIGHRES_IMU, GPS_RAW_INT, ATTITUDE, LOCAL_POSITION_NED,
    SYS_STATUS, EKF_STATUS_REPORT, ESTIMATOR_STATUS, with the constant values in VALUES below
    (the test checks the daemon's unit conversion against them);
  * optionally a second system (--other-system-id) that also streams, which the daemon must
    ignore, and datagrams of garbage (--garbage-hz) the daemon must count and skip;
  * --gps-lost-after S: from S seconds after start GPS_RAW_INT reports no fix (fix_type 1,
    no satellites), as a GNSS loss;
  * --signing-passphrase P: MAVLink 2 signing with key SHA-256(P) (as MAVProxy's `signing
    setup`): everything it sends is signed, and pymavlink checks every signature it receives
    (counted by message and source in "signed" / "unsigned" / "bad_signature");
  * --inject AT_S,SYS,COMP,CMD,P1,SIG: at AT_S seconds send COMMAND_LONG CMD (param1 P1) to
    system 1 / component 197 from SYS/COMP, signed with the key (SIG = good), with another key
    (bad) or unsigned (none); repeatable. COMMAND_ACKs received are recorded in "acks";
  * --param AT_S,SYS,COMP,TCOMP,OP,SIG: at AT_S seconds act as a ground station (SYS/COMP) on
    the parameter protocol, to system 1 / component TCOMP (0 = all, as QGroundControl lists):
    OP = list (PARAM_REQUEST_LIST), read=NAME or read#INDEX (PARAM_REQUEST_READ), set=NAME=VALUE
    (PARAM_SET, REAL32); SIG as for --inject; repeatable. PARAM_VALUEs received are recorded
    in "param_values";
  * records everything it receives to --record FILE (JSON, rewritten atomically every 0.2 s
    and at exit): every message type by source, all heartbeats' fields (first 20), all
    COMMAND_LONGs, the active stream intervals, the MAVLink versions seen, gaps in each
    sender's sequence numbers, and the receive times (s since start, monotonic) of every
    HEARTBEAT and VISION_POSITION_ESTIMATE (first 20000).

Address: --listen HOST:PORT (bind; replies go to the last sender; port 0 picks one) or
--connect HOST:PORT (send there). The first stdout line is JSON: {"port": N} (the bound port).
Runs until SIGTERM/SIGINT or --max-seconds. Needs pymavlink (pinned in
scripts/setup-test-deps.sh).
"""

import argparse
import hashlib
import json
import os
import random
import signal
import socket
import sys
import time

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mav  # noqa: E402
from pymavlink.dialects.v10 import ardupilotmega as mav1  # noqa: E402  (no extensions)

# Values streamed, in wire units. The daemon must turn RAW_IMU/SCALED_IMU mG and mrad/s into
# m/s² and rad/s (x 9.80665/1000, x 1/1000) and take HIGHRES_IMU as is.
VALUES = {
    "raw_imu": {"xacc": 12, "yacc": -34, "zacc": -1000, "xgyro": 5, "ygyro": -7, "zgyro": 11},
    "highres_imu": {"xacc": 0.25, "yacc": -0.5, "zacc": -9.80665,
                    "xgyro": 0.0125, "ygyro": -0.025, "zgyro": 0.05},
    "gps_raw_int": {"fix_type": 3, "lat": 473977420, "lon": 85455940, "alt": 488000,
                    "eph": 121, "epv": 200, "vel": 150, "cog": 9000,
                    "satellites_visible": 14, "h_acc": 1500},
    "attitude": {"roll": 0.1, "pitch": -0.05, "yaw": 1.25},
    "local_position_ned": {"x": 1.5, "y": -2.25, "z": -10.0, "vx": 0.5, "vy": -0.25, "vz": 0.125},
}
DEFAULT_INTERVAL_US = 100_000
OTHER_SYSTEM_ZACC_MG = 5000  # a value the daemon must never take as the vehicle's


def parse_hostport(s):
    host, _, port = s.rpartition(":")
    return host, int(port)


class Fc:
    def __init__(self, args):
        self.args = args
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setblocking(False)
        if args.listen:
            self.sock.bind(parse_hostport(args.listen))
            self.peer = None
        else:
            self.sock.bind(("127.0.0.1", 0))
            self.peer = parse_hostport(args.connect)
        self.port = self.sock.getsockname()[1]
        self.mav = mav.MAVLink(self, srcSystem=args.system_id, srcComponent=1)
        self.parser = mav.MAVLink(None)
        self.parser.robust_parsing = True
        self.other = None
        if args.other_system_id:
            self.other = mav.MAVLink(self, srcSystem=args.other_system_id, srcComponent=1)
        # MAVLink 1 senders (as a real v1 channel): base fields only, no extensions
        self.v1 = {id(self.mav): mav1.MAVLink(self, srcSystem=args.system_id, srcComponent=1)}
        if self.other:
            self.v1[id(self.other)] = mav1.MAVLink(self, srcSystem=args.other_system_id,
                                                   srcComponent=1)
        self.t0 = time.monotonic()
        self.streams = {}  # msg id -> [interval_s, next_due]
        self.rec = {
            "port": self.port,
            "autopilot": args.autopilot,
            "counts": {},
            "versions": {},
            "heartbeats": [],
            "heartbeat_count": 0,
            "commands": [],
            "acks_sent": [],
            "intervals_us": {},
            "sent": {},
            "bad_data": 0,
            "seq_gaps": {},
            "heartbeat_t_s": [],
            "vpe_t_s": [],
        }
        self.rec.update({"signed": {}, "unsigned": {}, "bad_signature": 0, "acks": []})
        self.key = None
        if args.signing_passphrase:
            self.key = hashlib.sha256(args.signing_passphrase.encode()).digest()
            for link in [self.mav] + ([self.other] if self.other else []):
                self.sign(link, self.key)
            # check what we receive; unsigned frames are accepted and counted
            self.sign(self.parser, self.key)
            self.parser.signing.sign_outgoing = False
            self.parser.signing.allow_unsigned_callback = self.unsigned
        self.injects = sorted([self.parse_inject(i) for i in args.inject]
                              + [self.parse_param(p) for p in args.param],
                              key=lambda item: item[0])
        self.last_seq = {}
        self.force_v1 = args.mavlink1
        self.last_save = 0.0

    @staticmethod
    def sign(link, key):
        link.signing.secret_key = key
        link.signing.link_id = 1
        link.signing.timestamp = int((time.time() - 1420070400) * 100000)
        link.signing.sign_outgoing = True

    def unsigned(self, _mav, msg_id):
        self.rec["unsigned"][str(msg_id)] = self.rec["unsigned"].get(str(msg_id), 0) + 1
        return True

    @staticmethod
    def parse_inject(text):
        at, sys_id, comp, cmd, p1, sig = text.split(",")
        assert sig in ("good", "bad", "none"), text
        return (float(at), int(sys_id), int(comp), int(cmd), float(p1), sig)

    @staticmethod
    def parse_param(text):
        at, sys_id, comp, tcomp, op, sig = text.split(",")
        assert sig in ("good", "bad", "none"), text
        assert op == "list" or op.startswith(("read=", "read#", "set=")), text
        return (float(at), int(sys_id), int(comp), int(tcomp), op, sig)

    def ground_station(self, sys_id, comp, sig):
        link = mav.MAVLink(self, srcSystem=sys_id, srcComponent=comp)
        if sig == "good":
            self.sign(link, self.key)
        elif sig == "bad":
            self.sign(link, hashlib.sha256(b"not the key").digest())
        return link

    def inject(self, item):
        if len(item) == 6 and isinstance(item[4], str):
            return self.inject_param(item)
        _, sys_id, comp, cmd, p1, sig = item
        link = self.ground_station(sys_id, comp, sig)
        link.send(mav.MAVLink_command_long_message(1, 197, cmd, 0, p1, 0, 0, 0, 0, 0, 0))
        self.rec.setdefault("injected", []).append(
            {"t_s": time.monotonic() - self.t0, "from": "%d:%d" % (sys_id, comp),
             "command": cmd, "sig": sig})

    def inject_param(self, item):
        _, sys_id, comp, tcomp, op, sig = item
        link = self.ground_station(sys_id, comp, sig)
        if op == "list":
            link.send(mav.MAVLink_param_request_list_message(1, tcomp))
        elif op.startswith("read="):
            link.send(mav.MAVLink_param_request_read_message(1, tcomp, op[5:].encode(), -1))
        elif op.startswith("read#"):
            link.send(mav.MAVLink_param_request_read_message(1, tcomp, b"", int(op[5:])))
        else:
            _, name, value = op.split("=")
            link.send(mav.MAVLink_param_set_message(1, tcomp, name.encode(), float(value),
                                                    mav.MAV_PARAM_TYPE_REAL32))
        self.rec.setdefault("injected", []).append(
            {"t_s": time.monotonic() - self.t0, "from": "%d:%d" % (sys_id, comp),
             "param": op, "sig": sig})

    # pymavlink calls write() with the packed frame
    def write(self, buf):
        if self.peer is None:
            return
        try:
            self.sock.sendto(buf, self.peer)
        except OSError:
            pass

    def boot_us(self):
        return int((time.monotonic() - self.t0) * 1e6)

    def send(self, msg, via=None):
        link = via or self.mav
        if self.force_v1:
            cls1 = getattr(mav1, type(msg).__name__)
            msg = cls1(*[getattr(msg, f) for f in cls1.fieldnames])
            self.v1[id(link)].send(msg)
        else:
            link.send(msg)
        name = msg.get_type()
        self.rec["sent"][name] = self.rec["sent"].get(name, 0) + 1

    def heartbeat(self):
        if self.args.autopilot == "px4":
            ap, custom = mav.MAV_AUTOPILOT_PX4, 0
        else:
            ap, custom = mav.MAV_AUTOPILOT_ARDUPILOTMEGA, 4  # GUIDED
        self.send(mav.MAVLink_heartbeat_message(
            mav.MAV_TYPE_QUADROTOR, ap, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, custom,
            mav.MAV_STATE_STANDBY, 3))
        if self.other:
            self.send(mav.MAVLink_heartbeat_message(
                mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_ARDUPILOTMEGA,
                mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 0, mav.MAV_STATE_STANDBY, 3),
                via=self.other)

    def make(self, msg_id):
        t_us = self.boot_us()
        t_ms = (t_us // 1000) & 0xFFFFFFFF
        if msg_id == mav.MAVLINK_MSG_ID_RAW_IMU:
            v = VALUES["raw_imu"]
            return mav.MAVLink_raw_imu_message(t_us, v["xacc"], v["yacc"], v["zacc"], v["xgyro"],
                                               v["ygyro"], v["zgyro"], 100, 200, 300, 0, 2500)
        if msg_id == mav.MAVLINK_MSG_ID_SCALED_IMU:
            v = VALUES["raw_imu"]
            return mav.MAVLink_scaled_imu_message(t_ms, v["xacc"], v["yacc"], v["zacc"],
                                                  v["xgyro"], v["ygyro"], v["zgyro"], 100, 200,
                                                  300, 2500)
        if msg_id == mav.MAVLINK_MSG_ID_HIGHRES_IMU:
            v = VALUES["highres_imu"]
            return mav.MAVLink_highres_imu_message(t_us, v["xacc"], v["yacc"], v["zacc"],
                                                   v["xgyro"], v["ygyro"], v["zgyro"], 0.2, 0.0,
                                                   0.4, 1013.25, 0.0, 488.0, 25.0, 0x1FFF, 0)
        if msg_id == mav.MAVLINK_MSG_ID_GPS_RAW_INT:
            v = dict(VALUES["gps_raw_int"])
            lost = self.args.gps_lost_after
            if lost is not None and time.monotonic() - self.t0 >= lost:
                v.update(fix_type=1, satellites_visible=0, eph=9999, h_acc=99_999_000)
            return mav.MAVLink_gps_raw_int_message(t_us, v["fix_type"], v["lat"], v["lon"],
                                                   v["alt"], v["eph"], v["epv"], v["vel"],
                                                   v["cog"], v["satellites_visible"], 0,
                                                   v["h_acc"], 2500, 300, 0, 0)
        if msg_id == mav.MAVLINK_MSG_ID_ATTITUDE:
            v = VALUES["attitude"]
            return mav.MAVLink_attitude_message(t_ms, v["roll"], v["pitch"], v["yaw"],
                                                0.0, 0.0, 0.0)
        if msg_id == mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
            v = VALUES["local_position_ned"]
            return mav.MAVLink_local_position_ned_message(t_ms, v["x"], v["y"], v["z"],
                                                          v["vx"], v["vy"], v["vz"])
        if msg_id == mav.MAVLINK_MSG_ID_SYS_STATUS:
            bits = 0x20 | 0x200000 | 0x01 | 0x02
            return mav.MAVLink_sys_status_message(bits, bits, bits, 100, 12000, 500, 80, 0, 0,
                                                  0, 0, 0, 0)
        if msg_id == mav.MAVLINK_MSG_ID_EKF_STATUS_REPORT:
            return mav.MAVLink_ekf_status_report_message(0x1F | 0x20, 0.1, 0.1, 0.1, 0.1, 0.0)
        if msg_id == mav.MAVLINK_MSG_ID_ESTIMATOR_STATUS:
            return mav.MAVLink_estimator_status_message(t_us, 0x1F, 0.1, 0.1, 0.1, 0.1, 0.1,
                                                        0.0, 0.5, 0.5)
        return None

    def refuses(self, msg_id):
        if msg_id in self.args.refuse:
            return True
        if msg_id == mav.MAVLINK_MSG_ID_HIGHRES_IMU:
            return self.args.autopilot != "px4" and not self.args.allow_highres
        if msg_id == mav.MAVLINK_MSG_ID_EKF_STATUS_REPORT:
            return self.args.autopilot == "px4"
        if msg_id == mav.MAVLINK_MSG_ID_ESTIMATOR_STATUS:
            return self.args.autopilot != "px4"
        return self.make(msg_id) is None

    def handle(self, m, version):
        name = m.get_type()
        if name == "BAD_DATA":
            self.rec["bad_data"] += 1
            if "signature" in str(getattr(m, "reason", "")).lower():
                self.rec["bad_signature"] += 1
            return
        src = "%d:%d" % (m.get_srcSystem(), m.get_srcComponent())
        if self.key is not None and getattr(m, "_signed", False):
            k = "%s@%s" % (name, src)
            self.rec["signed"][k] = self.rec["signed"].get(k, 0) + 1
        key = "%s@%s" % (name, src)
        self.rec["counts"][key] = self.rec["counts"].get(key, 0) + 1
        self.rec["versions"][str(version)] = self.rec["versions"].get(str(version), 0) + 1
        # a sender's sequence numbers must count up by one per frame (mod 256)
        last = self.last_seq.get(src)
        if last is not None and (last + 1) % 256 != m.get_seq():
            self.rec["seq_gaps"][src] = self.rec["seq_gaps"].get(src, 0) + 1
        self.last_seq[src] = m.get_seq()
        t_s = time.monotonic() - self.t0
        if name in ("HEARTBEAT", "VISION_POSITION_ESTIMATE"):
            times = self.rec["heartbeat_t_s" if name == "HEARTBEAT" else "vpe_t_s"]
            if len(times) < 20000:
                times.append(round(t_s, 4))
        if name == "HEARTBEAT":
            self.rec["heartbeat_count"] += 1
            if len(self.rec["heartbeats"]) < 20:
                self.rec["heartbeats"].append({
                    "src_system": m.get_srcSystem(), "src_component": m.get_srcComponent(),
                    "type": m.type, "autopilot": m.autopilot, "base_mode": m.base_mode,
                    "custom_mode": m.custom_mode, "system_status": m.system_status,
                    "mavlink_version": m.mavlink_version, "t_s": time.monotonic() - self.t0,
                })
        elif name == "PARAM_VALUE":
            pid = m.param_id.decode() if isinstance(m.param_id, bytes) else m.param_id
            self.rec.setdefault("param_values", []).append({
                "src": src, "name": pid.rstrip("\x00"), "value": m.param_value,
                "type": m.param_type, "index": m.param_index, "count": m.param_count,
                "t_s": t_s})
        elif name == "COMMAND_ACK":
            self.rec["acks"].append({"src": src, "command": m.command, "result": m.result,
                                     "target": "%d:%d" % (m.target_system, m.target_component),
                                     "t_s": t_s})
        elif name == "COMMAND_LONG":
            self.rec["commands"].append({
                "src_system": m.get_srcSystem(), "src_component": m.get_srcComponent(),
                "command": m.command, "target_system": m.target_system,
                "target_component": m.target_component, "confirmation": m.confirmation,
                "params": [m.param1, m.param2, m.param3, m.param4, m.param5, m.param6, m.param7],
                "t_s": time.monotonic() - self.t0,
            })
            if m.target_system not in (0, self.args.system_id) or m.target_component not in (0, 1):
                return
            if m.command == mav.MAV_CMD_SET_MESSAGE_INTERVAL:
                msg_id, interval_us = int(m.param1), int(m.param2)
                if self.refuses(msg_id):
                    result = mav.MAV_RESULT_FAILED
                else:
                    result = mav.MAV_RESULT_ACCEPTED
                    if interval_us < 0:
                        self.streams.pop(msg_id, None)
                    else:
                        iv = (interval_us or DEFAULT_INTERVAL_US) / 1e6
                        self.streams[msg_id] = [iv, time.monotonic()]
                    self.rec["intervals_us"][str(msg_id)] = interval_us
            else:
                result = mav.MAV_RESULT_UNSUPPORTED
            self.send(mav.MAVLink_command_ack_message(m.command, result, 0, 0,
                                                      m.get_srcSystem(), m.get_srcComponent()))
            self.rec["acks_sent"].append({"command": m.command, "result": result,
                                          "param1": m.param1})

    def save(self):
        if not self.args.record:
            return
        tmp = self.args.record + ".tmp"
        with open(tmp, "w") as f:
            json.dump(self.rec, f, indent=1, sort_keys=True)
        os.replace(tmp, self.args.record)

    def run(self):
        print(json.dumps({"port": self.port}), flush=True)
        stop = []
        signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
        signal.signal(signal.SIGINT, lambda *_: stop.append(1))
        deadline = time.monotonic() + self.args.max_seconds
        next_hb = time.monotonic()
        next_other = time.monotonic()
        next_garbage = time.monotonic()
        rng = random.Random(7)
        while not stop and time.monotonic() < deadline:
            now = time.monotonic()
            # receive everything pending
            while True:
                try:
                    data, addr = self.sock.recvfrom(65536)
                except (BlockingIOError, InterruptedError):
                    break
                except OSError:
                    break
                if self.args.listen:
                    self.peer = addr  # reply to the last sender
                version = 2 if data[:1] == b"\xfd" else 1 if data[:1] == b"\xfe" else 0
                try:
                    msgs = self.parser.parse_buffer(data) or []
                except Exception:  # a judge must not crash on what it judges
                    self.rec["bad_data"] += 1
                    msgs = []
                for m in msgs:
                    self.handle(m, version)
            while self.injects and now - self.t0 >= self.injects[0][0]:
                self.inject(self.injects.pop(0))
            if now >= next_hb:
                self.heartbeat()
                next_hb += 1.0
            for msg_id, st in list(self.streams.items()):
                if now >= st[1]:
                    m = self.make(msg_id)
                    if m is not None:
                        self.send(m)
                    st[1] += st[0]
                    if st[1] < now - 0.5:  # fell far behind: do not burst
                        st[1] = now + st[0]
            if self.other and now >= next_other:
                v = VALUES["raw_imu"]
                self.send(mav.MAVLink_raw_imu_message(self.boot_us(), v["xacc"], v["yacc"],
                                                      OTHER_SYSTEM_ZACC_MG, 0, 0, 0, 0, 0, 0),
                          via=self.other)
                next_other = now + 0.1
            if self.args.garbage_hz > 0 and now >= next_garbage:
                junk = bytes(rng.choice((0xFD, 0xFE, rng.randrange(256))) for _ in range(40))
                self.write(junk)
                self.rec["sent"]["GARBAGE"] = self.rec["sent"].get("GARBAGE", 0) + 1
                next_garbage = now + 1.0 / self.args.garbage_hz
            if now - self.last_save > 0.2:
                self.save()
                self.last_save = now
            due = [next_hb] + [st[1] for st in self.streams.values()]
            time.sleep(max(0.0, min(min(due) - time.monotonic(), 0.002)))
        self.save()


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--listen", help="HOST:PORT to bind; replies go to the last sender")
    g.add_argument("--connect", help="HOST:PORT to send to")
    ap.add_argument("--autopilot", choices=["ardupilot", "px4"], default="ardupilot")
    ap.add_argument("--allow-highres", action="store_true",
                    help="ArduPilot with AP_MAVLINK_MSG_HIGHRES_IMU_ENABLED")
    ap.add_argument("--refuse", type=int, action="append", default=[], metavar="MSG_ID",
                    help="answer SET_MESSAGE_INTERVAL for this message id with FAILED")
    ap.add_argument("--system-id", type=int, default=1)
    ap.add_argument("--other-system-id", type=int, default=0,
                    help="also stream RAW_IMU from this system id (must be ignored)")
    ap.add_argument("--garbage-hz", type=float, default=0.0,
                    help="send a datagram of garbage this often")
    ap.add_argument("--mavlink1", action="store_true", help="send MAVLink 1 frames")
    ap.add_argument("--gps-lost-after", type=float, default=None, metavar="S",
                    help="GPS_RAW_INT reports no fix from S seconds after start")
    ap.add_argument("--signing-passphrase", default=None,
                    help="sign what we send and check what we receive with SHA-256 of this")
    ap.add_argument("--inject", action="append", default=[], metavar="AT_S,SYS,COMP,CMD,P1,SIG",
                    help="send a COMMAND_LONG to 1/197 at AT_S s (SIG: good, bad or none)")
    ap.add_argument("--param", action="append", default=[],
                    metavar="AT_S,SYS,COMP,TCOMP,OP,SIG",
                    help="act as a ground station on the parameter protocol (see above)")
    ap.add_argument("--record", help="JSON file to write what was received")
    ap.add_argument("--max-seconds", type=float, default=60.0)
    args = ap.parse_args()
    Fc(args).run()
    return 0


if __name__ == "__main__":
    sys.exit(main())
