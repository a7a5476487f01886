//! Evaluation as in §IV of the paper: per test trajectory, chain the predicted Δp from the GT
//! start point over non-overlapping windows, compare with GT at the window ends (3D RMSE),
//! average over test trajectories, then mean ± std over seeds; the paired per-trajectory
//! comparison of methods ([`stats`]), the calibration of a learned σ, the mean over a
//! session's IMUs (`+imus` methods); Markdown table and SVG plots.

pub mod ins;
pub mod outages;
pub mod plot;
pub mod stats;

use std::path::{Path, PathBuf};

use crate::dataset::ansfl::ImuIndex;
use crate::dataset::split::{load_trajectories, SplitFile};
use crate::dataset::{make_windows, DatasetError, DatasetId, Trajectory};
use crate::engine::regressor::RegressorError;
use crate::nn::raw_to_ned;
use crate::nn::{ModelError, TractRegressor};

/// Network architectures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Arch {
    /// SH-QuadPosNet.
    Sh,
    /// MH-QuadPosNet.
    Mh,
    /// QuadNet baseline.
    QuadNet,
}

impl Arch {
    /// Parses `sh`, `mh`, `quadnet`.
    pub fn parse(s: &str) -> Option<Self> {
        match s.trim().to_ascii_lowercase().as_str() {
            "sh" => Some(Arch::Sh),
            "mh" => Some(Arch::Mh),
            "quadnet" | "qn" => Some(Arch::QuadNet),
            _ => None,
        }
    }
    /// File-name form.
    pub fn as_str(self) -> &'static str {
        match self {
            Arch::Sh => "sh",
            Arch::Mh => "mh",
            Arch::QuadNet => "quadnet",
        }
    }
    /// Table label.
    pub fn label(self) -> &'static str {
        match self {
            Arch::Sh => "SH-QuadPosNet",
            Arch::Mh => "MH-QuadPosNet",
            Arch::QuadNet => "QuadNet (baseline)",
        }
    }
}

/// A row of the table: an architecture and, for SH/MH, the output frame it was trained in;
/// whether it has the learned-σ head (`-nll` models); whether its predictions on each of
/// the session's IMUs are averaged (`+imus`, an evaluation mode of the same models).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Method {
    pub arch: Arch,
    /// Trained on heading-frame Δp (`-heading` models) instead of NED Δp (the paper's).
    pub heading: bool,
    /// Trained with the log-variance head (`-nll` models, `train --nll`).
    pub nll: bool,
    /// Trained on every IMU of the sessions, pooled (`-allimu` models, `train --imu all`).
    pub all_imus_trained: bool,
    /// The session's four DOTs stacked as input channels (`-stack` models, `train --imu
    /// stack`, issue 17): evaluated on the runs loaded with all of them.
    pub stacked: bool,
    /// Trained with the cosine learning-rate decay (`-cos` models, `train --lr-schedule
    /// cosine`).
    pub cosine_lr: bool,
    /// Trained with the misalignment/bias augmentation (`-aug` models, `train --augment-*`).
    pub augmented: bool,
    /// Trained with the misalignment augmentation alone, no biases (`-augrot` models, `train
    /// --augment-rot-deg`).
    pub rot_augmented: bool,
    /// Given the context of several successive windows (`-ctx` models, `train --context K`,
    /// issue 17): the sidecar's `context` says how many.
    pub context: bool,
    /// Run on every IMU the test trajectory has (ANSFL: up to 4 DOTs) and average the NED Δp
    /// of each window (`+imus`); the models are the single-IMU (`IMU_1`) ones.
    pub fuse_imus: bool,
    /// One seed ensemble of every seed's model (`+ens`): the window's Δp is the mean over the
    /// seeds, σ their spread (plus their own σ), as `nn::ensemble` runs it in the daemon.
    pub ensemble: bool,
    /// A row of this dataset only (`d3:mh-heading-cos`: the models exist for D3 alone); `None`
    /// on every dataset evaluated.
    pub only_dataset: Option<DatasetId>,
}

