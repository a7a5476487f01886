//! clap arguments for `quadposnet train` (feature `train`).

use std::path::PathBuf;

use clap::Args;

use super::{Hyper, TrainArgs};
use crate::dataset::ansfl::ImuIndex;
use crate::dataset::DatasetId;
use crate::eval::Arch;
use crate::nn::meta::OutputKind;

/// `quadposnet train --dataset d3 --arch mh --seed 0 --out models/d3-mh-s0.onnx`
#[derive(Debug, Clone, Args)]
pub struct TrainCli {
    /// d2, d3, cf, or tlog (your own flights: give --tlog-train/--tlog-val/--tlog-test).
    #[arg(long)]
    pub dataset: String,
    /// tlog dataset: training flights (comma separated .tlog files).
    #[arg(long, value_delimiter = ',')]
    pub tlog_train: Vec<PathBuf>,
    /// tlog dataset: more training flights, SITL tlogs labelled with the simulator's SIM_STATE
    /// truth over the whole flight, GNSS outages included (e.g. closed-loop flights, where the
    /// vehicle flew on the daemon's dead reckoning: `scripts/sitl/campaign.sh --set train`).
    #[arg(long, value_delimiter = ',')]
    pub tlog_train_truth: Vec<PathBuf>,
    /// tlog dataset: validation flights for early stopping.
    #[arg(long, value_delimiter = ',')]
    pub tlog_val: Vec<PathBuf>,
    /// tlog dataset: test flights (RMSE recorded in the sidecar).
    #[arg(long, value_delimiter = ',')]
    pub tlog_test: Vec<PathBuf>,
    /// tlog dataset: vehicle system id.
    #[arg(long, default_value_t = 1)]
    pub tlog_system_id: u8,
    /// sh, mh or quadnet.
    #[arg(long)]
    pub arch: String,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Output ONNX file (sidecar `.toml` and `.onnx.sha256` are written beside it).
    #[arg(long)]
    pub out: PathBuf,
    /// The shared data folder (default: $QUADPOSNET_SHARED/data or ../shared/data).
    #[arg(long)]
    pub data: Option<PathBuf>,
    #[arg(long, default_value = "models/split.toml")]
    pub split: PathBuf,
    /// IMU_1..IMU_4 (ANSFL only), or `all`: every IMU each run has, pooled (training and
    /// validation; the test metrics in the sidecar stay on IMU_1), or `stack`: the four DOTs
    /// of each run at once, stacked as input channels (24; MH only; a run without one of
    /// them is refused).
    #[arg(long, default_value = "IMU_1")]
    pub imu: String,
    /// ned (paper) or heading (deployable at any heading); QuadNet ignores it.
    #[arg(long, default_value = "ned")]
    pub frame: String,
    #[arg(long, default_value_t = 60)]
    pub max_epochs: usize,
    #[arg(long, default_value_t = 10)]
    pub patience: usize,
    #[arg(long, default_value_t = 64)]
    pub batch: usize,
    #[arg(long, default_value_t = 1e-3)]
    pub lr: f64,
    /// Hide the progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Stride between training windows, samples (default: the model's stride). Validation
    /// and test windows keep the model's stride.
    #[arg(long)]
    pub fit_stride: Option<usize>,
    /// tlog dataset: passes of wind removal from the training labels before the final
    /// training (each pass trains, measures every training segment's wind as the mean
    /// label − model velocity, and subtracts it). 0 = labels as logged.
    #[arg(long, default_value_t = 0)]
    pub debias_passes: usize,
    /// Learned uncertainty: add a log-variance head (Gaussian NLL on the detached residual),
    /// recalibrated on the validation windows and exported as the optional second ONNX output.
    #[arg(long)]
    pub nll: bool,
    /// Learning-rate schedule: constant (the paper's) or cosine (decay from --lr to 1 % of it
    /// over --max-epochs, per step; early stopping still applies).
    #[arg(long, default_value = "constant")]
    pub lr_schedule: String,
    /// Augmentation: std of the per-window misalignment rotation of the IMU frame (applied
    /// to acc and gyro alike, each rotation-vector component), degrees. 0 = off.
    #[arg(long, default_value_t = 0.0)]
    pub augment_rot_deg: f64,
    /// Augmentation: std of a constant per-window accelerometer bias per axis, m/s². 0 = off.
    #[arg(long, default_value_t = 0.0)]
    pub augment_acc_bias: f64,
    /// Augmentation: std of a constant per-window gyro bias per axis, deg/s. 0 = off.
    #[arg(long, default_value_t = 0.0)]
    pub augment_gyro_bias_dps: f64,
    /// Context (MH only): the network sees this many successive windows and predicts the
    /// last one's Δp (1 = the window alone, the paper's). The sidecar records it.
    #[arg(long, default_value_t = 1)]
    pub context: usize,
}

