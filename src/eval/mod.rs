//! Evaluation as in §IV of the paper: per test trajectory, chain the predicted Δp from the GT
//! start point over non-overlapping windows, compare with GT at the window ends (3D RMSE),
//! average over test trajectories, then mean ± std over seeds; Markdown table and SVG plots.

pub mod ins;
pub mod outages;
pub mod plot;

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

/// A row of the table: an architecture and, for SH/MH, the output frame it was trained in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Method {
    pub arch: Arch,
    /// Trained on heading-frame Δp (`-heading` models) instead of NED Δp (the paper's).
    pub heading: bool,
}

impl Method {
    /// A NED (paper) model of `arch`.
    pub const fn ned(arch: Arch) -> Self {
        Method {
            arch,
            heading: false,
        }
    }
    /// Parses `sh`, `mh`, `quadnet`, `sh-heading`, `mh-heading`.
    pub fn parse(s: &str) -> Option<Self> {
        let s = s.trim().to_ascii_lowercase();
        match s.strip_suffix("-heading") {
            Some(a) => match Arch::parse(a)? {
                Arch::QuadNet => None,
                arch => Some(Method {
                    arch,
                    heading: true,
                }),
            },
            None => Arch::parse(&s).map(Method::ned),
        }
    }
    /// File-name form, e.g. `mh` or `mh-heading`.
    pub fn stem(self) -> String {
        if self.heading {
            format!("{}-heading", self.arch.as_str())
        } else {
            self.arch.as_str().to_string()
        }
    }
    /// Table label.
    pub fn label(self) -> String {
        if self.heading {
            format!("{} (heading frame)", self.arch.label())
        } else {
            self.arch.label().to_string()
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
    let len = reg.meta().window;
    let kind = reg.meta().output;
    let mut out = Vec::new();
    for t in trajs {
        let w = make_windows(&[t], len, len);
        let mut p = t.pos_ned_m[0];
        let mut gt = vec![p];
        let mut pred = vec![p];
        for i in 0..w.count() {
            let raw = reg
                .run_raw(w.input(i))
                .map_err(|e| EvalError::Predict(t.name.clone(), e))?;
            let d = raw_to_ned(kind, &raw, w.yaw0_rad[i]);
            for c in 0..3 {
                p[c] += d[c];
            }
            pred.push(p);
            gt.push(t.pos_ned_m[w.start[i] + len]);
        }
        out.push(TrajResult {
            name: t.name.clone(),
            rmse_m: rmse_3d(&gt, &pred),
            gt_ned_m: gt,
            pred_ned_m: pred,
        });
    }
    Ok(out)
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
            }
        })
        .collect()
}

