#!/usr/bin/env python3
"""MAVLink 2 signing against the real ArduCopter 4.5.5 SITL, with the daemon requiring it.

Run inside a loopback-only network namespace (scripts/sitl/signing.sh does that):
  1. boots SITL (../shared/tools/ardupilot-sitl/run-sitl.sh, SERIAL0 not waiting);
  2. a pymavlink ground station on SERIAL0 (TCP 5760) sends SETUP_SIGNING (256) with the key
     SHA-256(passphrase), exactly what MAVProxy's `signing setup PASSPHRASE` sends, then signs
     everything it sends itself;
  3. starts the daemon on SERIAL1 (TCP 5762) with the same passphrase in a chmod-600 key file and
     `require_signing = true`, JSON logs to a file;
  4. counts on SERIAL2 (TCP 5763, a second pymavlink client without the key) whether SITL's
     frames are signed (incompat flag), and whether SITL answers an unsigned COMMAND_LONG there
     (MAV_CMD_REQUEST_MESSAGE), before the key is set (control) and after;
  5. reads the daemon's log: streams confirmed (SITL accepted its signed SET_MESSAGE_INTERVAL),
     frames with a valid signature, frames refused.
Prints one JSON object; exit 1 when the daemon did not work with signing required.
"""

import argparse
import hashlib
import json
import os
import subprocess
import sys
import tempfile
import time

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

EPOCH_2015 = 1420070400


def ts_now():
    return int((time.time() - EPOCH_2015) * 100000)


def connect(port, key=None, timeout_s=60):
    until = time.time() + timeout_s
    while True:
        try:
            m = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=255,
                                           source_component=190)
            break
        except OSError:
            if time.time() > until:
                raise
            time.sleep(0.5)
    if key is not None:
        m.setup_signing(key, sign_outgoing=True, initial_timestamp=ts_now())
    if m.wait_heartbeat(timeout=30) is None:
        raise RuntimeError(f"no heartbeat on {port}")
    return m


def unsigned_command_acks(m, wait_s=3.0):
    """Send MAV_CMD_REQUEST_MESSAGE (512) for AUTOPILOT_VERSION unsigned; count the ACKs."""
    m.mav.command_long_send(1, 1, 512, 0, 148, 0, 0, 0, 0, 0, 0)
    acks, until = 0, time.time() + wait_s
    while time.time() < until:
        r = m.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.5)
        if r is not None and r.command == 512:
            acks += 1
    return acks


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--binary", required=True, help="the quadposnet binary")
    ap.add_argument("--shared", required=True, help="the shared folder (tools/ardupilot-sitl)")
    ap.add_argument("--seconds", type=float, default=25.0, help="how long the daemon runs")
    ap.add_argument("--passphrase", default="quadposnet sitl signing probe")
    ap.add_argument("--out", default=None, help="work directory (default: a temporary one)")
    args = ap.parse_args()
    work = args.out or tempfile.mkdtemp(prefix="qpn-signing-")
    os.makedirs(work, exist_ok=True)
    key = hashlib.sha256(args.passphrase.encode()).digest()
    env = dict(os.environ, SITL_SERIAL0="tcp:0")
    run_sitl = os.path.join(args.shared, "tools/ardupilot-sitl/run-sitl.sh")
    subprocess.run(["bash", run_sitl, os.path.join(work, "sitl")], check=True, env=env)
    pidfile = os.path.join(work, "sitl", "sitl.pid")
    daemon = None
    result = {"work": work}
    try:
        gcs = connect(5760)
        # control, before any key: an unsigned command on SERIAL2 is answered
        plain = connect(5763)
        result["sitl_acks_to_unsigned_command_before_key"] = unsigned_command_acks(plain)
        # what MAVProxy's `signing setup` does: SETUP_SIGNING to the vehicle, then sign
        gcs.mav.setup_signing_send(gcs.target_system, gcs.target_component, key, ts_now())
        time.sleep(1.0)
        gcs.setup_signing(key, sign_outgoing=True, initial_timestamp=ts_now())
        keyfile = os.path.join(work, "signing.key")
        with open(keyfile, "w") as f:
            f.write(args.passphrase + "\n")
        os.chmod(keyfile, 0o600)
        cfg = os.path.join(work, "config.toml")
        with open(cfg, "w") as f:
            f.write(f'[mavlink]\nsigning_key_file = "{keyfile}"\nrequire_signing = true\n')
        log_path = os.path.join(work, "daemon.jsonl")
        log = open(log_path, "w")
        daemon = subprocess.Popen(
            [args.binary, "--config", cfg, "run", "--no-record", "--log-format", "json",
             "--link", "tcp" + "out:127.0.0.1:5762"],
            stdout=log, stderr=log)
        # the client without the key on SERIAL2: are SITL's frames signed, is unsigned obeyed?
        signed = unsigned = 0
        acks = 0
        t_end = time.time() + args.seconds
        sent_unsigned = False
        while time.time() < t_end:
            m = plain.recv_match(blocking=True, timeout=0.5)
            gcs.recv_match(blocking=False)  # keep SERIAL0 drained
            if m is None:
                continue
            if m.get_srcSystem() == 1 and m.get_srcComponent() == 1:
                if m.get_header().incompat_flags & 1:
                    signed += 1
                else:
                    unsigned += 1
            if m.get_type() == "COMMAND_ACK" and m.command == 512:
                acks += 1
            if not sent_unsigned and time.time() > t_end - args.seconds / 2:
                # MAV_CMD_REQUEST_MESSAGE (512) for AUTOPILOT_VERSION, unsigned
                plain.mav.command_long_send(1, 1, 512, 0, 148, 0, 0, 0, 0, 0, 0)
                sent_unsigned = True
        result["sitl_frames_on_serial2"] = {"signed": signed, "unsigned": unsigned}
        result["sitl_acks_to_unsigned_command_after_key"] = acks
        daemon.terminate()
        daemon.wait(timeout=10)
        log.close()
        confirmed, stats, refused = [], None, []
        with open(log_path) as f:
            for line in f:
                try:
                    e = json.loads(line)
                except ValueError:
                    continue
                fields = e.get("fields", {})
                if fields.get("event") == "stream_confirmed":
                    confirmed.append(fields.get("message"))
                if fields.get("event") == "frames_refused":
                    refused.append(fields)
                if "signed_valid" in fields:
                    stats = fields
        result["daemon_streams_confirmed"] = confirmed
        result["daemon_signed_valid"] = stats and stats.get("signed_valid")
        result["daemon_signature_refused"] = stats and stats.get("signature_refused")
        result["daemon_frames_refused_events"] = refused[:5]
    finally:
        if daemon and daemon.poll() is None:
            daemon.kill()
        try:
            with open(pidfile) as f:
                os.kill(int(f.read().strip()), 15)
        except (OSError, ValueError):
            pass
    print(json.dumps(result, indent=1))
    frames = result.get("sitl_frames_on_serial2", {})
    ok = (len(result.get("daemon_streams_confirmed", [])) >= 3
          and (result.get("daemon_signed_valid") or 0) > 100
          and result.get("daemon_signature_refused") == 0
          and frames.get("signed", 0) > 0 and frames.get("unsigned", 1) == 0
          and result.get("sitl_acks_to_unsigned_command_after_key") == 0)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