impl Method {
    /// A NED (paper) model of `arch`.
    pub const fn ned(arch: Arch) -> Self {
        Method {
            arch,
            heading: false,
            nll: false,
            all_imus_trained: false,
            stacked: false,
            cosine_lr: false,
            augmented: false,
            rot_augmented: false,
            context: false,
            fuse_imus: false,
            ensemble: false,
            only_dataset: None,
        }
    }
    /// Parses `sh`, `mh`, `quadnet`, `sh-heading`, `mh-heading`, each optionally followed by
    /// `-nll`, then `-allimu`, then `-cos`, then `-aug` or `-augrot`, then `-ctx`, then the
    /// modes `+imus`, `+ens` (e.g.
    /// `mh-heading-nll+imus+ens`, `mh-heading-cos-aug+ens`); a `d2:`/`d3:`/`cf:` prefix makes
    /// it a row of that dataset only.
    pub fn parse(s: &str) -> Option<Self> {
        let s = s.trim().to_ascii_lowercase();
        let (only_dataset, s) = match s.split_once(':') {
            Some((d, rest)) => (Some(DatasetId::parse(d)?), rest.to_string()),
            None => (None, s),
        };
        let mut parts = s.split('+');
        let s = parts.next()?;
        let (mut fuse_imus, mut ensemble) = (false, false);
        // `a+b` modes, in any order
        for p in parts {
            match p {
                "imus" => fuse_imus = true,
                "ens" => ensemble = true,
                _ => return None,
            }
        }
        let (s, context) = match s.strip_suffix("-ctx") {
            Some(a) => (a, true),
            None => (s, false),
        };
        let (s, rot_augmented) = match s.strip_suffix("-augrot") {
            Some(a) => (a, true),
            None => (s, false),
        };
        let (s, augmented) = match s.strip_suffix("-aug") {
            Some(a) if !rot_augmented => (a, true),
            _ => (s, false),
        };
        let (s, cosine_lr) = match s.strip_suffix("-cos") {
            Some(a) => (a, true),
            None => (s, false),
        };
        let (s, stacked) = match s.strip_suffix("-stack") {
            Some(a) => (a, true),
            None => (s, false),
        };
        if stacked && fuse_imus {
            // a stacked model already sees every IMU at once
            return None;
        }
        let (s, all_imus_trained) = match s.strip_suffix("-allimu") {
            Some(a) => (a, true),
            None => (s, false),
        };
        let (s, nll) = match s.strip_suffix("-nll") {
            Some(a) => (a, true),
            None => (s, false),
        };
        let mut m = match s.strip_suffix("-heading") {
            Some(a) => match Arch::parse(a)? {
                Arch::QuadNet => return None,
                arch => Method {
                    heading: true,
                    ..Method::ned(arch)
                },
            },
            None => Arch::parse(s).map(Method::ned)?,
        };
        m.nll = nll;
        m.all_imus_trained = all_imus_trained;
        m.stacked = stacked;
        m.cosine_lr = cosine_lr;
        m.augmented = augmented;
        m.rot_augmented = rot_augmented;
        m.context = context;
        m.fuse_imus = fuse_imus;
        m.ensemble = ensemble;
        m.only_dataset = only_dataset;
        Some(m)
    }
    /// File-name form, e.g. `mh`, `mh-heading` or `mh-heading-nll` (`+imus`, `+ens` use the
    /// same files).
    pub fn stem(self) -> String {
        let mut s = self.arch.as_str().to_string();
        for (on, suffix) in [
            (self.heading, "-heading"),
            (self.nll, "-nll"),
            (self.all_imus_trained, "-allimu"),
            (self.stacked, "-stack"),
            (self.cosine_lr, "-cos"),
            (self.augmented, "-aug"),
            (self.rot_augmented, "-augrot"),
            (self.context, "-ctx"),
        ] {
            if on {
                s += suffix;
            }
        }
        s
    }
    /// The same method trained with the plain recipe on `IMU_1` alone (no `-cos`, no `-aug`,
    /// no `-augrot`, no `-ctx`, no `-allimu`), on every dataset; `None` when this is it.
    pub fn plain_recipe(self) -> Option<Self> {
        (self.cosine_lr
            || self.augmented
            || self.rot_augmented
            || self.context
            || self.all_imus_trained
            || self.stacked)
            .then_some(Method {
                cosine_lr: false,
                augmented: false,
                rot_augmented: false,
                context: false,
                all_imus_trained: false,
                stacked: false,
                only_dataset: None,
                ..self
            })
    }
    /// Table label.
    pub fn label(self) -> String {
        let mut parts = Vec::new();
        if self.heading {
            parts.push("heading frame");
        }
        if self.nll {
            parts.push("σ head");
        }
        if self.all_imus_trained {
            parts.push("trained on all IMUs");
        }
        if self.stacked {
            parts.push("4 IMUs stacked");
        }
        if self.cosine_lr {
            parts.push("cosine lr");
        }
        if self.augmented {
            parts.push("augmented");
        }
        if self.rot_augmented {
            parts.push("augmented, rotation only");
        }
        if self.context {
            parts.push("context of several windows");
        }
        if self.fuse_imus {
            parts.push("mean over IMUs");
        }
        if self.ensemble {
            parts.push("seed ensemble");
        }
        if parts.is_empty() {
            self.arch.label().to_string()
        } else {
            format!("{} ({})", self.arch.label(), parts.join(", "))
        }
    }
}

/// Why evaluation failed.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error("{0}: {1}")]
    Predict(String, RegressorError),
    #[error("{path}: {msg}")]
    Output { path: PathBuf, msg: String },
}

/// The default `shared/data` folder: `$QUADPOSNET_SHARED/data`, else
/// `<CARGO_MANIFEST_DIR>/../shared/data`.
pub fn default_data_root() -> PathBuf {
    shared_dir().join("data")
}

/// `$QUADPOSNET_SHARED`, else `<CARGO_MANIFEST_DIR>/../shared`.
pub fn shared_dir() -> PathBuf {
    std::env::var_os("QUADPOSNET_SHARED")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared"))
}

/// One trajectory's result.
#[derive(Debug, Clone, PartialEq)]
pub struct TrajResult {
    pub name: String,
    /// 3D RMSE over window ends, m.
    pub rmse_m: f64,
    /// GT NED position at the start and at each window end.
    pub gt_ned_m: Vec<[f64; 3]>,
    /// Predicted NED position at the start (= GT) and at each window end.
    pub pred_ned_m: Vec<[f64; 3]>,
    /// The model's own σ of each window's Δp, marginal per NED axis, m (empty without one).
    pub sigma_ned_m: Vec<[f64; 3]>,
}

/// RMSE of the 3D distance between two tracks, skipping the shared start point.
pub fn rmse_3d(gt: &[[f64; 3]], pred: &[[f64; 3]]) -> f64 {
    let n = gt.len().min(pred.len());
    if n < 2 {
        return f64::NAN;
    }
    let s: f64 = (1..n)
        .map(|k| (0..3).map(|c| (gt[k][c] - pred[k][c]).powi(2)).sum::<f64>())
        .sum();
    (s / (n - 1) as f64).sqrt()
}

/// Runs a model over each trajectory in non-overlapping windows and integrates its output.
pub fn evaluate_regressor(
    reg: &mut TractRegressor,
    trajs: &[Trajectory],
) -> Result<Vec<TrajResult>, EvalError> {
    trajs.iter().map(|t| evaluate_imus(reg, &[t])).collect()
}

