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

use crate::app::score::{horizontal_m, ErrorStats};
use crate::config::Config;
use crate::engine::regressor::Regressor;
use crate::engine::Engine;
use crate::report::svg::{Plot, Series};
use crate::sim::autopilot::{mode, ApEvent, AutopilotConfig, Interval};
use crate::sim::dataset::Dataset;
use crate::sim::lockstep::Lockstep;
use crate::sim::{Scenario, SeriesRow, Sim, SimConfig, SimReport};
use clap::Args;
use std::fmt::Write as _;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Instant;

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

/// The figures of `errs`; without any, a NaN final error.
fn stats(errs: &[f64]) -> ErrorStats {
    ErrorStats::of(errs).unwrap_or(ErrorStats {
        final_m: f64::NAN,
        rmse_m: 0.0,
        max_m: 0.0,
    })
}

/// Pure IMU integration (strapdown INS, flat-earth NED, no Earth rate) of the replayed IMU
/// from `t0_s`, started from truth: position, velocity and attitude at `t0_s`. Positions at
/// every IMU row from `t0_s` on, with their times.
pub fn strapdown(d: &Dataset, t0_s: f64, t1_s: f64) -> Vec<(f64, [f64; 3])> {
    let start = d.truth_at(t0_s);
    let mut ins =
        crate::eval::ins::Strapdown::new(start.rpy_rad, start.vel_ned_mps, start.pos_ned_m);
    let dt = 1.0 / crate::sim::dataset::ANSFL_IMU_RATE_HZ;
    let mut out = Vec::new();
    for row in d.imu.iter().filter(|r| r.t_s >= t0_s && r.t_s <= t1_s) {
        out.push((row.t_s, ins.pos_ned_m()));
        ins.step(row.acc_frd_mps2, row.gyro_frd_rps, dt);
    }
    out
}

/// Score a finished run over `outage`.
fn score(r: &SimReport, d: &Dataset, outage: Interval) -> Result<ScoreRows, DemoError> {
    let rows: Vec<&SeriesRow> = r
        .series
        .iter()
        .filter(|s| s.t_s >= outage.start_s && s.t_s < outage.end_s)
        .collect();
    let first = rows
        .first()
        .ok_or_else(|| DemoError::Failed("no samples inside the outage".into()))?;
    let t0 = first.t_s;
    let p0 = first.truth_ned_m;
    let v0 = d.truth_at(t0).vel_ned_mps;
    let ins = strapdown(d, t0, outage.end_s);
    let ins_at = |t: f64| -> [f64; 3] {
        let k = ins.partition_point(|(ti, _)| *ti <= t).saturating_sub(1);
        ins.get(k).map(|x| x.1).unwrap_or(p0)
    };
    let mut out = ScoreRows::default();
    let mut prev = p0;
    for s in rows {
        let dt = s.t_s - t0;
        let cv = [p0[0] + v0[0] * dt, p0[1] + v0[1] * dt, p0[2] + v0[2] * dt];
        let vpe = s
            .vpe_ned_m
            .ok_or_else(|| DemoError::Failed("no VPE reached the autopilot".into()))?;
        out.t_s.push(s.t_s);
        out.vpe.push(horizontal_m(vpe, s.truth_ned_m));
        out.ekf.push(horizontal_m(s.ekf_ned_m, s.truth_ned_m));
        out.unaided.push(
            s.unaided_ned_m
                .map(|u| horizontal_m(u, s.truth_ned_m))
                .unwrap_or(0.0),
        );
        out.cv.push(horizontal_m(cv, s.truth_ned_m));
        out.cv_track.push(cv);
        let ip = ins_at(s.t_s);
        out.ins.push(horizontal_m(ip, s.truth_ned_m));
        out.ins_track.push(ip);
        out.distance_m += horizontal_m(s.truth_ned_m, prev);
        prev = s.truth_ned_m;
    }
    Ok(out)
}

