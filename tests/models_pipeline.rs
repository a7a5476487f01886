//! The whole model pipeline on the bundled fixture, without `../shared`: load → window →
//! train a few steps with burn → export ONNX → load in tract → parity → `model check` →
//! evaluate. Needs `--features train`.
#![cfg(feature = "train")]

use std::path::{Path, PathBuf};

use quadposnet::dataset::ansfl::{self, ImuIndex};
use quadposnet::dataset::{crazyflie, Trajectory};
use quadposnet::engine::regressor::{ImuWindow, OutputFrame, Regressor};
use quadposnet::eval::{evaluate_regressor, Arch};
use quadposnet::nn::meta::OutputKind;
use quadposnet::nn::{model_check, TractRegressor};
use quadposnet::train::{train_on, Augment, BaseMeta, Hyper, LrSchedule};

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/models")
}

fn ansfl_fixture() -> (Trajectory, Trajectory) {
    let root = fixtures().join("mimu_qdr_outdoor");
    (
        ansfl::load(&root, "Horizontal/path_4", ImuIndex::default()).unwrap(),
        ansfl::load(&root, "Vertical/path_21", ImuIndex::default()).unwrap(),
    )
}

fn base(window: usize, stride: usize, rate_hz: f64) -> BaseMeta {
    BaseMeta {
        dataset: "fixture".into(),
        imu: "IMU_1".into(),
        window,
        stride,
        rate_hz,
        seed: 7,
        split_file: "tests/data/models (fixture)".into(),
        split_sha256: String::new(),
    }
}

fn hyper() -> Hyper {
    Hyper {
        max_epochs: 3,
        patience: 3,
        batch: 8,
        lr: 1e-3,
        progress: false,
        fit_stride: None,
        nll: false,
        lr_schedule: LrSchedule::Constant,
        augment: Augment::default(),
        context: 1,
    }
}

fn run(arch: Arch, output: OutputKind) {
    let (fit, val) = ansfl_fixture();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join(format!("fx-{}.onnx", arch.as_str()));
    let r = train_on(
        arch,
        output,
        &base(120, 60, 120.0),
        &hyper(),
        std::slice::from_ref(&fit),
        std::slice::from_ref(&val),
        std::slice::from_ref(&fit),
        &out,
    )
    .unwrap();
    let m = r.meta.metrics.clone().unwrap();
    assert!(
        m.parity_max_abs_diff < 1e-4,
        "burn vs tract differ by {}",
        m.parity_max_abs_diff
    );
    assert!(m.test_rmse_m.is_finite());
    let t = r.meta.training.clone().unwrap();
    assert!(t.epochs_run >= 1 && t.params > 10_000);
    // The written files satisfy the contract.
    let rep = model_check(&out).unwrap();
    assert!(rep.params > 10_000, "{:?}", rep.lines);
    assert!(out.with_extension("onnx.sha256").exists());
    // The engine seam gives the same answer as the raw run.
    let mut reg = TractRegressor::load(&out).unwrap();
    assert_eq!(reg.spec().len, 120);
    let w = ImuWindow {
        acc_frd_mps2: fit.acc_frd_mps2[..120].to_vec(),
        gyro_frd_rps: fit.gyro_frd_rps[..120].to_vec(),
    };
    let p = reg.predict(&w).unwrap();
    let raw = reg
        .run_raw(&quadposnet::nn::tract::window_to_channels(&w))
        .unwrap();
    assert_eq!(p.dp_m[0], raw[0] as f64);
    let expected_frame = if output == OutputKind::DpNed && arch != Arch::QuadNet {
        OutputFrame::Ned
    } else {
        OutputFrame::Heading
    };
    assert_eq!(reg.output_frame(), expected_frame);
    // Re-evaluating reproduces the recorded metric exactly (deterministic inference).
    let res = evaluate_regressor(&mut reg, std::slice::from_ref(&fit)).unwrap();
    assert!((res[0].rmse_m - m.test_rmse_m).abs() < 1e-9);
}

#[test]
fn sh_pipeline_on_fixture() {
    run(Arch::Sh, OutputKind::DpNed);
}