/// One trajectory recorded by several IMUs (the same flight, same samples; the first is the
/// reference for GT): each window's NED Δp is the mean over the IMUs, its σ combined as
/// a seed ensemble's ([`crate::nn::ensemble::combine`]: the mean own σ² plus the spread²;
/// the spread alone for models without σ, none for one plain IMU).
pub fn evaluate_imus(
    reg: &mut TractRegressor,
    imus: &[&Trajectory],
) -> Result<TrajResult, EvalError> {
    evaluate_members(std::slice::from_mut(reg), imus)
}

/// [`evaluate_imus`] with several models of one contract (a seed ensemble): each window's
/// prediction combines every model on every IMU. A context model (sidecar `context` > 1)
/// gets each window with the windows before it ([`crate::dataset::window::with_context`]).
pub fn evaluate_members(
    regs: &mut [TractRegressor],
    imus: &[&Trajectory],
) -> Result<TrajResult, EvalError> {
    let Some(first) = regs.first() else {
        return Err(EvalError::Predict(
            String::new(),
            RegressorError::Backend("no model".into()),
        ));
    };
    let len = first.meta().window;
    let Some(t) = imus.first() else {
        return Err(EvalError::Predict(
            String::new(),
            RegressorError::Backend("no trajectory".into()),
        ));
    };
    let ws: Vec<_> = imus.iter().map(|t| make_windows(&[t], len, len)).collect();
    // stacked-channel models (sidecar `stack`): one stacked cut of the first S IMUs, per S
    let mut stack_ws: Vec<(usize, Vec<crate::dataset::Windows>)> = Vec::new();
    for reg in regs.iter() {
        let s = reg.meta().imus();
        if s > 1 && !stack_ws.iter().any(|(k, _)| *k == s) {
            if imus.len() < s {
                return Err(EvalError::Predict(
                    t.name.clone(),
                    RegressorError::Backend(format!(
                        "{}: the model stacks {s} IMUs ({}), the run has {}",
                        reg.path().display(),
                        reg.meta().stack.join(", "),
                        imus.len()
                    )),
                ));
            }
            let w = crate::dataset::window::make_stacked_windows(&imus[..s], len, len);
            stack_ws.push((s, vec![w]));
        }
    }
    // the windows with their context, per context length the models ask for
    let mut ctx_ws: Vec<(usize, Vec<crate::dataset::Windows>)> = Vec::new();
    for reg in regs.iter() {
        let m = reg.meta();
        if m.context > 1 && !ctx_ws.iter().any(|(k, _)| *k == m.context) {
            let pad: [f32; 6] = std::array::from_fn(|c| m.norm_mean.get(c).copied().unwrap_or(0.0));
            let v = imus
                .iter()
                .zip(&ws)
                .map(|(t, w)| crate::dataset::window::with_context(&[t], w, m.context, &pad))
                .collect();
            ctx_ws.push((m.context, v));
        }
    }
    let mut p = t.pos_ned_m[0];
    let mut gt = vec![p];
    let mut pred = vec![p];
    let mut sigma = Vec::new();
    for i in 0..ws[0].count() {
        let mut preds = Vec::with_capacity(imus.len() * regs.len());
        for reg in regs.iter_mut() {
            let kind = reg.meta().output;
            let ctx = reg.meta().context;
            let stacked = reg.meta().imus();
            let wsr = if stacked > 1 {
                stack_ws
                    .iter()
                    .find(|(k, _)| *k == stacked)
                    .map_or(&ws, |(_, v)| v)
            } else {
                ctx_ws
                    .iter()
                    .find(|(k, _)| *k == ctx)
                    .map_or(&ws, |(_, v)| v)
            };
            for w in wsr {
                if i >= w.count() {
                    continue;
                }
                let (raw, lv) = reg
                    .run_raw_both(w.input(i))
                    .map_err(|e| EvalError::Predict(t.name.clone(), e))?;
                let yaw = w.yaw0_rad[i];
                let s = lv.map(|lv| {
                    let s = TractRegressor::sigma_from_log_var(kind, &lv);
                    match kind {
                        crate::nn::OutputKind::DpNed => s,
                        _ => stats::sigma_heading_to_ned(s, yaw),
                    }
                });
                preds.push(crate::engine::regressor::Prediction {
                    dp_m: raw_to_ned(kind, &raw, yaw),
                    sigma_m: s,
                });
            }
        }
        let c = crate::nn::ensemble::combine(&preds)
            .ok_or_else(|| EvalError::Predict(t.name.clone(), RegressorError::NonFinite))?;
        for (pk, d) in p.iter_mut().zip(c.dp_m) {
            *pk += d;
        }
        if let Some(s) = c.sigma_m {
            sigma.push(s);
        }
        pred.push(p);
        gt.push(t.pos_ned_m[ws[0].start[i] + len]);
    }
    if sigma.len() != pred.len() - 1 {
        sigma.clear();
    }
    Ok(TrajResult {
        name: t.name.clone(),
        rmse_m: rmse_3d(&gt, &pred),
        gt_ned_m: gt,
        pred_ned_m: pred,
        sigma_ned_m: sigma,
    })
}

/// Strapdown INS sampled at the same window ends as the networks.
pub fn evaluate_ins(trajs: &[Trajectory], len: usize) -> Vec<TrajResult> {
    trajs
        .iter()
        .map(|t| {
            let all = ins::strapdown(t);
            let w = make_windows(&[t], len, len);
            let mut gt = vec![t.pos_ned_m[0]];
            let mut pred = vec![all[0]];
            for &s in &w.start {
                gt.push(t.pos_ned_m[s + len]);
                pred.push(all[s + len]);
            }
            TrajResult {
                name: t.name.clone(),
                rmse_m: rmse_3d(&gt, &pred),
                gt_ned_m: gt,
                pred_ned_m: pred,
                sigma_ned_m: Vec::new(),
            }
        })
        .collect()
}

