//! Every tlog in the shared data set replays with a correct summary, judged by pymavlink.
//!
//! Needs `../shared/data/mavlink-logs` (or `$QUADPOSNET_SHARED/data/mavlink-logs`) and
//! python3 with pymavlink (`scripts/setup-test-deps.sh`). Without them the test prints what
//! it needs and returns: fresh clones use `tests/io/tlog_*.rs` / `tests/replay/replay_golden.rs` instead.
//!
//! Per-type message counts must equal pymavlink's exactly, and every frame pymavlink decodes
//! decodes here too: ArduPilot acknowledges SET_MODE (message 11) with a COMMAND_ACK whose
//! `command` is 11, which is no MAV_CMD; the mavlink crate rejects the enum value, so those
//! acks are read from their payload (`mav::decode::raw_command_ack`), as pymavlink reads them.

use quadposnet::app::replay::{replay_file, ReplayOptions, ReplaySummary};
use quadposnet::engine::{Engine, EngineConfig};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

fn shared_logs() -> Option<PathBuf> {
    let root = std::env::var_os("QUADPOSNET_SHARED")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared"));
    let dir = root.join("data/mavlink-logs");
    if dir.is_dir() {
        Some(dir)
    } else {
        eprintln!(
            "SKIPPED: shared tlogs not found at {} — set QUADPOSNET_SHARED to the shared/ \
             directory (with data/mavlink-logs) to run this test",
            dir.display()
        );
        None
    }
}

fn tlogs_under(dir: &Path, out: &mut Vec<PathBuf>) {
    let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            tlogs_under(&p, out);
        } else if p.extension().is_some_and(|e| e == "tlog") {
            out.push(p);
        }
    }
}

