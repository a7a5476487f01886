//! Golden replay: each fixture in `tests/data/` → replay summary (JSON) and engine outputs
//! (JSONL), compared with the checked-in expected files. `UPDATE_GOLDEN=1` rewrites them.

use quadposnet::app::replay::{output_jsonl, replay_file, ReplayOptions};
use quadposnet::config::Config;
use quadposnet::engine::Engine;
use std::path::{Path, PathBuf};

const FIXTURES: &[&str] = &["sitl_gnss_outage_onset", "plane_vtol_v1"];

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

fn check(expected_path: &Path, actual: &str) {
    if std::env::var_os("UPDATE_GOLDEN").is_some() {
        std::fs::write(expected_path, actual).unwrap();
        eprintln!("rewrote {}", expected_path.display());
        return;
    }
    let expected = std::fs::read_to_string(expected_path).unwrap_or_else(|e| {
        panic!(
            "{}: {e} (run with UPDATE_GOLDEN=1 to create it)",
            expected_path.display()
        )
    });
    if expected != actual {
        let first = expected
            .lines()
            .zip(actual.lines())
            .position(|(a, b)| a != b)
            .unwrap_or(expected.lines().count().min(actual.lines().count()));
        panic!(
            "{} differs from the replay, first at line {}:\n expected: {:?}\n   actual: {:?}\n\
             (UPDATE_GOLDEN=1 regenerates; review the diff)",
            expected_path.display(),
            first + 1,
            expected.lines().nth(first),
            actual.lines().nth(first)
        );
    }
}

#[test]
fn fixtures_replay_to_golden_summary_and_outputs() {
    for name in FIXTURES {
        let engine = Engine::new(Config::default().engine_config(), None);
        let mut lines = String::new();
        let mut summary = replay_file(
            &data(&format!("{name}.tlog")),
            &ReplayOptions::default(),
            engine,
            &mut |t_us, o| {
                lines.push_str(&output_jsonl(t_us, o));
                lines.push('\n');
            },
        )
        .unwrap();
        summary.file = format!("tests/data/{name}.tlog"); // independent of the checkout path
        check(
            &data(&format!("{name}.expected.json")),
            &(summary.to_json() + "\n"),
        );
        check(&data(&format!("{name}.expected.jsonl")), &lines);
    }
}

#[test]
fn outage_onset_fixture_shows_the_outage() {
    let engine = Engine::new(Config::default().engine_config(), None);
    let s = replay_file(
        &data("sitl_gnss_outage_onset.tlog"),
        &ReplayOptions::default(),
        engine,
        &mut |_, _| {},
    )
    .unwrap();
    let fixes: Vec<u8> = s.gnss_fix.iter().map(|i| i.fix_type).collect();
    assert_eq!(fixes, vec![6, 1]);
    assert_eq!(s.gnss_fix[1].satellites_max, Some(3));
    // 100 Hz IMU streams, by the vehicle's own record time
    for imu in ["RAW_IMU", "SCALED_IMU", "SCALED_IMU2"] {
        let r = s.rates[imu].rate_hz;
        assert!((95.0..105.0).contains(&r), "{imu} {r} Hz");
    }
    assert_eq!(s.v2_frames, s.records);
    assert_eq!(s.bad.skipped_bytes + s.bad.bad_crc, 0);
}

#[test]
fn v1_fixture_is_all_v1() {
    let engine = Engine::new(Config::default().engine_config(), None);
    let s = replay_file(
        &data("plane_vtol_v1.tlog"),
        &ReplayOptions::default(),
        engine,
        &mut |_, _| {},
    )
    .unwrap();
    assert_eq!(s.v1_frames, s.records);
    assert_eq!(s.vehicle_system_id, Some(1));
    assert!(s.by_type.contains_key("SIMSTATE"));
}
