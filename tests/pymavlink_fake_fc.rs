//! The daemon's live mode against `scripts/fake_fc.py`, a pymavlink flight controller, over
//! real UDP on 127.0.0.1: we announce ourselves correctly, request the rates we need, and
//! decode what the FC streams with the right units. pymavlink is the independent judge of
//! what we send; the fake FC's own constants are the judge of what we decode.

mod py_support;

use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use py_support::{python_with_pymavlink, PyProcess};
use quadposnet::app::live::{run_live, LiveOptions, LiveSummary, LiveTaps};
use quadposnet::engine::types::{FixType, ImuSource, Input};
use quadposnet::engine::EngineConfig;
use quadposnet::io::link::LinkAddress;
use quadposnet::io::reconnect::{Direction, FrameSink, LinkSettings};
use quadposnet::mav::decode::{Addressing, MG_TO_MPS2};
use serde_json::Value;
use tokio::sync::mpsc;
use tokio::time::Instant;
use tokio_util::sync::CancellationToken;

/// Generous: the rate plan is sequential (one SET_MESSAGE_INTERVAL outstanding at a time).
const DEADLINE: Duration = Duration::from_secs(20);

#[derive(Default)]
struct MemorySink(Mutex<Vec<(u64, Direction, Vec<u8>)>>);

impl FrameSink for MemorySink {
    fn record(&self, t_us: u64, direction: Direction, frame: &[u8]) {
        self.0
            .lock()
            .unwrap()
            .push((t_us, direction, frame.to_vec()));
    }
}

struct Session {
    token: CancellationToken,
    run: tokio::task::JoinHandle<Result<LiveSummary, quadposnet::app::live::LiveError>>,
    inputs: mpsc::UnboundedReceiver<(u64, Input)>,
    sink: Arc<MemorySink>,
}

fn start_daemon(address: &str) -> Session {
    let (tap_tx, inputs) = mpsc::unbounded_channel();
    let sink = Arc::new(MemorySink::default());
    let opts = LiveOptions {
        address: LinkAddress::parse(address).unwrap(),
        link: LinkSettings {
            reconnect_min_ms: 50,
            reconnect_max_ms: 400,
            silence_timeout_ms: 3000,
            ..LinkSettings::default()
        },
        ids: Addressing {
            vehicle_system_id: 1,
            our_system_id: 1,
            our_component_id: 197,
        },
        engine: EngineConfig::default(),
        tick_period_ms: 100,
        stats_interval_ms: 1000,
        recorder: Some(sink.clone()),
        taps: LiveTaps {
            inputs: Some(tap_tx),
            outputs: None,
        },
    };
    let token = CancellationToken::new();
    let run = tokio::spawn(run_live(opts, token.clone()));
    Session {
        token,
        run,
        inputs,
        sink,
    }
}

/// What the daemon decoded, by kind: the first sample of each.
#[derive(Default, Debug)]
struct Seen {
    imu: Vec<(u64, quadposnet::engine::types::ImuSample)>,
    gnss: Option<quadposnet::engine::types::GnssFix>,
    attitude: Option<quadposnet::engine::types::Attitude>,
    local: Option<quadposnet::engine::types::LocalPosition>,
    heartbeat: Option<quadposnet::engine::types::VehicleHeartbeat>,
    link_up: bool,
}