impl TrainCli {
    /// The optimisation settings of the flags.
    fn hyper(&self) -> Result<Hyper, String> {
        let augment = super::Augment {
            rot_deg: self.augment_rot_deg,
            acc_bias_mps2: self.augment_acc_bias,
            gyro_bias_dps: self.augment_gyro_bias_dps,
        };
        if [
            augment.rot_deg,
            augment.acc_bias_mps2,
            augment.gyro_bias_dps,
        ]
        .iter()
        .any(|v| !v.is_finite() || *v < 0.0)
        {
            return Err("augmentation levels must be finite and ≥ 0".into());
        }
        if !(1..=crate::nn::meta::MAX_CONTEXT).contains(&self.context) {
            return Err(format!(
                "--context {} is outside 1..={}",
                self.context,
                crate::nn::meta::MAX_CONTEXT
            ));
        }
        Ok(Hyper {
            max_epochs: self.max_epochs,
            patience: self.patience,
            batch: self.batch,
            lr: self.lr,
            progress: !self.quiet,
            fit_stride: self.fit_stride,
            nll: self.nll,
            lr_schedule: super::LrSchedule::parse(&self.lr_schedule)
                .ok_or_else(|| format!("unknown lr schedule {:?}", self.lr_schedule))?,
            augment,
            context: self.context,
        })
    }

    /// The clap-free argument struct.
    pub fn to_args(&self) -> Result<TrainArgs, String> {
        Ok(TrainArgs {
            dataset: DatasetId::parse(&self.dataset)
                .ok_or_else(|| format!("unknown dataset {:?}", self.dataset))?,
            arch: Arch::parse(&self.arch).ok_or_else(|| format!("unknown arch {:?}", self.arch))?,
            seed: self.seed,
            out: self.out.clone(),
            data_root: self
                .data
                .clone()
                .unwrap_or_else(crate::eval::default_data_root),
            split_file: self.split.clone(),
            imu: if self.imu == "all" || self.imu == "stack" {
                ImuIndex::default()
            } else {
                ImuIndex::parse(&self.imu).ok_or_else(|| format!("unknown IMU {:?}", self.imu))?
            },
            all_imus: self.imu == "all",
            stack: self.imu == "stack",
            output: OutputKind::parse(&self.frame)
                .ok_or_else(|| format!("unknown frame {:?}", self.frame))?,
            hyper: self.hyper()?,
        })
    }

