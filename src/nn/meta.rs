//! The metadata sidecar that travels with every model (`<model>.toml` beside `<model>.onnx`).
//!
//! It is the contract between a trained network and the daemon: what goes in (window length,
//! sample rate, channel order and units, normalisation, which channels feed which ONNX input),
//! what comes out (components and frame), and where the model came from (dataset, split, commit,
//! metrics). `models/README.md` documents every field.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::ModelError;
use crate::dataset::window::CHANNELS;
use crate::engine::regressor::{OutputFrame, WindowSpec};

/// Metadata format tag; bumped on incompatible changes.
pub const FORMAT: &str = "quadposnet-model/1";
/// Lowest model sample rate a sidecar may declare, Hz.
pub const MIN_RATE_HZ: f64 = 1.0;
/// Highest model sample rate a sidecar may declare, Hz (autopilots stream IMU at ≤ 1 kHz).
pub const MAX_RATE_HZ: f64 = 10_000.0;
/// Longest window a sidecar may declare, samples (6 channels × 100 000 × f32 = 2.4 MB).
pub const MAX_WINDOW: usize = 100_000;
/// Largest |norm_mean| and norm_std a sidecar may declare (SI units: a ±16 g accelerometer
/// reads up to 157 m/s², a ±2000 °/s gyro 35 rad/s), so normalising never overflows f32.
pub const MAX_NORM: f32 = 1000.0;
/// Smallest norm_std a sidecar may declare.
pub const MIN_NORM_STD: f32 = 1e-6;
/// Most successive windows a context model may take (`context`, issue 17).
pub const MAX_CONTEXT: usize = 64;
/// Most IMUs a stacked model may take (`stack`, issue 17).
pub const MAX_STACK: usize = 16;

fn one() -> usize {
    1
}

fn is_one(v: &usize) -> bool {
    *v == 1
}

/// What the single ONNX output means.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OutputKind {
    /// `[1,3]`: change of position over the window, m, NED (the paper's target).
    DpNed,
    /// `[1,3]`: change of position, m, in the heading frame of the window start (level,
    /// x forward along yaw, y right, z down).
    DpHeading,
    /// `[1,2]`: QuadNet: distance along the heading at the window start (signed, m) and
    /// change of the down coordinate (m). Horizontal position follows eq. 5–6 of the paper.
    DistDown,
}

impl OutputKind {
    /// Number of output components.
    pub fn dim(self) -> usize {
        match self {
            OutputKind::DpNed | OutputKind::DpHeading => 3,
            OutputKind::DistDown => 2,
        }
    }
    /// The engine frame the regressor reports in.
    pub fn frame(self) -> OutputFrame {
        match self {
            OutputKind::DpNed => OutputFrame::Ned,
            OutputKind::DpHeading | OutputKind::DistDown => OutputFrame::Heading,
        }
    }
    /// Component names, for the sidecar.
    pub fn components(self) -> Vec<String> {
        let v: &[&str] = match self {
            OutputKind::DpNed => &["dn_m", "de_m", "dd_m"],
            OutputKind::DpHeading => &["dx_fwd_m", "dy_right_m", "dz_down_m"],
            OutputKind::DistDown => &["d_fwd_m", "dd_m"],
        };
        v.iter().map(|s| s.to_string()).collect()
    }
    /// Component names of the optional second output, the log-variance of each component
    /// (natural log of m²): `log_var_` + the component name + `2`, e.g. `log_var_dn_m2`.
    pub fn log_var_components(self) -> Vec<String> {
        self.components()
            .iter()
            .map(|c| format!("log_var_{c}2"))
            .collect()
    }
    /// Parses `ned`, `heading`, `dist_down`.
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "ned" | "dp_ned" => Some(OutputKind::DpNed),
            "heading" | "dp_heading" => Some(OutputKind::DpHeading),
            "dist_down" | "quadnet" => Some(OutputKind::DistDown),
            _ => None,
        }
    }
}

