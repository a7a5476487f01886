//! Shared harness for live-mode tests: run the daemon (`run_live`) with taps and an in-memory
//! recorder, collect what it decoded, read the fake FC's JSON record.
#![allow(dead_code)]

use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use crate::py_support::PyProcess;
use quadposnet::app::live::{run_live, LiveError, LiveOptions, LiveSummary, LiveTaps};
use quadposnet::engine::types::{ImuSource, Input};
use quadposnet::engine::EngineConfig;
use quadposnet::io::link::LinkAddress;
use quadposnet::io::reconnect::{Direction, FrameSink, LinkSettings};
use quadposnet::io::recorder::RecorderSettings;
use quadposnet::mav::decode::Addressing;
use serde_json::Value;
use tokio::sync::mpsc;
use tokio::time::Instant;
use tokio_util::sync::CancellationToken;

/// Generous: the rate plan is sequential (one SET_MESSAGE_INTERVAL outstanding at a time).
pub const DEADLINE: Duration = Duration::from_secs(20);

#[derive(Default)]
pub struct MemorySink(pub Mutex<Vec<(u64, Direction, Vec<u8>)>>);

impl FrameSink for MemorySink {
    fn record(&self, t_us: u64, direction: Direction, frame: &[u8]) {
        self.0
            .lock()
            .unwrap()
            .push((t_us, direction, frame.to_vec()));
    }
}

pub struct Session {
    pub token: CancellationToken,
    pub run: tokio::task::JoinHandle<Result<LiveSummary, LiveError>>,
    pub inputs: mpsc::UnboundedReceiver<(u64, Input)>,
    pub opened: mpsc::UnboundedReceiver<Option<std::net::SocketAddr>>,
    pub sink: Arc<MemorySink>,
}

pub fn start_daemon(address: &str) -> Session {
    start_daemon_with(address, 3000)
}

/// Start live mode on `address` with the given watchdog timeout.
pub fn start_daemon_with(address: &str, silence_timeout_ms: u64) -> Session {
    start_daemon_full(address, silence_timeout_ms, None)
}

/// Start live mode; with `record_dir` the real session recorder writes tlogs there (and the
/// in-memory sink stays empty).
pub fn start_daemon_full(
    address: &str,
    silence_timeout_ms: u64,
    record_dir: Option<std::path::PathBuf>,
) -> Session {
    let (tap_tx, inputs) = mpsc::unbounded_channel();
    let (opened_tx, opened) = mpsc::unbounded_channel();
    let sink = Arc::new(MemorySink::default());
    let opts = LiveOptions {
        address: LinkAddress::parse(address).unwrap(),
        link: LinkSettings {
            reconnect_min_ms: 50,
            reconnect_max_ms: 400,
            silence_timeout_ms,
            ..LinkSettings::default()
        },
        ids: Addressing {
            vehicle_system_id: 1,
            vehicle_component_id: 1,
            our_system_id: 1,
            our_component_id: 197,
        },
        engine: EngineConfig::default(),
        regressor: None,
        tick_period_ms: 100,
        stats_interval_ms: 1000,
        record: record_dir.clone().map(|dir| RecorderSettings {
            dir,
            ..RecorderSettings::default()
        }),
        recorder: match record_dir {
            Some(_) => None,
            None => Some(sink.clone()),
        },
        taps: LiveTaps {
            inputs: Some(tap_tx),
            outputs: None,
            opened: Some(opened_tx),
        },
        signing: None,
        require_signing: false,
    };
    let token = CancellationToken::new();
    let run = tokio::spawn(run_live(opts, token.clone()));
    Session {
        token,
        run,
        inputs,
        opened,
        sink,
    }
}

/// What the daemon decoded, by kind: the first sample of each.
#[derive(Default, Debug)]
pub struct Seen {
    pub imu: Vec<(u64, quadposnet::engine::types::ImuSample)>,
    pub gnss: Option<quadposnet::engine::types::GnssFix>,
    pub attitude: Option<quadposnet::engine::types::Attitude>,
    pub local: Option<quadposnet::engine::types::LocalPosition>,
    pub heartbeat: Option<quadposnet::engine::types::VehicleHeartbeat>,
    pub link_up: bool,
}

pub async fn collect(
    inputs: &mut mpsc::UnboundedReceiver<(u64, Input)>,
    want_imu: ImuSource,
    want_imu_samples: usize,
) -> Seen {
    let mut seen = Seen::default();
    let until = Instant::now() + DEADLINE;
    loop {
        let done = seen
            .imu
            .iter()
            .filter(|(_, s)| s.source == want_imu)
            .count()
            >= want_imu_samples
            && seen.gnss.is_some()
            && seen.attitude.is_some()
            && seen.local.is_some();
        if done {
            return seen;
        }
        let (t_us, input) = match tokio::time::timeout_at(until, inputs.recv()).await {
            Ok(Some(x)) => x,
            _ => panic!("daemon did not decode everything within {DEADLINE:?}: {seen:?}"),
        };
        match input {
            Input::Imu(s) => seen.imu.push((t_us, s)),
            Input::Gnss(g) => seen.gnss = seen.gnss.or(Some(g)),
            Input::Attitude(a) => seen.attitude = seen.attitude.or(Some(a)),
            Input::LocalPosition(l) => seen.local = seen.local.or(Some(l)),
            Input::Heartbeat(h) => seen.heartbeat = seen.heartbeat.or(Some(h)),
            Input::Link(quadposnet::engine::types::LinkEvent::Up) => seen.link_up = true,
            _ => {}
        }
    }
}