    /// tlog dataset: loads the flights (100 Hz grid, window 100 / stride 50) and trains.
    pub fn run_tlog(&self) -> Result<super::TrainReport, String> {
        use crate::dataset::tlog::{load, TlogLabels, TlogOptions};
        let opts = TlogOptions {
            system_id: self.tlog_system_id,
            ..Default::default()
        };
        let load_all = |files: &[PathBuf],
                        labels: TlogLabels|
         -> Result<Vec<crate::dataset::Trajectory>, String> {
            let o = TlogOptions {
                labels,
                ..opts.clone()
            };
            let mut v = Vec::new();
            for f in files {
                v.extend(load(f, &o).map_err(|e| e.to_string())?);
            }
            Ok(v)
        };
        let (mut fit, val, test) = (
            load_all(&self.tlog_train, TlogLabels::Ekf)?,
            load_all(&self.tlog_val, TlogLabels::Ekf)?,
            load_all(&self.tlog_test, TlogLabels::Ekf)?,
        );
        fit.extend(load_all(&self.tlog_train_truth, TlogLabels::SimState)?);
        let arch =
            Arch::parse(&self.arch).ok_or_else(|| format!("unknown arch {:?}", self.arch))?;
        let output = OutputKind::parse(&self.frame)
            .ok_or_else(|| format!("unknown frame {:?}", self.frame))?;
        let names = |v: &[PathBuf]| {
            v.iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(",")
        };
        let base = super::BaseMeta {
            dataset: "tlog".into(),
            imu: "RAW_IMU".into(),
            window: 100,
            stride: 50,
            rate_hz: opts.rate_hz,
            seed: self.seed,
            split_file: format!(
                "train={}{} val={} test={}",
                names(&self.tlog_train),
                if self.tlog_train_truth.is_empty() {
                    String::new()
                } else {
                    format!(" train_truth={}", names(&self.tlog_train_truth))
                },
                names(&self.tlog_val),
                names(&self.tlog_test)
            ),
            split_sha256: String::new(),
        };
        let hyper = self.hyper()?;
        let mut label_wind = Vec::new();
        let mut cum = vec![[0.0f64; 2]; fit.len()];
        for pass in 1..=self.debias_passes {
            let tmp = self.out.with_extension(format!("debias{pass}.onnx"));
            super::train_on(arch, output, &base, &hyper, &fit, &val, &test, &tmp)
                .map_err(|e| e.to_string())?;
            let mut reg =
                crate::nn::tract::TractRegressor::load(&tmp).map_err(|e| e.to_string())?;
            let winds = super::debias::measure(&mut reg, &fit)?;
            super::debias::remove(&mut fit, &winds);
            for side in [
                tmp.clone(),
                crate::nn::meta::sidecar_path(&tmp),
                tmp.with_extension("onnx.sha256"),
            ] {
                let _ = std::fs::remove_file(side);
            }
            label_wind.clear();
            for (w, c) in winds.iter().zip(cum.iter_mut()) {
                c[0] += w.wind_ne_mps[0];
                c[1] += w.wind_ne_mps[1];
                let line = format!(
                    "{}: {:.2} {:.2} m/s over {:.0} s",
                    w.name, c[0], c[1], w.span_s
                );
                eprintln!(
                    "debias pass {pass}: {line} (this pass {:.2} {:.2})",
                    w.wind_ne_mps[0], w.wind_ne_mps[1]
                );
                label_wind.push(line);
            }
        }
        let mut report = super::train_on(arch, output, &base, &hyper, &fit, &val, &test, &self.out)
            .map_err(|e| e.to_string())?;
        if !label_wind.is_empty() {
            // north/east wind removed in total, per training segment
            if let Some(t) = report.meta.training.as_mut() {
                t.label_wind = label_wind;
            }
            report.meta.save_for(&self.out).map_err(|e| e.to_string())?;
        }
        Ok(report)
    }

    /// Prints parameter counts, trains, and prints a summary.
    pub fn run(&self) -> Result<super::TrainReport, String> {
        if self.dataset == "tlog" {
            let r = self.run_tlog()?;
            let m = r.meta.metrics.clone().unwrap_or_default();
            println!(
                "{}: test RMSE {:.2} m, burn↔tract max diff {:.2e}",
                r.onnx.display(),
                m.test_rmse_m,
                m.parity_max_abs_diff
            );
            return Ok(r);
        }
        let args = self.to_args()?;
        let window = match args.dataset {
            DatasetId::Cf => 100,
            _ => 120,
        };
        for (a, n) in super::param_counts(window) {
            eprintln!("{:14} {n:>8} parameters (window {window})", a.label());
        }
        let r = super::train(&args).map_err(|e| e.to_string())?;
        let t = r.meta.training.clone().unwrap_or_default();
        let m = r.meta.metrics.clone().unwrap_or_default();
        let recipe = args.hyper.recipe();
        println!(
            "{}{}: {} epochs (best {}), val MSE {:.4}, {:.2} min, test RMSE {:.2} m, burn↔tract max diff {:.2e}",
            r.onnx.display(),
            if recipe.is_empty() {
                String::new()
            } else {
                format!(" ({recipe})")
            },
            t.epochs_run,
            t.best_epoch,
            t.best_val_mse,
            t.minutes,
            m.test_rmse_m,
            m.parity_max_abs_diff
        );
        Ok(r)
    }
}
