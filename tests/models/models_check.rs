//! `model check` and the tract regressor's startup checks against the sidecar contract, on a
//! committed model (`models/d2-sh-s0.onnx`, `models/d3-mh-s0.onnx`).

use std::path::{Path, PathBuf};

use quadposnet::engine::regressor::{ImuWindow, Regressor, RegressorError};
use quadposnet::nn::meta::ModelMeta;
use quadposnet::nn::{model_check, ModelError, TractRegressor};

fn model(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("models")
        .join(name)
}

/// Copies a committed model and its sidecar into a temp dir (without the .sha256 file).
fn copy(name: &str) -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let dst = dir.path().join(name);
    std::fs::copy(model(name), &dst).unwrap();
    std::fs::copy(
        model(name).with_extension("toml"),
        dst.with_extension("toml"),
    )
    .unwrap();
    (dir, dst)
}

#[test]
fn committed_models_pass_model_check() {
    for name in ["d2-sh-s0.onnx", "d3-mh-s0.onnx"] {
        let r = model_check(&model(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(r.params > 100_000, "{:?}", r.lines);
        assert!(
            r.lines.iter().any(|l| l.contains("matches")),
            "{:?}",
            r.lines
        );
        assert_eq!(r.hover_output.len(), 3);
    }
}

/// #16 item 2: a still, level IMU window must predict near-zero motion; the ArduPilot SITL
/// default does, the ANSFL D2/D3 models (trained on another IMU's biases) do not and are warned.
#[test]
fn a_hover_window_predicting_motion_is_warned_about() {
    // the default SITL model, and the one trained on closed-loop flights too (issue 11 item 5)
    for name in ["sitl-mh-heading-s0.onnx", "sitl-cl-mh-heading-s0.onnx"] {
        let sitl = model_check(&model(name)).unwrap();
        assert!(
            sitl.hover_speed_mps < 0.5,
            "{name}: {}",
            sitl.hover_speed_mps
        );
        assert!(sitl.warnings.is_empty(), "{name}: {:?}", sitl.warnings);
    }
    for name in ["d2-mh-s0.onnx", "d3-mh-s0.onnx"] {
        let r = model_check(&model(name)).unwrap();
        assert!(r.hover_speed_mps > 0.5, "{name}: {}", r.hover_speed_mps);
        assert!(
            r.warnings.iter().any(|w| w.contains("hovering vehicle")),
            "{name}: {:?}",
            r.warnings
        );
    }
}

#[test]
fn renamed_input_in_sidecar_is_a_clear_mismatch() {
    let (_d, f) = copy("d3-mh-s0.onnx");
    let mut m = ModelMeta::load_for(&f).unwrap();
    m.inputs[1].name = "gyro".into();
    m.save_for(&f).unwrap();
    let e = TractRegressor::load(&f).unwrap_err();
    assert!(matches!(e, ModelError::Mismatch { .. }), "{e:?}");
    let s = e.to_string();
    assert!(s.contains("\"gyro\"") && s.contains("input 1"), "{s}");
    assert!(model_check(&f).is_err());
}

#[test]
fn wrong_window_in_sidecar_is_a_mismatch() {
    let (_d, f) = copy("d2-sh-s0.onnx");
    let mut m = ModelMeta::load_for(&f).unwrap();
    m.window = 100;
    m.inputs[0].shape = vec![1, 6, 100];
    m.save_for(&f).unwrap();
    let e = TractRegressor::load(&f).unwrap_err();
    assert!(e.to_string().contains("dim 2 is 120"), "{e}");
}

#[test]
fn inconsistent_sidecar_is_rejected_before_loading() {
    let (_d, f) = copy("d2-sh-s0.onnx");
    let mut m = ModelMeta::load_for(&f).unwrap();
    m.norm_std[2] = 0.0;
    let text = toml::to_string(&m).unwrap();
    std::fs::write(f.with_extension("toml"), text).unwrap();
    let e = TractRegressor::load(&f).unwrap_err();
    assert!(matches!(e, ModelError::Meta { .. }), "{e:?}");
}

#[test]
fn tampered_onnx_fails_the_checksum_and_missing_sidecar_is_named() {
    let (_d, f) = copy("d2-sh-s0.onnx");
    let mut bytes = std::fs::read(&f).unwrap();
    let k = bytes.len() - 10;
    bytes[k] ^= 0x55;
    std::fs::write(&f, bytes).unwrap();
    assert!(matches!(
        TractRegressor::load(&f).unwrap_err(),
        ModelError::Checksum { .. }
    ));
    std::fs::remove_file(f.with_extension("toml")).unwrap();
    let e = model_check(&f).unwrap_err();
    assert!(e.to_string().contains("d2-sh-s0.toml"), "{e}");
}

#[test]
fn regressor_rejects_bad_windows() {
    let mut r = TractRegressor::load(&model("d2-sh-s0.onnx")).unwrap();
    assert_eq!(r.spec().len, 120);
    assert_eq!(r.spec().rate_hz, 120.0);
    let short = ImuWindow {
        acc_frd_mps2: vec![[0.0, 0.0, -9.81]; 100],
        gyro_frd_rps: vec![[0.0; 3]; 100],
    };
    assert_eq!(
        r.predict(&short).unwrap_err(),
        RegressorError::WrongLength {
            expected: 120,
            got: 100
        }
    );
    let mut nan = ImuWindow {
        acc_frd_mps2: vec![[0.0, 0.0, -9.81]; 120],
        gyro_frd_rps: vec![[0.0; 3]; 120],
    };
    nan.gyro_frd_rps[7][1] = f32::NAN;
    assert_eq!(r.predict(&nan).unwrap_err(), RegressorError::NonFinite);
    nan.gyro_frd_rps[7][1] = 0.0;
    let p = r.predict(&nan).unwrap();
    assert!(p.dp_m.iter().all(|v| v.is_finite()));
}

#[test]
fn non_finite_or_absurd_sidecar_values_are_rejected_naming_the_field_and_file() {
    // rate_hz = inf passed `model check` ("window 100 @ inf Hz") and hung `run`
    for (field, edit) in [
        (
            "rate_hz",
            (|m: &mut ModelMeta| m.rate_hz = f64::INFINITY) as fn(&mut ModelMeta),
        ),
        ("rate_hz", |m| m.rate_hz = 1e12),
        ("window", |m| m.window = 10_000_000_000),
        ("stride", |m| m.stride = m.window + 1),
    ] {
        let (_d, f) = copy("d2-sh-s0.onnx");
        let mut m = ModelMeta::load_for(&f).unwrap();
        edit(&mut m);
        m.save_for(&f).unwrap();
        let e = model_check(&f).unwrap_err().to_string();
        assert!(e.contains(field), "{field}: {e}");
        assert!(e.contains("d2-sh-s0.toml"), "{field}: {e}");
        assert!(TractRegressor::load(&f).is_err(), "{field}");
    }
}
