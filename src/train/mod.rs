//! Training the networks with burn (CPU backend), exporting them to ONNX with burn-onnx, and
//! writing the metadata sidecar and sha256 beside each model. Behind the cargo feature `train`.
//!
//! The loop follows §III-B and §IV of the paper: Adam, lr 1e-3, MSE, batch 64. A validation
//! set carved from the training trajectories (named in the split file) drives early stopping;
//! the best-validation weights are exported. Seeds fix weight initialisation and batch order.
//! Beyond the paper (issue 17, off by default): a cosine learning-rate decay ([`schedule`])
//! and a misalignment/bias augmentation of the training windows ([`augment`]), and context
//! longer than one window (MH over `K` successive windows, [`nets::CtxMhNet`]), and
//! stacked-channel fusion of a run's IMUs (`--imu stack`: the four DOTs' windows side by side
//! as 24 input channels, [`nets::MhNet::stacked`]).

pub mod augment;
pub mod cli;
pub mod debias;
pub mod nets;
pub mod schedule;

use std::path::{Path, PathBuf};
use std::time::Instant;

use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::{Device, Tensor, TensorData};
use burn_onnx::export::OnnxExporter;

use crate::dataset::ansfl::{ImuIndex, STACK_IMUS};
use crate::dataset::split::{load_stacked_sessions, load_trajectories, SplitFile};
use crate::dataset::window::{make_stacked_windows, ned_to_heading, with_context, CHANNELS};
use crate::dataset::{make_windows, DatasetError, DatasetId, Trajectory, Windows};
use crate::eval::{evaluate_members, Arch};
use crate::nn::meta::{Metrics, ModelMeta, OutputKind, TensorSpec, TrainingInfo, FORMAT};
use crate::nn::tract::proto_io;
use crate::nn::{sha256_hex, ModelError, TractRegressor};
pub use augment::Augment;
use nets::{CtxMhNet, MhNet, PosNet, QuadNet, ShNet};
pub use schedule::LrSchedule;

/// Why training failed.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error("onnx export: {0}")]
    Export(String),
    #[error("{0}")]
    Invalid(String),
}

/// Arguments of [`train`] (clap-free; see [`cli::TrainCli`]).
#[derive(Debug, Clone)]
pub struct TrainArgs {
    pub dataset: DatasetId,
    pub arch: Arch,
    pub seed: u64,
    /// Output ONNX path; the sidecar and `.onnx.sha256` go beside it.
    pub out: PathBuf,
    /// The `shared/data` folder.
    pub data_root: PathBuf,
    /// The split file (normally `models/split.toml`).
    pub split_file: PathBuf,
    pub imu: ImuIndex,
    /// ANSFL: train and validate on every IMU each run has (`IMU_1` and, where recorded,
    /// `IMU_2..4`, pooled as separate trajectories) instead of `imu` alone; the sidecar's
    /// `imu` is then `IMU_1-4`. Test metrics stay on `IMU_1`.
    pub all_imus: bool,
    /// ANSFL, MH (issue 17): stack the four DOTs of each run as input channels (24 per
    /// window, `IMU_1..4` in order; [`ansfl::load_stacked`](crate::dataset::ansfl::load_stacked)
    /// refuses a run without one of them) for training, validation and the test metrics; the
    /// sidecar's `stack` names them.
    pub stack: bool,
    /// Output of SH/MH (`DpNed` as in the paper, or `DpHeading`); QuadNet is always `DistDown`.
    pub output: OutputKind,
    pub hyper: Hyper,
}

/// Optimisation settings.
#[derive(Debug, Clone)]
pub struct Hyper {
    pub max_epochs: usize,
    pub patience: usize,
    pub batch: usize,
    pub lr: f64,
    /// Show an indicatif progress bar.
    pub progress: bool,
    /// Stride between training windows, samples (None: the model's own stride). A smaller
    /// stride gives more, overlapping training windows; the model still runs at its stride.
    pub fit_stride: Option<usize>,
    /// Add the log-variance head (Gaussian NLL on detached features and mean, so the Δp fit
    /// is the MSE fit), recalibrate it on the validation windows, and export it as the
    /// optional second ONNX output.
    pub nll: bool,
    /// Learning-rate schedule over the optimiser steps (default constant, as the paper).
    pub lr_schedule: LrSchedule,
    /// Augmentation of the training windows (default off), see [`augment`].
    pub augment: Augment,
    /// Successive windows the network sees (MH only; default 1, the window alone): the
    /// last window's Δp is predicted from it and the `context − 1` windows before it.
    pub context: usize,
}

