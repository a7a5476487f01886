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

/// `replay ARGS…` run and scored with `model`: the text it printed.
pub(crate) fn printed(
    args: &[&str],
    model: Option<Box<dyn quadposnet::engine::regressor::Regressor>>,
) -> String {
    let w = Wrap::parse_from(std::iter::once("x").chain(args.iter().copied()));
    let mut out = Vec::new();
    replay_scored(&w.args.to_request(), &Config::default(), model, &mut out).unwrap();
    String::from_utf8(out).unwrap()
}

#[test]
fn deny_gnss_from_past_the_end_of_the_log_is_an_error_that_says_so() {
    let w = Wrap::parse_from(["x", &fixture(), "--deny-gnss-from", "60s"]);
    let mut out = Vec::new();
    let e = replay_scored(&w.args.to_request(), &Config::default(), None, &mut out)
        .unwrap_err()
        .to_string();
    assert!(e.contains("past the end of the log"), "{e}");
    assert!(e.contains("sitl_gnss_outage_onset.tlog spans "), "{e}");
    assert!(
        out.is_empty(),
        "nothing replayed: {}",
        String::from_utf8_lossy(&out)
    );
    let w = Wrap::parse_from(["x", &fixture(), "--deny-gnss-from", "2", "--until", "1"]);
    let e = replay_scored(&w.args.to_request(), &Config::default(), None, &mut out)
        .unwrap_err()
        .to_string();
    assert!(e.contains("--until 1 s is not after"), "{e}");
}

#[test]
fn replay_says_what_the_model_did_and_warns_when_the_imu_is_slower_than_the_model() {
    // the ArduPlane 2018 SITL excerpt sends its IMUs at about 4 Hz; the model wants 120 Hz
    let vtol = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/plane_vtol_v1.tlog");
    let text = printed(
        &[vtol.to_str().unwrap(), "--no-score"],
        Some(Box::new(ConstantVelocity::new([0.0; 3]))),
    );
    assert!(
        text.contains("model       120 samples at 120 Hz, step 60"),
        "{text}"
    );
    assert!(text.contains("windows 0, inferences 0"), "{text}");
    assert!(
        text.contains(
            "WARNING     SCALED_IMU2 runs at 4.13 Hz, below the model's \
             120 Hz: 120 of 122 samples restarted the window on a gap, 0 windows formed"
        ),
        "{text}"
    );
    assert!(
        text.contains("WARNING     the model ran on no window"),
        "{text}"
    );

    // at the model's rate (the SITL excerpt: 100 Hz IMU, a 100 Hz model) it runs, unwarned
    let mut model = ConstantVelocity::new([0.0; 3]);
    model.spec.rate_hz = 100.0;
    model.spec.len = 100;
    model.spec.stride = 50;
    let out = printed(&[&fixture(), "--no-score", "--json"], Some(Box::new(model)));
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let m = &v["model"];
    assert_eq!(m["rate_hz"], 100.0);
    assert!(m["imu_rate_hz"].as_f64().unwrap() > 95.0, "{m}");
    assert!(m["inferences"].as_u64().unwrap() > 0, "{m}");
    assert_eq!(m["inferences"], m["windows"], "{m}");
    assert_eq!(m["failed"], 0, "{m}");
    assert_eq!(v["warnings"], serde_json::json!([]), "{v}");
}
