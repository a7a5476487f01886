//! `quadposnet demo`: the whole system on a laptop, no hardware, no `../shared`: a real flight (ANSFL `Horizontal/path_4`, bundled) replayed by the simulated flight controller, the daemon with a committed QuadPosNet model against it, GNSS dropped mid-flight, scored against truth.
//!
//! By default both run in this process but talk like separate programs: the simulator
//! ([`crate::sim::server`]) sends to the live daemon ([`crate::app::live::run_live`], the same
//! code as `quadposnet run`) over UDP on 127.0.0.1 with ephemeral ports, in real time (the
//! flight is 40 s; the daemon stamps messages with its own clock). `--fast` instead runs the
//! engine and the simulator on one virtual clock ([`crate::sim::lockstep`]), every message still
//! crossing as MAVLink bytes through the same framer, decoder and encoder: deterministic, about
//! two seconds. At the end it prints the dead-reckoning error at the end of the outage next to
//! what no aiding would have given, and writes a CSV and two SVG plots.
//!
//! Here: the options, the report and the run; `runners.rs` the lock-step and real-time runs,
//! `baselines.rs` the score against truth with its baselines, `output.rs` the files and the
//! printed summary.

use crate::app::score::ErrorStats;
use crate::config::Config;
use crate::engine::regressor::Regressor;
use crate::sim::autopilot::{mode, ApEvent, AutopilotConfig, Interval};
use crate::sim::dataset::Dataset;
use crate::sim::{Scenario, Sim, SimConfig};
use clap::Args;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Instant;

mod baselines;
mod output;
mod runners;

pub use baselines::strapdown;
pub use output::summary;

use baselines::{score, stats};
use output::write_outputs;
use runners::{run_lockstep, run_realtime, Progress};

/// The committed models the demo looks for, in order. D3 = ANSFL Horizontal, trained with
/// `Horizontal/path_4` held out for testing (`models/split.toml`). First: the D3 QuadPosNet
/// (Δp NED) with the lowest *validation* MSE (`d3-sh-s2`, 0.90; chosen without looking at the
/// test trajectory), then the others as fallbacks.
pub const DEFAULT_MODELS: [&str; 4] = [
    "models/d3-sh-s2.onnx",
    "models/d3-mh-s0.onnx",
    "models/d3-sh-s0.onnx",
    "models/d3-quadnet-s0.onnx",
];

/// `quadposnet demo` arguments.
#[derive(Debug, Clone, Args)]
pub struct DemoArgs {
    /// ONNX model (its .toml sidecar beside it). Default: the first committed D3 model found
    /// (models/d3-sh-s2.onnx, d3-mh-s0, ...) in the working directory or the source tree.
    #[arg(long, value_name = "FILE")]
    pub model: Option<PathBuf>,
    /// GNSS outage START..END, seconds into the 40 s flight.
    #[arg(long, default_value = "8..35", value_parser = crate::app::sim::parse_interval)]
    pub outage: Interval,
    /// Output directory for demo.csv, demo-track.svg and demo-error.svg.
    #[arg(long, default_value = "demo-out")]
    pub out: PathBuf,
    /// Random seed of the simulator.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Replay another ANSFL trajectory folder instead of the bundled one.
    #[arg(long, value_name = "DIR")]
    pub dataset: Option<PathBuf>,
    /// No progress line (for logs and tests).
    #[arg(long)]
    pub quiet: bool,
    /// Lock-step on a virtual clock instead of real time over UDP (deterministic, ~2 s).
    #[arg(long)]
    pub fast: bool,
}