/// One ONNX input or output: its name, shape (batch 1) and, for inputs, the channels it takes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TensorSpec {
    /// Name in the ONNX graph.
    pub name: String,
    /// Shape at batch 1, e.g. `[1, 6, 120]` or `[1, 3]`.
    pub shape: Vec<usize>,
    /// Input: channel names from the canonical list, in tensor order. Output: component names.
    pub channels: Vec<String>,
}

/// How the model was trained (informative).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct TrainingInfo {
    pub epochs_run: usize,
    pub best_epoch: usize,
    pub max_epochs: usize,
    pub patience: usize,
    pub batch: usize,
    pub lr: f64,
    pub train_windows: usize,
    /// Stride of the training windows, samples (older sidecars: the model's stride).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fit_stride: Option<usize>,
    /// Wind removed from the training labels per trajectory (`name: north east m/s`), see
    /// `train::debias`.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub label_wind: Vec<String>,
    pub val_windows: usize,
    pub best_val_mse: f64,
    pub minutes: f64,
    pub params: usize,
    pub threads: usize,
    pub backend: String,
    /// Trained with the log-variance head (Gaussian NLL), exported as the second output.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub nll: bool,
    /// ln m² added per component to the head's bias so that the validation windows' mean
    /// normalised squared error is 1 (post-hoc calibration on validation, never on test).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub log_var_val_offset: Vec<f64>,
}

/// Test-set metrics measured after export, with tract on the ONNX file (informative).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct Metrics {
    /// Mean over test trajectories of the 3D position RMSE at window ends, m.
    pub test_rmse_m: f64,
    /// Per test trajectory, same order as `test_trajectories`.
    pub test_rmse_per_traj_m: Vec<f64>,
    pub test_trajectories: Vec<String>,
    /// burn forward vs tract on the same windows, max |difference|.
    pub parity_max_abs_diff: f64,
}

/// The sidecar.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelMeta {
    /// Must be [`FORMAT`].
    pub format: String,
    /// `sh`, `mh`, `quadnet`, or any name for a foreign model.
    pub arch: String,
    /// Dataset the model was trained on (`d2`, `d3`, `cf`, `tlog`, …).
    pub dataset: String,
    /// Which IMU of the dataset (e.g. `IMU_1`).
    pub imu: String,
    /// Samples per window.
    pub window: usize,
    /// Optional (issue 17, context models): the input is the last `context` successive
    /// windows, `context · window` samples ending at the end of the window whose Δp is
    /// predicted (default 1: the window alone; written only when > 1). Samples before the
    /// trajectory's start are the normalisation mean (0 after normalising).
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub context: usize,
    /// Optional (issue 17, stacked-channel models): the IMUs whose windows are stacked as
    /// input channels, in stacking order (e.g. `["IMU_1", "IMU_2", "IMU_3", "IMU_4"]`; 2..=
    /// [`MAX_STACK`]). Empty (the default, then not written): one IMU. With `S` IMUs the
    /// canonical window is the IMUs' canonical windows one after the other (`6·S × len`),
    /// `norm_mean`/`norm_std` hold `6·S` values in that order, and each input tensor holds
    /// its `channels` for every IMU, IMU-major (`[1, S·len(channels), len]`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub stack: Vec<String>,
    /// Training stride, samples.
    pub stride: usize,
    /// Sample rate, Hz.
    pub rate_hz: f64,
    /// Frame of the input channels; must be `body_frd`.
    pub input_frame: String,
    /// Canonical channel names and units, in the order `norm_mean`/`norm_std` use.
    pub channels: Vec<String>,
    /// Normalisation: tensor value = (SI value − mean) / std, per canonical channel.
    pub norm_mean: Vec<f32>,
    pub norm_std: Vec<f32>,
    /// What the output means.
    pub output: OutputKind,
    /// ONNX inputs, in graph order.
    pub inputs: Vec<TensorSpec>,
    /// ONNX outputs: the output, then optionally its log-variance (same shape, components
    /// [`OutputKind::log_var_components`]).
    pub outputs: Vec<TensorSpec>,
    #[serde(default)]
    pub seed: u64,
    #[serde(default)]
    pub split_file: String,
    #[serde(default)]
    pub split_sha256: String,
    #[serde(default)]
    pub git_commit: String,
    /// sha256 of the ONNX file; checked at load when not empty.
    #[serde(default)]
    pub onnx_sha256: String,
    #[serde(default)]
    pub training: Option<TrainingInfo>,
    #[serde(default)]
    pub metrics: Option<Metrics>,
}

