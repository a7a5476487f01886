//! `quadposnet demo` end to end in-process: bundled trajectory, simulated autopilot, engine, scoring, files; with a test double for the network (the committed model is exercised when present).

use crate::common;

use common::ConstantVelocity;
use quadposnet::app::demo::{run_demo_with, summary, DemoArgs};
use quadposnet::sim::autopilot::{mode, Interval};

fn args(out: &std::path::Path) -> DemoArgs {
    DemoArgs {
        model: None,
        outage: Interval {
            start_s: 8.0,
            end_s: 35.0,
        },
        out: out.to_path_buf(),
        seed: 1,
        dataset: None,
        quiet: true,
        fast: true,
    }
}

#[test]
fn demo_pipeline_switches_scores_and_writes_files() {
    let dir = tempfile::tempdir().unwrap();
    // a double that "knows" only the mean velocity of path_4's outage: not a model, a plumbing check
    let reg = Box::new(ConstantVelocity::new([-1.0, -3.0, 0.0]));
    // DEMO_OUT=DIR keeps the files for a look
    let out = std::env::var("DEMO_OUT")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|_| dir.path().to_path_buf());
    let r = run_demo_with(&args(&out), reg, "constant-velocity double").unwrap();
    print!("{}", summary(&r));
    let sw = r.switch_after_s.expect("42007 set 2 sent");
    assert!(sw < 1.0, "switch {sw} s after the loss");
    assert!(!r.failsafe, "the EKF failsafe fired");
    assert_eq!(r.final_mode, mode::GUIDED);
    assert!(r.outage_distance_m > 60.0, "{}", r.outage_distance_m);
    // the no-aiding baselines grow; the EKF on VPE tracks the VPE closely
    assert!(r.ekf_unaided.final_m > 10.0, "{:?}", r.ekf_unaided);
    assert!((r.ekf_on_vpe.final_m - r.vpe.final_m).abs() < 2.0);
    for f in &r.files {
        let text = std::fs::read_to_string(f).unwrap();
        assert!(text.len() > 1000, "{}", f.display());
    }
    assert!(std::fs::read_to_string(out.join("demo-track.svg"))
        .unwrap()
        .starts_with("<svg"));
}

#[test]
fn demo_with_the_committed_model_beats_the_no_aiding_baselines() {
    let Ok(path) = quadposnet::app::demo::resolve_model(None) else {
        eprintln!("no committed model: skipped");
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let reg = quadposnet::app::demo::load_model(&path).unwrap();
    let r = run_demo_with(&args(dir.path()), reg, &path.display().to_string()).unwrap();
    print!("{}", summary(&r));
    assert!(r.switch_after_s.unwrap() < 1.0);
    assert!(!r.failsafe);
    assert!(r.vpe.final_m < r.constant_velocity.final_m, "{r:?}");
    assert!(r.vpe.final_m < r.strapdown.final_m / 10.0, "{r:?}");
}