/// Why the demo could not run.
#[derive(Debug, thiserror::Error)]
pub enum DemoError {
    /// The model could not be found or loaded.
    #[error("model: {0}")]
    Model(String),
    /// The trajectory could not be loaded.
    #[error(transparent)]
    Dataset(#[from] crate::sim::dataset::DatasetError),
    /// An output file could not be written.
    #[error("{0}")]
    Io(String),
    /// The run did not do what the demo is for (a bug, reported instead of hidden).
    #[error("demo: {0}")]
    Failed(String),
}

/// What the demo measured.
#[derive(Debug, Clone, PartialEq)]
pub struct DemoReport {
    /// Trajectory replayed.
    pub trajectory: String,
    /// Model used.
    pub model: String,
    /// Outage, s.
    pub outage: Interval,
    /// Distance flown during the outage, m.
    pub outage_distance_m: f64,
    /// The daemon's VPE (QuadPosNet dead reckoning) against truth.
    pub vpe: ErrorStats,
    /// The autopilot's EKF (fusing that VPE on source set 2) against truth.
    pub ekf_on_vpe: ErrorStats,
    /// The simulated EKF with no aiding since the loss (SITL-calibrated drift model).
    pub ekf_unaided: ErrorStats,
    /// Holding the last GNSS velocity from the start of the outage.
    pub constant_velocity: ErrorStats,
    /// Pure IMU integration (strapdown) from the true state at the start of the outage.
    pub strapdown: ErrorStats,
    /// When the daemon's 42007 set 2 reached the autopilot, s after the GNSS loss.
    pub switch_after_s: Option<f64>,
    /// Back on source set 1 at, s.
    pub switch_back_at_s: Option<f64>,
    /// The copter's mode at the end.
    pub final_mode: u32,
    /// Failsafe to LAND happened.
    pub failsafe: bool,
    /// Wall time, s.
    pub wall_s: f64,
    /// Files written.
    pub files: Vec<PathBuf>,
}

/// Where the installers put the models' folder: `<prefix>/share/quadposnet` beside the
/// binary's `<prefix>/bin`, and the packaged `/usr/share/quadposnet`.
pub const INSTALLED_SHARE: &str = "/usr/share/quadposnet";

/// Find the model: the flag, else the first of [`DEFAULT_MODELS`] in the working directory,
/// the installed share folder (next to the binary's prefix, then [`INSTALLED_SHARE`]), or the
/// source tree.
pub fn resolve_model(flag: Option<&Path>) -> Result<PathBuf, DemoError> {
    if let Some(p) = flag {
        return Ok(p.to_path_buf());
    }
    let beside_binary = std::env::current_exe()
        .ok()
        .and_then(|exe| Some(exe.parent()?.parent()?.join("share/quadposnet")));
    let roots: Vec<PathBuf> = [Some(PathBuf::from(".")), beside_binary]
        .into_iter()
        .flatten()
        .chain([
            PathBuf::from(INSTALLED_SHARE),
            PathBuf::from(env!("CARGO_MANIFEST_DIR")),
        ])
        .collect();
    for m in DEFAULT_MODELS {
        for r in &roots {
            let p = r.join(m);
            if p.exists() {
                return Ok(p);
            }
        }
    }
    Err(DemoError::Model(format!(
        "none of {} found in ., {INSTALLED_SHARE} or the source tree (run from the \
         repository root or pass --model FILE)",
        DEFAULT_MODELS.join(", ")
    )))
}

/// Run the demo with an already loaded regressor (tests use doubles; the CLI loads the model).
pub fn run_demo_with(
    args: &DemoArgs,
    regressor: Box<dyn Regressor>,
    model_name: &str,
) -> Result<DemoReport, DemoError> {
    let wall = Instant::now();
    let dataset = match &args.dataset {
        Some(dir) => Dataset::load_ansfl_dir(dir, 1)?,
        None => Dataset::demo()?,
    };
    let duration_s = dataset.duration_s();
    let outage = args.outage;
    if outage.start_s >= duration_s {
        return Err(DemoError::Failed(format!(
            "the outage starts at {} s but the flight is {duration_s:.1} s",
            outage.start_s
        )));
    }
    let sim = Sim::new(
        SimConfig {
            autopilot: AutopilotConfig {
                gps_outages: vec![outage],
                ..Default::default()
            },
            seed: args.seed,
            ..Default::default()
        },
        Scenario::Dataset(Box::new(dataset.clone())),
    );
    let cfg = Config::default();
    let quiet = args.quiet;
    let tty = std::io::stderr().is_terminal() && !quiet;
    if !quiet {
        eprintln!(
            "demo: replaying {} ({duration_s:.0} s) through the simulated ArduCopter; daemon with {model_name}; GNSS lost {:.0}..{:.0} s; {}",
            dataset.name,
            outage.start_s,
            outage.end_s.min(duration_s),
            if args.fast {
                "lock-step on a virtual clock"
            } else {
                "real time over UDP on 127.0.0.1"
            }
        );
    }
    let mut last_line = -1i64;
    // a terminal gets an indicatif bar (position in 0.1 s of flight); logs a line every 5 s
    let bar = if tty {
        let pb = indicatif::ProgressBar::new((duration_s * 10.0).round() as u64);
        pb.set_style(
            indicatif::ProgressStyle::with_template("[{bar:30}] {msg}")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
                .progress_chars("#>."),
        );
        pb
    } else {
        indicatif::ProgressBar::hidden()
    };
    let mut show = |p: &Progress| {
        if quiet {
            return;
        }
        let line = format!(
            "{:4.0}/{duration_s:.0} s  GNSS {}  EKF set {} {}  VPE {}  last VPE {:5.1} m from truth",
            p.t_s,
            if p.gps_ok { "ok  " } else { "LOST" },
            p.source_set,
            mode::name(p.mode),
            p.vpe_count,
            p.vpe_err_h_m.unwrap_or(f64::NAN),
        );
        if tty {
            bar.set_position((p.t_s * 10.0).round() as u64);
            bar.set_message(line);
        } else if (p.t_s as i64) / 5 != last_line {
            last_line = (p.t_s as i64) / 5;
            eprintln!("{line}");
        }
    };
    let (report, mut events) = if args.fast {
        run_lockstep(sim, &cfg, regressor, duration_s, &mut show)
    } else {
        run_realtime(sim, &cfg, regressor, &mut show)?
    };
    bar.finish();
    events.extend(report.events.iter().cloned());
    let sc = score(&report, &dataset, outage)?;

    let sets: Vec<(f64, u8)> = events
        .iter()
        .filter_map(|e| match e {
            ApEvent::SourceSet { t_s, set } => Some((*t_s, *set)),
            _ => None,
        })
        .collect();
    let switch_after_s = sets
        .iter()
        .find(|(t, s)| *s == 2 && *t >= outage.start_s)
        .map(|(t, _)| t - outage.start_s);
    let switch_back_at_s = sets
        .iter()
        .find(|(t, s)| *s == 1 && *t >= outage.start_s)
        .map(|(t, _)| *t);
    let failsafe = events
        .iter()
        .any(|e| matches!(e, ApEvent::Mode { mode: m, .. } if *m == mode::LAND));

    std::fs::create_dir_all(&args.out)
        .map_err(|e| DemoError::Io(format!("{}: {e}", args.out.display())))?;
    let files = write_outputs(&args.out, &report, &sc, outage)?;
    let rep = DemoReport {
        trajectory: dataset.name.clone(),
        model: model_name.into(),
        outage: Interval {
            start_s: outage.start_s,
            end_s: outage.end_s.min(duration_s),
        },
        outage_distance_m: sc.distance_m,
        vpe: stats(&sc.vpe),
        ekf_on_vpe: stats(&sc.ekf),
        ekf_unaided: stats(&sc.unaided),
        constant_velocity: stats(&sc.cv),
        strapdown: stats(&sc.ins),
        switch_after_s,
        switch_back_at_s,
        final_mode: report.mode,
        failsafe,
        wall_s: wall.elapsed().as_secs_f64(),
        files,
    };
    Ok(rep)
}

/// Load the model for the demo.
pub fn load_model(path: &Path) -> Result<Box<dyn Regressor>, DemoError> {
    crate::nn::TractRegressor::load(path)
        .and_then(crate::nn::TractRegressor::for_engine)
        .map(|r| Box::new(r) as Box<dyn Regressor>)
        .map_err(|e| DemoError::Model(e.to_string()))
}

/// `quadposnet demo`: run, print the summary, return the report.
pub fn run_demo(args: &DemoArgs) -> Result<DemoReport, DemoError> {
    let path = resolve_model(args.model.as_deref())?;
    let reg = load_model(&path)?;
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| path.display().to_string());
    let r = run_demo_with(args, reg, &name)?;
    print!("{}", summary(&r));
    println!("  model file: {}", path.display());
    Ok(r)
}
