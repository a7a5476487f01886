//! The session recorder when the daemon process ends: the daemon binary (`QUADPOSNET_DAEMON_BIN`,
//! e.g. the release build, else the test's) records a 200 Hz stream of RAW_IMU frames this test
//! sends it over loopback UDP, numbered in `time_usec`, and is stopped with SIGTERM or SIGKILL.
//!
//! What "not lost" means: after SIGTERM, every frame sent is in the tlog. After SIGKILL (no
//! handler runs: the same for the release build's abort after a panic without the flush hook,
//! and for systemd's watchdog SIGABRT), every frame sent at least [`KILL_MARGIN`] before the
//! kill is in the tlog: the recorder writes through to the kernel within
//! `recorder::WRITE_EVERY` (20 ms) of a frame's arrival, and the kernel keeps written data when
//! the process dies; the margin is for the scheduling of a loaded machine. In both cases the
//! frames in the file are exactly those sent from the first one recorded, in order, no hole.

use crate::live_support::{daemon_exe, signal};
use mavlink::dialects::ardupilotmega::{MavMessage, RAW_IMU_DATA};
use quadposnet::io::tlog::{TlogEvent, TlogReader};
use quadposnet::mav::frame::encode_v2;
use std::net::UdpSocket;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// A frame sent this long before SIGKILL must be in the tlog.
const KILL_MARGIN: Duration = Duration::from_millis(250);
const PERIOD: Duration = Duration::from_millis(5);

/// The RAW_IMU numbers (`time_usec`) in the session's tlogs, in file order.
fn recorded_numbers(dir: &Path) -> Vec<u64> {
    let mut files: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    let mut n = Vec::new();
    for f in files {
        for ev in TlogReader::open(&f).unwrap() {
            let Ok(TlogEvent::Record(r)) = ev else {
                continue;
            };
            if (r.frame.system_id, r.frame.message_id) != (1, 27) {
                continue;
            }
            if let Ok(MavMessage::RAW_IMU(m)) = r.frame.decode() {
                n.push(m.time_usec);
            }
        }
    }
    n
}

/// Run the daemon, stream frames for `stream_for`, then send `sig` `quiet` after the last
/// frame. Returns (send instants by number, the numbers recorded, the instant of the signal).
fn stream_then_signal(
    sig: libc::c_int,
    stream_for: Duration,
    quiet: Duration,
) -> (Vec<Instant>, Vec<u64>, Instant) {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("config.toml");
    std::fs::write(&cfg, "").unwrap();
    let tlogs = dir.path().join("tlogs");
    let port = UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let mut child = Command::new(daemon_exe())
        .args(["run", "--link", &format!("udpin:127.0.0.1:{port}")])
        .arg("--record-dir")
        .arg(&tlogs)
        .env("QUADPOSNET_CONFIG", &cfg)
        .env_remove("NOTIFY_SOCKET")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let sock = UdpSocket::bind("127.0.0.1:0").unwrap();
    let mut sent = Vec::new();
    let start = Instant::now();
    let mut streaming_since = None;
    loop {
        let now = Instant::now();
        // stream for `stream_for` after the first recorded frame (the daemon has the port)
        if streaming_since.is_none() && tlogs.exists() {
            streaming_since = Some(now);
        }
        if streaming_since.is_some_and(|s| now - s >= stream_for) {
            break;
        }
        assert!(now - start < Duration::from_secs(30), "no tlog after 30 s");
        let msg = MavMessage::RAW_IMU(RAW_IMU_DATA {
            time_usec: sent.len() as u64,
            zacc: -1000,
            ..Default::default()
        });
        let _ = sock.send_to(
            &encode_v2(1, 1, sent.len() as u8, &msg),
            ("127.0.0.1", port),
        );
        sent.push(now);
        std::thread::sleep(PERIOD);
    }
    std::thread::sleep(quiet);
    let at = Instant::now();
    signal(child.id(), sig);
    let status = child.wait().unwrap();
    eprintln!("daemon: {status:?}, {} frames sent", sent.len());
    (sent, recorded_numbers(&tlogs), at)
}

/// The recorded numbers are consecutive (no hole, no reordering) and start early.
fn assert_contiguous(recorded: &[u64]) {
    assert!(!recorded.is_empty());
    for w in recorded.windows(2) {
        assert_eq!(w[1], w[0] + 1, "a hole or reordering in the tlog");
    }
}

#[test]
fn after_sigterm_every_frame_received_is_in_the_tlog() {
    let (sent, recorded, _) = stream_then_signal(
        libc::SIGTERM,
        Duration::from_secs(2),
        Duration::from_millis(300),
    );
    assert_contiguous(&recorded);
    assert_eq!(*recorded.last().unwrap(), sent.len() as u64 - 1);
}

#[test]
fn after_sigkill_every_frame_received_before_the_margin_is_in_the_tlog() {
    // killed mid-stream: the frames of the last KILL_MARGIN may be missing, no earlier one
    let (sent, recorded, at) =
        stream_then_signal(libc::SIGKILL, Duration::from_secs(2), Duration::ZERO);
    assert_contiguous(&recorded);
    let must = sent.iter().filter(|&&t| t + KILL_MARGIN <= at).count() as u64;
    let last = *recorded.last().unwrap();
    assert!(
        last + 1 >= must,
        "frames 0..{must} were sent {KILL_MARGIN:?} before SIGKILL, the tlog ends at {last}"
    );
    eprintln!(
        "SIGKILL: {} sent, {} in the tlog (last {last}), {} within {KILL_MARGIN:?} of the kill",
        sent.len(),
        recorded.len(),
        sent.len() as u64 - must
    );
}
