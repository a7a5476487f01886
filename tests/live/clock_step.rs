//! Wall-clock steps change nothing the daemon decides (#14 item 1): the release-style binary
//! runs under libfaketime, its wall clock stepped back and forward by 120 s in flight, against
//! `scripts/fake_fc.py` (pymavlink, real UDP on 127.0.0.1, its own clock untouched).
//!
//! Judged from the fake FC's side: VPEs keep coming at their rate through both steps,
//! HEARTBEATs keep coming, no source switch (42007) goes out while GNSS is good, and a real
//! GNSS loss afterwards is still declared (42007 follows within seconds).
//!
//! Needs libfaketime (Debian package `faketime`; `scripts/check.sh` installs it when it can) and
//! pymavlink. Without libfaketime the test prints SKIP, unless `QUADPOSNET_REQUIRE_FAKETIME` is
//! set (check.sh sets it), which makes that a failure.

use crate::live_support::{daemon_binary, read_record};
use crate::py_support::{python_with_pymavlink, PyProcess};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

const REQUIRE_ENV: &str = "QUADPOSNET_REQUIRE_FAKETIME";
/// MAV_CMD_SET_EKF_SOURCE_SET (the switches to set 2 are counted).
const SET_SOURCE_SET: u64 = 42007;

fn libfaketime() -> Option<PathBuf> {
    let candidates = [
        "/usr/lib/x86_64-linux-gnu/faketime/libfaketimeMT.so.1",
        "/usr/lib/aarch64-linux-gnu/faketime/libfaketimeMT.so.1",
        "/usr/lib/faketime/libfaketimeMT.so.1",
        "/usr/local/lib/faketime/libfaketimeMT.so.1",
    ];
    candidates.iter().map(PathBuf::from).find(|p| p.exists())
}

fn times(rec: &Value, key: &str) -> Vec<f64> {
    rec[key]
        .as_array()
        .map(|a| a.iter().filter_map(Value::as_f64).collect())
        .unwrap_or_default()
}

/// The longest gap between successive times within `[from, to]`, s.
fn max_gap_s(t: &[f64], from: f64, to: f64) -> f64 {
    let inside: Vec<f64> = t
        .iter()
        .copied()
        .filter(|x| (from..=to).contains(x))
        .collect();
    let mut gap = inside.first().map_or(to - from, |f| f - from);
    for w in inside.windows(2) {
        gap = gap.max(w[1] - w[0]);
    }
    gap.max(inside.last().map_or(0.0, |l| to - l))
}

/// Kills the daemon if the test ends early.
struct Child(std::process::Child);

