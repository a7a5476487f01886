//! `evaluate-outages` end to end: the bundled SITL excerpt's real outage, simulated outages on
//! a GNSS-healthy cut of it, the command's JSON; and (when present) a corpus flight.

use quadposnet::app::outages::evaluate_flight;
use quadposnet::app::score::{collect_reference, TruthSource};
use quadposnet::config::Config;
use quadposnet::eval::outages::{summarise, OutageKind, OutageRule};
use quadposnet::io::tlog::{encode_record, TlogReader};
use std::path::{Path, PathBuf};

fn repo() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn fixture() -> PathBuf {
    repo().join("tests/data/sitl_gnss_outage_onset.tlog")
}

fn cfg() -> Config {
    let mut c = Config::default();
    c.model.path = repo().join("models/sitl-corpus-mh-heading-s0.onnx");
    c
}

/// The excerpt is at SITL speed-up 1, airborne throughout; no margins at its ends.
fn tiny_rule() -> OutageRule {
    OutageRule {
        durations_s: vec![0.5],
        start_fractions: vec![0.5, 0.8],
        margin_s: 0.0,
        ..OutageRule::default()
    }
}

#[test]
fn the_real_outage_is_scored_with_every_baseline() {
    let (note, rs) = evaluate_flight(&cfg(), &tiny_rule(), "bundled", &fixture()).unwrap();
    assert_eq!(note.skipped, None);
    assert_eq!(rs.len(), 1, "{rs:?}");
    let r = &rs[0];
    assert_eq!(r.kind, OutageKind::Real);
    // the span of the log's own non-3D GPS reports, read here independently
    let ids = quadposnet::mav::decode::Addressing {
        vehicle_system_id: 1,
        vehicle_component_id: 0,
        our_system_id: Config::default().mavlink.system_id,
        our_component_id: Config::default().mavlink.component_id,
    };
    let reference = collect_reference(
        &quadposnet::io::tlog::DecodedTlog::read(fixture()).unwrap(),
        &ids,
    );
    assert_eq!(reference.truth_source, Some(TruthSource::SimState));
    let first = reference.first_t_us.unwrap();
    let lost: Vec<u64> = reference
        .gnss
        .iter()
        .filter(|g| !g.1)
        .map(|g| g.0)
        .collect();
    let (a, b) = (
        (lost[0] - first) as f64 * 1e-6,
        (lost[lost.len() - 1] - first) as f64 * 1e-6,
    );
    assert!(
        (r.log_s.0 - a).abs() < 0.03 && (r.log_s.1 - b).abs() < 0.03,
        "{r:?} vs {a} {b}"
    );
    // at speed-up 1 FC time and log time agree
    assert!((r.duration_s - (b - a)).abs() < 0.05, "{r:?}");
    assert!(r.final_m.is_some_and(f64::is_finite), "{r:?}");
    assert!(r.ekf_m.is_some_and(f64::is_finite), "{r:?}");
    assert!(r.hold_position_m.is_finite() && r.hold_velocity_m.is_finite());
    // the vehicle flies in GUIDED: standing still is off by what it travelled, or less
    assert!(r.hold_position_m <= r.truth_path_m + 1e-9, "{r:?}");
    assert!(r.truth_path_m > 1.0, "{r:?}");
    // σ coverage: the end error ÷ the VPE's σ there is the final error's components over σ,
    // and every sample of the outage counted, two axes each
    let (z, sigma) = (r.z_final.unwrap(), r.sigma_final_m.unwrap());
    assert!(sigma > 0.0 && sigma.is_finite(), "{r:?}");
    let radial = z[0].hypot(z[1]) * sigma;
    assert!((radial - r.final_m.unwrap()).abs() < 0.05, "{r:?}");
    assert!(r.cover.n >= 20 && r.cover.n % 2 == 0, "{:?}", r.cover);
    assert!(r.cover.within_1 <= r.cover.within_2 && r.cover.within_2 <= r.cover.n);
}

/// The excerpt's first 3.5 s, before the GNSS loss: a GNSS-healthy flight.
fn healthy_cut(dir: &Path) -> PathBuf {
    let out = dir.join("healthy.tlog");
    let mut buf = Vec::new();
    let mut t0 = None;
    for ev in TlogReader::open(fixture()).unwrap() {
        let r = ev.unwrap().record().clone();
        let t0 = *t0.get_or_insert(r.t_us);
        if r.t_us - t0 < 3_500_000 {
            encode_record(r.t_us, &r.frame.bytes, &mut buf);
        }
    }
    std::fs::write(&out, buf).unwrap();
    out
}