fn pymavlink_available() -> bool {
    let ok = Command::new("python3")
        .args(["-c", "import pymavlink"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if !ok {
        eprintln!(
            "SKIPPED pymavlink comparison: python3 with pymavlink is missing \
             (run scripts/setup-test-deps.sh)"
        );
    }
    ok
}

fn replay(path: &Path, opts: &ReplayOptions) -> ReplaySummary {
    let engine = Engine::new(EngineConfig::default(), None);
    replay_file(path, opts, engine, &mut |_, _| {})
        .unwrap_or_else(|e| panic!("replay {}: {e}", path.display()))
}

#[test]
fn every_shared_tlog_matches_pymavlink() {
    let Some(dir) = shared_logs() else { return };
    let mut logs = Vec::new();
    tlogs_under(&dir, &mut logs);
    assert!(!logs.is_empty(), "no .tlog under {}", dir.display());
    eprintln!("comparing {} shared tlogs with pymavlink", logs.len());
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/pymavlink_counts.py");
    // pymavlink is slow: start all judges first, replay while they run
    let judges: Vec<_> = if pymavlink_available() {
        logs.iter()
            .map(|p| {
                Some(
                    Command::new("python3")
                        .arg(&script)
                        .arg(p)
                        .stdout(Stdio::piped())
                        .spawn()
                        .expect("spawn python3"),
                )
            })
            .collect()
    } else {
        logs.iter().map(|_| None).collect()
    };
    for (path, judge) in logs.iter().zip(judges) {
        let name = path.file_name().unwrap().to_string_lossy().to_string();
        let s = replay(path, &ReplayOptions::default());
        // the file parses cleanly, record by record
        assert_eq!(s.bad.bad_crc, 0, "{name}");
        assert_eq!(s.bad.skipped_bytes, 0, "{name}");
        assert_eq!(s.bad.truncated_tail, None, "{name}");
        assert!(
            s.bad.unknown_by_id.is_empty(),
            "{name}: {:?}",
            s.bad.unknown_by_id
        );
        // nothing pymavlink decodes is undecodable here (the SET_MODE acks: see the module doc)
        assert_eq!(
            s.bad.decode_errors, 0,
            "{name}: {:?}",
            s.bad.decode_errors_by_type
        );
        assert_eq!(s.vehicle_system_id, Some(1), "{name}");
        assert!(s.rates["GPS_RAW_INT"].count > 0, "{name}");
        assert!(!s.gnss_fix.is_empty(), "{name}");
        // the closed-loop flight's ground-station recording asked for no IMU stream
        if !name.ends_with("_gcs.tlog") {
            assert!(
                s.rates.get("RAW_IMU").is_some_and(|r| r.rate_hz > 0.5),
                "{name}"
            );
            assert!(
                s.engine.inputs.get("Imu").copied().unwrap_or(0) > 0,
                "{name}"
            );
        }
        if name.contains("gnss-outage") {
            // the outage shows as a NoFix span between two good spans
            let fixes: Vec<u8> = s.gnss_fix.iter().map(|i| i.fix_type).collect();
            let good = fixes.iter().position(|&f| f == 6).expect("RTK span");
            let outage = good
                + fixes[good..]
                    .iter()
                    .position(|&f| f == 1)
                    .expect("NoFix span");
            assert!(fixes[outage..].contains(&6), "{name}: {fixes:?}");
        }
        if name.starts_with("arducopter-4.5.5") {
            // 100 Hz by the autopilot's clock (record times come in bursts), never backwards
            let t = &s.sensor_timing["RAW_IMU"];
            assert!((t.median_ms - 10.0).abs() < 0.01, "{name}: {t:?}");
            assert!((t.rate_hz - 100.0).abs() < 1.0, "{name}: {t:?}");
            assert_eq!(t.backwards, 0, "{name}");
        }
        if name.starts_with("arducopter-3.5.7") {
            // Mission Planner and the SiK radio share these logs
            assert!(s.by_source.contains_key("255/190") && s.by_source.contains_key("51/68"));
            assert!(s.v1_frames > 0 && s.v2_frames == 1, "{name}");
        }
        let Some(judge) = judge else { continue };
        let out = judge.wait_with_output().expect("python3");
        assert!(out.status.success(), "pymavlink failed on {name}");
        let py: serde_json::Value = serde_json::from_slice(&out.stdout).expect("judge JSON");
        let py_types: BTreeMap<String, u64> = py["by_type"]
            .as_object()
            .unwrap()
            .iter()
            .map(|(k, v)| (k.clone(), v.as_u64().unwrap()))
            .collect();
        let ours: BTreeMap<String, u64> = s
            .by_type
            .iter()
            .filter(|(k, _)| !k.starts_with("UNKNOWN_"))
            .map(|(k, v)| (k.clone(), *v))
            .collect();
        assert_eq!(
            ours, py_types,
            "{name}: per-type counts differ from pymavlink"
        );
        // ids neither dialect knows: pymavlink says UNKNOWN_<id>, we count them by id
        let py_unknown: BTreeMap<u32, u64> = py["unknown"]
            .as_object()
            .unwrap()
            .iter()
            .map(|(k, v)| (k.parse().unwrap(), v.as_u64().unwrap()))
            .collect();
        assert_eq!(
            s.bad.unknown_by_id, py_unknown,
            "{name}: unknown ids differ"
        );
        assert_eq!(py["bad_data"].as_u64(), Some(0), "{name}");
        assert_eq!(py["records"].as_u64(), Some(s.records), "{name}");
        assert_eq!(py["first_t_us"].as_u64(), Some(s.first_t_us), "{name}");
        assert_eq!(py["last_t_us"].as_u64(), Some(s.last_t_us), "{name}");
        eprintln!("{name}: {} records, counts equal to pymavlink's", s.records);
    }
}

#[test]
fn sitl_at_rest_decodes_to_one_g() {
    let Some(dir) = shared_logs() else { return };
    let path = dir.join("ardupilot-sitl/arducopter-4.5.5_sitl_gnss-outage.tlog");
    let csv = tempfile::tempdir().unwrap();
    let opts = ReplayOptions {
        csv_dir: Some(csv.path().to_path_buf()),
        ..ReplayOptions::default()
    };
    let s = replay(&path, &opts);
    assert!(s.csv_files.iter().any(|f| f.ends_with("sim_state.csv")));
    let imu = std::fs::read_to_string(csv.path().join("imu.csv")).unwrap();
    let mut lines = imu.lines();
    let header = lines.next().unwrap();
    assert!(
        header.starts_with("t_us,sensor_t_us,source,acc_x_mps2"),
        "{header}"
    );
    let col = |name: &str| header.split(',').position(|c| c == name).unwrap();
    let (src, accz, gyrz) = (col("source"), col("acc_z_mps2"), col("gyro_z_rps"));
    // the first 20 s of the file are on the ground (boot, EKF alignment)
    let t0: u64 = s.first_t_us;
    let mut n = 0;
    for l in lines {
        let f: Vec<&str> = l.split(',').collect();
        let t: u64 = f[0].parse().unwrap();
        if t > t0 + 20_000_000 {
            break;
        }
        if f[src] != "RAW_IMU" {
            continue;
        }
        let z: f64 = f[accz].parse().unwrap();
        let r: f64 = f[gyrz].parse().unwrap();
        assert!((z + 9.81).abs() < 0.15, "acc z {z} m/s² at rest");
        assert!(r.abs() < 0.02, "gyro z {r} rad/s at rest");
        n += 1;
    }
    assert!(n > 100, "{n} samples at rest");
}

#[test]
fn a_sitl_log_at_speed_up_4_is_scored_in_fc_time() {
    // recorded at SIM_SPEEDUP 4 with a 50 s GNSS outage (FC time; its .events.txt says so):
    // the score must say 50 s, not the 12.5 s of record time it spans
    let Some(dir) = shared_logs() else { return };
    let path = dir.join(
        "ardupilot-sitl-periodic/arducopter-4.5.5_sitl_periodic_horizontal_A0.5_P4_v1_h300_gnss-outage_noise-wind.tlog",
    );
    let score_dir = tempfile::tempdir().unwrap();
    let (s, out) = replay_default(path, None, score_dir.path());
    let s = s.expect("the log's own outage is scored");
    let text = String::from_utf8(out).unwrap();
    let fc_s = s.fc_duration_s.expect("FC time");
    assert!((45.0..=51.0).contains(&fc_s), "{fc_s}\n{text}");
    assert!(s.record_duration_s() < 14.0, "{}", s.record_duration_s());
    assert!(text.contains("s of FC time"), "{text}");
    assert!(
        text.contains("recorded at ×4.0") || text.contains("recorded at ×3.9"),
        "{text}"
    );
    assert!(
        text.contains("time        ") && text.contains("(SITL speed-up)"),
        "{text}"
    );
    // the score CSV's time runs in FC seconds to the outage's end
    let csv = std::fs::read_to_string(score_dir.path().join("score.csv")).unwrap();
    let last_t: f64 = csv
        .lines()
        .last()
        .unwrap()
        .split(',')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    assert!((last_t - fc_s).abs() < 0.5, "{last_t} vs {fc_s}");
}

#[test]
fn a_sitl_log_at_speed_up_4_takes_the_denial_in_fc_time() {
    // needs the shared SIM_SPEEDUP 4 flight (ardupilot-sitl-periodic/…_P4_…_gnss-outage…):
    // `--deny-time fc` counts the flight controller's seconds, 4 of them per record second
    let Some(dir) = shared_logs() else { return };
    let path = dir.join(
        "ardupilot-sitl-periodic/arducopter-4.5.5_sitl_periodic_horizontal_A0.5_P4_v1_h300_gnss-outage_noise-wind.tlog",
    );
    if !path.is_file() {
        eprintln!("SKIPPED: {} not found", path.display());
        return;
    }
    let score_dir = tempfile::tempdir().unwrap();
    let (s, out) = replay_default(
        path,
        Some((100.0, 140.0, quadposnet::app::replay_run::DenyTime::Fc)),
        score_dir.path(),
    );
    let s = s.expect("the denied interval is scored");
    let text = String::from_utf8(out).unwrap();
    let fc_s = s.fc_duration_s.expect("FC time");
    assert!((fc_s - 40.0).abs() < 0.5, "{fc_s}\n{text}");
    assert!(
        (s.record_duration_s() - 10.0).abs() < 0.6,
        "{}",
        s.record_duration_s()
    );
    assert!(text.contains("(FC 100.0..140.0 s)"), "{text}");
    assert!(text.contains("GNSS denied"), "{text}");
    assert!(
        text.contains("gaps (FC time; log recorded at ×4.0")
            || text.contains("gaps (FC time; log recorded at ×3.9"),
        "{text}"
    );
}

/// `replay` of `path` with the default configuration and model, GNSS denied over `deny`
/// (from, until, axis) when given: the score and the printed summary.
fn replay_default(
    path: std::path::PathBuf,
    deny: Option<(f64, f64, quadposnet::app::replay_run::DenyTime)>,
    score_dir: &std::path::Path,
) -> (Option<quadposnet::app::score::Score>, Vec<u8>) {
    let req = quadposnet::app::replay_run::ReplayRequest {
        file: path,
        vehicle_sysid: None,
        speed: 0.0,
        csv_dir: None,
        json: false,
        outputs: None,
        deny_gnss_from: deny.map(|d| d.0),
        until: deny.map(|d| d.1),
        deny_time: deny.map_or(quadposnet::app::replay_run::DenyTime::Log, |d| d.2),
        score_dir: score_dir.to_path_buf(),
        no_score: false,
        model: None,
        rerun: None,
        rerun_truth: None,
    };
    let mut out = Vec::new();
    let s = quadposnet::app::score::replay_scored(
        &req,
        &quadposnet::config::Config::default(),
        None,
        &mut out,
    )
    .unwrap();
    (s, out)
}