impl Drop for Child {
    fn drop(&mut self) {
        if let Ok(None) = self.0.try_wait() {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
}

fn switches(rec: &Value) -> Vec<f64> {
    rec["commands"]
        .as_array()
        .map(|a| {
            a.iter()
                .filter(|c| c["command"].as_u64() == Some(SET_SOURCE_SET))
                // set 2 (ExtNav); the daemon may select set 1 (GPS) when it connects
                .filter(|c| c["params"][0].as_f64() == Some(2.0))
                .filter_map(|c| c["t_s"].as_f64())
                .collect()
        })
        .unwrap_or_default()
}

fn fc_time_s(rec_path: &Path) -> f64 {
    // the fake FC's clock: the latest receive time it recorded
    read_record(rec_path)
        .map(|r| times(&r, "vpe_t_s").last().copied().unwrap_or(0.0))
        .unwrap_or(0.0)
}

#[test]
fn wall_clock_steps_of_120_s_change_nothing_the_daemon_decides() {
    let Some(lib) = libfaketime() else {
        let msg = "SKIP wall_clock_steps: libfaketime not found (Debian: apt-get install faketime)";
        if std::env::var_os(REQUIRE_ENV).is_some() {
            panic!("{msg} ({REQUIRE_ENV} is set, so this is a failure)");
        }
        eprintln!("{msg}");
        return;
    };
    let Some(py) = python_with_pymavlink("wall clock steps") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let rec_path = dir.path().join("fc.json");
    let rec_arg = rec_path.display().to_string();
    // GNSS is good for 16 s; the steps come at about 5 s (back) and 9 s (forward)
    let gps_lost_after_s = 16.0;
    let (fc, port) = PyProcess::fake_fc_listening(
        &py,
        &rec_arg,
        &[
            "--gps-lost-after",
            &gps_lost_after_s.to_string(),
            "--max-seconds",
            "60",
        ],
    );
    let offset = dir.path().join("faketime");
    std::fs::write(&offset, "+0\n").unwrap();
    let cfg = dir.path().join("config.toml");
    std::fs::write(&cfg, "").unwrap();
    let daemon = daemon_binary(port, &cfg)
        .env("LD_PRELOAD", &lib)
        .env("FAKETIME_TIMESTAMP_FILE", &offset)
        .env("FAKETIME_NO_CACHE", "1")
        .env("FAKETIME_DONT_FAKE_MONOTONIC", "1")
        .spawn()
        .unwrap();
    let mut daemon = Child(daemon);

    // wait for VPEs to flow, then step the daemon's wall clock
    let until = Instant::now() + Duration::from_secs(30);
    while fc_time_s(&rec_path) < 4.0 {
        assert!(Instant::now() < until, "no VPE reached the fake FC");
        std::thread::sleep(Duration::from_millis(100));
    }
    std::fs::write(&offset, "-120\n").unwrap();
    let back_at_s = fc_time_s(&rec_path);
    while fc_time_s(&rec_path) < back_at_s + 4.0 {
        assert!(
            Instant::now() < until,
            "the VPEs stopped after the step back"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    std::fs::write(&offset, "+120\n").unwrap();
    let fwd_at_s = fc_time_s(&rec_path);
    // past the GNSS loss, long enough for detection and the switch
    let until = Instant::now() + Duration::from_secs(40);
    loop {
        let rec = read_record(&rec_path).unwrap_or_default();
        let lost_seen = switches(&rec).iter().any(|t| *t > gps_lost_after_s);
        let late = fc_time_s(&rec_path) > gps_lost_after_s + 8.0;
        if lost_seen || late || Instant::now() > until {
            break;
        }
        std::thread::sleep(Duration::from_millis(200));
    }
    let _ = Command::new("kill").arg(daemon.0.id().to_string()).status();
    let _ = daemon.0.wait();
    fc.terminate();
    let rec = read_record(&rec_path).expect("fake FC record");

    let vpe = times(&rec, "vpe_t_s");
    let hb = times(&rec, "heartbeat_t_s");
    let step_span = (back_at_s - 1.0, gps_lost_after_s);
    let vpe_gap = max_gap_s(&vpe, step_span.0, step_span.1);
    let hb_gap = max_gap_s(&hb, step_span.0, step_span.1);
    let sw = switches(&rec);
    eprintln!(
        "steps at {back_at_s:.1} s (-120 s) and {fwd_at_s:.1} s (+120 s); longest VPE gap \
         {vpe_gap:.2} s, HEARTBEAT gap {hb_gap:.2} s; 42007 at {sw:?}"
    );
    // a daemon that read the wall clock would stop for the step (120 s) or stall its timers by
    // seconds; on a loaded 2-core machine the Python judge itself has stalled 0.5-1.0 s (the
    // whole suite runs in parallel), so the bound sits between the two
    assert!(
        vpe_gap < 1.5,
        "the VPE stream stopped for {vpe_gap:.2} s around the wall-clock steps"
    );
    assert!(
        hb_gap < 2.0,
        "HEARTBEATs stopped for {hb_gap:.2} s around the wall-clock steps"
    );
    assert!(
        sw.iter().all(|t| *t > gps_lost_after_s),
        "a source switch while GNSS was good (the clock step looked like silence): {sw:?}"
    );
    let first = sw.first().copied();
    assert!(
        first.is_some_and(|t| t < gps_lost_after_s + 6.0),
        "the real GNSS loss at {gps_lost_after_s} s was not acted on: 42007 at {sw:?}"
    );
}
