//! The `replay` subcommand: clap arguments and the driver that prints the summary.

use crate::app::replay::{output_jsonl, replay_file, ReplayError, ReplayOptions, ReplaySummary};
use crate::engine::Engine;
use clap::Args;
use std::io::Write;
use std::path::PathBuf;

/// `quadposnet replay FILE.tlog`: feed a tlog through the engine and summarise it.
#[derive(Debug, Clone, Args)]
pub struct ReplayArgs {
    /// The tlog to replay (ours, MAVProxy's, Mission Planner's, mavlink-router's, QGC's).
    #[arg(value_name = "FILE.tlog")]
    pub file: PathBuf,
    /// The vehicle's system id (default: the first HEARTBEAT whose autopilot is not INVALID).
    #[arg(long, value_name = "ID")]
    pub vehicle_sysid: Option<u8>,
    /// Pace by record time: 0 = as fast as possible, 1 = real time, 2 = twice as fast.
    #[arg(long, default_value_t = 0.0, value_name = "X")]
    pub speed: f64,
    /// Export decoded IMU / GPS / attitude / local-position (and SIM_STATE) CSV files here.
    #[arg(long, value_name = "DIR")]
    pub csv_dir: Option<PathBuf>,
    /// Print the summary as JSON instead of text.
    #[arg(long)]
    pub json: bool,
    /// Write every engine output as one JSON line to this file.
    #[arg(long, value_name = "FILE.jsonl")]
    pub outputs: Option<PathBuf>,
    /// Hide GNSS from the engine from this many seconds after the log's start (scored then).
    #[arg(long, value_name = "SECONDS", value_parser = crate::cli::parse_duration_s)]
    pub deny_gnss_from: Option<f64>,
    /// ... until this many seconds after the start (default: the end of the log).
    #[arg(long, value_name = "SECONDS", value_parser = crate::cli::parse_duration_s)]
    pub until: Option<f64>,
    /// Where the score (CSV + SVG plots) goes.
    #[arg(long, value_name = "DIR", default_value = "out/replay")]
    pub score_dir: PathBuf,
    /// Do not score (no truth pass, no files).
    #[arg(long)]
    pub no_score: bool,
    /// ONNX model to run (overrides `[model] path`).
    #[arg(long, value_name = "FILE")]
    pub model: Option<PathBuf>,
}

impl ReplayArgs {
    /// The replay options these flags ask for, our ids from `[mavlink]` as live mode takes
    /// them (`--vehicle-sysid`, as `run --vehicle-sysid`, sets our system id too).
    pub fn options(&self, cfg: &crate::config::Config) -> ReplayOptions {
        let base = ReplayOptions::from_config(cfg);
        ReplayOptions {
            vehicle_system_id: self.vehicle_sysid,
            our_system_id: self.vehicle_sysid.unwrap_or(base.our_system_id),
            speed: self.speed,
            csv_dir: self.csv_dir.clone(),
            ..base
        }
    }
}

/// Run `replay` into `engine` (built by the caller from the configuration, exactly as live
/// mode builds it): outputs to `--outputs` (if given), the summary to `out` (text or JSON).
pub fn run(
    args: &ReplayArgs,
    cfg: &crate::config::Config,
    engine: Engine,
    out: &mut dyn Write,
    observer: &mut dyn FnMut(u64, &crate::engine::types::Output),
) -> Result<ReplaySummary, ReplayError> {
    let opts = args.options(cfg);
    let mut jsonl = match &args.outputs {
        Some(p) => {
            let f = std::fs::File::create(p).map_err(|source| ReplayError::Write {
                path: p.clone(),
                error: source,
            })?;
            Some((p.clone(), std::io::BufWriter::new(f)))
        }
        None => None,
    };
    let mut write_err: Option<ReplayError> = None;
    let summary = replay_file(&args.file, &opts, engine, &mut |t_us, o| {
        observer(t_us, o);
        if let Some((p, w)) = jsonl.as_mut() {
            if write_err.is_none() {
                if let Err(source) = writeln!(w, "{}", output_jsonl(t_us, o)) {
                    write_err = Some(ReplayError::Write {
                        path: p.clone(),
                        error: source,
                    });
                }
            }
        }
    })?;
    if let Some(e) = write_err {
        return Err(e);
    }
    if let Some((p, mut w)) = jsonl {
        w.flush()
            .map_err(|error| ReplayError::Write { path: p, error })?;
    }
    let text = if args.json {
        summary.to_json() + "\n"
    } else {
        summary.to_text()
    };
    out.write_all(text.as_bytes())
        .map_err(|source| ReplayError::Write {
            path: PathBuf::from("<stdout>"),
            error: source,
        })?;
    Ok(summary)
}