/// Arguments of [`eval`].
#[derive(Debug, Clone)]
pub struct EvalArgs {
    pub datasets: Vec<DatasetId>,
    pub archs: Vec<Method>,
    /// Seeds 0..seeds are used where their model files exist (seed 0 must); each row says
    /// how many it has.
    pub seeds: u64,
    /// Folder holding `<dataset>-<arch>-s<seed>.onnx` and `split.toml`.
    pub models_dir: PathBuf,
    pub data_root: PathBuf,
    /// Where the Markdown table and plots go.
    pub out_dir: PathBuf,
    /// Restrict to these test trajectories (empty: all). Validation runs of the split may be
    /// named too, and `val` stands for all of them: `["val"]` evaluates on the validation runs
    /// instead of the test runs (to choose between methods without looking at the test runs).
    pub only: Vec<String>,
}

/// The trajectories of `split` that `only` selects (see [`EvalArgs::only`]): the test runs
/// when `only` is empty, else the named test or validation runs in split order (test first).
pub fn selected_runs(split: &crate::dataset::split::Split, only: &[String]) -> Vec<String> {
    if only.is_empty() {
        return split.test.clone();
    }
    let all_val = only.iter().any(|o| o == "val");
    split
        .test
        .iter()
        .filter(|n| only.contains(n))
        .chain(split.val.iter().filter(|n| all_val || only.contains(n)))
        .cloned()
        .collect()
}

/// One row of the table.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    pub dataset: DatasetId,
    /// `None` for the strapdown INS row.
    pub arch: Option<Method>,
    /// Mean over test trajectories, one value per seed.
    pub rmse_per_seed_m: Vec<f64>,
    pub mean_m: f64,
    pub std_m: f64,
    /// Per test trajectory, mean over seeds.
    pub per_traj_m: Vec<(String, f64)>,
    /// Per test trajectory, one RMSE per seed (`[trajectory][seed]`).
    pub per_traj_seed_m: Vec<Vec<f64>>,
    /// Calibration of the models' own σ, pooled over seeds and test trajectories (`None`
    /// when the models have none).
    pub calibration: Option<stats::Calibration>,
}

/// What [`eval`] produced.
#[derive(Debug, Clone)]
pub struct EvalReport {
    pub rows: Vec<Row>,
    pub markdown: String,
    pub files: Vec<PathBuf>,
}

/// Model path convention.
pub fn model_path(dir: &Path, ds: DatasetId, method: Method, seed: u64) -> PathBuf {
    dir.join(format!("{}-{}-s{seed}.onnx", ds.as_str(), method.stem()))
}

/// The seeds of `0..max` whose model file exists; seed 0 is always listed (so that a
/// missing model is reported by the loader).
pub fn seeds_present(dir: &Path, ds: DatasetId, method: Method, max: u64) -> Vec<u64> {
    (0..max.max(1))
        .filter(|&s| s == 0 || model_path(dir, ds, method, s).is_file())
        .collect()
}

/// Loads `names` with each IMU the trajectory has (`IMU_1` first; ANSFL `IMU_2..4` when the
/// file exists; the Crazyflie has one IMU).
fn load_all_imus(
    data_root: &Path,
    ds: DatasetId,
    split: &crate::dataset::split::Split,
    names: &[String],
) -> Result<Vec<Vec<Trajectory>>, EvalError> {
    let mut out = Vec::new();
    for n in names {
        let mut v = load_trajectories(
            data_root,
            ds,
            split,
            std::slice::from_ref(n),
            ImuIndex::default(),
        )?;
        if matches!(ds, DatasetId::D2 | DatasetId::D3) {
            for k in 2..=4u8 {
                let imu = ImuIndex(k);
                let f = data_root
                    .join(&split.root)
                    .join(n)
                    .join(format!("{}.csv", imu.file_stem()));
                if f.is_file() {
                    v.extend(load_trajectories(
                        data_root,
                        ds,
                        split,
                        std::slice::from_ref(n),
                        imu,
                    )?);
                }
            }
        }
        out.push(v);
    }
    Ok(out)
}