#[test]
fn mh_pipeline_on_fixture_two_inputs_in_order() {
    // Parity with acc and gyro fed to separate inputs also proves their order.
    run(Arch::Mh, OutputKind::DpNed);
}

#[test]
fn quadnet_pipeline_on_fixture() {
    run(Arch::QuadNet, OutputKind::DpNed);
}

#[test]
fn heading_frame_sh_on_crazyflie_fixture() {
    let t = crazyflie::load(
        &fixtures().join("nanobench_crazyflie"),
        "B2_circle_fast_rep1",
    )
    .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("fx-cf.onnx");
    let r = train_on(
        Arch::Sh,
        OutputKind::DpHeading,
        &base(100, 50, 100.0),
        &hyper(),
        std::slice::from_ref(&t),
        std::slice::from_ref(&t),
        std::slice::from_ref(&t),
        &out,
    )
    .unwrap();
    assert_eq!(r.meta.output, OutputKind::DpHeading);
    assert!(r.meta.metrics.unwrap().parity_max_abs_diff < 1e-4);
    let reg = TractRegressor::load(&out).unwrap();
    assert_eq!(reg.output_frame(), OutputFrame::Heading);
}

#[test]
fn dist_down_output_is_refused_for_quadposnet() {
    let (fit, val) = ansfl_fixture();
    let dir = tempfile::tempdir().unwrap();
    let e = train_on(
        Arch::Sh,
        OutputKind::DistDown,
        &base(120, 60, 120.0),
        &hyper(),
        std::slice::from_ref(&fit),
        std::slice::from_ref(&val),
        std::slice::from_ref(&fit),
        &dir.path().join("x.onnx"),
    )
    .unwrap_err();
    assert!(e.to_string().contains("QuadNet"), "{e}");
}

/// A small heading-frame MH on the fixture (fitted on `fit`, validated on `val`, tested on
/// `fit`), exported to `out`.
fn train_mh_heading(
    h: &Hyper,
    fit: &Trajectory,
    val: &Trajectory,
    out: &Path,
) -> quadposnet::train::TrainReport {
    train_on(
        Arch::Mh,
        OutputKind::DpHeading,
        &base(120, 60, 120.0),
        h,
        std::slice::from_ref(fit),
        std::slice::from_ref(val),
        std::slice::from_ref(fit),
        out,
    )
    .unwrap()
}

