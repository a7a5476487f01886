//! What the binary says and returns for a bad command line, file or address (#16 items 5 and
//! 7): the file the user named, TOML errors in their own shape, the exit status systemd and
//! scripts act on, and `check-config` saying which file it read.

use std::path::Path;
use std::process::{Command, Output};

fn qpn(args: &[&str], config: Option<&Path>) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_quadposnet"));
    c.env_remove("QUADPOSNET_CONFIG").env_remove("RUST_LOG");
    if let Some(cfg) = config {
        c.arg("--config").arg(cfg);
    }
    c.args(args).output().unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn a_missing_model_is_named_as_given_and_a_missing_sidecar_as_the_sidecar() {
    let dir = tempfile::tempdir().unwrap();
    let gone = dir.path().join("nope.onnx");
    let o = qpn(
        &["run", "--no-record", "--model", gone.to_str().unwrap()],
        None,
    );
    assert_eq!(o.status.code(), Some(78), "{o:?}");
    let e = stderr(&o);
    assert!(e.contains("nope.onnx") && !e.contains("nope.toml"), "{e}");
    // said once, not once per cause
    assert_eq!(e.matches("No such file").count(), 1, "{e}");
    // a model without its sidecar: the sidecar is what is missing, and the message says why
    let lone = dir.path().join("lone.onnx");
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    std::fs::copy(root.join("models/sitl-mh-heading-s0.onnx"), &lone).unwrap();
    let o = qpn(&["model", "check", lone.to_str().unwrap()], None);
    assert!(!o.status.success());
    let e = stderr(&o);
    assert!(e.contains("lone.toml") && e.contains("sidecar"), "{e}");
}

#[test]
fn a_toml_error_keeps_its_line_caret_and_expectation() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("bad.toml");
    std::fs::write(
        &cfg,
        "[link]\naddress = \"udpin:0.0.0.0:14550\"\n[mavlink\n",
    )
    .unwrap();
    let o = qpn(&["check-config"], Some(&cfg));
    assert_eq!(o.status.code(), Some(78), "{o:?}");
    let e = stderr(&o);
    assert!(e.contains("bad.toml"), "{e}");
    assert!(e.contains("line 3"), "{e}");
    assert!(e.lines().any(|l| l.contains("3 | [mavlink")), "{e}");
    assert!(e.lines().any(|l| l.trim_end().ends_with('^')), "{e}");
    assert!(!e.contains(" | |"), "flattened onto one line: {e}");
}

#[test]
fn check_config_says_which_file_it_read_and_still_prints_valid_toml() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("mine.toml");
    std::fs::write(&cfg, "[link]\naddress = \"tcpin:0.0.0.0:5761\"\n").unwrap();
    let o = qpn(&["check-config"], Some(&cfg));
    assert!(o.status.success(), "{o:?}");
    let out = String::from_utf8(o.stdout).unwrap();
    let first = out.lines().next().unwrap_or("");
    assert!(
        first.starts_with("# read: ") && first.contains("mine.toml"),
        "{first}"
    );
    let parsed: toml::Value = toml::from_str(&out).expect("check-config output is TOML");
    assert_eq!(
        parsed["link"]["address"].as_str(),
        Some("tcpin:0.0.0.0:5761")
    );
    let o = qpn(&["check-config"], None);
    let out = String::from_utf8(o.stdout).unwrap();
    if !Path::new("/etc/quadposnet/config.toml").exists() {
        assert!(out.starts_with("# read: no file"), "{out}");
    }
}

#[test]
fn usage_errors_are_64_and_fly_must_say_how() {
    // a bad command line, and `fly` without --dry-run or --live
    assert_eq!(qpn(&["bogus"], None).status.code(), Some(64));
    let o = qpn(&["fly"], None);
    assert_eq!(o.status.code(), Some(64), "{o:?}");
    assert!(stderr(&o).contains("--dry-run|--live"), "{}", stderr(&o));
    // help and version succeed
    assert_eq!(qpn(&["--help"], None).status.code(), Some(0));
    // flying with the trajectory disabled is refused, not silently a plain daemon
    for args in [&["fly", "--live"][..], &["run", "--fly", "--no-record"][..]] {
        let o = qpn(args, None);
        assert_eq!(o.status.code(), Some(78), "{args:?}: {o:?}");
        assert!(stderr(&o).contains("trajectory.enabled"), "{}", stderr(&o));
    }
    #[cfg(not(feature = "train"))]
    {
        let o = qpn(&["train", "--dataset", "tlog"], None);
        assert_eq!(o.status.code(), Some(64), "{o:?}");
        assert!(stderr(&o).contains("--features train"), "{}", stderr(&o));
    }
}

#[test]
fn fly_preset_applies_to_the_plan() {
    let dir = tempfile::tempdir().unwrap();
    let plan = |preset: Option<&str>| {
        let out = dir.path().join(preset.unwrap_or("configured"));
        let mut args = vec!["fly", "--dry-run", "--out", out.to_str().unwrap()];
        if let Some(p) = preset {
            args.extend(["--preset", p]);
        }
        let o = qpn(&args, None);
        assert!(o.status.success(), "{o:?}");
        String::from_utf8(o.stdout).unwrap()
    };
    let configured = plan(None);
    let d4 = plan(Some("d4"));
    assert_ne!(configured, d4, "the preset changed nothing");
    let o = qpn(&["fly", "--dry-run", "--preset", "d9"], None);
    assert_eq!(o.status.code(), Some(64), "{o:?}");
}

#[test]
fn link_addresses_get_the_message_the_docs_promise() {
    let o = qpn(&["check-config", "--link", "file:/tmp/flight.tlog"], None);
    assert_eq!(o.status.code(), Some(78));
    assert!(stderr(&o).contains("quadposnet replay"), "{}", stderr(&o));
    let o = qpn(
        &["check-config", "--link", "udpbcast:192.168.1.255:14550"],
        None,
    );
    assert!(stderr(&o).contains("not supported"), "{}", stderr(&o));
    for ok in ["tcpin:0.0.0.0:5761", "udpin:[::1]:14550", "/dev/ttyACM0"] {
        let o = qpn(&["check-config", "--link", ok], None);
        assert!(o.status.success(), "{ok}: {}", stderr(&o));
    }
    let o = qpn(&["check-config", "--link", "udpout:::1:14550"], None);
    assert!(stderr(&o).contains("brackets"), "{}", stderr(&o));
}

#[test]
fn an_ensemble_needs_its_first_model_and_members_of_one_contract() {
    let dir = tempfile::tempdir().unwrap();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let m = |n: &str| root.join("models").join(n).display().to_string();
    let cfg = dir.path().join("e.toml");
    std::fs::write(
        &cfg,
        format!("[model]\nensemble = [\"{}\"]\n", m("d3-mh-s1.onnx")),
    )
    .unwrap();
    let o = qpn(&["run", "--no-record"], Some(&cfg));
    assert_eq!(o.status.code(), Some(64), "{o:?}");
    assert!(stderr(&o).contains("needs [model] path"), "{}", stderr(&o));
    // a member with another window and rate is named
    std::fs::write(
        &cfg,
        format!(
            "[model]\npath = \"{}\"\nensemble = [\"{}\"]\n",
            m("d3-mh-s0.onnx"),
            m("cf-mh-s0.onnx")
        ),
    )
    .unwrap();
    let o = qpn(&["run", "--no-record"], Some(&cfg));
    assert_eq!(o.status.code(), Some(78), "{o:?}");
    let e = stderr(&o);
    assert!(
        e.contains("cf-mh-s0.onnx") && e.contains("ensemble member"),
        "{e}"
    );
}
