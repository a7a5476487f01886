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