#[test]
fn a_healthy_flight_gets_the_simulated_outages_of_the_rule() {
    let dir = tempfile::tempdir().unwrap();
    let path = healthy_cut(dir.path());
    let (note, rs) = evaluate_flight(&cfg(), &tiny_rule(), "cut", &path).unwrap();
    let (a, b) = note.usable_fc_s.expect("airborne");
    assert!(b - a > 3.0 && b - a < 3.6, "{a} {b}");
    assert_eq!(rs.len(), 2, "{rs:?}");
    for (r, f) in rs.iter().zip([0.5, 0.8]) {
        assert_eq!(r.kind, OutageKind::Simulated);
        assert!((r.start_fc_s - (a + f * (b - a))).abs() < 1e-9, "{r:?}");
        assert!((r.log_s.1 - r.log_s.0 - 0.5).abs() < 0.05, "{r:?}");
        assert_eq!(r.ekf_m, None, "the EKF had GNSS: not a baseline");
        assert!(r.final_m.is_some_and(f64::is_finite), "{r:?}");
    }
    let rows = summarise(&rs);
    assert_eq!(rows.len(), 1);
    assert_eq!((rows[0].class.as_str(), rows[0].n), ("simulated 0.5 s", 2));
}

#[test]
fn the_command_prints_json() {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_quadposnet"))
        .args([
            "evaluate-outages",
            "--files-label",
            "bundled",
            "--margin-s",
            "0",
            "--json",
        ])
        .arg("--model")
        .arg(repo().join("models/sitl-corpus-mh-heading-s0.onnx"))
        .arg(fixture())
        .env("QUADPOSNET_CONFIG", repo().join("config/default.toml"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["summary"][0]["set"], "bundled");
    assert_eq!(v["summary"][0]["class"], "real");
    assert_eq!(v["summary"][0]["n"], 1);
    assert!(v["summary"][0]["ratio_ekf"]["median"].as_f64().unwrap() > 0.0);
    assert_eq!(
        v["rule"]["durations_s"],
        serde_json::json!([30.0, 60.0, 120.0])
    );
    assert_eq!(v["calibration"], "bias");
    let cover = &v["summary"][0]["cover_final"];
    assert_eq!(cover["n"], 2, "{cover}");
    assert!(v["outages"][0]["z_final"]
        .as_array()
        .is_some_and(|z| z.len() == 2));
}

/// Needs the SITL corpus (`out/corpus/` in the repo, or `$QPN_CORPUS_DIR`, see
/// data/sitl-corpus/README.md): skipped, saying so, without it.
#[test]
fn a_corpus_flight_at_speed_up_8_gets_fc_time_outages() {
    let dir = std::env::var_os("QPN_CORPUS_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| repo().join("out/corpus"));
    let path = dir.join("kin-h-A1-P12-v3-h150-clean-s27447.tlog");
    if !path.is_file() {
        eprintln!(
            "SKIPPED: needs the SITL corpus tlog {} (set QPN_CORPUS_DIR)",
            path.display()
        );
        return;
    }
    let (note, rs) = evaluate_flight(&cfg(), &OutageRule::default(), "test", &path).unwrap();
    let (a, b) = note.usable_fc_s.unwrap();
    // the manifest: airborne from FC 57.2 s, trajectory 60.3-204.7 s, landing until 231 s
    assert!(a > 60.0 && a < 75.0 && b > 200.0 && b < 230.0, "{a} {b}");
    assert!(rs.iter().all(|r| r.kind == OutageKind::Simulated));
    for d in [30.0, 60.0] {
        assert!(rs.iter().any(|r| r.duration_s == d), "{d}");
    }
    for r in &rs {
        // speed-up 8: D s of FC time are D/8 s of log time
        let log = r.log_s.1 - r.log_s.0;
        assert!(
            (log * 8.0 - r.duration_s).abs() < 0.05 * r.duration_s,
            "{r:?}"
        );
        assert!(r.final_m.is_some_and(f64::is_finite), "{r:?}");
    }
}
