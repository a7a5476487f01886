//! Seed ensembles through the regressor seam: the mean of the members' answers, their spread
//! as the prediction's σ, and a clear refusal of a member with another contract.

use quadposnet::engine::regressor::{ImuWindow, Regressor};
use quadposnet::nn::ensemble::Ensemble;
use quadposnet::nn::TractRegressor;
use std::path::{Path, PathBuf};

fn model(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("models")
        .join(name)
}

/// A gently moving window of `len` samples (SI, body FRD).
fn window(len: usize) -> ImuWindow {
    ImuWindow {
        acc_frd_mps2: (0..len)
            .map(|i| {
                let t = i as f32 * 0.01;
                [
                    0.8 * (2.0 * t).sin(),
                    0.3 * t.cos(),
                    -9.81 + 0.2 * (3.0 * t).sin(),
                ]
            })
            .collect(),
        gyro_frd_rps: (0..len)
            .map(|i| [0.02 * (i as f32 * 0.05).sin(), 0.01, -0.03])
            .collect(),
    }
}

#[test]
fn an_ensemble_answers_the_mean_of_its_members_and_their_spread() {
    let names = ["d3-mh-s0.onnx", "d3-mh-s1.onnx", "d3-mh-s2.onnx"];
    let paths: Vec<PathBuf> = names.iter().map(|n| model(n)).collect();
    let mut e = Ensemble::load(&paths).unwrap();
    let len = e.spec().len;
    let w = window(len);
    let mut each = Vec::new();
    for p in &paths {
        let mut m = TractRegressor::load(p).unwrap();
        each.push(m.predict(&w).unwrap().dp_m);
    }
    let p = e.predict(&w).unwrap();
    let sd = p.sigma_m.expect("an ensemble reports its spread");
    for k in 0..3 {
        let mean = each.iter().map(|d| d[k]).sum::<f64>() / 3.0;
        let var = each.iter().map(|d| (d[k] - mean).powi(2)).sum::<f64>() / 3.0;
        assert!(
            (p.dp_m[k] - mean).abs() < 1e-9,
            "{k}: {:?} vs {each:?}",
            p.dp_m
        );
        assert!((sd[k] - var.sqrt()).abs() < 1e-9, "{k}: {sd:?}");
    }
    // the seeds do differ, so the spread is not zero
    assert!(sd.iter().any(|s| *s > 1e-4), "{sd:?}");
    // one member: its own answer, no σ of its own
    let mut one = Ensemble::load(&paths[..1]).unwrap();
    let q = one.predict(&w).unwrap();
    assert_eq!(q.dp_m, each[0]);
    assert!(q.sigma_m.is_none());
}

#[test]
fn a_member_with_another_contract_is_refused_by_name() {
    // a Crazyflie model: another window and rate than the DJI/Xsens one
    let paths = vec![model("d3-mh-s0.onnx"), model("cf-mh-s0.onnx")];
    let e = Ensemble::load(&paths).unwrap_err().to_string();
    assert!(
        e.contains("cf-mh-s0.onnx") && e.contains("ensemble member differs"),
        "{e}"
    );
    let missing = vec![model("d3-mh-s0.onnx"), model("nope.onnx")];
    let e = Ensemble::load(&missing).unwrap_err().to_string();
    assert!(e.contains("nope"), "{e}");
}