/// The learned-uncertainty head: the export carries the log-variance as a second output,
/// tract matches burn on both (the parity of `train_on` covers every output value), `model
/// check` reports it, and the engine seam fills `sigma_m` from it. The same network without
/// the head loads as before and gives no σ.
#[test]
fn nll_head_is_the_optional_second_output_and_fills_sigma() {
    let (fit, val) = ansfl_fixture();
    let dir = tempfile::tempdir().unwrap();
    let train = |nll: bool, name: &str| {
        let out = dir.path().join(name);
        let r = train_mh_heading(&Hyper { nll, ..hyper() }, &fit, &val, &out);
        (out, r)
    };
    let (with, rw) = train(true, "fx-nll.onnx");
    let (without, ro) = train(false, "fx-plain.onnx");
    assert_eq!(rw.meta.outputs.len(), 2, "{:?}", rw.meta.outputs);
    assert_eq!(
        rw.meta.outputs[1].channels,
        [
            "log_var_dx_fwd_m2",
            "log_var_dy_right_m2",
            "log_var_dz_down_m2"
        ]
    );
    assert_eq!(ro.meta.outputs.len(), 1);
    let t = rw.meta.training.clone().unwrap();
    assert!(t.nll && t.log_var_val_offset.len() == 3, "{t:?}");
    let parity = rw.meta.metrics.clone().unwrap().parity_max_abs_diff;
    assert!(
        parity < 1e-4,
        "burn vs tract (both outputs) differ by {parity}"
    );
    let rep = model_check(&with).unwrap();
    assert!(
        rep.lines
            .iter()
            .any(|l| l.contains("log-variance output") && l.contains("present")),
        "{:?}",
        rep.lines
    );
    assert!(
        rep.lines.iter().any(|l| l.contains("→ σ")),
        "{:?}",
        rep.lines
    );
    let rep = model_check(&without).unwrap();
    assert!(
        rep.lines
            .iter()
            .any(|l| l.contains("no log-variance output")),
        "{:?}",
        rep.lines
    );
    let w = ImuWindow {
        acc_frd_mps2: val.acc_frd_mps2[240..360].to_vec(),
        gyro_frd_rps: val.gyro_frd_rps[240..360].to_vec(),
    };
    let mut a = TractRegressor::load(&with).unwrap();
    let mut b = TractRegressor::load(&without).unwrap();
    let (pa, pb) = (a.predict(&w).unwrap(), b.predict(&w).unwrap());
    let s = pa.sigma_m.expect("the head model carries its own σ");
    assert!(s.iter().all(|v| v.is_finite() && *v > 0.0), "{s:?}");
    let (_, lv) = a
        .run_raw_both(&quadposnet::nn::tract::window_to_channels(&w))
        .unwrap();
    let lv = lv.unwrap();
    assert!((s[0] - (0.5 * lv[0] as f64).exp()).abs() < 1e-9);
    assert_eq!(pb.sigma_m, None, "a model without the output has no σ");
    assert!(pb.dp_m.iter().all(|v| v.is_finite()));
    // a seed ensemble of head models: σ² = mean own σ² + spread² (here two identical members)
    let mut e = quadposnet::nn::ensemble::Ensemble::load(&[with.clone(), with]).unwrap();
    let pe = e.predict(&w).unwrap();
    for (se, sk) in pe.sigma_m.unwrap().iter().zip(s) {
        assert!((se - sk).abs() < 1e-9);
    }
}

/// Issue 17's recipe options: the cosine learning-rate decay and the misalignment/bias
/// augmentation train, export and pass parity like the plain recipe, and they change the
/// weights (same seed, so the same initialisation and batch order as the plain run).
#[test]
fn cosine_schedule_and_augmentation_train_and_export() {
    let (fit, val) = ansfl_fixture();
    let dir = tempfile::tempdir().unwrap();
    let train = |h: Hyper, name: &str| {
        let out = dir.path().join(name);
        let r = train_mh_heading(&h, &fit, &val, &out);
        assert!(r.meta.metrics.as_ref().unwrap().parity_max_abs_diff < 1e-4);
        model_check(&out).unwrap();
        r
    };
    let plain = train(hyper(), "fx-plain.onnx");
    let both = Hyper {
        lr_schedule: LrSchedule::Cosine,
        augment: Augment {
            rot_deg: 1.0,
            acc_bias_mps2: 0.25,
            gyro_bias_dps: 1.0,
        },
        ..hyper()
    };
    assert_eq!(
        both.recipe(),
        "lr schedule cosine, augment rot 1° acc bias 0.25 m/s² gyro bias 1°/s"
    );
    assert_eq!(hyper().recipe(), "");
    let r = train(both, "fx-cos-aug.onnx");
    assert_ne!(r.meta.onnx_sha256, plain.meta.onnx_sha256);
    // the validation windows are never augmented: the sidecar's count is the plain one
    assert_eq!(
        r.meta.training.unwrap().val_windows,
        plain.meta.training.unwrap().val_windows
    );
}

