//! The daemon's live mode against `scripts/fake_fc.py`, a pymavlink flight controller, over
//! real UDP on 127.0.0.1: we announce ourselves correctly, request the rates we need, and
//! decode what the FC streams with the right units. pymavlink is the independent judge of
//! what we send; the fake FC's own constants are the judge of what we decode.

use crate::live_support;
use crate::py_support;

use live_support::{
    check_identity, close, collect, finish, interval_requested, start_daemon, wait_record,
};
use py_support::{python_with_pymavlink, PyProcess};
use quadposnet::engine::types::{FixType, ImuSource};
use quadposnet::io::reconnect::Direction;
use quadposnet::mav::decode::MG_TO_MPS2;
use serde_json::Value;

/// ArduPilot over MAVLink 1, with a second system and garbage on the wire.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ardupilot_v1_raw_imu_in_milli_g_other_system_and_garbage_ignored() {
    let Some(py) = python_with_pymavlink("ardupilot fake FC") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let rec_path = dir.path().join("fc.json");
    let rec_arg = rec_path.display().to_string();
    let (fc, port) = PyProcess::fake_fc_listening(
        &py,
        &rec_arg,
        &["--mavlink1", "--other-system-id", "2", "--garbage-hz", "10"],
    );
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
    let (fc, port) = PyProcess::fake_fc_listening(&py, &rec_arg, &["--autopilot", "px4"]);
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
    let (fc, port) =
        PyProcess::fake_fc_listening(&py, &rec_arg, &["--autopilot", "px4", "--refuse", "105"]);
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