/// The sidecar path of a model: `x.onnx` → `x.toml`.
pub fn sidecar_path(onnx: &Path) -> PathBuf {
    onnx.with_extension("toml")
}

impl ModelMeta {
    /// Reads and validates the sidecar of `onnx`.
    pub fn load_for(onnx: &Path) -> Result<Self, ModelError> {
        // the file the user named comes first: a missing model is not a missing sidecar
        if let Err(source) = std::fs::metadata(onnx) {
            return Err(ModelError::Io {
                path: onnx.to_path_buf(),
                source,
            });
        }
        let path = sidecar_path(onnx);
        let text = std::fs::read_to_string(&path).map_err(|source| match source.kind() {
            std::io::ErrorKind::NotFound => ModelError::Meta {
                path: path.clone(),
                msg: format!(
                    "missing: every model needs its metadata sidecar beside it ({} for {}; \
                     models/README.md, \"the ONNX contract\")",
                    path.display(),
                    onnx.display()
                ),
            },
            _ => ModelError::Io {
                path: path.clone(),
                source,
            },
        })?;
        Self::from_toml(&text, &path)
    }

    /// Parses and validates sidecar text; `path` names the file in errors.
    pub fn from_toml(text: &str, path: &Path) -> Result<Self, ModelError> {
        let m: ModelMeta = toml::from_str(text).map_err(|e| ModelError::Meta {
            path: path.to_path_buf(),
            msg: e.to_string(),
        })?;
        m.validate().map_err(|msg| ModelError::Meta {
            path: path.to_path_buf(),
            msg,
        })?;
        Ok(m)
    }

    /// Writes the sidecar of `onnx`.
    pub fn save_for(&self, onnx: &Path) -> Result<(), ModelError> {
        let path = sidecar_path(onnx);
        let text = toml::to_string(self).map_err(|e| ModelError::Meta {
            path: path.clone(),
            msg: e.to_string(),
        })?;
        std::fs::write(&path, text).map_err(|source| ModelError::Io { path, source })
    }

    /// Samples of each input tensor: `context · window`.
    pub fn input_len(&self) -> usize {
        self.context.saturating_mul(self.window)
    }

    /// IMUs per window: the `stack` length, 1 without it.
    pub fn imus(&self) -> usize {
        self.stack.len().max(1)
    }

    /// Channels of the canonical window: 6 per IMU.
    pub fn canonical_channels(&self) -> usize {
        6 * self.imus()
    }

    /// The window the engine must deliver.
    pub fn window_spec(&self) -> WindowSpec {
        WindowSpec {
            len: self.window,
            stride: self.stride,
            rate_hz: self.rate_hz,
        }
    }

    /// For each ONNX input, the indices into the canonical channel list, in tensor order.
    pub fn input_channel_indices(&self) -> Result<Vec<Vec<usize>>, String> {
        self.inputs
            .iter()
            .map(|i| {
                i.channels
                    .iter()
                    .map(|c| {
                        CHANNELS
                            .iter()
                            .position(|k| k == c)
                            .ok_or_else(|| format!("input {}: unknown channel {c:?}", i.name))
                    })
                    .collect()
            })
            .collect()
    }

    /// The fixed probe window every benchmark and profile feeds this model (and
    /// `scripts/bench_ort.py` rebuilds): channel c, sample k is `sin(0.37·k + c)` in normalised
    /// units, i.e. `mean + std · sin(…)` in SI units; canonical layout, 6 × `window` (6 ×
    /// `context · window` for a context model).
    pub fn probe_window(&self) -> Vec<f32> {
        let n = self.input_len();
        let mut x = vec![0f32; self.canonical_channels() * n];
        for (c, chan) in x.chunks_exact_mut(n).enumerate() {
            for (k, v) in chan.iter_mut().enumerate() {
                *v = self.norm_mean[c] + self.norm_std[c] * (0.37 * k as f32 + c as f32).sin();
            }
        }
        x
    }