pub fn read_record(path: &Path) -> Option<Value> {
    let text = std::fs::read_to_string(path).ok()?;
    serde_json::from_str(&text).ok()
}

/// Poll the fake FC's record until `pred` holds.
pub async fn wait_record(path: &Path, what: &str, pred: impl Fn(&Value) -> bool) -> Value {
    let until = Instant::now() + DEADLINE;
    loop {
        if let Some(v) = read_record(path) {
            if pred(&v) {
                return v;
            }
            if Instant::now() > until {
                panic!("fake FC record never showed {what}: {v:#}");
            }
        } else if Instant::now() > until {
            panic!("fake FC record {} missing", path.display());
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

pub fn interval_requested(rec: &Value, msg_id: u32) -> Option<i64> {
    rec["commands"].as_array()?.iter().rev().find_map(|c| {
        (c["command"] == 511 && c["params"][0].as_f64()? as u32 == msg_id)
            .then(|| c["params"][1].as_f64().map(|v| v as i64))
            .flatten()
    })
}

pub fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * b.abs().max(1.0)
}

pub fn check_identity(rec: &Value) {
    let hbs = rec["heartbeats"].as_array().unwrap();
    let ours: Vec<&Value> = hbs
        .iter()
        .filter(|h| h["src_system"] == 1 && h["src_component"] == 197)
        .collect();
    assert!(!ours.is_empty(), "no heartbeat from 1:197 in {hbs:?}");
    for h in ours {
        assert_eq!(h["type"], 18, "MAV_TYPE_ONBOARD_CONTROLLER: {h}");
        assert_eq!(h["autopilot"], 8, "MAV_AUTOPILOT_INVALID: {h}");
        assert_eq!(h["base_mode"], 0, "{h}");
        assert_eq!(h["mavlink_version"], 3, "{h}");
    }
    // one sequence counter per link, counting up without gaps (nothing was dropped here)
    assert_eq!(
        rec["seq_gaps"].get("1:197"),
        None,
        "gaps in our sequence numbers: {}",
        rec["seq_gaps"]
    );
    // every command we sent targets the autopilot and comes from us
    for c in rec["commands"].as_array().unwrap() {
        assert_eq!(
            (&c["src_system"], &c["src_component"]),
            (&Value::from(1), &Value::from(197)),
            "{c}"
        );
        assert_eq!(
            (&c["target_system"], &c["target_component"]),
            (&Value::from(1), &Value::from(1)),
            "{c}"
        );
    }
}

pub async fn finish(s: Session, fc: PyProcess) -> (LiveSummary, Arc<MemorySink>) {
    s.token.cancel();
    let summary = tokio::time::timeout(Duration::from_secs(10), s.run)
        .await
        .expect("daemon did not shut down on cancel")
        .unwrap()
        .expect("live mode failed");
    fc.terminate();
    (summary, s.sink)
}

/// The daemon binary, `run` against a fake FC on `udpout:127.0.0.1:PORT` with the SITL model and
/// the configuration file `cfg`; no recording, no systemd, output discarded. Add env and spawn.
pub fn daemon_binary(port: u16, cfg: &Path) -> std::process::Command {
    let model = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/sitl-mh-heading-s0.onnx");
    let mut c = std::process::Command::new(env!("CARGO_BIN_EXE_quadposnet"));
    c.args(["run", "--no-record", "--link"])
        .arg(format!("udpout:127.0.0.1:{port}"))
        .arg("--model")
        .arg(model)
        .env("QUADPOSNET_CONFIG", cfg)
        .env_remove("NOTIFY_SOCKET")
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null());
    c
}

/// Send `sig` to our child process `pid`.
pub fn signal(pid: u32, sig: libc::c_int) {
    // SAFETY: kill(2) on our own child process id
    let rc = unsafe { libc::kill(pid as libc::pid_t, sig) };
    assert_eq!(rc, 0, "kill({pid}, {sig})");
}

/// The daemon binary the process-level tests run: `QUADPOSNET_DAEMON_BIN` when set (e.g.
/// `target/release/quadposnet`, to test the release build's `panic = "abort"` profile),
/// else the one cargo built for this test.
pub fn daemon_exe() -> std::path::PathBuf {
    std::env::var_os("QUADPOSNET_DAEMON_BIN")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| env!("CARGO_BIN_EXE_quadposnet").into())
}