/// Arguments of [`eval`].
#[derive(Debug, Clone)]
pub struct EvalArgs {
    pub datasets: Vec<DatasetId>,
    pub archs: Vec<Method>,
    pub seeds: u64,
    /// Folder holding `<dataset>-<arch>-s<seed>.onnx` and `split.toml`.
    pub models_dir: PathBuf,
    pub data_root: PathBuf,
    /// Where the Markdown table and plots go.
    pub out_dir: PathBuf,
    /// Restrict to these test trajectories (empty: all).
    pub only: Vec<String>,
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

fn mean_std(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    if v.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let m = v.iter().sum::<f64>() / n;
    let var = if v.len() > 1 {
        v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0)
    } else {
        0.0
    };
    (m, var.sqrt())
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
        let names: Vec<String> = split
            .test
            .iter()
            .filter(|n| args.only.is_empty() || args.only.contains(n))
            .cloned()
            .collect();
        let test = load_trajectories(&args.data_root, ds, split, &names, ImuIndex::default())?;
        let mut tracks: Vec<(String, Vec<TrajResult>)> = Vec::new();
        for &arch in &args.archs {
            let mut per_seed = Vec::new();
            let mut per_traj = vec![0.0; test.len()];
            for seed in 0..args.seeds {
                let mut reg = TractRegressor::load(&model_path(&args.models_dir, ds, arch, seed))?;
                let res = evaluate_regressor(&mut reg, &test)?;
                for (a, r) in per_traj.iter_mut().zip(&res) {
                    *a += r.rmse_m / args.seeds as f64;
                }
                per_seed.push(res.iter().map(|r| r.rmse_m).sum::<f64>() / res.len().max(1) as f64);
                if seed == 0 {
                    tracks.push((arch.label(), res));
                }
            }
            let (mean_m, std_m) = mean_std(&per_seed);
            rows.push(Row {
                dataset: ds,
                arch: Some(arch),
                rmse_per_seed_m: per_seed,
                mean_m,
                std_m,
                per_traj_m: names.iter().cloned().zip(per_traj).collect(),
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
            per_traj_m: names.iter().cloned().zip(r).collect(),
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
    let markdown = markdown_table(&rows, args.seeds);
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

/// The table in the paper's form, plus seeds and per-trajectory detail.
pub fn markdown_table(rows: &[Row], seeds: u64) -> String {
    let mut s = format!(
        "| Dataset | Method | RMSE [m], mean ± std over {seeds} seeds | Improvement over QuadNet [%] | per seed [m] |\n|---|---|---|---|---|\n"
    );
    for r in rows {
        let base = rows
            .iter()
            .find(|b| b.dataset == r.dataset && b.arch == Some(Method::ned(Arch::QuadNet)))
            .map(|b| b.mean_m);
        let imp = match (r.arch, base) {
            (Some(m), Some(b)) if m.arch != Arch::QuadNet && b > 0.0 => {
                format!("{:.1}", 100.0 * (b - r.mean_m) / b)
            }
            _ => "–".to_string(),
        };
        let (label, rmse, seeds_s) = match r.arch {
            Some(a) => (
                a.label(),
                format!("{:.2} ± {:.2}", r.mean_m, r.std_m),
                r.rmse_per_seed_m
                    .iter()
                    .map(|v| format!("{v:.2}"))
                    .collect::<Vec<_>>()
                    .join(", "),
            ),
            None => (
                "Strapdown INS (context)".to_string(),
                format!("{:.1}", r.mean_m),
                "deterministic".to_string(),
            ),
        };
        s += &format!(
            "| {} | {label} | {rmse} | {imp} | {seeds_s} |\n",
            r.dataset.as_str().to_uppercase()
        );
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
            out += &format!(
                "| {} | {} |\n",
                r.arch.map_or("Strapdown INS".to_string(), |a| a.label()),
                r.per_traj_m
                    .iter()
                    .map(|(_, v)| format!("{v:.2}"))
                    .collect::<Vec<_>>()
                    .join(" | ")
            );
        }
    }
    s + "\nPer test trajectory (mean over seeds), RMSE [m]:\n" + &out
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
        };
        let rows = vec![
            row(Some(Method::ned(Arch::QuadNet)), 20.0),
            row(Some(Method::ned(Arch::Mh)), 15.0),
            row(None, 900.0),
        ];
        let t = markdown_table(&rows, 1);
        assert!(
            t.contains("| D3 | MH-QuadPosNet | 15.00 ± 0.00 | 25.0 |"),
            "{t}"
        );
        assert!(
            t.contains("| D3 | Strapdown INS (context) | 900.0 | – |"),
            "{t}"
        );
    }

    #[test]
    fn methods_parse_and_name_files() {
        let m = Method::parse("mh-heading").unwrap();
        assert_eq!(m.stem(), "mh-heading");
        assert!(Method::parse("quadnet-heading").is_none());
        let p = model_path(Path::new("m"), DatasetId::Cf, Method::ned(Arch::Sh), 2);
        assert_eq!(p, Path::new("m/cf-sh-s2.onnx"));
    }
}
