//! The daemon under a fake systemd: `quadposnet run` with `NOTIFY_SOCKET` pointing at a unix
//! datagram socket of ours and `WATCHDOG_USEC` set, as `Type=notify` + `WatchdogSec=` do.
//!
//! systemd itself is not usable in this environment (PID 1 is not systemd), so this test plays
//! its part: it checks the protocol (`READY=1`, then `WATCHDOG=1` pings, `STOPPING=1` at
//! SIGTERM) and that a daemon stopped with SIGSTOP stops pinging — which is what makes
//! systemd's watchdog fire and `Restart=on-failure` restart it — and pings again after
//! SIGCONT. The timeouts are generous bounds for a loaded machine, not speed claims.

use std::os::unix::net::UnixDatagram;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use crate::live_support::signal;

/// WATCHDOG_USEC for the test: pings every 150 ms.
const WATCHDOG_US: u64 = 300_000;

fn recv(sock: &UnixDatagram, within: Duration) -> Option<String> {
    sock.set_read_timeout(Some(within)).unwrap();
    let mut buf = [0u8; 256];
    sock.recv(&mut buf)
        .ok()
        .map(|n| String::from_utf8_lossy(&buf[..n]).to_string())
}

/// Wait for `msg`, skipping others; panics after `within`.
fn expect(sock: &UnixDatagram, msg: &str, within: Duration) {
    let until = Instant::now() + within;
    while let Some(left) = until.checked_duration_since(Instant::now()) {
        match recv(sock, left.max(Duration::from_millis(1))) {
            Some(m) if m == msg => return,
            Some(_) => continue,
            None => break,
        }
    }
    panic!("no {msg} within {within:?}");
}

fn drain(sock: &UnixDatagram) -> Vec<String> {
    std::iter::from_fn(|| recv(sock, Duration::from_millis(1))).collect()
}

#[test]
fn watchdog_pings_stop_while_the_daemon_is_stopped_and_resume_after() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("notify.sock");
    let sock = UnixDatagram::bind(&path).unwrap();
    // an empty configuration file: defaults (and never the machine's /etc/quadposnet)
    let cfg = dir.path().join("config.toml");
    std::fs::write(&cfg, "").unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_quadposnet"))
        .args(["run", "--link", "udpin:127.0.0.1:0", "--no-record"])
        .env("NOTIFY_SOCKET", &path)
        .env("WATCHDOG_USEC", WATCHDOG_US.to_string())
        .env("QUADPOSNET_CONFIG", &cfg)
        .env_remove("WATCHDOG_PID")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let pid = child.id();
    let result = std::panic::catch_unwind(|| {
        expect(&sock, "READY=1", Duration::from_secs(20));
        for _ in 0..3 {
            expect(&sock, "WATCHDOG=1", Duration::from_secs(5));
        }
        // stopped: not a single ping for 10 watchdog periods
        signal(pid, libc::SIGSTOP);
        std::thread::sleep(Duration::from_millis(200));
        drain(&sock);
        let quiet = recv(&sock, Duration::from_micros(10 * WATCHDOG_US));
        assert_eq!(quiet, None, "a stopped daemon fed the watchdog");
        // continued: it pings again
        signal(pid, libc::SIGCONT);
        expect(&sock, "WATCHDOG=1", Duration::from_secs(5));
        signal(pid, libc::SIGTERM);
        expect(&sock, "STOPPING=1", Duration::from_secs(10));
    });
    if result.is_err() {
        let _ = child.kill();
    }
    let status = child.wait().unwrap();
    if let Err(e) = result {
        std::panic::resume_unwind(e);
    }
    assert!(status.success(), "{status:?}");
}