#[derive(Debug, Default)]
struct ScoreRows {
    t_s: Vec<f64>,
    vpe: Vec<f64>,
    ekf: Vec<f64>,
    unaided: Vec<f64>,
    cv: Vec<f64>,
    cv_track: Vec<[f64; 3]>,
    ins: Vec<f64>,
    ins_track: Vec<[f64; 3]>,
    distance_m: f64,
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

/// Progress of either runner, for the progress line.
#[derive(Debug, Clone, Copy, Default)]
struct Progress {
    t_s: f64,
    gps_ok: bool,
    source_set: u8,
    mode: u32,
    vpe_count: u64,
    vpe_err_h_m: Option<f64>,
}

fn run_lockstep(
    sim: Sim,
    cfg: &Config,
    regressor: Box<dyn Regressor>,
    duration_s: f64,
    show: &mut dyn FnMut(&Progress),
) -> (SimReport, Vec<ApEvent>) {
    let ids = crate::feed::addressing(cfg);
    let engine = Engine::new(cfg.engine_config(), Some(regressor));
    let mut ls = Lockstep::new(sim, engine, ids);
    ls.keep_outputs = false;
    ls.run_until((duration_s * 1e6) as u64, |sim, _| {
        let ap = sim.autopilot();
        show(&Progress {
            t_s: sim.t_us() as f64 * 1e-6,
            gps_ok: ap.gps_ok(sim.t_us()),
            source_set: ap.source_set(),
            mode: ap.mode(),
            vpe_count: ap.vpe_stats().count,
            vpe_err_h_m: ap.vpe_stats().last.map(|v| v.err_h_m),
        })
    });
    let events = ls.sim.take_events();
    (ls.sim.report(), events)
}

fn run_realtime(
    sim: Sim,
    cfg: &Config,
    regressor: Box<dyn Regressor>,
    show: &mut dyn FnMut(&Progress),
) -> Result<(SimReport, Vec<ApEvent>), DemoError> {
    use crate::app::live::{run_live, LiveOptions, LiveTaps};
    use crate::sim::server::{self, Endpoint, ServerConfig, SimProgress};
    use tokio_util::sync::CancellationToken;
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .map_err(|e| DemoError::Io(format!("tokio runtime: {e}")))?;
    rt.block_on(async {
        let mut cfg = cfg.clone();
        cfg.link.address = "udpin:127.0.0.1:0".into();
        cfg.record.enabled = false;
        let mut opts =
            LiveOptions::from_config(&cfg).map_err(|e| DemoError::Failed(e.to_string()))?;
        opts.regressor = Some(regressor);
        opts.stats_interval_ms = 0;
        let (open_tx, mut open_rx) = tokio::sync::mpsc::unbounded_channel();
        opts.taps = LiveTaps {
            opened: Some(open_tx),
            ..LiveTaps::default()
        };
        let daemon_token = CancellationToken::new();
        let daemon = tokio::spawn(run_live(opts, daemon_token.clone()));
        let local = tokio::time::timeout(std::time::Duration::from_secs(10), open_rx.recv())
            .await
            .ok()
            .flatten()
            .flatten()
            .ok_or_else(|| DemoError::Failed("the daemon's UDP link did not open".into()))?;
        let scfg = ServerConfig {
            endpoints: vec![Endpoint::UdpOut(([127, 0, 0, 1], local.port()).into())],
            ..ServerConfig::default()
        };
        let (_, sockets) = server::bind(&scfg)
            .await
            .map_err(|e| DemoError::Failed(e.to_string()))?;
        let (ptx, mut prx) = tokio::sync::watch::channel(SimProgress::default());
        let serve = tokio::spawn(server::serve(
            sim,
            scfg,
            sockets,
            CancellationToken::new(),
            Some(ptx),
        ));
        let mut last_t = -1.0;
        while prx.changed().await.is_ok() {
            let p = *prx.borrow();
            if p.t_s - last_t >= 1.0 {
                last_t = p.t_s;
                show(&Progress {
                    t_s: p.t_s,
                    gps_ok: p.gps_ok,
                    source_set: p.source_set,
                    mode: p.mode,
                    vpe_count: p.vpe_count,
                    vpe_err_h_m: p.last_vpe_err_h_m,
                });
            }
        }
        let (report, _) = serve
            .await
            .map_err(|e| DemoError::Failed(format!("simulator task: {e}")))?;
        daemon_token.cancel();
        match daemon.await {
            Ok(Ok(_)) => {}
            Ok(Err(e)) => return Err(DemoError::Failed(format!("daemon: {e}"))),
            Err(e) => return Err(DemoError::Failed(format!("daemon task: {e}"))),
        }
        Ok((report, Vec::new()))
    })
}

fn write_outputs(
    dir: &Path,
    r: &SimReport,
    sc: &ScoreRows,
    outage: Interval,
) -> Result<Vec<PathBuf>, DemoError> {
    let w = |name: &str, text: String| -> Result<PathBuf, DemoError> {
        let p = dir.join(name);
        std::fs::write(&p, text).map_err(|e| DemoError::Io(format!("{}: {e}", p.display())))?;
        Ok(p)
    };
    let series = crate::app::sim::series_csv(r).map_err(|e| DemoError::Io(e.to_string()))?;
    let mut files = vec![w("demo.csv", series)?];
    let ne = |f: &dyn Fn(&SeriesRow) -> Option<[f64; 3]>| -> Vec<(f64, f64)> {
        r.series
            .iter()
            .filter_map(|s| f(s).map(|p| (p[1], p[0])))
            .collect()
    };
    let in_outage = |s: &SeriesRow| s.t_s >= outage.start_s && s.t_s < outage.end_s;
    let track = Plot {
        title: "ANSFL Horizontal/path_4: GNSS lost, dead reckoning (top view)".into(),
        x_label: "East (m)".into(),
        y_label: "North (m)".into(),
        equal_aspect: true,
        series: vec![
            Series::new("truth (RTK)", "#222222", ne(&|s| Some(s.truth_ned_m))),
            Series::new(
                "QuadPosNet VPE during the outage",
                "#d62728",
                ne(&|s| if in_outage(s) { s.vpe_ned_m } else { None }),
            ),
            Series::new(
                "EKF without aiding (model)",
                "#1f77b4",
                ne(&|s| if in_outage(s) { s.unaided_ned_m } else { None }),
            )
            .dashed(),
            Series::new(
                "hold last GNSS velocity",
                "#2ca02c",
                sc.cv_track.iter().map(|p| (p[1], p[0])).collect(),
            )
            .dashed(),
        ],
    };
    files.push(w("demo-track.svg", track.to_svg())?);
    let pts = |v: &[f64]| sc.t_s.iter().copied().zip(v.iter().copied()).collect();
    let cap = sc
        .vpe
        .iter()
        .chain(&sc.cv)
        .chain(&sc.unaided)
        .copied()
        .fold(1.0, f64::max);
    let err = Plot {
        title: "Horizontal error against truth during the GNSS outage".into(),
        x_label: "time (s)".into(),
        y_label: "error (m)".into(),
        equal_aspect: false,
        series: vec![
            Series::new("QuadPosNet VPE", "#d62728", pts(&sc.vpe)),
            Series::new("EKF on VPE (source set 2)", "#ff7f0e", pts(&sc.ekf)).dashed(),
            Series::new("EKF without aiding (model)", "#1f77b4", pts(&sc.unaided)),
            Series::new("hold last GNSS velocity", "#2ca02c", pts(&sc.cv)),
            Series::new(
                "pure IMU integration (shown while < 2x the others)",
                "#9467bd",
                sc.t_s
                    .iter()
                    .copied()
                    .zip(sc.ins.iter().copied())
                    .take_while(|(_, e)| *e < 2.0 * cap)
                    .collect(),
            )
            .dashed(),
        ],
    };
    files.push(w("demo-error.svg", err.to_svg())?);
    #[derive(serde::Serialize)]
    struct ErrorRow {
        #[serde(serialize_with = "crate::report::csv::dp2")]
        t_s: f64,
        #[serde(serialize_with = "crate::report::csv::dp3")]
        err_vpe_m: f64,
        #[serde(serialize_with = "crate::report::csv::dp3")]
        err_ekf_m: f64,
        #[serde(serialize_with = "crate::report::csv::dp3")]
        err_unaided_m: f64,
        #[serde(serialize_with = "crate::report::csv::dp3")]
        err_const_vel_m: f64,
        #[serde(serialize_with = "crate::report::csv::dp3")]
        err_strapdown_m: f64,
    }
    let header = [
        "t_s",
        "err_vpe_m",
        "err_ekf_m",
        "err_unaided_m",
        "err_const_vel_m",
        "err_strapdown_m",
    ];
    let rows = (0..sc.t_s.len()).map(|i| ErrorRow {
        t_s: sc.t_s[i],
        err_vpe_m: sc.vpe[i],
        err_ekf_m: sc.ekf[i],
        err_unaided_m: sc.unaided[i],
        err_const_vel_m: sc.cv[i],
        err_strapdown_m: sc.ins[i],
    });
    let csv =
        crate::report::csv::to_string(&header, rows).map_err(|e| DemoError::Io(e.to_string()))?;
    files.push(w("demo-errors.csv", csv)?);
    Ok(files)
}

/// The printed summary.
pub fn summary(r: &DemoReport) -> String {
    let mut s = String::new();
    let dur = r.outage.end_s - r.outage.start_s;
    let _ = writeln!(
        s,
        "\nGNSS outage {:.0}..{:.0} s ({dur:.0} s, {:.0} m flown) on {}; model {}",
        r.outage.start_s, r.outage.end_s, r.outage_distance_m, r.trajectory, r.model
    );
    let _ = writeln!(
        s,
        "  {:<44} {:>9} {:>9} {:>9}",
        "horizontal error vs RTK truth", "final", "RMSE", "max"
    );
    let row = |s: &mut String, name: &str, e: &ErrorStats| {
        let _ = writeln!(
            s,
            "  {:<44} {:>7.1} m {:>7.1} m {:>7.1} m",
            name, e.final_m, e.rmse_m, e.max_m
        );
    };
    row(&mut s, "QuadPosNet dead reckoning (VPE sent)", &r.vpe);
    row(
        &mut s,
        "autopilot EKF fusing it (source set 2)",
        &r.ekf_on_vpe,
    );
    row(
        &mut s,
        "no aiding: EKF drift (SITL-calibrated model)",
        &r.ekf_unaided,
    );
    row(
        &mut s,
        "no aiding: hold last GNSS velocity",
        &r.constant_velocity,
    );
    row(
        &mut s,
        "no aiding: pure IMU integration (strapdown)",
        &r.strapdown,
    );
    let _ = writeln!(
        s,
        "  42007 set 2 reached the autopilot {} after the loss; back on GPS {}; mode at the end {}{}",
        r.switch_after_s
            .map(|t| format!("{t:.2} s"))
            .unwrap_or_else(|| "never".into()),
        r.switch_back_at_s
            .map(|t| format!("at {t:.1} s"))
            .unwrap_or_else(|| "not yet when the flight ended (the daemon first blends its offset out at [switching] blend_mps)".into()),
        mode::name(r.final_mode),
        if r.failsafe { " (EKF failsafe fired)" } else { "" }
    );
    let _ = writeln!(
        s,
        "  (without the switch the EKF failsafe would have landed the copter {:.0} s into the outage)",
        crate::sim::autopilot::FAILSAFE_AFTER_US as f64 * 1e-6
    );
    let files: Vec<String> = r.files.iter().map(|p| p.display().to_string()).collect();
    let _ = writeln!(s, "  wrote {}", files.join(", "));
    let _ = writeln!(s, "  finished in {:.1} s wall time", r.wall_s);
    let _ = writeln!(
        s,
        "  data: ANSFL quadrotor dataset (Hurwitz & Klein 2023), CC BY 4.0; see data/demo/README.md"
    );
    s
}

/// Load the model for the demo.
pub fn load_model(path: &Path) -> Result<Box<dyn Regressor>, DemoError> {
    crate::nn::TractRegressor::load(path)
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
