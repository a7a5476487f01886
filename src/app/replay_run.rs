//! The `replay` subcommand's driver, clap-free: a [`ReplayRequest`] in, outputs to `--outputs`
//! and the summary (text or JSON) out. The flags are parsed in `quadposnet::cli::replay`.

use crate::app::replay::{output_jsonl, replay_log, ReplayError, ReplayOptions, ReplaySummary};
use crate::engine::Engine;
use crate::io::tlog::DecodedTlog;
use std::io::Write;
use std::path::PathBuf;

/// The clock `--deny-gnss-from` / `--until` count seconds of, both from the log's first record.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum DenyTime {
    /// Record (log) seconds: the ground station's clock, what the summary's `time` line spans.
    #[default]
    Log,
    /// Flight-controller seconds (ATTITUDE `time_boot_ms`), the axis the summary prints the
    /// GNSS fix and gap lists on when a SITL log was recorded at a speed-up.
    Fc,
}

impl DenyTime {
    /// The name the command line takes (`log`, `fc`).
    pub fn name(self) -> &'static str {
        match self {
            DenyTime::Log => "log",
            DenyTime::Fc => "fc",
        }
    }
}

/// What `quadposnet replay` was asked to do.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayRequest {
    /// The tlog to replay.
    pub file: PathBuf,
    /// The vehicle's system id (None: the first HEARTBEAT whose autopilot is not INVALID).
    pub vehicle_sysid: Option<u8>,
    /// Pacing by record time: 0 = as fast as possible, 1 = real time.
    pub speed: f64,
    /// Export decoded streams as CSV files here.
    pub csv_dir: Option<PathBuf>,
    /// The summary as JSON instead of text.
    pub json: bool,
    /// Every engine output as one JSON line to this file.
    pub outputs: Option<PathBuf>,
    /// Hide GNSS from the engine from this many seconds after the log's start.
    pub deny_gnss_from: Option<f64>,
    /// ... until this many seconds after the start (None: the end of the log).
    pub until: Option<f64>,
    /// Which clock `deny_gnss_from` and `until` count seconds of.
    pub deny_time: DenyTime,
    /// Where the score (CSV + SVG plots) goes.
    pub score_dir: PathBuf,
    /// Do not score.
    pub no_score: bool,
    /// ONNX model to run (overrides `[model] path`).
    pub model: Option<PathBuf>,
    /// Write a Rerun recording here (feature `rerun`).
    pub rerun: Option<PathBuf>,
    /// The recording's truth (SIM_STATE) from this tlog of the same flight instead.
    pub rerun_truth: Option<PathBuf>,
}

impl ReplayRequest {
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

/// Run `replay` of `log` (`args.file`, read once by the caller) into `engine` (built by the
/// caller from the configuration, exactly as live mode builds it): outputs to `--outputs` (if
/// given), the summary to `out` (text or JSON).
pub fn run(
    args: &ReplayRequest,
    log: &DecodedTlog,
    cfg: &crate::config::Config,
    engine: Engine,
    out: &mut dyn Write,
    observer: &mut dyn FnMut(u64, &crate::engine::types::Output),
) -> Result<ReplaySummary, ReplayError> {
    let mut opts = args.options(cfg);
    if cfg.mavlink.signing() {
        opts.signing_key = Some(crate::io::keyfile::load_signing_key(
            &cfg.mavlink.signing_key_file,
        )?);
    }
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
    let summary = replay_log(log, &opts, engine, &mut |t_us, o| {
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
