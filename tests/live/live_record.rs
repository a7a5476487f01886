//! A live session against the pymavlink fake FC, recorded by the real session recorder: the
//! tlog holds every frame both ways, pymavlink reads it, and replaying it feeds the engine the
//! very `(t_us, input)` sequence live mode fed it (same receive stamps, same decoding).

use crate::live_support;
use crate::py_support;

use std::path::PathBuf;
use std::process::Command;

use live_support::{finish, start_daemon_full};
use py_support::{python_with_pymavlink, scripts_dir, PyProcess};
use quadposnet::app::replay::{replay_file, ReplayOptions};
use quadposnet::engine::types::{ImuSource, Input};
use quadposnet::engine::{Engine, EngineConfig};
use quadposnet::io::tlog::{TlogEvent, TlogReader};
use quadposnet::mav::decode::{decode, Addressing};
use serde_json::Value;

fn is_data(input: &Input) -> bool {
    !matches!(input, Input::Tick | Input::Link(_))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn live_session_is_recorded_and_replays_to_the_same_engine_inputs() {
    let Some(py) = python_with_pymavlink("live recording") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let record_dir = dir.path().join("tlogs");
    let mut fc = PyProcess::spawn(
        &py,
        "fake_fc.py",
        &["--listen", "127.0.0.1:0", "--other-system-id", "2"],
    );
    let port = fc.read_port();
    let mut s = start_daemon_full(
        &format!("udpout:127.0.0.1:{port}"),
        3000,
        Some(record_dir.clone()),
    );
    // everything the engine gets, in order, until 100 RAW_IMU samples have arrived
    let mut live: Vec<(u64, Input)> = Vec::new();
    let until = tokio::time::Instant::now() + live_support::DEADLINE;
    while live
        .iter()
        .filter(|(_, i)| matches!(i, Input::Imu(x) if x.source == ImuSource::RawImu))
        .count()
        < 100
    {
        match tokio::time::timeout_at(until, s.inputs.recv()).await {
            Ok(Some(x)) => live.push(x),
            _ => panic!("no 100 RAW_IMU samples: {} inputs", live.len()),
        }
    }
    let mut inputs = std::mem::replace(&mut s.inputs, tokio::sync::mpsc::unbounded_channel().1);
    let (summary, _) = finish(s, fc).await;
    while let Ok(x) = inputs.try_recv() {
        live.push(x);
    }
    let rec = summary.recorder.clone().expect("recorder stats");
    eprintln!("{summary:?}");
    let l = summary.link;
    assert_eq!(
        rec.frames_written,
        l.rx_frames + l.rx_unknown + l.tx_frames,
        "every frame both ways: {rec:?}"
    );
    assert_eq!(
        rec.dropped_queue_full + rec.dropped_write_error,
        0,
        "{rec:?}"
    );

    let files: Vec<PathBuf> = std::fs::read_dir(&record_dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(files.len(), 1, "{files:?}");
    let path = &files[0];
    assert!(
        path.file_name()
            .unwrap()
            .to_str()
            .unwrap()
            .starts_with("quadposnet-"),
        "{path:?}"
    );

    // decode the tlog as replay does: the vehicle's inputs with their record times
    let ids = Addressing {
        vehicle_system_id: 1,
        vehicle_component_id: 1,
        our_system_id: 1,
        our_component_id: 197,
    };
    let mut from_tlog: Vec<(u64, Input)> = Vec::new();
    let mut records = 0u64;
    let mut ours = 0u64;
    for ev in TlogReader::open(path).unwrap() {
        let ev = ev.unwrap();
        records += 1;
        let TlogEvent::Record(r) = ev else { continue };
        if (r.frame.system_id, r.frame.component_id) == (1, 197) {
            ours += 1;
        }
        let msg = r.frame.decode().unwrap();
        if let Ok(input) = decode(&ids, r.frame.system_id, r.frame.component_id, &msg) {
            from_tlog.push((r.t_us, input));
        }
    }
    assert_eq!(records, rec.frames_written);
    assert_eq!(ours, l.tx_frames, "our own frames are in the tlog");
    let live_data: Vec<&(u64, Input)> = live.iter().filter(|(_, i)| is_data(i)).collect();
    // frames still queued at shutdown were recorded but never reached the engine: the live
    // sequence is a prefix of the tlog's, short by at most what was in flight
    assert!(live_data.len() > 100, "{}", live_data.len());
    assert!(from_tlog.len() >= live_data.len());
    assert!(
        from_tlog.len() - live_data.len() < 50,
        "{} vs {}",
        from_tlog.len(),
        live_data.len()
    );
    for (k, (a, b)) in from_tlog.iter().zip(live_data.iter()).enumerate() {
        assert_eq!(a, *b, "input {k} differs between the tlog and live mode");
    }

    // pymavlink reads the same file with the same record count and no bad data
    let out = Command::new(&py)
        .arg(scripts_dir().join("pymavlink_counts.py"))
        .arg(path)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let counts: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(counts["records"].as_u64(), Some(records), "{counts}");
    assert_eq!(counts["bad_data"].as_u64(), Some(0), "{counts}");
    assert!(
        counts["by_type"]["RAW_IMU"].as_u64() > Some(100),
        "{counts}"
    );
    assert!(
        counts["by_type"]["COMMAND_LONG"].as_u64() > Some(0),
        "{counts}"
    );

    // and the replay subcommand's path takes it without complaint
    let engine = Engine::new(EngineConfig::default(), None);
    let summary =
        replay_file(path, &ReplayOptions::default(), engine, &mut |_, _| {}).expect("replay");
    assert_eq!(summary.records, records);
    assert_eq!(summary.vehicle_system_id, Some(1));
}