/// Evaluates the committed models (tract on the ONNX files) and writes table and plots.
pub fn eval(args: &EvalArgs) -> Result<EvalReport, EvalError> {
    let sf = SplitFile::load(&args.models_dir.join("split.toml"))?;
    let mut rows = Vec::new();
    let mut files = Vec::new();
    std::fs::create_dir_all(&args.out_dir).map_err(|e| EvalError::Output {
        path: args.out_dir.clone(),
        msg: e.to_string(),
    })?;
    for &ds in &args.datasets {
        let split = sf.get(ds);
        let names = selected_runs(split, &args.only);
        let test = load_trajectories(&args.data_root, ds, split, &names, ImuIndex::default())?;
        let all_imus = if args.archs.iter().any(|m| m.fuse_imus) {
            load_all_imus(&args.data_root, ds, split, &names)?
        } else {
            Vec::new()
        };
        // the runs with every DOT, for stacked-channel models of this dataset
        let stacked_runs = if args
            .archs
            .iter()
            .any(|m| m.stacked && m.only_dataset.is_none_or(|d| d == ds))
        {
            crate::dataset::split::load_stacked_sessions(
                &args.data_root,
                ds,
                split,
                &names,
                &crate::dataset::ansfl::STACK_IMUS,
            )?
        } else {
            Vec::new()
        };
        let mut tracks: Vec<(String, Vec<TrajResult>)> = Vec::new();
        for &arch in &args.archs {
            if arch.only_dataset.is_some_and(|d| d != ds) {
                continue;
            }
            let seeds = seeds_present(&args.models_dir, ds, arch, args.seeds);
            let mut per_seed = Vec::new();
            let mut per_traj_seed = vec![Vec::new(); test.len()];
            let mut calib: Option<stats::Calibration> = None;
            // an ensemble is one "seed": all the models at once
            let groups: Vec<Vec<u64>> = if arch.ensemble {
                vec![seeds.clone()]
            } else {
                seeds.iter().map(|s| vec![*s]).collect()
            };
            for group in &groups {
                let seed = group[0];
                let mut regs = group
                    .iter()
                    .map(|&s| TractRegressor::load(&model_path(&args.models_dir, ds, arch, s)))
                    .collect::<Result<Vec<_>, _>>()?;
                let res = if arch.stacked {
                    stacked_runs
                        .iter()
                        .map(|v| evaluate_members(&mut regs, &v.iter().collect::<Vec<_>>()))
                        .collect::<Result<Vec<_>, _>>()?
                } else if arch.fuse_imus {
                    all_imus
                        .iter()
                        .map(|v| evaluate_members(&mut regs, &v.iter().collect::<Vec<_>>()))
                        .collect::<Result<Vec<_>, _>>()?
                } else {
                    test.iter()
                        .map(|t| evaluate_members(&mut regs, &[t]))
                        .collect::<Result<Vec<_>, _>>()?
                };
                for (a, r) in per_traj_seed.iter_mut().zip(&res) {
                    a.push(r.rmse_m);
                    if !r.sigma_ned_m.is_empty() {
                        calib.get_or_insert_with(Default::default).add(
                            &r.gt_ned_m,
                            &r.pred_ned_m,
                            &r.sigma_ned_m,
                        );
                    }
                }
                per_seed.push(res.iter().map(|r| r.rmse_m).sum::<f64>() / res.len().max(1) as f64);
                if seed == 0 {
                    tracks.push((arch.label(), res));
                }
            }
            let (mean_m, std_m) = stats::mean_std(&per_seed);
            let per_traj: Vec<f64> = per_traj_seed.iter().map(|v| stats::mean_std(v).0).collect();
            rows.push(Row {
                dataset: ds,
                arch: Some(arch),
                rmse_per_seed_m: per_seed,
                mean_m,
                std_m,
                per_traj_m: names.iter().cloned().zip(per_traj).collect(),
                per_traj_seed_m: per_traj_seed,
                calibration: calib,
            });
        }
        let ins = evaluate_ins(&test, split.window);
        let r: Vec<f64> = ins.iter().map(|r| r.rmse_m).collect();
        let m = r.iter().sum::<f64>() / r.len().max(1) as f64;
        rows.push(Row {
            dataset: ds,
            arch: None,
            rmse_per_seed_m: vec![m],
            mean_m: m,
            std_m: 0.0,
            per_traj_seed_m: r.iter().map(|v| vec![*v]).collect(),
            per_traj_m: names.iter().cloned().zip(r).collect(),
            calibration: None,
        });
        for (k, name) in names.iter().enumerate() {
            let gt = tracks
                .first()
                .map(|t| t.1[k].gt_ned_m.clone())
                .unwrap_or_default();
            let series: Vec<(String, Vec<[f64; 3]>)> = tracks
                .iter()
                .map(|(l, res)| (format!("{l} (seed 0)"), res[k].pred_ned_m.clone()))
                .collect();
            let file = args
                .out_dir
                .join(format!("{}-{}.svg", ds.as_str(), name.replace('/', "_")));
            plot::plot_tracks(
                &file,
                &format!("{} — {name}", ds.label()),
                ds.is_vertical(),
                &gt,
                &series,
            )
            .map_err(|msg| EvalError::Output {
                path: file.clone(),
                msg,
            })?;
            files.push(file);
        }
    }
    let markdown = markdown_table(&rows);
    let md = args.out_dir.join("results.md");
    std::fs::write(&md, &markdown).map_err(|e| EvalError::Output {
        path: md.clone(),
        msg: e.to_string(),
    })?;
    files.push(md);
    Ok(EvalReport {
        rows,
        markdown,
        files,
    })
}

