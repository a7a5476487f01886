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
    // the estimate carried by the test double alone: no rotor drag, the network's σ unscaled
    // (by default the drag and the IMU outweigh a model that says "hover" while it flies)
    let mut cfg = Config::default();
    cfg.vision.drag = false;
    cfg.vision.network_sigma_scale = 1.0;
    let s = replay_scored(
        &w.args.to_request(),
        &cfg,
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

/// The bundled excerpt as if recorded at a SITL speed-up of 4: record times squeezed 4× about
/// the first record, the autopilot's clock (ATTITUDE `time_boot_ms`) untouched.
fn sped_up_fixture(dir: &Path) -> (std::path::PathBuf, u64) {
    use quadposnet::io::tlog::{encode_record, TlogReader};
    let out = dir.join("sped_up_x4.tlog");
    let mut buf = Vec::new();
    let mut t0 = None;
    for ev in TlogReader::open(fixture()).unwrap() {
        let r = ev.unwrap().record().clone();
        let t0 = *t0.get_or_insert(r.t_us);
        encode_record(t0 + (r.t_us - t0) / 4, &r.frame.bytes, &mut buf);
    }
    std::fs::write(&out, buf).unwrap();
    (out, t0.expect("records"))
}

#[test]
fn deny_time_fc_takes_flight_controller_seconds_on_a_sped_up_log() {
    let dir = tempfile::tempdir().unwrap();
    let (log, first_t_us) = sped_up_fixture(dir.path());
    let score_dir = dir.path().join("score");
    let run = |extra: &[&str]| {
        let mut argv = vec!["x", log.to_str().unwrap()];
        argv.extend_from_slice(extra);
        argv.extend_from_slice(&["--score-dir", score_dir.to_str().unwrap()]);
        let w = Wrap::parse_from(argv);
        let mut out = Vec::new();
        let s = replay_scored(
            &w.args.to_request(),
            &Config::default(),
            Some(Box::new(ConstantVelocity::new([0.0; 3]))),
            &mut out,
        )
        .unwrap()
        .expect("a score");
        (s, String::from_utf8(out).unwrap())
    };
    let (fc, text) = run(&["--deny-gnss-from", "2", "--until", "4", "--deny-time", "fc"]);
    // 2 s of FC time denied and scored: a quarter of that in record time
    let fc_s = fc.fc_duration_s.expect("FC time");
    assert!((fc_s - 2.0).abs() < 0.05, "{fc_s}\n{text}");
    assert!(
        (fc.record_duration_s() - 0.5).abs() < 0.05,
        "{}\n{text}",
        fc.record_duration_s()
    );
    assert!(text.contains("(FC 2.0..4.0 s)"), "{text}");
    assert!(text.contains("GNSS denied"), "{text}");
    assert!(text.contains("s of FC time ("), "{text}");
    // the gap list is on the FC axis too, and says so
    assert!(text.contains("gaps (FC time; log recorded at ×"), "{text}");
    assert!(!text.contains("gaps (record time)"), "{text}");

    // the same interval given in record seconds (the default axis, unchanged) scores the same
    let ids = quadposnet::mav::decode::Addressing {
        vehicle_system_id: 1,
        vehicle_component_id: 0,
        our_system_id: Config::default().mavlink.system_id,
        our_component_id: Config::default().mavlink.component_id,
    };
    let r = quadposnet::app::score::collect_reference(
        &quadposnet::io::tlog::DecodedTlog::read(&log).unwrap(),
        &ids,
    );
    assert_eq!(r.first_t_us, Some(first_t_us));
    let clock = quadposnet::eval::outages::FcClock::new(&r.fc_clock).expect("a clock");
    let (from_log_s, until_log_s) = quadposnet::app::replay::denial_fc_to_log_s(
        &log,
        Some(&clock),
        (first_t_us, r.last_t_us.unwrap()),
        2.0,
        Some(4.0),
    )
    .unwrap();
    assert!((from_log_s - 0.5).abs() < 0.05, "{from_log_s}");
    let (from_arg, until_arg) = (from_log_s.to_string(), until_log_s.unwrap().to_string());
    let (log_axis, _) = run(&["--deny-gnss-from", &from_arg, "--until", &until_arg]);
    assert_eq!(
        (log_axis.from_us, log_axis.until_us),
        (fc.from_us, fc.until_us)
    );
    assert_eq!(log_axis.final_m, fc.final_m);
    assert_eq!(log_axis.samples, fc.samples);
}

#[test]
fn deny_time_fc_past_the_end_names_the_fc_span_and_needs_a_clock() {
    let dir = tempfile::tempdir().unwrap();
    let (log, _) = sped_up_fixture(dir.path());
    let log = log.to_str().unwrap().to_string();
    let err = |argv: &[&str]| {
        let w = Wrap::parse_from(std::iter::once("x").chain(argv.iter().copied()));
        let mut out = Vec::new();
        let e = replay_scored(&w.args.to_request(), &Config::default(), None, &mut out)
            .unwrap_err()
            .to_string();
        assert!(out.is_empty(), "nothing replayed");
        e
    };
    // the log spans about 4× more FC time than record time: 6 s is inside in FC time only
    let e = err(&[&log, "--deny-gnss-from", "60", "--deny-time", "fc"]);
    assert!(
        e.contains("60 s (FC time) is past the end of the log"),
        "{e}"
    );
    assert!(e.contains("s of FC time ("), "{e}");
    assert!(e.contains("s of record time)"), "{e}");
    let e = err(&[
        &log,
        "--deny-gnss-from",
        "3",
        "--until",
        "2",
        "--deny-time",
        "fc",
    ]);
    assert!(
        e.contains("--until 2 s is not after --deny-gnss-from 3 s (FC time)"),
        "{e}"
    );
    // an FC time past the record span is inside the FC span
    let w = Wrap::parse_from(["x", &log, "--deny-gnss-from", "3", "--deny-time", "fc"]);
    let mut out = Vec::new();
    assert!(replay_scored(&w.args.to_request(), &Config::default(), None, &mut out).is_ok());
    // … while on the record axis (the default) the same number is past the end
    let e = err(&[&log, "--deny-gnss-from", "3"]);
    assert!(e.contains("(record time, from its first record)"), "{e}");
    // without the autopilot's clock there is no FC axis
    let no_clock = quadposnet::app::replay::denial_fc_to_log_s(
        Path::new("x.tlog"),
        None,
        (0, 10_000_000),
        1.0,
        None,
    )
    .unwrap_err()
    .to_string();
    assert!(
        no_clock.contains("--deny-time fc: x.tlog has no ATTITUDE"),
        "{no_clock}"
    );
}

#[test]
fn deny_time_is_log_by_default_and_takes_only_log_or_fc() {
    use quadposnet::app::replay_run::DenyTime;
    let w = Wrap::parse_from(["x", "f.tlog", "--deny-gnss-from", "1"]);
    assert_eq!(w.args.to_request().deny_time, DenyTime::Log);
    let w = Wrap::parse_from(["x", "f.tlog", "--deny-time", "fc"]);
    assert_eq!(w.args.to_request().deny_time, DenyTime::Fc);
    assert!(Wrap::try_parse_from(["x", "f.tlog", "--deny-time", "boot"]).is_err());
}

#[test]
fn a_log_at_speed_up_1_keeps_its_gap_list_in_record_time() {
    let text = printed(&[&fixture(), "--no-score"], None);
    assert!(text.contains("gaps (record time)"), "{text}");
    assert!(!text.contains("gaps (FC time"), "{text}");
}