impl Default for Hyper {
    fn default() -> Self {
        Hyper {
            max_epochs: 60,
            patience: 10,
            batch: 64,
            lr: 1e-3,
            progress: true,
            fit_stride: None,
            nll: false,
            lr_schedule: LrSchedule::Constant,
            augment: Augment::default(),
            context: 1,
        }
    }
}

impl Hyper {
    /// The recipe beyond the paper's, for the train summary line (empty for the plain one).
    pub fn recipe(&self) -> String {
        let mut v = Vec::new();
        if self.lr_schedule != LrSchedule::Constant {
            v.push(format!("lr schedule {}", self.lr_schedule.as_str()));
        }
        if self.augment.is_on() {
            v.push(format!("augment {}", self.augment.describe()));
        }
        if self.context > 1 {
            v.push(format!("context {} windows", self.context));
        }
        v.join(", ")
    }
}

/// What [`train`] produced.
#[derive(Debug, Clone)]
pub struct TrainReport {
    pub onnx: PathBuf,
    pub meta: ModelMeta,
}

/// Trains one model on a dataset of the split file and writes ONNX + sidecar + sha256.
pub fn train(args: &TrainArgs) -> Result<TrainReport, TrainError> {
    let sf = SplitFile::load(&args.split_file)?;
    let split = sf.get(args.dataset).clone();
    let load = |names: &[String]| {
        load_trajectories(&args.data_root, args.dataset, &split, names, args.imu)
    };
    let load_pooled = |names: &[String]| -> Result<Vec<Trajectory>, DatasetError> {
        if !args.all_imus || !matches!(args.dataset, DatasetId::D2 | DatasetId::D3) {
            return load(names);
        }
        let mut v = Vec::new();
        for n in names {
            for k in 1..=4u8 {
                let imu = ImuIndex(k);
                let f = args
                    .data_root
                    .join(&split.root)
                    .join(n)
                    .join(format!("{}.csv", imu.file_stem()));
                if k == 1 || f.is_file() {
                    v.extend(load_trajectories(
                        &args.data_root,
                        args.dataset,
                        &split,
                        std::slice::from_ref(n),
                        imu,
                    )?);
                }
            }
        }
        Ok(v)
    };
    let split_bytes = std::fs::read(&args.split_file).map_err(|source| DatasetError::Io {
        path: args.split_file.clone(),
        source,
    })?;
    let stack: Vec<String> = if args.stack {
        STACK_IMUS.iter().map(|i| i.file_stem()).collect()
    } else {
        Vec::new()
    };
    let base = BaseMeta {
        dataset: args.dataset.as_str().to_string(),
        imu: if args.all_imus {
            "IMU_1-4".to_string()
        } else if args.stack {
            stack.join("+")
        } else {
            args.imu.file_stem()
        },
        window: split.window,
        stride: split.stride,
        rate_hz: split.rate_hz,
        seed: args.seed,
        split_file: args.split_file.display().to_string(),
        split_sha256: sha256_hex(&split_bytes),
    };
    if args.stack {
        if args.all_imus {
            return Err(TrainError::Invalid(
                "--imu is either all or stack, not both".into(),
            ));
        }
        let sessions = |names: &[String]| {
            load_stacked_sessions(&args.data_root, args.dataset, &split, names, &STACK_IMUS)
        };
        let (fit, val, test) = (
            sessions(&split.fit())?,
            sessions(&split.val)?,
            sessions(&split.test)?,
        );
        return train_on_sessions(
            args.arch,
            args.output,
            &base,
            &args.hyper,
            &Sessions::new(&fit, stack.clone()),
            &Sessions::new(&val, stack.clone()),
            &Sessions::new(&test, stack),
            &args.out,
        );
    }
    let fit = load_pooled(&split.fit())?;
    let val = load_pooled(&split.val)?;
    let test = load(&split.test)?;
    train_on(
        args.arch,
        args.output,
        &base,
        &args.hyper,
        &fit,
        &val,
        &test,
        &args.out,
    )
}

/// Runs for [`train_on_sessions`]: each run as one trajectory per IMU (one for a plain model,
/// the stacked IMUs in order for a stacked one, [`crate::dataset::ansfl::load_stacked`]).
#[derive(Debug, Clone)]
pub struct Sessions<'a> {
    pub runs: Vec<Vec<&'a Trajectory>>,
    /// The stacked IMUs' names (the sidecar's `stack`); empty for one IMU.
    pub stack: Vec<String>,
}