async fn collect(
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

fn read_record(path: &Path) -> Option<Value> {
    let text = std::fs::read_to_string(path).ok()?;
    serde_json::from_str(&text).ok()
}

/// Poll the fake FC's record until `pred` holds.
async fn wait_record(path: &Path, what: &str, pred: impl Fn(&Value) -> bool) -> Value {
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

fn interval_requested(rec: &Value, msg_id: u32) -> Option<i64> {
    rec["commands"].as_array()?.iter().rev().find_map(|c| {
        (c["command"] == 511 && c["params"][0].as_f64()? as u32 == msg_id)
            .then(|| c["params"][1].as_f64().map(|v| v as i64))
            .flatten()
    })
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * b.abs().max(1.0)
}

fn check_identity(rec: &Value) {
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

async fn finish(s: Session, fc: PyProcess) -> (LiveSummary, Arc<MemorySink>) {
    s.token.cancel();
    let summary = tokio::time::timeout(Duration::from_secs(10), s.run)
        .await
        .expect("daemon did not shut down on cancel")
        .unwrap()
        .expect("live mode failed");
    fc.terminate();
    (summary, s.sink)
}

/// ArduPilot over MAVLink 1, with a second system and garbage on the wire.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ardupilot_v1_raw_imu_in_milli_g_other_system_and_garbage_ignored() {
    let Some(py) = python_with_pymavlink("ardupilot fake FC") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let rec_path = dir.path().join("fc.json");
    let rec_arg = rec_path.display().to_string();
    let mut fc = PyProcess::spawn(
        &py,
        "fake_fc.py",
        &[
            "--listen",
            "127.0.0.1:0",
            "--record",
            &rec_arg,
            "--mavlink1",
            "--other-system-id",
            "2",
            "--garbage-hz",
            "10",
        ],
    );
    let port = fc.read_port();
    let mut s = start_daemon(&format!("udpout:127.0.0.1:{port}"));
    let seen = collect(&mut s.inputs, ImuSource::RawImu, 50).await;

    // RAW_IMU: ArduPilot's calibrated milli-g and mrad/s → m/s² and rad/s
    let (_, imu) = seen
        .imu
        .iter()
        .find(|(_, i)| i.source == ImuSource::RawImu)
        .unwrap();
    let want_acc = [12.0 * MG_TO_MPS2, -34.0 * MG_TO_MPS2, -1000.0 * MG_TO_MPS2];
    for (got, want) in imu.acc_frd_mps2.iter().zip(want_acc) {
        assert!(close(*got, want), "{imu:?}");
    }
    assert!(close(imu.acc_frd_mps2[2], -9.80665), "{imu:?}");
    let want_gyro = [0.005, -0.007, 0.011];
    for (got, want) in imu.gyro_frd_rps.iter().zip(want_gyro) {
        assert!(close(*got, want), "{imu:?}");
    }
    // the other system's RAW_IMU (zacc = +5000 mG) never reaches the engine
    assert!(
        seen.imu.iter().all(|(_, i)| i.acc_frd_mps2[2] < 0.0),
        "another system's IMU was taken as the vehicle's"
    );
    let g = seen.gnss.unwrap();
    assert_eq!(g.fix, FixType::Fix3d);
    assert_eq!(g.satellites, Some(14));
    assert!(
        close(g.lat_deg, 47.397742) && close(g.lon_deg, 8.545594),
        "{g:?}"
    );
    assert!(close(g.alt_msl_m, 488.0), "{g:?}");
    assert!(close(g.hdop.unwrap(), 1.21), "{g:?}");
    // MAVLink 1 carries no extensions: h_acc is unknown, not 0 m
    assert_eq!(g.h_acc_m, None, "{g:?}");
    let a = seen.attitude.unwrap();
    assert_eq!(
        (a.roll_rad, a.pitch_rad, a.yaw_rad),
        (0.1f32 as f64, -0.05f32 as f64, 1.25)
    );
    let l = seen.local.unwrap();
    assert_eq!(l.pos_ned_m, [1.5, -2.25, -10.0]);
    assert_eq!(l.vel_ned_mps, [0.5, -0.25, 0.125]);
    assert!(seen.link_up);

    // the FC saw us announce ourselves and ask for the streams
    let rec = wait_record(&rec_path, "rate requests", |r| {
        [27, 30, 32, 24]
            .iter()
            .all(|&id| interval_requested(r, id).is_some())
    })
    .await;
    check_identity(&rec);
    assert_eq!(
        interval_requested(&rec, 27),
        Some(5000),
        "RAW_IMU at 200 Hz"
    );
    assert_eq!(
        interval_requested(&rec, 30),
        Some(20_000),
        "ATTITUDE at 50 Hz"
    );
    assert_eq!(interval_requested(&rec, 24), Some(200_000), "GPS at 5 Hz");
    assert_eq!(
        interval_requested(&rec, 105),
        None,
        "HIGHRES_IMU is not asked of ArduPilot"
    );

    let (summary, sink) = finish(s, fc).await;
    eprintln!("summary: {summary:?}");
    assert!(summary.shell.other_system > 0, "{summary:?}");
    assert!(summary.link.rx_garbage_bytes > 0, "{summary:?}");
    assert!(summary.link.tx_frames > 0, "{summary:?}");

    // the recorder got both directions; an IMU sample's receive stamp equals its record time
    let recorded = sink.0.lock().unwrap();
    assert!(recorded.iter().any(|(_, d, _)| *d == Direction::Tx));
    assert!(
        recorded
            .iter()
            .any(|(_, d, f)| *d == Direction::Rx && f[0] == 0xFE),
        "the FC spoke MAVLink 1; frames should be recorded as received"
    );
    assert!(
        recorded
            .iter()
            .filter(|(_, d, _)| *d == Direction::Tx)
            .all(|(_, _, f)| f[0] == 0xFD),
        "we send MAVLink 2 only"
    );
    let rx_stamps: std::collections::BTreeSet<u64> = recorded
        .iter()
        .filter(|(_, d, _)| *d == Direction::Rx)
        .map(|(t, _, _)| *t)
        .collect();
    for (t_us, _) in seen.imu.iter().take(20) {
        assert!(
            rx_stamps.contains(t_us),
            "engine input t_us {t_us} was not a recorder stamp"
        );
    }
}

/// PX4 over MAVLink 2: HIGHRES_IMU in SI units, GPS extensions present.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn px4_highres_imu_in_si_units() {
    let Some(py) = python_with_pymavlink("px4 fake FC") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let rec_path = dir.path().join("fc.json");
    let rec_arg = rec_path.display().to_string();
    let mut fc = PyProcess::spawn(
        &py,
        "fake_fc.py",
        &[
            "--listen",
            "127.0.0.1:0",
            "--record",
            &rec_arg,
            "--autopilot",
            "px4",
        ],
    );
    let port = fc.read_port();
    let mut s = start_daemon(&format!("udpout:127.0.0.1:{port}"));
    let seen = collect(&mut s.inputs, ImuSource::HighresImu, 50).await;
    let (_, imu) = seen
        .imu
        .iter()
        .find(|(_, i)| i.source == ImuSource::HighresImu)
        .unwrap();
    assert_eq!(
        imu.acc_frd_mps2,
        [0.25, -0.5, -9.80665f32 as f64],
        "HIGHRES_IMU is m/s² already"
    );
    assert_eq!(
        imu.gyro_frd_rps,
        [0.0125f32 as f64, -0.025f32 as f64, 0.05f32 as f64],
        "HIGHRES_IMU is rad/s already"
    );
    let g = seen.gnss.unwrap();
    assert_eq!(g.h_acc_m, Some(1.5), "GPS_RAW_INT h_acc extension (mm → m)");
    let hb = seen.heartbeat.expect("vehicle heartbeat");
    assert_eq!(hb.autopilot, quadposnet::engine::types::AutopilotKind::Px4);

    let rec = wait_record(&rec_path, "rate requests", |r| {
        [105, 230]
            .iter()
            .all(|&id| interval_requested(r, id).is_some())
    })
    .await;
    check_identity(&rec);
    assert_eq!(
        interval_requested(&rec, 105),
        Some(5000),
        "HIGHRES_IMU at 200 Hz"
    );
    assert_eq!(
        interval_requested(&rec, 27),
        None,
        "no RAW_IMU fallback needed"
    );
    assert_eq!(rec["versions"]["2"].as_u64().map(|n| n > 0), Some(true));
    let (summary, _) = finish(s, fc).await;
    assert_eq!(summary.shell.other_system, 0, "{summary:?}");
}

/// A refused IMU request falls back along the chain (PX4 refusing HIGHRES_IMU → SCALED_IMU).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn refused_highres_falls_back_to_scaled_imu() {
    let Some(py) = python_with_pymavlink("fallback fake FC") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let rec_path = dir.path().join("fc.json");
    let rec_arg = rec_path.display().to_string();
    let mut fc = PyProcess::spawn(
        &py,
        "fake_fc.py",
        &[
            "--listen",
            "127.0.0.1:0",
            "--record",
            &rec_arg,
            "--autopilot",
            "px4",
            "--refuse",
            "105",
        ],
    );
    let port = fc.read_port();
    let mut s = start_daemon(&format!("udpout:127.0.0.1:{port}"));
    let seen = collect(&mut s.inputs, ImuSource::ScaledImu(1), 20).await;
    let (_, imu) = seen
        .imu
        .iter()
        .find(|(_, i)| i.source == ImuSource::ScaledImu(1))
        .unwrap();
    assert!(
        close(imu.acc_frd_mps2[2], -9.80665),
        "SCALED_IMU mG: {imu:?}"
    );
    let rec = wait_record(&rec_path, "fallback", |r| {
        interval_requested(r, 26).is_some()
    })
    .await;
    let refused: Vec<&Value> = rec["acks_sent"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|a| a["param1"] == 105.0)
        .collect();
    assert!(
        refused.iter().all(|a| a["result"] == 4),
        "HIGHRES refused: {refused:?}"
    );
    assert!(!refused.is_empty());
    finish(s, fc).await;
}
