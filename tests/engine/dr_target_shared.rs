//! Issue 4's target on the real noisy SITL outage: the committed SITL model, through the whole
//! engine as `quadposnet replay` runs it, ends the 40 s outage within a third of ArduPilot
//! EKF3's error — and the velocity-bias (wind) correction is what makes that possible.
//!
//! Needs `../shared/data/mavlink-logs/ardupilot-sitl/arducopter-4.5.5_sitl_gnss-outage_noise-wind.tlog`
//! (or `$QUADPOSNET_SHARED/...`): prints SKIPPED and passes when it is absent (a fresh clone).
//! The model is `models/sitl-mh-heading-s0.onnx`, trained on other SITL flights only (its
//! sidecar lists them; the scored flight is not among them).

use clap::Parser;
use quadposnet::app::score::replay_scored;
use quadposnet::cli::replay::ReplayArgs;
use quadposnet::config::{Config, EstimatorName};
use quadposnet::nn::tract::TractRegressor;
use std::path::{Path, PathBuf};

#[derive(Parser)]
struct Wrap {
    #[command(flatten)]
    args: ReplayArgs,
}

const LOG: &str =
    "data/mavlink-logs/ardupilot-sitl/arducopter-4.5.5_sitl_gnss-outage_noise-wind.tlog";
const MODEL: &str = "models/sitl-mh-heading-s0.onnx";

fn shared_log() -> Option<PathBuf> {
    let root = std::env::var_os("QUADPOSNET_SHARED")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared"));
    let p = root.join(LOG);
    if p.is_file() {
        Some(p)
    } else {
        eprintln!(
            "SKIPPED: {} not found — set QUADPOSNET_SHARED to the shared/ folder to run this test",
            p.display()
        );
        None
    }
}

fn score(
    log: &Path,
    dir: &Path,
    bias_window_s: f64,
    estimator: EstimatorName,
) -> quadposnet::app::score::Score {
    let w = Wrap::parse_from([
        "x",
        log.to_str().unwrap(),
        "--score-dir",
        dir.to_str().unwrap(),
    ]);
    let mut cfg = Config::default();
    cfg.vision.velocity_bias_window_s = bias_window_s;
    cfg.vision.estimator = estimator;
    let model = TractRegressor::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join(MODEL)).unwrap();
    let mut out = Vec::new();
    let s = replay_scored(&w.args.to_request(), &cfg, Some(Box::new(model)), &mut out)
        .unwrap()
        .expect("the log's own outage is scored");
    eprintln!("{}", String::from_utf8_lossy(&out));
    s
}

#[test]
fn sitl_model_ends_the_noisy_outage_within_a_third_of_ekf3() {
    let Some(log) = shared_log() else { return };
    let dir = tempfile::tempdir().unwrap();
    let bias_s = Config::default().vision.velocity_bias_window_s;
    // the default estimator: IMU-propagated filter with the network's and rotor drag's velocities
    let s = score(&log, dir.path(), bias_s, EstimatorName::Filter);
    let ekf = s
        .ekf_final_m
        .expect("EKF baseline from GLOBAL_POSITION_INT");
    // the log's own outage: 40 s, EKF3 49.8 m off at its end (the figure)
    assert!((ekf - 49.8).abs() < 0.5, "EKF3 final error {ekf}");
    assert!(s.coverage > 0.95, "{s:?}");
    assert!(
        s.final_m <= ekf / 3.0,
        "final error {:.1} m > a third of EKF3's {:.1} m",
        s.final_m,
        ekf
    );
    // the network alone, integrated on one chain, also meets it — with the wind correction;
    // without it the same model is far off: the bias is doing real work there
    let chain = score(&log, dir.path(), bias_s, EstimatorName::Chain);
    assert!(
        chain.final_m <= ekf / 3.0,
        "chain estimator: final error {:.1} m",
        chain.final_m
    );
    let raw = score(&log, dir.path(), 0.0, EstimatorName::Chain);
    assert!(
        raw.final_m > 2.0 * chain.final_m,
        "{} vs {}",
        raw.final_m,
        chain.final_m
    );
}