impl<'a> Sessions<'a> {
    /// Runs recorded by the IMUs `stack` (each run's trajectories in that order).
    pub fn new(runs: &'a [Vec<Trajectory>], stack: Vec<String>) -> Self {
        Sessions {
            runs: runs.iter().map(|r| r.iter().collect()).collect(),
            stack,
        }
    }
    /// One IMU per run.
    pub fn single(t: &'a [Trajectory]) -> Self {
        Sessions {
            runs: t.iter().map(|t| vec![t]).collect(),
            stack: Vec::new(),
        }
    }
    fn imus(&self) -> usize {
        self.stack.len().max(1)
    }
    /// Each run's reference (first) trajectory.
    fn firsts(&self) -> Vec<&'a Trajectory> {
        self.runs
            .iter()
            .filter_map(|r| r.first().copied())
            .collect()
    }
    /// Windows of every run (stacked when there are several IMUs).
    fn windows(&self, len: usize, stride: usize) -> Result<Windows, TrainError> {
        if self.imus() == 1 {
            return Ok(make_windows(&self.firsts(), len, stride));
        }
        let mut w = Windows {
            len,
            imus: self.imus(),
            ..Default::default()
        };
        for r in &self.runs {
            if r.len() != self.imus() {
                return Err(TrainError::Invalid(format!(
                    "run {} has {} IMUs, the stack has {} ({})",
                    r.first().map_or("?", |t| t.name.as_str()),
                    r.len(),
                    self.imus(),
                    self.stack.join(", ")
                )));
            }
            w.extend(make_stacked_windows(r, len, stride));
        }
        Ok(w)
    }
}

/// Provenance fields of the sidecar that come from the data, not from training.
#[derive(Debug, Clone)]
pub struct BaseMeta {
    pub dataset: String,
    pub imu: String,
    pub window: usize,
    pub stride: usize,
    pub rate_hz: f64,
    pub seed: u64,
    pub split_file: String,
    pub split_sha256: String,
}

/// Training targets for the chosen output kind, row-major `count × dim`.
pub fn targets(w: &Windows, kind: OutputKind) -> Vec<f32> {
    let mut y = Vec::with_capacity(w.count() * kind.dim());
    for (dp, &yaw) in w.dp_ned_m.iter().zip(&w.yaw0_rad) {
        let p = [dp[0] as f64, dp[1] as f64, dp[2] as f64];
        match kind {
            OutputKind::DpNed => y.extend(dp),
            OutputKind::DpHeading => y.extend(ned_to_heading(p, yaw).map(|v| v as f32)),
            OutputKind::DistDown => {
                let h = ned_to_heading(p, yaw);
                y.extend([h[0] as f32, h[2] as f32]);
            }
        }
    }
    y
}

/// Per-channel mean and standard deviation over all samples of all windows (6 values per
/// stacked IMU, in the windows' channel order).
pub fn channel_stats(w: &Windows) -> (Vec<f32>, Vec<f32>) {
    let nc = w.channels();
    let mut mean = vec![0f32; nc];
    let mut std = vec![1f32; nc];
    let n = w.len;
    for c in 0..nc {
        let (mut s, mut s2, mut k) = (0f64, 0f64, 0f64);
        for i in 0..w.count() {
            for v in &w.x[(i * nc + c) * n..(i * nc + c + 1) * n] {
                s += *v as f64;
                s2 += (*v as f64) * (*v as f64);
                k += 1.0;
            }
        }
        if k > 0.0 {
            let m = s / k;
            mean[c] = m as f32;
            std[c] = ((s2 / k - m * m).max(0.0).sqrt()).max(1e-3) as f32;
        }
    }
    (mean, std)
}

fn normalise(w: &Windows, mean: &[f32], std: &[f32]) -> Vec<f32> {
    let n = w.len;
    let nc = w.channels();
    w.x.iter()
        .enumerate()
        .map(|(i, v)| {
            let c = (i / n) % nc;
            (v - mean[c]) / std[c]
        })
        .collect()
}

/// Stacked windows (`6·imus` channels per window, IMU-major: IMU `j`'s six canonical channels
/// at `6j..6j + 6`) reordered for the MH network: the accelerometer channels of every IMU
/// (IMU 1 x, y, z, IMU 2 x, y, z, …), then the gyroscope channels likewise — exactly the
/// rows of the `acc` and `gyro` ONNX inputs the tract side builds from the canonical window.
pub fn mh_layout(x: &[f32], imus: usize, len: usize) -> Vec<f32> {
    let m = 6 * imus * len;
    let mut out = Vec::with_capacity(x.len());
    for w in x.chunks_exact(m) {
        for group in [0..3, 3..6] {
            for j in 0..imus {
                for c in group.clone() {
                    let r = 6 * j + c;
                    out.extend_from_slice(&w[r * len..(r + 1) * len]);
                }
            }
        }
    }
    out
}

/// SplitMix64: a tiny deterministic generator for batch order.
#[derive(Debug, Clone)]
pub struct SplitMix64(pub u64);

