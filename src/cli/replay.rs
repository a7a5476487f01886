//! `quadposnet replay` flags (clap), converted to the clap-free [`ReplayRequest`].

use crate::app::replay_run::{DenyTime, ReplayRequest};
use clap::builder::{PossibleValuesParser, TypedValueParser};
use clap::Args;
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
    #[arg(long, value_name = "SECONDS", value_parser = super::parse_duration_s)]
    pub deny_gnss_from: Option<f64>,
    /// ... until this many seconds after the start (default: the end of the log).
    #[arg(long, value_name = "SECONDS", value_parser = super::parse_duration_s)]
    pub until: Option<f64>,
    /// The clock of --deny-gnss-from / --until: `log` = record seconds (the summary's `time`
    /// line), `fc` = flight-controller seconds (ATTITUDE time_boot_ms; the axis the summary
    /// uses for a SITL log recorded at a speed-up). Both count from the log's first record.
    #[arg(
        long,
        value_name = "CLOCK",
        default_value = "log",
        value_parser = PossibleValuesParser::new(["log", "fc"])
            .map(|s| if s == "fc" { DenyTime::Fc } else { DenyTime::Log })
    )]
    pub deny_time: DenyTime,
    /// Where the score (CSV + SVG plots) goes.
    #[arg(long, value_name = "DIR", default_value = "out/replay")]
    pub score_dir: PathBuf,
    /// Do not score (no truth pass, no files).
    #[arg(long)]
    pub no_score: bool,
    /// ONNX model to run (overrides `[model] path`).
    #[arg(long, value_name = "FILE")]
    pub model: Option<PathBuf>,
    /// Write a Rerun recording (truth, EKF, VPE and σ, plan, GNSS, events) to this file
    /// (needs a build with `--features rerun`).
    #[arg(long, value_name = "FILE.rrd")]
    pub rerun: Option<PathBuf>,
    /// With --rerun: the recording's truth (SIM_STATE) from this tlog of the same flight, on
    /// the same clock (e.g. the ground station's, when FILE.tlog is the daemon's own recording,
    /// whose link carries no SIM_STATE).
    #[arg(long, value_name = "FILE.tlog", requires = "rerun")]
    pub rerun_truth: Option<PathBuf>,
}

impl ReplayArgs {
    /// The clap-free request.
    pub fn to_request(&self) -> ReplayRequest {
        ReplayRequest {
            file: self.file.clone(),
            vehicle_sysid: self.vehicle_sysid,
            speed: self.speed,
            csv_dir: self.csv_dir.clone(),
            json: self.json,
            outputs: self.outputs.clone(),
            deny_gnss_from: self.deny_gnss_from,
            until: self.until,
            deny_time: self.deny_time,
            score_dir: self.score_dir.clone(),
            no_score: self.no_score,
            model: self.model.clone(),
            rerun: self.rerun.clone(),
            rerun_truth: self.rerun_truth.clone(),
        }
    }
}
