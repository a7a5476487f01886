//! The `replay` subcommand end to end: the binary on a fixture (text, JSON, CSV, JSONL
//! outputs) and on files that are not tlogs.

use std::path::{Path, PathBuf};
use std::process::Command;

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

/// `quadposnet` with an empty environment config; `replay` calls add `--no-score` so nothing
/// is written into the source tree.
fn quadposnet() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_quadposnet"));
    // no config file from the environment or /etc
    c.env_remove("QUADPOSNET_CONFIG").env_remove("RUST_LOG");
    c
}

#[test]
fn replay_prints_a_summary_and_exports_csv_and_outputs() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("csv");
    let jsonl = dir.path().join("out.jsonl");
    let out = quadposnet()
        .args(["replay", "--no-score"])
        .arg(fixture("sitl_gnss_outage_onset.tlog"))
        .arg("--csv-dir")
        .arg(&csv)
        .arg("--outputs")
        .arg(&jsonl)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for needle in [
        "records     4206",
        "RAW_IMU",
        "GNSS fix over time",
        "fix 1 NoFix",
        "vehicle     system 1",
    ] {
        assert!(stdout.contains(needle), "missing {needle:?} in\n{stdout}");
    }
    for (file, header) in [
        ("imu.csv", "t_us,sensor_t_us,source,acc_x_mps2,acc_y_mps2,acc_z_mps2,gyro_x_rps,gyro_y_rps,gyro_z_rps"),
        ("gps.csv", "t_us,sensor_t_us,fix_type,satellites,lat_deg,lon_deg,alt_msl_m,h_acc_m,hdop,ground_speed_mps"),
        ("attitude.csv", "t_us,boot_t_us,roll_rad,pitch_rad,yaw_rad,roll_rate_rps,pitch_rate_rps,yaw_rate_rps"),
        ("local_position.csv", "t_us,boot_t_us,x_ned_m,y_ned_m,z_ned_m,vx_ned_mps,vy_ned_mps,vz_ned_mps"),
        ("sim_state.csv", "t_us,lat_deg,lon_deg,alt_m,vn_mps,ve_mps,vd_mps"),
    ] {
        let text = std::fs::read_to_string(csv.join(file)).unwrap();
        let mut lines = text.lines();
        assert_eq!(lines.next(), Some(header), "{file}");
        let n = header.split(',').count();
        let rows: Vec<&str> = lines.collect();
        assert!(!rows.is_empty(), "{file}");
        assert!(rows.iter().all(|r| r.split(',').count() == n), "{file}");
    }
    let imu_rows = std::fs::read_to_string(csv.join("imu.csv"))
        .unwrap()
        .lines()
        .count()
        - 1;
    assert_eq!(imu_rows, 2400); // RAW_IMU + SCALED_IMU + SCALED_IMU2, 800 each
    let outputs = std::fs::read_to_string(&jsonl).unwrap();
    assert!(outputs.lines().count() > 0);
    for l in outputs.lines() {
        let v: serde_json::Value = serde_json::from_str(l).unwrap();
        assert!(v["t_us"].is_u64() && v["output"].is_string(), "{l}");
    }
}

#[test]
fn replay_json_is_the_summary_struct() {
    let out = quadposnet()
        .args(["replay", "--no-score", "--json", "--vehicle-sysid", "1"])
        .arg(fixture("plane_vtol_v1.tlog"))
        .output()
        .unwrap();
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["records"], 3369);
    assert_eq!(v["v1_frames"], 3369);
    assert_eq!(v["vehicle_id_source"], "configured");
    assert!(v["rates"]["RAW_IMU"]["rate_hz"].as_f64().unwrap() > 3.0);
    assert!(
        v["gaps"]["GPS_RAW_INT"]["largest"]
            .as_array()
            .unwrap()
            .len()
            == 3
    );
}

#[test]
fn replay_of_a_non_tlog_fails_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("flight.BIN");
    std::fs::write(&p, [0xA3, 0x95, 0x80, 0x80, 89, 0x42].repeat(20000)).unwrap();
    let out = quadposnet()
        .args(["replay", "--no-score"])
        .arg(&p)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("flight.BIN") && err.contains("is this a tlog?"),
        "{err}"
    );
    let out = quadposnet()
        .args(["replay", "/nonexistent/x.tlog"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent/x.tlog"));
}

#[test]
fn paced_replay_gives_the_same_summary() {
    // --speed only paces; results are identical. 8 s of record time at 50x ≈ 0.16 s.
    let run = |extra: &[&str]| {
        let out = quadposnet()
            .args(["replay", "--no-score", "--json"])
            .args(extra)
            .arg(fixture("sitl_gnss_outage_onset.tlog"))
            .output()
            .unwrap();
        assert!(out.status.success());
        out.stdout
    };
    assert_eq!(run(&[]), run(&["--speed", "50"]));
}
