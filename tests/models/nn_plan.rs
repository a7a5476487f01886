//! `TractRegressor` plans its convolutions as lazy-im2col products (`nn::tract::PLAN_KNOBS`)
//! and refills its input tensors in place: its outputs must be bit-identical to the plan tract
//! builds by default from the same (LeakyRelu-fused) graph with fresh input tensors.

use std::path::{Path, PathBuf};

use quadposnet::nn::tract::{fuse_leaky_relu, plan_inputs, PLAN_KNOBS};
use quadposnet::nn::{ModelMeta, TractRegressor};
use tract_onnx::prelude::*;
use tract_onnx::tract_core::knobs::KnobScope;

fn models() -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("models");
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.extension().is_some_and(|x| x == "onnx")
                && p.file_stem()
                    .is_some_and(|s| s.to_string_lossy().ends_with("-s0"))
        })
        .collect();
    v.sort();
    v
}

/// The plan as `TractRegressor` builds it, with `knobs` (none: tract's defaults).
fn plan(path: &Path, meta: &ModelMeta, knobs: &[(&str, &str)]) -> Arc<TypedRunnableModel> {
    let mut proto = tract_onnx::onnx().proto_model_for_path(path).unwrap();
    fuse_leaky_relu(&mut proto);
    let mut model = tract_onnx::onnx().model_for_proto_model(&proto).unwrap();
    for (k, spec) in meta.inputs.iter().enumerate() {
        model = model
            .with_input_fact(k, f32::fact(spec.shape.clone()).into())
            .unwrap();
    }
    let scope = KnobScope::new(knobs.iter().copied()).unwrap();
    scope.enter(|| model.into_optimized().unwrap().into_runnable().unwrap())
}

/// Pseudo-random windows around the normalisation means, channel-major 6 × len (len =
/// `context · window`; 6·S channels for a model stacking S IMUs).
fn windows(meta: &ModelMeta, n: usize) -> Vec<Vec<f32>> {
    let mut seed: u64 = 7;
    (0..n)
        .map(|_| {
            // a context model's input spans its `context` windows
            let len = meta.input_len();
            let nc = meta.canonical_channels();
            let mut x = vec![0f32; nc * len];
            for c in 0..nc {
                for k in 0..len {
                    seed = seed
                        .wrapping_mul(6364136223846793005)
                        .wrapping_add(1442695040888963407);
                    let u = ((seed >> 33) as f32 / (1u64 << 31) as f32) * 2.0 - 1.0;
                    x[c * len + k] = meta.norm_mean[c] + meta.norm_std[c] * 1.5 * u;
                }
            }
            x
        })
        .collect()
}

#[test]
fn regressor_outputs_are_bit_identical_to_the_default_plan() {
    let files = models();
    assert!(!files.is_empty());
    for path in files {
        let meta = ModelMeta::load_for(&path).unwrap();
        let reference = plan(&path, &meta, &[]);
        let mut state = reference.spawn().unwrap();
        let mut reg = TractRegressor::load(&path).unwrap();
        for x in windows(&meta, 8) {
            let inputs = plan_inputs(&meta, &x).unwrap();
            let want: Vec<u32> = state.run(inputs).unwrap()[0]
                .to_plain_array_view::<f32>()
                .unwrap()
                .iter()
                .map(|v| v.to_bits())
                .collect();
            let got: Vec<u32> = reg
                .run_raw(&x)
                .unwrap()
                .iter()
                .map(|v| v.to_bits())
                .collect();
            assert_eq!(got, want, "{}", path.display());
        }
    }
}

#[test]
fn the_knobs_plan_convolutions_as_lazy_im2col() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/d3-mh-s0.onnx");
    let meta = ModelMeta::load_for(&path).unwrap();
    let ops = |p: &Arc<TypedRunnableModel>, name: &str| {
        p.model()
            .nodes()
            .iter()
            .filter(|n| n.op().name() == name)
            .count()
    };
    let (eager, lazy) = (plan(&path, &meta, &[]), plan(&path, &meta, PLAN_KNOBS));
    assert!(ops(&eager, "Im2col") > 0, "tract's default plan changed");
    assert_eq!(ops(&lazy, "Im2col"), 0);
    assert_eq!(
        ops(&lazy, "LazyIm2col"),
        ops(&eager, "LazyIm2col") + ops(&eager, "Im2col")
    );
}

#[test]
fn the_probe_window_normalises_to_the_documented_sines() {
    // what scripts/bench_ort.py feeds onnxruntime: normalised channel c, sample k = sin(0.37k + c)
    for path in models() {
        let meta = ModelMeta::load_for(&path).unwrap();
        let inputs = plan_inputs(&meta, &meta.probe_window()).unwrap();
        let idx = meta.input_channel_indices().unwrap();
        let n = meta.input_len();
        for (t, ch) in inputs.iter().zip(&idx) {
            let v = t.to_plain_array_view::<f32>().unwrap();
            let v = v.as_slice().unwrap();
            assert_eq!(v.len(), ch.len() * meta.imus() * n);
            // a stacked model's tensor holds `ch` of IMU 1, then of IMU 2, …: canonical
            // channel 6·imu + c
            let rows = (0..meta.imus()).flat_map(|i| ch.iter().map(move |&c| 6 * i + c));
            for (j, c) in rows.enumerate() {
                for k in 0..n {
                    let want = (0.37 * k as f32 + c as f32).sin();
                    let got = v[j * n + k];
                    assert!(
                        (got - want).abs() < 1e-4,
                        "{}: c{c} k{k}: {got} vs {want}",
                        path.display()
                    );
                }
            }
        }
    }
}
