//! `model check FILE.onnx`: validates any ONNX model against the contract in `models/README.md`.
//!
//! The contract: a sidecar `FILE.toml` that passes [`ModelMeta::validate`]; an ONNX file whose
//! sha256 matches the sidecar (when recorded); real inputs and the single output named and
//! shaped as the sidecar says; tract can load and optimise it at batch 1; and it gives finite
//! outputs of the declared size on a hover window and on a moving window.

use std::path::Path;

use tract_onnx::prelude::Framework;

use super::meta::ModelMeta;
use super::tract::{proto_io, TractRegressor};
use super::{sha256_hex, ModelError};
use crate::engine::regressor::{ImuWindow, Regressor};

/// What `model check` found.
#[derive(Debug, Clone, PartialEq)]
pub struct CheckReport {
    /// Human-readable lines, one per fact checked.
    pub lines: Vec<String>,
    /// Number of float parameters stored in the graph's initializers.
    pub params: usize,
    /// Output on the hover window.
    pub hover_output: Vec<f32>,
    /// Horizontal speed the model predicts on the hover window, m/s.
    pub hover_speed_mps: f64,
    /// What an operator should know before flying the model (not contract violations).
    pub warnings: Vec<String>,
}

/// A hover window predicting more horizontal speed than this is warned about, m/s.
pub const HOVER_SPEED_WARN_MPS: f64 = 0.5;