impl SplitMix64 {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    pub fn shuffle<T>(&mut self, v: &mut [T]) {
        for i in (1..v.len()).rev() {
            let j = (self.next_u64() % (i as u64 + 1)) as usize;
            v.swap(i, j);
        }
    }
}

struct Data {
    x: Vec<f32>,
    y: Vec<f32>,
    count: usize,
    len: usize,
    /// Channels per window (6; 6 per IMU when stacked, in [`mh_layout`] order).
    channels: usize,
    dim: usize,
    /// The normalisation `x` went through (the augmentation works on physical units).
    mean: [f32; 6],
    std: [f32; 6],
}

impl Data {
    fn batch(&self, idx: &[usize], device: &Device) -> (Tensor<3>, Tensor<2>) {
        self.batch_aug(idx, device, None)
    }

    /// A batch, each window augmented with a fresh draw when `aug` is given.
    fn batch_aug(
        &self,
        idx: &[usize],
        device: &Device,
        aug: Option<(&Augment, &mut augment::Normal)>,
    ) -> (Tensor<3>, Tensor<2>) {
        let m = self.channels * self.len;
        let mut xb = Vec::with_capacity(idx.len() * m);
        let mut yb = Vec::with_capacity(idx.len() * self.dim);
        let mut aug = aug;
        for &i in idx {
            let from = xb.len();
            xb.extend_from_slice(&self.x[i * m..(i + 1) * m]);
            if let Some((a, rng)) = aug.as_mut() {
                a.apply(&mut xb[from..], self.len, &self.mean, &self.std, rng);
            }
            yb.extend_from_slice(&self.y[i * self.dim..(i + 1) * self.dim]);
        }
        (
            Tensor::from_data(
                TensorData::new(xb, [idx.len(), self.channels, self.len]),
                device,
            ),
            Tensor::from_data(TensorData::new(yb, [idx.len(), self.dim]), device),
        )
    }
}

/// Log-variances are clamped to ±this in the NLL loss (ln m²; e^±12 spans 2.5 mm to 400 m σ).
pub const LOG_VAR_CLAMP: f64 = 12.0;

/// Per-component scale of the log-variance head on `d`: `ln mean(e² / σ²)`. Added to the
/// head's bias it makes the mean normalised squared error 1 on these windows.
fn log_var_offset<M: PosNet>(model: &M, d: &Data, device: &Device) -> Vec<f64> {
    let idx: Vec<usize> = (0..d.count).collect();
    let mut sum = vec![0f64; d.dim];
    for chunk in idx.chunks(256) {
        let (x, y) = d.batch(chunk, device);
        let (mu, lv) = model.forward6_both(x, false);
        let Some(lv) = lv else {
            return vec![0.0; d.dim];
        };
        let z = (mu - y).powi_scalar(2) * lv.clamp(-LOG_VAR_CLAMP, LOG_VAR_CLAMP).neg().exp();
        let v = z
            .sum_dim(0)
            .into_data()
            .try_to_vec::<f32>()
            .unwrap_or_default();
        for (s, x) in sum.iter_mut().zip(v) {
            *s += x as f64;
        }
    }
    sum.iter()
        .map(|s| (s / d.count.max(1) as f64).max(1e-12).ln())
        .collect()
}

/// Adds `offset` (per component, ln m²) to the log-variance head's bias.
fn shift_log_var<M: PosNet>(model: &mut M, offset: &[f64], device: &Device) {
    if let Some(l) = model.fc_mut().log_var.as_mut() {
        let add = Tensor::<1>::from_data(
            TensorData::new(
                offset.iter().map(|v| *v as f32).collect::<Vec<_>>(),
                [offset.len()],
            ),
            device,
        );
        l.bias = l.bias.take().map(|b| b.map(|t| t + add));
    }
}

fn mse<M: PosNet>(model: &M, d: &Data, device: &Device) -> f64 {
    let idx: Vec<usize> = (0..d.count).collect();
    let mut sum = 0.0;
    for chunk in idx.chunks(256) {
        let (x, y) = d.batch(chunk, device);
        let e = (model.forward6(x) - y).powi_scalar(2).sum();
        sum += e.into_scalar::<f32>() as f64;
    }
    sum / (d.count * d.dim).max(1) as f64
}

struct Fitted<M> {
    model: M,
    info: TrainingInfo,
}