    /// Checks the sidecar on its own (not against an ONNX file).
    pub fn validate(&self) -> Result<(), String> {
        if self.format != FORMAT {
            return Err(format!("format {:?}, expected {FORMAT:?}", self.format));
        }
        if !(self.rate_hz.is_finite() && (MIN_RATE_HZ..=MAX_RATE_HZ).contains(&self.rate_hz)) {
            return Err(format!(
                "rate_hz: {} is outside {MIN_RATE_HZ}..={MAX_RATE_HZ} Hz",
                self.rate_hz
            ));
        }
        if !(1..=MAX_WINDOW).contains(&self.window) {
            return Err(format!(
                "window: {} samples is outside 1..={MAX_WINDOW}",
                self.window
            ));
        }
        if !(1..=MAX_CONTEXT).contains(&self.context) || self.input_len() > MAX_WINDOW {
            return Err(format!(
                "context: {} windows is outside 1..={MAX_CONTEXT}, or context × window over \
                 {MAX_WINDOW} samples",
                self.context
            ));
        }
        if !(1..=self.window).contains(&self.stride) {
            return Err(format!(
                "stride: {} samples is outside 1..=window ({})",
                self.stride, self.window
            ));
        }
        if self.input_frame != "body_frd" {
            return Err(format!(
                "input_frame {:?}, expected \"body_frd\"",
                self.input_frame
            ));
        }
        let canon: Vec<String> = CHANNELS.iter().map(|s| s.to_string()).collect();
        if self.channels != canon {
            return Err(format!(
                "channels {:?}, expected {:?}",
                self.channels, canon
            ));
        }
        if self.stack.len() == 1 || self.stack.len() > MAX_STACK {
            return Err(format!(
                "stack: {} IMUs, expected 2..={MAX_STACK} (or no stack for one IMU)",
                self.stack.len()
            ));
        }
        let nc = self.canonical_channels();
        if self.norm_mean.len() != nc || self.norm_std.len() != nc {
            return Err(if self.stack.is_empty() {
                "norm_mean and norm_std need 6 values".into()
            } else {
                format!(
                    "norm_mean and norm_std need {nc} values (6 per stacked IMU, {} IMUs)",
                    self.imus()
                )
            });
        }
        if self
            .norm_mean
            .iter()
            .any(|m| !(-MAX_NORM..=MAX_NORM).contains(m))
            || self
                .norm_std
                .iter()
                .any(|s| !(MIN_NORM_STD..=MAX_NORM).contains(s))
        {
            return Err(format!(
                "norm_mean must lie within ±{MAX_NORM}, norm_std within {MIN_NORM_STD}..={MAX_NORM}"
            ));
        }
        if self.inputs.is_empty() {
            return Err("no inputs".into());
        }
        let idx = self.input_channel_indices()?;
        for (i, ch) in self.inputs.iter().zip(&idx) {
            let c = ch.len() * self.imus();
            if i.shape != [1, c, self.input_len()] {
                return Err(format!(
                    "input {}: shape {:?}, expected [1, {c}, {}] from its channels, window, \
                     context and stack",
                    i.name,
                    i.shape,
                    self.input_len()
                ));
            }
        }
        if !(1..=2).contains(&self.outputs.len()) {
            return Err(format!(
                "{} outputs, expected 1 (the output) or 2 (the output and its log-variance)",
                self.outputs.len()
            ));
        }
        for o in &self.outputs {
            if o.shape != [1, self.output.dim()] {
                return Err(format!(
                    "output {}: shape {:?}, expected [1, {}] for {:?}",
                    o.name,
                    o.shape,
                    self.output.dim(),
                    self.output
                ));
            }
        }
        if let Some(o) = self.outputs.get(1) {
            let want = self.output.log_var_components();
            if o.channels != want {
                return Err(format!(
                    "output 2 ({}): components {:?}, expected the log-variances {want:?}",
                    o.name, o.channels
                ));
            }
        }
        Ok(())
    }