fn join_f(v: &[f64], prec: usize) -> String {
    v.iter()
        .map(|x| format!("{x:.prec$}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// The table in the paper's form (mean ± sample std over the seeds each row has, min–max),
/// per-trajectory detail, the paired comparisons, and the calibration of learned σ.
pub fn markdown_table(rows: &[Row]) -> String {
    let mut s = String::from(
        "| Dataset | Method | seeds | RMSE [m], mean ± std over seeds | min – max [m] | Improvement over QuadNet [%] | per seed [m] |\n|---|---|---|---|---|---|---|\n",
    );
    let baseline = |ds: DatasetId| {
        rows.iter()
            .find(|b| b.dataset == ds && b.arch == Some(Method::ned(Arch::QuadNet)))
    };
    for r in rows {
        let base = baseline(r.dataset).map(|b| b.mean_m);
        let imp = match (r.arch, base) {
            (Some(m), Some(b)) if m != Method::ned(Arch::QuadNet) && b > 0.0 => {
                format!("{:.1}", 100.0 * (b - r.mean_m) / b)
            }
            _ => "–".to_string(),
        };
        let row = match r.arch {
            Some(a) => {
                let lo = r
                    .rmse_per_seed_m
                    .iter()
                    .copied()
                    .fold(f64::INFINITY, f64::min);
                let hi = r
                    .rmse_per_seed_m
                    .iter()
                    .copied()
                    .fold(f64::NEG_INFINITY, f64::max);
                format!(
                    "{} | {} | {:.2} ± {:.2} | {lo:.2} – {hi:.2} | {imp} | {}",
                    a.label(),
                    r.rmse_per_seed_m.len(),
                    r.mean_m,
                    r.std_m,
                    join_f(&r.rmse_per_seed_m, 2)
                )
            }
            None => format!(
                "Strapdown INS (context) | – | {:.1} | – | {imp} | deterministic",
                r.mean_m
            ),
        };
        s += &format!("| {} | {row} |\n", r.dataset.as_str().to_uppercase());
    }
    let mut out = String::new();
    for ds in DatasetId::ALL {
        let dr: Vec<&Row> = rows.iter().filter(|r| r.dataset == ds).collect();
        let Some(first) = dr.first() else { continue };
        out += &format!(
            "\n| {} | {} |\n|---|{}\n",
            ds.as_str().to_uppercase(),
            first
                .per_traj_m
                .iter()
                .map(|(n, _)| n.as_str())
                .collect::<Vec<_>>()
                .join(" | "),
            "---|".repeat(first.per_traj_m.len())
        );
        for r in dr {
            let cells: Vec<String> = r
                .per_traj_seed_m
                .iter()
                .map(|v| {
                    let (m, sd) = stats::mean_std(v);
                    if r.arch.is_some() && v.len() > 1 {
                        format!("{m:.2} ± {sd:.2}")
                    } else {
                        format!("{m:.2}")
                    }
                })
                .collect();
            out += &format!(
                "| {} | {} |\n",
                r.arch.map_or("Strapdown INS".to_string(), |a| a.label()),
                cells.join(" | ")
            );
        }
    }
    s + "\nPer test trajectory, RMSE [m], mean ± std over seeds:\n"
        + &out
        + &paired_table(rows)
        + &calibration_table(rows)
}

/// The pairs compared: every method against QuadNet, every method against the one listed
/// before it, and a recipe variant (`-cos`, `-aug`, `-allimu`) against the same method trained
/// with the plain recipe on `IMU_1` when that row is in the table.
fn pairs(dr: &[&Row]) -> Vec<(usize, usize)> {
    let nets: Vec<usize> = (0..dr.len()).filter(|&i| dr[i].arch.is_some()).collect();
    let base = nets
        .iter()
        .copied()
        .find(|&i| dr[i].arch == Some(Method::ned(Arch::QuadNet)));
    let mut v = Vec::new();
    for (k, &i) in nets.iter().enumerate() {
        if let Some(b) = base.filter(|&b| b != i) {
            v.push((i, b));
        }
        if k > 0 {
            let j = nets[k - 1];
            if Some(j) != base && !v.contains(&(i, j)) {
                v.push((i, j));
            }
        }
        let plain = dr[i].arch.and_then(Method::plain_recipe);
        if let Some(j) = nets.iter().copied().find(|&j| {
            plain.is_some()
                && dr[j].arch.map(|m| Method {
                    only_dataset: None,
                    ..m
                }) == plain
        }) {
            if Some(j) != base && !v.contains(&(i, j)) {
                v.push((i, j));
            }
        }
    }
    v
}

/// Paired comparison: per pair the difference of the mean RMSE with its standard error from
/// the seed spreads, and per test trajectory the difference of the seed means.
fn paired_table(rows: &[Row]) -> String {
    let mut s = String::from(
 "\nPaired comparison (A − B; negative: A better). SE from the seed spreads, √(s_A²/n_A + s_B²/n_B); \"exceeds\" when |Δ| > 2 SE. Per trajectory: Δ of the seed means, * where it exceeds 2 SE of that trajectory's seeds.\n\n\
         | Dataset | A | B | Δ RMSE [m] | SE [m] | exceeds the seed spread | per trajectory Δ [m] | A better on |\n\
         |---|---|---|---|---|---|---|---|\n",
    );
    let mut any = false;
    for ds in DatasetId::ALL {
        let dr: Vec<&Row> = rows.iter().filter(|r| r.dataset == ds).collect();
        for (i, j) in pairs(&dr) {
            let (a, b) = (dr[i], dr[j]);
            let (Some(ma), Some(mb)) = (a.arch, b.arch) else {
                continue;
            };
            any = true;
            let d = stats::Diff::of(&a.rmse_per_seed_m, &b.rmse_per_seed_m);
            let per: Vec<stats::Diff> = a
                .per_traj_seed_m
                .iter()
                .zip(&b.per_traj_seed_m)
                .map(|(x, y)| stats::Diff::of(x, y))
                .collect();
            let cells: Vec<String> = per
                .iter()
                .map(|d| {
                    format!(
                        "{:+.2}{}",
                        d.delta_m,
                        if d.exceeds_spread() { "*" } else { "" }
                    )
                })
                .collect();
            let better = per.iter().filter(|d| d.delta_m < 0.0).count();
            let sig = per
                .iter()
                .filter(|d| d.delta_m < 0.0 && d.exceeds_spread())
                .count();
            let worse_sig = per
                .iter()
                .filter(|d| d.delta_m > 0.0 && d.exceeds_spread())
                .count();
            s += &format!(
                "| {} | {} | {} | {:+.2} | {:.2} | {} | {} | {better} of {} ({sig} beyond, {worse_sig} worse beyond 2 SE) |\n",
                ds.as_str().to_uppercase(),
                ma.label(),
                mb.label(),
                d.delta_m,
                d.se_m,
                if d.exceeds_spread() { "yes" } else { "no" },
                cells.join(", "),
                per.len()
            );
        }
    }
    if any {
        s
    } else {
        String::new()
    }
}

/// Calibration of the rows whose models predict their own σ.
fn calibration_table(rows: &[Row]) -> String {
    let cal: Vec<(&Row, &stats::Calibration)> = rows
        .iter()
        .filter_map(|r| r.calibration.as_ref().map(|c| (r, c)))
        .collect();
    if cal.is_empty() {
        return String::new();
    }
    let mut s = String::from(
 "\nCalibration of the predicted σ (per NED axis, pooled over seeds and test trajectories; Gaussian: 68.3 % within 1σ, 95.4 % within 2σ). Per window: the window's Δp error against its σ. Over the trajectory: the position error at each window end against √Σσ² of the windows so far (independent windows assumed).\n\n\
         | Dataset | Method | seeds | windows × axes | per window within 1σ / 2σ [%] | over the trajectory within 1σ / 2σ [%] | mean σ / RMS error per window [m] |\n\
         |---|---|---|---|---|---|---|\n",
    );
    for (r, c) in cal {
        let (w1, w2) = c.window_pct();
        let (t1, t2) = c.track_pct();
        let (ms, rms) = c.mean_sigma_and_rms_m();
        s += &format!(
            "| {} | {} | {} | {} | {w1:.1} / {w2:.1} | {t1:.1} / {t2:.1} | {ms:.3} / {rms:.3} |\n",
            r.dataset.as_str().to_uppercase(),
            r.arch.map_or(String::new(), |a| a.label()),
            r.rmse_per_seed_m.len(),
            c.windows
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rmse_skips_the_shared_start_and_is_3d() {
        let gt = [[0.0; 3], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]];
        let pr = [[0.0; 3], [1.0, 3.0, 4.0], [2.0, 0.0, 0.0]];
        // errors 5 and 0 → sqrt((25 + 0) / 2)
        assert!((rmse_3d(&gt, &pr) - (12.5f64).sqrt()).abs() < 1e-12);
    }

    #[test]
    fn table_gives_improvement_over_quadnet_and_none_for_ins() {
        let row = |arch: Option<Method>, m: f64| Row {
            dataset: DatasetId::D3,
            arch,
            rmse_per_seed_m: vec![m],
            mean_m: m,
            std_m: 0.0,
            per_traj_m: vec![("a".into(), m)],
            per_traj_seed_m: vec![vec![m]],
            calibration: None,
        };
        let rows = vec![
            row(Some(Method::ned(Arch::QuadNet)), 20.0),
            row(Some(Method::ned(Arch::Mh)), 15.0),
            row(None, 900.0),
        ];
        let t = markdown_table(&rows);
        assert!(
            t.contains("| D3 | MH-QuadPosNet | 1 | 15.00 ± 0.00 | 15.00 – 15.00 | 25.0 |"),
            "{t}"
        );
        assert!(
            t.contains("| D3 | Strapdown INS (context) | – | 900.0 | – | – |"),
            "{t}"
        );
        // one seed each: a difference, but no spread to judge it by
        assert!(
            t.contains("| D3 | MH-QuadPosNet | QuadNet (baseline) | -5.00 | 0.00 | no | -5.00 | 1 of 1 (0 beyond, 0 worse beyond 2 SE) |"),
            "{t}"
        );
        assert!(!t.contains("Calibration"), "{t}");
    }

    #[test]
    fn paired_comparison_says_when_a_difference_exceeds_the_seed_spread() {
        let row = |arch: Method, seeds: Vec<f64>, traj: Vec<Vec<f64>>| {
            let (m, sd) = stats::mean_std(&seeds);
            Row {
                dataset: DatasetId::D2,
                arch: Some(arch),
                rmse_per_seed_m: seeds,
                mean_m: m,
                std_m: sd,
                per_traj_m: vec![("a".into(), 0.0), ("b".into(), 0.0)],
                per_traj_seed_m: traj,
                calibration: Some(stats::Calibration::default()),
            }
        };
        let rows = vec![
            row(
                Method::ned(Arch::QuadNet),
                vec![20.0, 21.0, 22.0],
                vec![vec![20.0, 21.0, 22.0], vec![20.0, 21.0, 22.0]],
            ),
            row(
                Method::ned(Arch::Mh),
                vec![10.0, 11.0, 12.0],
                vec![vec![10.0, 11.0, 12.0], vec![15.0, 25.0, 35.0]],
            ),
        ];
        let t = markdown_table(&rows);
        assert!(
            t.contains("| D2 | MH-QuadPosNet | QuadNet (baseline) | -10.00 | 0.82 | yes | -10.00*, +4.00 | 1 of 2 (1 beyond, 0 worse beyond 2 SE) |"),
            "{t}"
        );
        assert!(t.contains("Calibration"), "{t}");
    }

    #[test]
    fn only_selects_test_runs_or_the_validation_runs() {
        let sf = SplitFile::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("models/split.toml"))
            .unwrap();
        let d3 = sf.get(DatasetId::D3);
        assert_eq!(selected_runs(d3, &[]), d3.test);
        assert_eq!(selected_runs(d3, &["val".into()]), d3.val);
        assert_eq!(d3.val.len(), 3);
        let one = vec![d3.test[1].clone(), d3.val[0].clone()];
        assert_eq!(selected_runs(d3, &one), one);
        // a training run is never selected
        let fit = d3.fit();
        assert!(selected_runs(d3, &[fit[0].clone()]).is_empty());
    }

    #[test]
    fn a_recipe_variant_is_compared_with_its_plain_recipe() {
        let row = |m: &str, v: f64| Row {
            dataset: DatasetId::D3,
            arch: Some(Method::parse(m).unwrap()),
            rmse_per_seed_m: vec![v, v + 1.0],
            mean_m: v + 0.5,
            std_m: 0.7,
            per_traj_m: vec![("a".into(), v)],
            per_traj_seed_m: vec![vec![v, v + 1.0]],
            calibration: None,
        };
        let rows = [
            row("quadnet", 12.0),
            row("mh-heading", 10.0),
            row("mh-heading+ens", 9.0),
            row("mh", 11.0),
            row("d3:mh-heading-cos", 8.0),
            row("d3:mh-heading-cos-aug", 7.0),
        ];
        let dr: Vec<&Row> = rows.iter().collect();
        let p = pairs(&dr);
        // each against QuadNet and the one before it, and the variants against mh-heading
        assert!(p.contains(&(4, 3)) && p.contains(&(4, 1)), "{p:?}");
        assert!(p.contains(&(5, 4)) && p.contains(&(5, 1)), "{p:?}");
        assert!(!p.contains(&(3, 1)) && !p.contains(&(2, 4)), "{p:?}");
        let t = markdown_table(&rows);
        assert!(
            t.contains("| D3 | MH-QuadPosNet (heading frame, cosine lr) | MH-QuadPosNet (heading frame) | -2.00 |"),
            "{t}"
        );
    }

    #[test]
    fn stacked_methods_parse_pair_with_the_imu_1_recipe_and_refuse_imus() {
        let s = Method::parse("d3:mh-heading-stack+ens").unwrap();
        assert!(s.stacked && s.heading && s.ensemble && !s.all_imus_trained);
        assert_eq!(s.stem(), "mh-heading-stack");
        assert_eq!(
            s.label(),
            "MH-QuadPosNet (heading frame, 4 IMUs stacked, seed ensemble)"
        );
        assert_eq!(
            s.plain_recipe(),
            Some(Method::parse("mh-heading+ens").unwrap())
        );
        // a stacked model sees every IMU already: no mean over IMUs of it
        assert!(Method::parse("mh-heading-stack+imus").is_none());
        assert!(!Method::parse("mh-heading").unwrap().stacked);
    }

    #[test]
    fn methods_parse_and_name_files() {
        let m = Method::parse("mh-heading").unwrap();
        assert_eq!(m.stem(), "mh-heading");
        assert!(Method::parse("quadnet-heading").is_none());
        let f = Method::parse("mh-heading-nll+imus").unwrap();
        assert!(f.heading && f.nll && f.fuse_imus);
        assert_eq!(f.stem(), "mh-heading-nll");
        assert_eq!(
            f.label(),
            "MH-QuadPosNet (heading frame, σ head, mean over IMUs)"
        );
        assert_eq!(Method::parse("quadnet+imus").unwrap().stem(), "quadnet");
        let e = Method::parse("mh-heading+ens+imus").unwrap();
        assert!(e.ensemble && e.fuse_imus && !e.nll);
        assert!(Method::parse("mh+bogus").is_none());
        let a = Method::parse("mh-heading-allimu+imus").unwrap();
        assert!(a.all_imus_trained && a.fuse_imus && a.heading);
        assert_eq!(a.stem(), "mh-heading-allimu");
        let c = Method::parse("mh-heading-allimu-cos-aug+ens").unwrap();
        assert!(c.cosine_lr && c.augmented && c.all_imus_trained && c.ensemble && !c.nll);
        assert_eq!(c.stem(), "mh-heading-allimu-cos-aug");
        assert_eq!(
            c.label(),
            "MH-QuadPosNet (heading frame, trained on all IMUs, cosine lr, augmented, seed ensemble)"
        );
        let d = Method::parse("mh-cos").unwrap();
        assert!(d.cosine_lr && !d.augmented && !d.heading);
        let r = Method::parse("mh-heading-augrot+imus").unwrap();
        assert!(r.rot_augmented && !r.augmented && r.fuse_imus);
        assert_eq!(r.stem(), "mh-heading-augrot");
        assert_eq!(
            r.label(),
            "MH-QuadPosNet (heading frame, augmented, rotation only, mean over IMUs)"
        );
        assert_eq!(
            r.plain_recipe(),
            Some(Method::parse("mh-heading+imus").unwrap())
        );
        assert_eq!(d.stem(), "mh-cos");
        // the suffixes come in one order only
        assert!(Method::parse("mh-aug-cos").is_none());
        let o = Method::parse("d3:mh-heading-cos+ens").unwrap();
        assert_eq!(o.only_dataset, Some(DatasetId::D3));
        assert_eq!(o.stem(), "mh-heading-cos");
        assert_eq!(
            o.plain_recipe(),
            Some(Method::parse("mh-heading+ens").unwrap())
        );
        assert_eq!(Method::parse("mh-heading").unwrap().plain_recipe(), None);
        assert_eq!(
            Method::parse("d2:mh-allimu+imus").unwrap().plain_recipe(),
            Some(Method::parse("mh+imus").unwrap())
        );
        assert!(Method::parse("d9:mh").is_none());
        let x = Method::parse("d3:mh-heading-ctx+ens").unwrap();
        assert!(x.context && x.heading && x.ensemble && !x.rot_augmented);
        assert_eq!(x.stem(), "mh-heading-ctx");
        assert_eq!(
            x.label(),
            "MH-QuadPosNet (heading frame, context of several windows, seed ensemble)"
        );
        assert_eq!(
            x.plain_recipe(),
            Some(Method::parse("mh-heading+ens").unwrap())
        );
        assert_eq!(
            Method::parse("mh-augrot-ctx").unwrap().stem(),
            "mh-augrot-ctx"
        );
        assert!(Method::parse("mh-ctx-augrot").is_none());
        let p = model_path(Path::new("m"), DatasetId::Cf, Method::ned(Arch::Sh), 2);
        assert_eq!(p, Path::new("m/cf-sh-s2.onnx"));
    }
}