fn fit<M: PosNet>(
    mut model: M,
    fit_d: &Data,
    val_d: &Data,
    hyper: &Hyper,
    seed: u64,
    label: &str,
) -> Result<Fitted<M>, TrainError> {
    let t0 = Instant::now();
    let ad = Device::flex().autodiff();
    let plain = Device::flex();
    let params = model.num_params();
    let mut optim = AdamConfig::new().init();
    let mut rng = SplitMix64(seed ^ 0x5155_4144_504f_534e);
    // its own stream, so that the batch order of a seed is the same with and without it
    let mut aug_rng = augment::Normal::new(seed ^ 0x4155_474d_454e_5421);
    let mut order: Vec<usize> = (0..fit_d.count).collect();
    let batches = fit_d.count.div_ceil(hyper.batch);
    let total_steps = hyper.max_epochs * batches;
    let mut step = 0usize;
    let pb = if hyper.progress {
        let pb = indicatif::ProgressBar::new((hyper.max_epochs * batches) as u64);
        pb.set_style(
            indicatif::ProgressStyle::with_template(
                "{prefix} [{elapsed_precise}] {bar:30} {pos}/{len} {msg}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        pb.set_prefix(label.to_string());
        pb
    } else {
        indicatif::ProgressBar::hidden()
    };
    let mut best = (f64::INFINITY, 0usize, model.valid());
    let mut epochs_run = 0;
    for epoch in 1..=hyper.max_epochs {
        epochs_run = epoch;
        rng.shuffle(&mut order);
        let mut run_loss = 0.0;
        for (b, chunk) in order.chunks(hyper.batch).enumerate() {
            let aug = hyper
                .augment
                .is_on()
                .then_some((&hyper.augment, &mut aug_rng));
            let (x, y) = fit_d.batch_aug(chunk, &ad, aug);
            let (mu, lv) = model.forward6_both(x, true);
            let mut loss = (mu.clone() - y.clone()).powi_scalar(2).mean();
            if let Some(lv) = lv {
                // Gaussian NLL of the (detached) residual: ½ (ln σ² + e² / σ²)
                let lv = lv.clamp(-LOG_VAR_CLAMP, LOG_VAR_CLAMP);
                let e2 = (mu.detach() - y).powi_scalar(2);
                loss = loss + (lv.clone() + e2 * lv.neg().exp()).mean().mul_scalar(0.5);
            }
            let grads = GradientsParams::from_grads(loss.backward(), &model);
            let lr = hyper.lr_schedule.lr_at(hyper.lr, step, total_steps);
            step += 1;
            model = optim.step(lr, model, grads);
            if b % 8 == 0 || b + 1 == batches {
                run_loss = loss.into_scalar::<f32>() as f64;
            }
            pb.inc(1);
            pb.set_message(format!(
                "epoch {epoch} loss {run_loss:.4} best val {:.4}",
                best.0
            ));
        }
        let v = mse(&model.valid(), val_d, &plain);
        if !v.is_finite() {
            return Err(TrainError::Invalid(format!(
                "validation loss is {v} at epoch {epoch}"
            )));
        }
        if v < best.0 {
            best = (v, epoch, model.valid());
        }
        pb.set_message(format!(
            "epoch {epoch} loss {run_loss:.4} val {v:.4} best {:.4}",
            best.0
        ));
        if epoch - best.1 >= hyper.patience {
            break;
        }
    }
    pb.finish_and_clear();
    let mut best_model = best.2;
    let log_var_offset_v = if hyper.nll {
        let off = log_var_offset(&best_model, val_d, &plain);
        shift_log_var(&mut best_model, &off, &plain);
        off
    } else {
        Vec::new()
    };
    let info = TrainingInfo {
        epochs_run,
        best_epoch: best.1,
        max_epochs: hyper.max_epochs,
        patience: hyper.patience,
        batch: hyper.batch,
        lr: hyper.lr,
        train_windows: fit_d.count,
        fit_stride: hyper.fit_stride,
        label_wind: Vec::new(),
        val_windows: val_d.count,
        best_val_mse: best.0,
        minutes: t0.elapsed().as_secs_f64() / 60.0,
        params,
        threads: std::thread::available_parallelism().map_or(1, |n| n.get()),
        backend: "burn 0.22.1 flex (CPU)".into(),
        nll: hyper.nll,
        log_var_val_offset: log_var_offset_v,
    };
    Ok(Fitted {
        model: best_model,
        info,
    })
}

/// The commit this binary was built from (build.rs; `-dirty` with uncommitted changes).
fn git_commit() -> String {
    env!("QUADPOSNET_GIT_COMMIT").to_string()
}

/// Trains on given trajectories and writes the model to `out` (used by [`train`] and by the
/// fixture tests).
#[allow(clippy::too_many_arguments)]
pub fn train_on(
    arch: Arch,
    output: OutputKind,
    base: &BaseMeta,
    hyper: &Hyper,
    fit_t: &[Trajectory],
    val_t: &[Trajectory],
    test_t: &[Trajectory],
    out: &Path,
) -> Result<TrainReport, TrainError> {
    train_on_sessions(
        arch,
        output,
        base,
        hyper,
        &Sessions::single(fit_t),
        &Sessions::single(val_t),
        &Sessions::single(test_t),
        out,
    )
}

/// [`train_on`] for runs given as [`Sessions`]: with several IMUs per run their windows are
/// stacked as input channels (MH only; the sidecar's `stack` names them).
#[allow(clippy::too_many_arguments)]
pub fn train_on_sessions(
    arch: Arch,
    output: OutputKind,
    base: &BaseMeta,
    hyper: &Hyper,
    fit_s: &Sessions,
    val_s: &Sessions,
    test_s: &Sessions,
    out: &Path,
) -> Result<TrainReport, TrainError> {
    let output = if arch == Arch::QuadNet {
        OutputKind::DistDown
    } else if output == OutputKind::DistDown {
        return Err(TrainError::Invalid(
            "dist_down output is for QuadNet only".into(),
        ));
    } else {
        output
    };
    let imus = fit_s.imus();
    if val_s.stack != fit_s.stack || test_s.stack != fit_s.stack {
        return Err(TrainError::Invalid(
            "training, validation and test runs must stack the same IMUs".into(),
        ));
    }
    if imus > 1 && arch != Arch::Mh {
        return Err(TrainError::Invalid(
            "stacked IMUs (--imu stack) are for the MH network only".into(),
        ));
    }
    if imus > 1 && (hyper.context > 1 || hyper.augment.is_on()) {
        return Err(TrainError::Invalid(
            "stacked IMUs (--imu stack) go with neither --context nor --augment-*".into(),
        ));
    }
    let (fit_t, val_t) = (fit_s.firsts(), val_s.firsts());
    let fit_stride = hyper.fit_stride.unwrap_or(base.stride).max(1);
    let wf = fit_s.windows(base.window, fit_stride)?;
    let wv = val_s.windows(base.window, base.stride)?;
    if wf.count() == 0 || wv.count() == 0 {
        return Err(TrainError::Invalid(format!(
            "{} training and {} validation windows: need at least one of each",
            wf.count(),
            wv.count()
        )));
    }
    let (mean, std) = channel_stats(&wf);
    // context models: each window with the windows before it (padded with the mean)
    let context = hyper.context.max(1);
    if context > 1 && arch != Arch::Mh {
        return Err(TrainError::Invalid(format!(
            "--context {context} is for the MH network only"
        )));
    }
    let pad: [f32; 6] = std::array::from_fn(|c| mean[c]);
    let (wf, wv) = if context > 1 {
        (
            with_context(&fit_t, &wf, context, &pad),
            with_context(&val_t, &wv, context, &pad),
        )
    } else {
        (wf, wv)
    };
    // canonical channels per window: 6 per IMU
    let nc = wf.channels();
    let mk = |w: &Windows| Data {
        x: if imus > 1 {
            mh_layout(&normalise(w, &mean, &std), imus, w.len)
        } else {
            normalise(w, &mean, &std)
        },
        y: targets(w, output),
        count: w.count(),
        len: w.len,
        channels: nc,
        dim: output.dim(),
        mean: pad,
        std: std::array::from_fn(|c| std[c]),
    };
    let (fd, vd) = (mk(&wf), mk(&wv));
    let ad = Device::flex().autodiff();
    ad.seed(base.seed);
    let label = format!("{}-{}-s{}", base.dataset, arch.as_str(), base.seed);
    let n = base.window;
    // samples per input tensor
    let len = context * n;
    let one = |c: usize| Tensor::<3>::zeros([1, c, len], &Device::flex());
    if let Some(dir) = out.parent() {
        std::fs::create_dir_all(dir).map_err(|source| ModelError::Io {
            path: dir.to_path_buf(),
            source,
        })?;
    }
    // Train, export, and keep a burn forward for the parity check.
    let nll = hyper.nll;
    let export_err = |e| TrainError::Export(format!("{e:?}"));
    let (onnx, info, burn_fwd): (Vec<u8>, TrainingInfo, BurnForward) = match arch {
        Arch::Sh => {
            let mut net = ShNet::new(n, output.dim(), &ad);
            if nll {
                net.fc.add_log_var(&ad);
            }
            let f = fit(net, &fd, &vd, hyper, base.seed, &label)?;
            let onnx = if nll {
                OnnxExporter::new().export(&f.model, one(6), |m: &ShNet, x| m.forward_nll(x))
            } else {
                OnnxExporter::new().export(&f.model, one(6), |m: &ShNet, x| m.forward(x))
            }
            .map_err(export_err)?;
            let m = f.model;
            (
                onnx.into_bytes(),
                f.info,
                Box::new(move |x| burn_run(&m, x, 6, n)),
            )
        }
        Arch::Mh if context > 1 => {
            let mut net = CtxMhNet::new(n, context, output.dim(), &ad);
            if nll {
                net.fc.add_log_var(&ad);
            }
            let f = fit(net, &fd, &vd, hyper, base.seed, &label)?;
            let onnx = if nll {
                OnnxExporter::new().export(&f.model, (one(3), one(3)), |m: &CtxMhNet, x| {
                    m.forward_pair_nll(x)
                })
            } else {
                OnnxExporter::new().export(&f.model, (one(3), one(3)), |m: &CtxMhNet, x| {
                    m.forward_pair(x)
                })
            }
            .map_err(export_err)?;
            let m = f.model;
            (
                onnx.into_bytes(),
                f.info,
                Box::new(move |x| burn_run(&m, x, 6, len)),
            )
        }
        Arch::Mh => {
            // 3 channels per head and IMU
            let c = 3 * imus;
            let mut net = MhNet::stacked(n, imus, output.dim(), &ad);
            if nll {
                net.fc.add_log_var(&ad);
            }
            let f = fit(net, &fd, &vd, hyper, base.seed, &label)?;
            let onnx = if nll {
                OnnxExporter::new().export(&f.model, (one(c), one(c)), |m: &MhNet, x| {
                    m.forward_pair_nll(x)
                })
            } else {
                OnnxExporter::new()
                    .export(&f.model, (one(c), one(c)), |m: &MhNet, x| m.forward_pair(x))
            }
            .map_err(export_err)?;
            let m = f.model;
            (
                onnx.into_bytes(),
                f.info,
                Box::new(move |x| burn_run(&m, x, nc, n)),
            )
        }
        Arch::QuadNet => {
            let mut net = QuadNet::new(n, &ad);
            if nll {
                net.fc.add_log_var(&ad);
            }
            let f = fit(net, &fd, &vd, hyper, base.seed, &label)?;
            let onnx = if nll {
                OnnxExporter::new().export(&f.model, one(6), |m: &QuadNet, x| m.forward_nll(x))
            } else {
                OnnxExporter::new().export(&f.model, one(6), |m: &QuadNet, x| m.forward(x))
            }
            .map_err(export_err)?;
            let m = f.model;
            (
                onnx.into_bytes(),
                f.info,
                Box::new(move |x| burn_run(&m, x, 6, n)),
            )
        }
    };
    std::fs::write(out, &onnx).map_err(|source| ModelError::Io {
        path: out.to_path_buf(),
        source,
    })?;
    let sha = sha256_hex(&onnx);
    let file_name = out
        .file_name()
        .map(|f| f.to_string_lossy().to_string())
        .unwrap_or_default();
    let sha_path = out.with_extension("onnx.sha256");
    std::fs::write(&sha_path, format!("{sha}  {file_name}\n")).map_err(|source| {
        ModelError::Io {
            path: sha_path.clone(),
            source,
        }
    })?;
    // Names come out generated (e.g. `tensor_16`): read them back from the file.
    let proto = tract_onnx::prelude::Framework::proto_model_for_read(
        &tract_onnx::onnx(),
        &mut onnx.as_slice(),
    )
    .map_err(|e| TrainError::Export(format!("reading back the export: {e:#}")))?;
    let (ins, outs) = proto_io(&proto);
    let chan = |r: std::ops::Range<usize>| CHANNELS[r].iter().map(|s| s.to_string()).collect();
    let in_channels: Vec<Vec<String>> = match arch {
        Arch::Mh => vec![chan(0..3), chan(3..6)],
        _ => vec![chan(0..6)],
    };
    let n_outs = if nll { 2 } else { 1 };
    if ins.len() != in_channels.len() || outs.len() != n_outs {
        return Err(TrainError::Export(format!(
            "unexpected exported IO {ins:?} → {outs:?}"
        )));
    }
    let mut meta = ModelMeta {
        format: FORMAT.into(),
        arch: arch.as_str().into(),
        dataset: base.dataset.clone(),
        imu: base.imu.clone(),
        window: n,
        context,
        stack: fit_s.stack.clone(),
        stride: base.stride,
        rate_hz: base.rate_hz,
        input_frame: "body_frd".into(),
        channels: CHANNELS.iter().map(|s| s.to_string()).collect(),
        norm_mean: mean.clone(),
        norm_std: std.clone(),
        output,
        inputs: ins
            .iter()
            .zip(in_channels)
            .map(|((name, _), ch)| TensorSpec {
                name: name.clone(),
                shape: vec![1, ch.len() * imus, len],
                channels: ch,
            })
            .collect(),
        outputs: outs
            .iter()
            .enumerate()
            .map(|(k, (name, _))| TensorSpec {
                name: name.clone(),
                shape: vec![1, output.dim()],
                channels: if k == 0 {
                    output.components()
                } else {
                    output.log_var_components()
                },
            })
            .collect(),
        seed: base.seed,
        split_file: base.split_file.clone(),
        split_sha256: base.split_sha256.clone(),
        git_commit: git_commit(),
        onnx_sha256: sha,
        training: Some(info),
        metrics: None,
    };
    meta.save_for(out)?;
    // Parity: burn's forward vs tract on validation windows (normalised identically).
    let mut reg = TractRegressor::load(out)?;
    let mut parity = 0f64;
    for i in (0..wv.count()).step_by((wv.count() / 16).max(1)) {
        let (mut t, lv) = reg
            .run_raw_both(wv.input(i))
            .map_err(|e| TrainError::Invalid(format!("tract: {e}")))?;
        t.extend(lv.unwrap_or_default());
        let b = burn_fwd(&vd.x[i * nc * len..(i + 1) * nc * len]);
        if t.len() != b.len() {
            return Err(TrainError::Invalid(format!(
                "tract gives {} output values, burn {}",
                t.len(),
                b.len()
            )));
        }
        for (p, q) in t.iter().zip(&b) {
            parity = parity.max((p - q).abs() as f64);
        }
    }
    let res = test_s
        .runs
        .iter()
        .map(|r| evaluate_members(std::slice::from_mut(&mut reg), r))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| TrainError::Invalid(format!("evaluation: {e}")))?;
    let rmse: Vec<f64> = res.iter().map(|r| r.rmse_m).collect();
    meta.metrics = Some(Metrics {
        test_rmse_m: rmse.iter().sum::<f64>() / rmse.len().max(1) as f64,
        test_rmse_per_traj_m: rmse,
        test_trajectories: test_s.firsts().iter().map(|t| t.name.clone()).collect(),
        parity_max_abs_diff: parity,
    });
    meta.save_for(out)?;
    Ok(TrainReport {
        onnx: out.to_path_buf(),
        meta,
    })
}

/// A trained network's burn forward on one normalised `6 × n` window (`6·imus × n` stacked,
/// in [`mh_layout`] order) for the parity check.
type BurnForward = Box<dyn Fn(&[f32]) -> Vec<f32>>;

/// burn forward of one normalised `channels × n` window on the plain CPU device: the output,
/// then the log-variance when the network has the head.
fn burn_run<M: PosNet>(m: &M, x_norm: &[f32], channels: usize, n: usize) -> Vec<f32> {
    let x = Tensor::<3>::from_data(
        TensorData::new(x_norm.to_vec(), [1, channels, n]),
        &Device::flex(),
    );
    let (mu, lv) = m.forward6_both(x, false);
    let mut v = mu.into_data().try_to_vec::<f32>().unwrap_or_default();
    if let Some(lv) = lv {
        v.extend(lv.into_data().try_to_vec::<f32>().unwrap_or_default());
    }
    v
}

/// Parameter counts of the three architectures for a window length (printed by `train`).
pub fn param_counts(window: usize) -> [(Arch, usize); 3] {
    let d = Device::flex();
    [
        (Arch::Sh, ShNet::new(window, 3, &d).num_params()),
        (Arch::Mh, MhNet::new(window, 3, &d).num_params()),
        (Arch::QuadNet, QuadNet::new(window, &d).num_params()),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mh_layout_puts_every_imus_acc_before_every_imus_gyro() {
        // 2 windows of 2 IMUs, len 2: value = 100·window + 10·row + sample
        let (imus, len) = (2, 2);
        let x: Vec<f32> = (0..2)
            .flat_map(|w| {
                (0..12).flat_map(move |r| (0..2).map(move |k| (100 * w + 10 * r + k) as f32))
            })
            .collect();
        let y = mh_layout(&x, imus, len);
        assert_eq!(y.len(), x.len());
        let rows =
            |w: usize| -> Vec<f32> { (0..12).map(|r| y[(w * 12 + r) * len] / 10.0).collect() };
        // acc of IMU 1 (rows 0-2), acc of IMU 2 (6-8), gyro of IMU 1 (3-5), gyro of IMU 2 (9-11)
        assert_eq!(rows(0), [0., 1., 2., 6., 7., 8., 3., 4., 5., 9., 10., 11.]);
        // window 1, its 4th row (IMU 2 acc x, source row 6), sample 1
        assert_eq!(y[(12 + 3) * len + 1], 100.0 + 60.0 + 1.0);
        // one IMU: unchanged
        let one: Vec<f32> = (0..12).map(|v| v as f32).collect();
        assert_eq!(mh_layout(&one, 1, 2), one);
    }
}