    /// The model has the optional log-variance output.
    pub fn has_log_var(&self) -> bool {
        self.outputs.len() == 2
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SIDECAR: &str = include_str!("../../models/cf-sh-s0.toml");

    #[test]
    fn context_is_optional_and_sets_the_input_length() {
        let path = Path::new("m.toml");
        let plain = ModelMeta::from_toml(SIDECAR, path).unwrap();
        assert_eq!((plain.context, plain.input_len()), (1, plain.window));
        // written only when > 1, so the sidecars of one-window models are unchanged
        assert!(!toml::to_string(&plain).unwrap().contains("context"));
        let mut m = plain.clone();
        m.context = 4;
        // the inputs still declare one window: refused
        let e = m.validate().unwrap_err();
        assert!(e.contains("context"), "{e}");
        for i in &mut m.inputs {
            i.shape[2] = 4 * m.window;
        }
        m.validate().unwrap();
        assert_eq!(m.probe_window().len(), 6 * 4 * m.window);
        let back = ModelMeta::from_toml(&toml::to_string(&m).unwrap(), path).unwrap();
        assert_eq!(back, m);
        m.context = 0;
        assert!(m.validate().unwrap_err().contains("context"));
    }

    #[test]
    fn stack_is_optional_and_sets_the_channels_per_imu() {
        let path = Path::new("m.toml");
        let plain = ModelMeta::from_toml(SIDECAR, path).unwrap();
        assert!(plain.stack.is_empty());
        assert_eq!((plain.imus(), plain.canonical_channels()), (1, 6));
        // written only when set, so the sidecars of one-IMU models are unchanged
        assert!(!toml::to_string(&plain).unwrap().contains("stack"));
        let mut m = plain.clone();
        m.stack = (1..=4).map(|k| format!("IMU_{k}")).collect();
        // 6 normalisation values and one IMU's input channels: refused
        let e = m.validate().unwrap_err();
        assert!(e.contains("24 values"), "{e}");
        m.norm_mean = m.norm_mean.repeat(4);
        m.norm_std = m.norm_std.repeat(4);
        let e = m.validate().unwrap_err();
        assert!(e.contains("stack"), "{e}");
        for i in &mut m.inputs {
            i.shape[1] *= 4;
        }
        m.validate().unwrap();
        assert_eq!((m.imus(), m.canonical_channels()), (4, 24));
        assert_eq!(m.probe_window().len(), 24 * m.window);
        let back = ModelMeta::from_toml(&toml::to_string(&m).unwrap(), path).unwrap();
        assert_eq!(back, m);
        m.stack.truncate(1);
        assert!(m.validate().unwrap_err().contains("stack: 1 IMUs"));
    }

    #[test]
    fn absurd_normalisation_is_refused_so_the_probe_window_stays_finite() {
        let path = Path::new("m.toml");
        let ok = ModelMeta::from_toml(SIDECAR, path).unwrap();
        assert!(ok.probe_window().iter().all(|x| x.is_finite()));
        // accepted before: mean + std · sin(…) overflowed f32 to ∞ in the probe window
        for (key, value) in [
            ("norm_mean", "[3e38, 0.0, -9.8, 0.0, 0.0, 0.0]"),
            ("norm_std", "[3e38, 1.0, 1.0, 1.0, 1.0, 1.0]"),
            ("norm_std", "[1e-30, 1.0, 1.0, 1.0, 1.0, 1.0]"),
            ("norm_std", "[0.0, 1.0, 1.0, 1.0, 1.0, 1.0]"),
            ("norm_mean", "[nan, 0.0, -9.8, 0.0, 0.0, 0.0]"),
        ] {
            let text: String = SIDECAR
                .lines()
                .map(|l| {
                    if l.starts_with(&format!("{key} =")) {
                        format!("{key} = {value}\n")
                    } else {
                        format!("{l}\n")
                    }
                })
                .collect();
            let e = ModelMeta::from_toml(&text, path).unwrap_err().to_string();
            assert!(
                e.contains("m.toml") && e.contains(key),
                "{key} = {value}: {e}"
            );
        }
    }
}
