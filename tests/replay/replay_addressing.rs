//! Replay addressing and ticks on synthetic tlogs: the vehicle is found among ground
//! stations and companions, other systems are counted and ignored, and ticks fill silences.

use mavlink::dialects::ardupilotmega::{
    MavAutopilot, MavMessage, MavType, HEARTBEAT_DATA, RAW_IMU_DATA,
};
use quadposnet::app::replay::{replay_file, ReplayOptions, ReplaySummary, VehicleIdSource};
use quadposnet::config::Config;
use quadposnet::engine::Engine;
use quadposnet::io::tlog::TlogWriter;
use quadposnet::mav::frame::{encode_v1, encode_v2};
use std::path::Path;

const T0: u64 = 1_797_059_811_000_000;

fn heartbeat(mavtype: MavType, autopilot: MavAutopilot) -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        mavtype,
        autopilot,
        ..Default::default()
    })
}

fn imu(t: u64) -> MavMessage {
    MavMessage::RAW_IMU(RAW_IMU_DATA {
        time_usec: t,
        zacc: -1000,
        ..Default::default()
    })
}

/// (t offset µs, sysid, compid, message, v1?)
fn write(path: &Path, recs: &[(u64, u8, u8, MavMessage, bool)]) {
    let f = std::fs::File::create(path).unwrap();
    let mut w = TlogWriter::new(f, path);
    for (i, (dt, sys, comp, msg, v1)) in recs.iter().enumerate() {
        let frame = if *v1 {
            encode_v1(*sys, *comp, i as u8, msg)
        } else {
            encode_v2(*sys, *comp, i as u8, msg)
        };
        w.write_record(T0 + dt, &frame).unwrap();
    }
}

fn replay(path: &Path, opts: &ReplayOptions) -> (ReplaySummary, Vec<u64>) {
    let engine = Engine::new(Config::default().engine_config(), None);
    let mut times = Vec::new();
    let s = replay_file(path, opts, engine, &mut |t, _| times.push(t)).unwrap();
    (s, times)
}

#[test]
fn vehicle_is_the_first_autopilot_heartbeat() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("mixed.tlog");
    use MavAutopilot::{MAV_AUTOPILOT_ARDUPILOTMEGA as APM, MAV_AUTOPILOT_INVALID as INVALID};
    write(
        &p,
        &[
            (0, 255, 190, heartbeat(MavType::MAV_TYPE_GCS, INVALID), true),
            (
                1_000,
                7,
                197,
                heartbeat(MavType::MAV_TYPE_ONBOARD_CONTROLLER, INVALID),
                false,
            ),
            (2_000, 255, 190, imu(1), false),
            (
                10_000,
                7,
                1,
                heartbeat(MavType::MAV_TYPE_QUADROTOR, APM),
                false,
            ),
            (20_000, 7, 1, imu(100), false),
            (30_000, 7, 1, imu(200), true),
            (40_000, 9, 1, imu(300), false),
        ],
    );
    let (s, _) = replay(&p, &ReplayOptions::default());
    assert_eq!(s.vehicle_system_id, Some(7));
    assert_eq!(s.vehicle_id_source, Some(VehicleIdSource::Detected));
    assert_eq!(s.engine.inputs.get("Imu"), Some(&2));
    assert_eq!(s.engine.inputs.get("Heartbeat"), Some(&1));
    // GCS heartbeat + GCS imu + system 9 + the companion's heartbeat (7/197: the vehicle's
    // system, not its autopilot component)
    assert_eq!(s.engine.other_system, 4);
    assert_eq!(
        s.by_source.keys().collect::<Vec<_>>(),
        ["255/190", "7/1", "7/197", "9/1"]
    );
    assert_eq!((s.v1_frames, s.v2_frames), (2, 5));
    assert_eq!(s.rates["RAW_IMU"].count, 2); // the vehicle's only
    assert_eq!(s.by_type["RAW_IMU"], 4); // everyone's

    // a configured id wins over detection
    let (s, _) = replay(
        &p,
        &ReplayOptions {
            vehicle_system_id: Some(9),
            ..ReplayOptions::default()
        },
    );
    assert_eq!(s.vehicle_id_source, Some(VehicleIdSource::Configured));
    assert_eq!(s.engine.inputs.get("Imu"), Some(&1));
}

#[test]
fn no_autopilot_means_nothing_reaches_the_engine() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("gcs-only.tlog");
    let gcs = heartbeat(MavType::MAV_TYPE_GCS, MavAutopilot::MAV_AUTOPILOT_INVALID);
    write(
        &p,
        &[(0, 255, 190, gcs.clone(), false), (5, 1, 1, imu(1), false)],
    );
    let (s, outputs) = replay(&p, &ReplayOptions::default());
    assert_eq!(s.vehicle_system_id, None);
    assert_eq!(s.vehicle_id_source, Some(VehicleIdSource::NotFound));
    assert!(s.engine.inputs.is_empty() && outputs.is_empty());
    assert_eq!(s.records, 2);
    assert!(s.to_text().contains("--vehicle-sysid"));
}

#[test]
fn ticks_fill_silences_at_the_tick_period() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("gap.tlog");
    let hb = heartbeat(
        MavType::MAV_TYPE_QUADROTOR,
        MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
    );
    write(
        &p,
        &[
            (0, 1, 1, hb, false),
            (50_000, 1, 1, imu(1), false),
            // 400 ms of silence: ticks at 150, 250, 350 ms; the record at 450 ms wins
            (450_000, 1, 1, imu(2), false),
            // a frame from someone else still advances time: ticks at 550, 650 ms
            (700_000, 2, 1, imu(3), false),
            (720_000, 1, 1, imu(4), false),
        ],
    );
    let (s, _) = replay(&p, &ReplayOptions::default());
    assert_eq!(
        s.engine.inputs.get("Tick"),
        Some(&5),
        "{:?}",
        s.engine.inputs
    );
    let (s, _) = replay(
        &p,
        &ReplayOptions {
            tick_period_us: 40_000,
            ..ReplayOptions::default()
        },
    );
    // 0..50: 40 (1); 50..450: 90,130,...,410 (9); 450..700: 490..690 (6); 700..720: none
    assert_eq!(s.engine.inputs.get("Tick"), Some(&16));
}
