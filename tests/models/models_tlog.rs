//! The tlog dataset loader: IMU + LOCAL_POSITION_NED while GNSS is healthy become trajectories.

use std::path::{Path, PathBuf};

use quadposnet::dataset::make_windows;
use quadposnet::dataset::tlog::{load, TlogOptions};

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn bundled_sitl_excerpt_gives_a_healthy_segment_in_frd_si() {
    let p = repo().join("tests/data/sitl_gnss_outage_onset.tlog");
    let opts = TlogOptions {
        min_duration_s: 1.0,
        ..Default::default()
    };
    let trajs = load(&p, &opts).unwrap();
    assert!(!trajs.is_empty(), "no healthy segment");
    for t in &trajs {
        eprintln!("{}: {} samples, {:.1} s", t.name, t.len(), t.duration_s());
        assert_eq!(t.rate_hz, 100.0);
        let mz: f32 = t.acc_frd_mps2.iter().map(|a| a[2]).sum::<f32>() / t.len() as f32;
        assert!((mz + 9.81).abs() < 1.5, "mean acc z {mz}");
        let w = make_windows(&[t], 100, 50);
        assert!(w.count() >= 1 || t.len() <= 100);
    }
}

#[test]
fn non_tlog_and_missing_files_are_errors_naming_the_file() {
    let e = load(Path::new("/nonexistent/x.tlog"), &TlogOptions::default()).unwrap_err();
    assert!(e.to_string().contains("x.tlog"), "{e}");
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("junk.tlog");
    std::fs::write(&f, vec![0x55u8; 4096]).unwrap();
    let e = load(&f, &TlogOptions::default()).unwrap_err();
    assert!(e.to_string().contains("junk.tlog"), "{e}");
}

#[test]
fn sitl_periodic_flight_with_outage_splits_around_it() {
    let d = quadposnet::eval::shared_dir().join("data/mavlink-logs/ardupilot-sitl-periodic");
    let f =
        d.join("arducopter-4.5.5_sitl_periodic_vertical_A2_P8_v1_h0_gnss-outage_noise-wind.tlog");
    if !f.exists() {
        eprintln!("SKIPPED: needs {} (set QUADPOSNET_SHARED)", f.display());
        return;
    }
    let trajs = load(&f, &TlogOptions::default()).unwrap();
    for t in &trajs {
        eprintln!("{}: {:.1} s", t.name, t.duration_s());
    }
    // The 30 s outage (FC time) separates healthy stretches before and after it.
    assert!(trajs.len() >= 2, "{} segments", trajs.len());
    let total: f64 = trajs.iter().map(|t| t.duration_s()).sum();
    assert!(total > 100.0, "only {total:.1} s healthy");
}