/// Issue 17's context model: MH over K successive windows. It trains, exports with inputs of
/// K·n samples (recorded as `context` in the sidecar), matches burn in tract, passes `model
/// check`, is evaluated over the same windows as the plain model (re-evaluation reproduces
/// the recorded metric), its output depends on the earlier windows, a one-window input is
/// refused, and the daemon engine refuses the model.
#[test]
fn context_model_trains_exports_and_runs_only_in_eval() {
    let (fit, val) = ansfl_fixture();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("fx-ctx.onnx");
    let k = 3;
    let r = train_mh_heading(
        &Hyper {
            context: k,
            ..hyper()
        },
        &fit,
        &val,
        &out,
    );
    assert_eq!(hyper().recipe(), "");
    assert_eq!(
        Hyper {
            context: k,
            ..hyper()
        }
        .recipe(),
        "context 3 windows"
    );
    let m = r.meta.metrics.clone().unwrap();
    assert!(m.parity_max_abs_diff < 1e-4, "{}", m.parity_max_abs_diff);
    assert_eq!(
        (r.meta.window, r.meta.context, r.meta.input_len()),
        (120, 3, 360)
    );
    assert_eq!(r.meta.inputs.len(), 2);
    assert!(r.meta.inputs.iter().all(|i| i.shape == [1, 3, 360]));
    let text = std::fs::read_to_string(out.with_extension("toml")).unwrap();
    assert!(text.contains("context = 3"), "{text}");
    let rep = model_check(&out).unwrap();
    assert!(
        rep.lines
            .iter()
            .any(|l| l.contains("context: 3 successive windows")),
        "{:?}",
        rep.lines
    );
    let mut reg = TractRegressor::load(&out).unwrap();
    // the same number of windows and the same recorded RMSE as when it was trained
    let res = evaluate_regressor(&mut reg, std::slice::from_ref(&fit)).unwrap();
    assert!((res[0].rmse_m - m.test_rmse_m).abs() < 1e-9);
    let windows = quadposnet::dataset::make_windows(&[&fit], 120, 120).count();
    assert_eq!(res[0].pred_ned_m.len(), windows + 1);
    // the earlier windows matter: change the first of the three, the output changes
    let w = quadposnet::dataset::make_windows(&[&fit], 120, 120);
    let pad = [0f32; 6];
    let c = quadposnet::dataset::window::with_context(&[&fit], &w, k, &pad);
    let x = c.input(5).to_vec();
    let mut y = x.clone();
    for c in 0..6 {
        for v in &mut y[c * 360..c * 360 + 120] {
            *v += 0.5;
        }
    }
    assert_ne!(reg.run_raw(&x).unwrap(), reg.run_raw(&y).unwrap());
    // one window alone is the wrong length
    let e = reg.run_raw(w.input(5)).unwrap_err();
    assert!(e.to_string().contains("360"), "{e}");
    // the engine feeds one window: refused at load and by predict
    let e = TractRegressor::load(&out)
        .unwrap()
        .for_engine()
        .unwrap_err()
        .to_string();
    assert!(e.contains("context"), "{e}");
    let iw = ImuWindow {
        acc_frd_mps2: fit.acc_frd_mps2[..120].to_vec(),
        gyro_frd_rps: fit.gyro_frd_rps[..120].to_vec(),
    };
    assert!(reg.predict(&iw).is_err());
    // a plain model passes for_engine
    let plain = dir.path().join("fx-plain1.onnx");
    train_mh_heading(&hyper(), &fit, &val, &plain);
    TractRegressor::load(&plain).unwrap().for_engine().unwrap();
    // context is for MH only
    let e = train_on(
        Arch::Sh,
        OutputKind::DpHeading,
        &base(120, 60, 120.0),
        &Hyper {
            context: 2,
            ..hyper()
        },
        std::slice::from_ref(&fit),
        std::slice::from_ref(&val),
        std::slice::from_ref(&fit),
        &dir.path().join("sh-ctx.onnx"),
    )
    .unwrap_err();
    assert!(e.to_string().contains("MH"), "{e}");
}

