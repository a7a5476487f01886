//! Replay scoring end to end on a bundled SITL excerpt: denial, DR with a regressor, score files.

use crate::common;

use clap::Parser;
use common::ConstantVelocity;
use quadposnet::app::score::replay_scored;
use quadposnet::cli::replay::ReplayArgs;
use quadposnet::config::Config;
use std::path::Path;

#[derive(Parser)]
struct Wrap {
    #[command(flatten)]
    args: ReplayArgs,
}

fn fixture() -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/sitl_gnss_outage_onset.tlog")
        .display()
        .to_string()
}

#[test]
fn denied_interval_is_scored_against_sim_state_with_the_ekf_beside() {
    let dir = tempfile::tempdir().unwrap();
    let score_dir = dir.path().join("score");
    let w = Wrap::parse_from([
        "x",
        &fixture(),
        "--deny-gnss-from",
        "1.5",
        "--score-dir",
        score_dir.to_str().unwrap(),
    ]);
    let mut out = Vec::new();
    let s = replay_scored(
        &w.args.to_request(),
        &Config::default(),
        Some(Box::new(ConstantVelocity::new([0.0; 3]))),
        &mut out,
    )
    .unwrap()
    .expect("a score");
    let text = String::from_utf8(out).unwrap();
    assert!(text.contains("GNSS denied"), "{text}");
    assert!(text.contains("| QuadPosNet (ours) |"), "{text}");
    assert!(text.contains("| autopilot EKF (from the log) |"), "{text}");
    // the vehicle moves in GUIDED while our test double says it hovers: the error is the
    // distance it really travelled, and the EKF (still on GPS for most of it) is far better
    assert!(s.truth_path_m > 1.0, "{}", s.truth_path_m);
    assert!(
        (s.final_m - s.truth_path_m).abs() < 0.35 * s.truth_path_m + 1.0,
        "{s:?}"
    );
    assert!(s.ekf_final_m.unwrap() < s.final_m);
    assert!(s.coverage > 0.95);
    for f in ["score.csv", "error.svg", "tracks.svg"] {
        let body = std::fs::read_to_string(score_dir.join(f)).unwrap();
        assert!(body.len() > 100, "{f}");
    }
}

#[test]
fn a_log_without_an_outage_says_how_to_score_it() {
    let w = Wrap::parse_from(["x", &fixture(), "--score-dir", "/nonexistent/never-written"]);
    let mut out = Vec::new();
    let s = replay_scored(&w.args.to_request(), &Config::default(), None, &mut out).unwrap();
    assert!(s.is_none());
    let text = String::from_utf8(out).unwrap();
    assert!(text.contains("--deny-gnss-from"), "{text}");
}
