//! `replay --rerun FILE.rrd` (feature `rerun`): the recording is written and holds the flight.

use crate::common::ConstantVelocity;
use std::path::Path;

#[test]
fn replay_writes_a_rerun_recording_of_truth_ekf_vpe_gnss_and_events() {
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("flight.rrd");
    let fixture =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/sitl_gnss_outage_onset.tlog");
    let text = crate::replay_score::printed(
        &[
            fixture.to_str().unwrap(),
            "--deny-gnss-from",
            "1.5",
            "--no-score",
            "--rerun",
            rrd.to_str().unwrap(),
        ],
        Some(Box::new(ConstantVelocity::new([0.0; 3]))),
    );
    let line = text
        .lines()
        .find(|l| l.starts_with("wrote ") && l.contains("(Rerun: "))
        .unwrap_or_else(|| panic!("{text}"));
    // every kind of data made it in: "(Rerun: N truth, N EKF, N VPE, N setpoints, N GNSS, N events)"
    let counts: Vec<u64> = line
        .split("(Rerun: ")
        .nth(1)
        .unwrap()
        .split(", ")
        .map(|p| p.split(' ').next().unwrap().parse().unwrap())
        .collect();
    assert_eq!(counts.len(), 6, "{line}");
    for (k, name) in [
        (0, "truth"),
        (1, "EKF"),
        (2, "VPE"),
        (4, "GNSS"),
        (5, "events"),
    ] {
        assert!(counts[k] > 0, "no {name}: {line}");
    }
    let bytes = std::fs::read(&rrd).unwrap();
    assert_eq!(&bytes[..4], b"RRF2", "an .rrd file");
    // thousands of logged rows, not a header alone
    assert!(bytes.len() > 20_000, "{} bytes", bytes.len());
}

/// The counts of a "wrote … (Rerun: N truth, N EKF, N VPE, N setpoints, N GNSS, N events)" line.
fn rerun_counts(text: &str) -> Vec<u64> {
    let line = text
        .lines()
        .find(|l| l.starts_with("wrote ") && l.contains("(Rerun: "))
        .unwrap_or_else(|| panic!("{text}"));
    line.split("(Rerun: ")
        .nth(1)
        .unwrap()
        .split(", ")
        .map(|p| p.split(' ').next().unwrap().parse().unwrap())
        .collect()
}

#[test]
fn rerun_truth_takes_sim_state_from_the_ground_stations_tlog() {
    use quadposnet::io::tlog::{encode_record, TlogReader};
    // a daemon's own recording: the flight without SIM_STATE (id 108), which its link lacks
    let dir = tempfile::tempdir().unwrap();
    let fixture =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/sitl_gnss_outage_onset.tlog");
    let daemon = dir.path().join("daemon.tlog");
    let mut buf = Vec::new();
    let (mut sim_state_t_us, mut span_us) = (Vec::new(), None::<(u64, u64)>);
    for ev in TlogReader::open(&fixture).unwrap() {
        let r = ev.unwrap().record().clone();
        if r.frame.message_id == 108 {
            sim_state_t_us.push(r.t_us);
        } else {
            encode_record(r.t_us, &r.frame.bytes, &mut buf);
            let (a, _) = span_us.get_or_insert((r.t_us, r.t_us));
            span_us = Some((*a, r.t_us));
        }
    }
    // the SIM_STATE inside the daemon log's span is what the recording shows
    let (a, b) = span_us.unwrap();
    let sim_state = sim_state_t_us
        .iter()
        .filter(|t| (a..=b).contains(*t))
        .count() as u64;
    assert!(sim_state > 10, "{sim_state} SIM_STATE in the fixture");
    std::fs::write(&daemon, buf).unwrap();
    let rrd = dir.path().join("flight.rrd");
    let run = |extra: &[&str]| {
        let mut argv = vec![
            daemon.to_str().unwrap(),
            "--no-score",
            "--rerun",
            rrd.to_str().unwrap(),
        ];
        argv.extend_from_slice(extra);
        crate::replay_score::printed(&argv, Some(Box::new(ConstantVelocity::new([0.0; 3]))))
    };
    // alone, its truth is the GPS fixes; with the ground station's tlog, every SIM_STATE
    let gps_only = rerun_counts(&run(&[]));
    let with_truth = rerun_counts(&run(&["--rerun-truth", fixture.to_str().unwrap()]));
    assert_eq!(with_truth[0], sim_state, "{with_truth:?}");
    assert_ne!(gps_only[0], with_truth[0], "{gps_only:?}");
    assert_eq!(gps_only[1..], with_truth[1..], "only the truth changes");
}

#[test]
fn rerun_truth_without_sim_state_is_an_error_and_needs_rerun() {
    use clap::Parser;
    #[derive(Parser)]
    struct Wrap {
        #[command(flatten)]
        args: quadposnet::cli::replay::ReplayArgs,
    }
    let dir = tempfile::tempdir().unwrap();
    let vtol = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/plane_vtol_v1.tlog");
    let fixture =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/sitl_gnss_outage_onset.tlog");
    let rrd = dir.path().join("x.rrd");
    // the 2018 plane excerpt has no SIM_STATE
    let w = Wrap::parse_from([
        "x",
        fixture.to_str().unwrap(),
        "--no-score",
        "--rerun",
        rrd.to_str().unwrap(),
        "--rerun-truth",
        vtol.to_str().unwrap(),
    ]);
    let mut out = Vec::new();
    let e = quadposnet::app::score::replay_scored(
        &w.args.to_request(),
        &quadposnet::config::Config::default(),
        None,
        &mut out,
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("no SIM_STATE in it"), "{e}");
    assert!(Wrap::try_parse_from(["x", "f.tlog", "--rerun-truth", "g.tlog"]).is_err());
}