/// Issue 17's stacked-channel fusion: MH with the windows of several IMUs of one run as input
/// channels (here the fixture run's two DOTs; the real models stack four). It trains, exports
/// with `3·S` channels per head (recorded as `stack` in the sidecar, 6·S normalisation
/// values), matches burn in tract (the parity covers the IMU-major → head-major reordering),
/// passes `model check`, re-evaluation on the stacked run reproduces the recorded metric, the
/// second IMU's channels matter, a run with too few IMUs is refused by `eval`, and the daemon
/// engine refuses the model at load.
#[test]
fn stacked_model_trains_exports_and_runs_only_in_eval() {
    use quadposnet::dataset::window::make_stacked_windows;
    use quadposnet::eval::evaluate_members;
    use quadposnet::train::{train_on_sessions, Sessions};
    let root = fixtures().join("mimu_qdr_outdoor");
    let run =
        vec![ansfl::load_stacked(&root, "Horizontal/path_4", &[ImuIndex(1), ImuIndex(2)]).unwrap()];
    let stack = vec!["IMU_1".to_string(), "IMU_2".to_string()];
    let s = Sessions::new(&run, stack.clone());
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("fx-stack.onnx");
    let r = train_on_sessions(
        Arch::Mh,
        OutputKind::DpHeading,
        &base(120, 60, 120.0),
        &hyper(),
        &s,
        &s,
        &s,
        &out,
    )
    .unwrap();
    let m = r.meta.metrics.clone().unwrap();
    assert!(m.parity_max_abs_diff < 1e-4, "{}", m.parity_max_abs_diff);
    assert_eq!(r.meta.stack, stack);
    assert_eq!((r.meta.imus(), r.meta.canonical_channels()), (2, 12));
    assert_eq!(r.meta.norm_mean.len(), 12);
    // each IMU's own statistics: the two DOTs differ
    assert_ne!(r.meta.norm_mean[..6], r.meta.norm_mean[6..]);
    assert_eq!(r.meta.inputs.len(), 2);
    assert!(r.meta.inputs.iter().all(|i| i.shape == [1, 6, 120]));
    assert_eq!(r.meta.inputs[0].channels[0], "acc_x_mps2");
    let text = std::fs::read_to_string(out.with_extension("toml")).unwrap();
    assert!(text.contains("stack = [\"IMU_1\", \"IMU_2\"]"), "{text}");
    let rep = model_check(&out).unwrap();
    assert!(
        rep.lines.iter().any(|l| l.contains("stack: 2 IMUs")),
        "{:?}",
        rep.lines
    );
    let mut reg = TractRegressor::load(&out).unwrap();
    let refs: Vec<&Trajectory> = run[0].iter().collect();
    let res = evaluate_members(std::slice::from_mut(&mut reg), &refs).unwrap();
    assert!((res.rmse_m - m.test_rmse_m).abs() < 1e-9);
    let windows = quadposnet::dataset::make_windows(&[&run[0][0]], 120, 120).count();
    assert_eq!(res.pred_ned_m.len(), windows + 1);
    // the second IMU's channels matter: perturb them, the output changes; one IMU's window
    // alone is the wrong length
    let w = make_stacked_windows(&refs, 120, 120);
    let x = w.input(3).to_vec();
    let mut y = x.clone();
    for v in &mut y[6 * 120..] {
        *v += 0.5;
    }
    assert_ne!(reg.run_raw(&x).unwrap(), reg.run_raw(&y).unwrap());
    assert!(reg.run_raw(&x[..6 * 120]).is_err());
    // a run recorded by one IMU cannot feed it
    let e = evaluate_members(std::slice::from_mut(&mut reg), &refs[..1])
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("stacks 2 IMUs") && e.contains("Horizontal/path_4"),
        "{e}"
    );
    // the engine feeds one IMU: refused at load and by predict
    let e = TractRegressor::load(&out)
        .unwrap()
        .for_engine()
        .unwrap_err()
        .to_string();
    assert!(e.contains("stacked-channel model"), "{e}");
    assert!(e.contains("fx-stack.toml"), "{e}");
    let iw = ImuWindow {
        acc_frd_mps2: run[0][0].acc_frd_mps2[..120].to_vec(),
        gyro_frd_rps: run[0][0].gyro_frd_rps[..120].to_vec(),
    };
    assert!(reg.predict(&iw).is_err());
    // stacking is for MH only
    let e = train_on_sessions(
        Arch::Sh,
        OutputKind::DpHeading,
        &base(120, 60, 120.0),
        &hyper(),
        &s,
        &s,
        &s,
        &dir.path().join("sh-stack.onnx"),
    )
    .unwrap_err();
    assert!(e.to_string().contains("MH"), "{e}");
}
