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

#[test]
fn sim_state_labels_keep_the_gnss_outage_and_agree_with_the_ekf_before_it() {
    use quadposnet::dataset::tlog::TlogLabels;
    let p = repo().join("tests/data/sitl_gnss_outage_onset.tlog");
    let ekf_opts = TlogOptions {
        min_duration_s: 1.0,
        ..Default::default()
    };
    let ekf = load(&p, &ekf_opts).unwrap();
    let truth = load(
        &p,
        &TlogOptions {
            labels: TlogLabels::SimState,
            ..ekf_opts
        },
    )
    .unwrap();
    let span =
        |v: &[quadposnet::dataset::Trajectory]| v.iter().map(|t| t.duration_s()).sum::<f64>();
    eprintln!(
        "EKF labels {:.2} s, SIM_STATE labels {:.2} s",
        span(&ekf),
        span(&truth)
    );
    // GNSS goes at about 114.8 s of the 111..119 s excerpt: the EKF labels stop there, the
    // simulator's truth goes on through the outage
    assert_eq!(truth.len(), 1, "{} segments", truth.len());
    assert!(
        span(&truth) > span(&ekf) + 2.0,
        "{} vs {}",
        span(&truth),
        span(&ekf)
    );
    // the same grid, whatever labels it: the truth segment starts where the EKF one does or
    // earlier (LOCAL_POSITION_NED starts later than SIM_STATE), with the same IMU samples
    let (e, t) = (&ekf[0], &truth[0]);
    let k0 = (0..t.len())
        .find(|&k| t.acc_frd_mps2[k..].starts_with(&e.acc_frd_mps2[..50]))
        .expect("the EKF segment's IMU samples are in the truth segment");
    let n = e.len().min(t.len() - k0) - 1;
    assert!(
        t.acc_frd_mps2[k0..k0 + n] == e.acc_frd_mps2[..n],
        "IMU samples differ"
    );
    // over the healthy stretch, the truth moves as the EKF does (both NED metres, same clock)
    let d = |tr: &quadposnet::dataset::Trajectory, i0: usize, i: usize| {
        let (a, b) = (tr.pos_ned_m[i0], tr.pos_ned_m[i0 + i]);
        [b[0] - a[0], b[1] - a[1], b[2] - a[2]]
    };
    let (de, dt) = (d(e, 0, n), d(t, k0, n));
    let moved = de[0].hypot(de[1]);
    let diff = (de[0] - dt[0]).hypot(de[1] - dt[1]);
    eprintln!(
        "offset {k0}, over {n} samples: EKF moved {moved:.2} m, truth differs by {diff:.3} m"
    );
    assert!(moved > 1.0, "the excerpt should be in motion: {moved} m");
    assert!(diff < 0.1 * moved + 0.2, "truth {dt:?} vs EKF {de:?}");
}

#[test]
fn sim_state_labels_on_a_log_without_sim_state_are_an_error_naming_the_file() {
    use quadposnet::dataset::tlog::TlogLabels;
    // ArduPlane 3.10's SITL sends SIMSTATE, not SIM_STATE
    let p = repo().join("tests/data/plane_vtol_v1.tlog");
    let e = load(
        &p,
        &TlogOptions {
            labels: TlogLabels::SimState,
            min_duration_s: 1.0,
            ..Default::default()
        },
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("plane_vtol_v1.tlog") && e.contains("SIM_STATE"),
        "{e}"
    );
}