/// Validates `onnx` and its sidecar; any contract violation is an error.
pub fn model_check(onnx: &Path) -> Result<CheckReport, ModelError> {
    let meta = ModelMeta::load_for(onnx)?;
    let mut lines = vec![format!(
        "sidecar {}: ok (format {}, arch {}, dataset {}, window {} @ {} Hz, output {:?})",
        super::meta::sidecar_path(onnx).display(),
        meta.format,
        meta.arch,
        meta.dataset,
        meta.window,
        meta.rate_hz,
        meta.output
    )];
    let bytes = std::fs::read(onnx).map_err(|source| ModelError::Io {
        path: onnx.to_path_buf(),
        source,
    })?;
    let sha = sha256_hex(&bytes);
    let sha_file = onnx.with_extension("onnx.sha256");
    if let Ok(text) = std::fs::read_to_string(&sha_file) {
        let recorded = text.split_whitespace().next().unwrap_or("").to_string();
        if recorded != sha {
            return Err(ModelError::Checksum {
                path: onnx.to_path_buf(),
                actual: sha,
                recorded,
            });
        }
        lines.push(format!("sha256 {sha}: matches {}", sha_file.display()));
    } else if meta.onnx_sha256.is_empty() {
        lines.push(format!("sha256 {sha}: none recorded (not checked)"));
    }
    let proto = tract_onnx::onnx()
        .proto_model_for_read(&mut bytes.as_slice())
        .map_err(|e| ModelError::Tract {
            path: onnx.to_path_buf(),
            msg: format!("{e:#}"),
        })?;
    super::guard::check_declared_sizes(&proto).map_err(|msg| ModelError::TooLarge {
        path: onnx.to_path_buf(),
        msg,
    })?;
    let params: usize = proto
        .graph
        .as_ref()
        .map(|g| {
            g.initializer
                .iter()
                .map(|t| t.dims.iter().product::<i64>().max(0) as usize)
                .sum()
        })
        .unwrap_or(0);
    let opsets: Vec<String> = proto
        .opset_import
        .iter()
        .map(|o| {
            format!(
                "{}:{}",
                if o.domain.is_empty() {
                    "ai.onnx"
                } else {
                    &o.domain
                },
                o.version
            )
        })
        .collect();
    let (ins, outs) = proto_io(&proto);
    lines.push(format!(
        "onnx: producer {:?}, opsets {opsets:?}, {params} parameters, inputs {ins:?}, outputs {outs:?}",
        proto.producer_name
    ));
    let mut reg = TractRegressor::load_with_meta(onnx, meta.clone())?;
    lines.push("tract: loaded and optimised at batch 1; IO matches the sidecar".to_string());
    lines.push(match meta.outputs.get(1) {
        Some(o) => format!(
            "uncertainty: log-variance output {:?} {:?} present: predictions carry the model's own σ",
            o.name, o.channels
        ),
        None => "uncertainty: no log-variance output (optional): predictions carry no σ".into(),
    });
    if meta.context > 1 {
        lines.push(format!(
            "context: {} successive windows per input ({} samples); {}",
            meta.context,
            meta.input_len(),
            super::tract::CONTEXT_NOT_IN_ENGINE
        ));
    }
    if meta.imus() > 1 {
        lines.push(format!(
            "stack: {} IMUs per window ({}; {} canonical channels); {}",
            meta.imus(),
            meta.stack.join(", "),
            meta.canonical_channels(),
            super::tract::STACK_NOT_IN_ENGINE
        ));
    }
    // a context model's probe windows span its whole input
    let n = meta.input_len();
    let hover = ImuWindow {
        acc_frd_mps2: vec![[0.0, 0.0, -9.81]; n],
        gyro_frd_rps: vec![[0.0; 3]; n],
    };
    let moving = ImuWindow {
        acc_frd_mps2: (0..n)
            .map(|k| {
                let t = k as f32 / meta.rate_hz as f32;
                [
                    -2.0 + (6.0 * t).sin(),
                    0.5 * (3.0 * t).cos(),
                    -9.81 + (9.0 * t).sin(),
                ]
            })
            .collect(),
        gyro_frd_rps: (0..n)
            .map(|k| {
                let t = k as f32 / meta.rate_hz as f32;
                [0.2 * (5.0 * t).sin(), 0.3 * (4.0 * t).cos(), 0.05]
            })
            .collect(),
    };
    let mut outs_v = Vec::new();
    let mut warnings = Vec::new();
    let mut hover_speed_mps = 0.0;
    for (label, w) in [("hover", &hover), ("moving", &moving)] {
        // a stacked model gets the same window from each of its IMUs
        let x = super::tract::window_to_channels(w).repeat(meta.imus());
        let (raw, log_var) = reg.run_raw_both(&x).map_err(|e| ModelError::Tract {
            path: onnx.to_path_buf(),
            msg: format!("{label} window: {e}"),
        })?;
        let p = if meta.context > 1 || meta.imus() > 1 {
            let mut p = TractRegressor::to_prediction(meta.output, &raw);
            p.sigma_m = log_var
                .as_ref()
                .map(|lv| TractRegressor::sigma_from_log_var(meta.output, lv));
            p
        } else {
            reg.predict(w).map_err(|e| ModelError::Tract {
                path: onnx.to_path_buf(),
                msg: format!("{label} window: {e}"),
            })?
        };
        lines.push(format!(
            "{label} window: output {raw:?} → dp {:?} m in {:?} frame",
            p.dp_m,
            reg.output_frame()
        ));
        if let (Some(lv), Some(s)) = (&log_var, p.sigma_m) {
            lines.push(format!(
                "{label} window: log-variance {lv:?} → σ {:?} m",
                s.map(|v| (v * 1000.0).round() / 1000.0)
            ));
        }
        if label == "hover" {
            let window_s = meta.window as f64 / meta.rate_hz;
            hover_speed_mps = p.dp_m[0].hypot(p.dp_m[1]) / window_s;
            lines.push(format!(
                "hover window: {hover_speed_mps:.2} m/s of horizontal motion predicted \
                 (a still, level IMU; {window_s:.2} s window)"
            ));
            if hover_speed_mps > HOVER_SPEED_WARN_MPS {
                warnings.push(format!(
                    "a still, level IMU window predicts {hover_speed_mps:.1} m/s of horizontal \
                     motion (over {HOVER_SPEED_WARN_MPS} m/s): this model will drift on a \
                     hovering vehicle unless its IMU has the biases it was trained with \
                     (dataset {}, IMU {})",
                    meta.dataset, meta.imu
                ));
            }
        }
        outs_v.push(raw);
    }
    if outs_v[0] == outs_v[1] {
        warnings.push("identical output for hover and moving windows".to_string());
    }
    Ok(CheckReport {
        lines,
        params,
        hover_output: outs_v.swap_remove(0),
        hover_speed_mps,
        warnings,
    })
}
