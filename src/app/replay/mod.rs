//! Replay: a tlog through `mav::decode` into `Engine::step`, exactly as live mode does it,
//! with a summary of what the file holds and an optional CSV export of the decoded streams.
//!
//! Every record goes to the same [`Feeder`] live mode uses, with its record time as receive
//! time (the tlog record time is the receive stamp the live recorder wrote), so decoding,
//! addressing and ticks are live mode's. Our own ids come from `[mavlink]` (as in live mode);
//! the vehicle's system id comes from the options or is detected: the system id of the first
//! HEARTBEAT whose autopilot is not `MAV_AUTOPILOT_INVALID` (ground stations, radios and
//! companions announce INVALID).
//! Replay runs as fast as possible unless a speed factor paces it by record time; pacing never
//! changes results.
//!
//! The file is read and decoded once ([`DecodedTlog`]); finding the vehicle, the denial check,
//! the replay and the scorer's reference all take that one buffer.
//!
//! The parts: [`feeding`] (the [`Replayer`]: records to the feeder), [`inspect`] (what the
//! file holds, folded into the summary), [`summary`] (the summary's types and names),
//! [`mod@csv`] (`--csv`), [`text`] (the summary as text or JSON, `--outputs` lines),
//! [`denial`] (`--deny-gnss-from` against the log). The subcommand's driver is
//! [`crate::app::replay_run`].

mod csv;
pub mod denial;
mod feeding;
mod inspect;
pub mod summary;
pub mod text;

pub use denial::{check_denial_inside, denial_fc_to_log_s};
pub use feeding::Replayer;
pub use summary::*;
pub use text::output_jsonl;

use crate::engine::types::Output;
use crate::engine::Engine;
use crate::io::tlog::{DecodedTlog, TlogError, TlogEvent};
use crate::mav::decode::Addressing;
use mavlink::dialects::ardupilotmega::{MavAutopilot, MavMessage};
use std::path::{Path, PathBuf};

/// How to replay.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayOptions {
    /// The vehicle's system id; `None` detects it from the first autopilot HEARTBEAT.
    pub vehicle_system_id: Option<u8>,
    /// The autopilot's component id (`[mavlink] vehicle_component_id`; 1; 0 = any).
    pub vehicle_component_id: u8,
    /// Our system id (`[mavlink] system_id`; 1 by default).
    pub our_system_id: u8,
    /// Our component id (`[mavlink] component_id`; 197 by default).
    pub our_component_id: u8,
    /// Pacing factor by record time: 0 = as fast as possible, 1 = real time.
    pub speed: f64,
    /// Tick period, µs.
    pub tick_period_us: u64,
    /// Write decoded IMU / GPS / attitude / local-position / SIM_STATE CSV files here.
    pub csv_dir: Option<PathBuf>,
    /// Check MAVLink 2 signatures with this key (`[mavlink] signing_key_file`), as live mode
    /// does; None: signatures are not checked.
    pub signing_key: Option<crate::mav::signing::SigningKey>,
    /// With a key: drop unsigned frames too (`[mavlink] require_signing`).
    pub require_signing: bool,
    /// Our signing link id (`[mavlink] signing_link_id`).
    pub signing_link_id: u8,
}

impl Default for ReplayOptions {
    fn default() -> Self {
        Self {
            vehicle_system_id: None,
            vehicle_component_id: 1,
            our_system_id: 1,
            our_component_id: 197,
            speed: 0.0,
            tick_period_us: crate::feed::TICK_PERIOD_US,
            csv_dir: None,
            signing_key: None,
            require_signing: false,
            signing_link_id: 0,
        }
    }
}

impl ReplayOptions {
    /// Our ids from `[mavlink]`, exactly as live mode takes them; the vehicle detected.
    pub fn from_config(cfg: &crate::config::Config) -> Self {
        Self {
            our_system_id: cfg.mavlink.system_id,
            our_component_id: cfg.mavlink.component_id,
            vehicle_component_id: cfg.mavlink.vehicle_component_id,
            require_signing: cfg.mavlink.require_signing,
            signing_link_id: cfg.mavlink.signing_link_id,
            ..Self::default()
        }
    }

    /// The feeder's addressing with `vehicle_system_id` as the vehicle.
    pub fn addressing(&self, vehicle_system_id: u8) -> Addressing {
        Addressing {
            vehicle_system_id,
            vehicle_component_id: self.vehicle_component_id,
            our_system_id: self.our_system_id,
            our_component_id: self.our_component_id,
        }
    }
}

/// Replay failed.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The tlog could not be read (or is not a tlog).
    #[error(transparent)]
    Tlog(#[from] TlogError),
    /// An output file (CSV, JSONL, stdout) could not be written.
    #[error("{}: {error}", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// What failed (shown in the message).
        error: std::io::Error,
    },
    /// A bad option value.
    #[error("invalid option: {0}")]
    Option(String),
    /// The signing key file cannot be used.
    #[error(transparent)]
    SigningKey(#[from] crate::io::keyfile::KeyFileError),
}

/// Find the vehicle: the system id of the first HEARTBEAT whose autopilot is not INVALID.
pub fn detect_vehicle_system_id(log: &DecodedTlog) -> Option<u8> {
    log.events.iter().find_map(|ev| {
        let TlogEvent::Record(r) = ev else {
            return None;
        };
        if r.frame.message_id != 0 {
            return None;
        }
        match r.frame.decode() {
            Ok(MavMessage::HEARTBEAT(hb))
                if hb.autopilot != MavAutopilot::MAV_AUTOPILOT_INVALID =>
            {
                Some(r.frame.system_id)
            }
            _ => None,
        }
    })
}

fn check_speed(opts: &ReplayOptions) -> Result<(), ReplayError> {
    if opts.speed >= 0.0 && opts.speed.is_finite() {
        return Ok(());
    }
    Err(ReplayError::Option(format!(
        "speed must be a finite number >= 0, got {}",
        opts.speed
    )))
}

/// Read `path` once and replay it into `engine` ([`replay_log`]).
pub fn replay_file(
    path: &Path,
    opts: &ReplayOptions,
    engine: Engine,
    on_output: &mut dyn FnMut(u64, &Output),
) -> Result<ReplaySummary, ReplayError> {
    check_speed(opts)?;
    replay_log(&DecodedTlog::read(path)?, opts, engine, on_output)
}

/// Replay a tlog read once into `engine`: every output goes to `on_output` with its engine
/// time. This is the entry point the `replay` subcommand uses.
pub fn replay_log(
    log: &DecodedTlog,
    opts: &ReplayOptions,
    engine: Engine,
    on_output: &mut dyn FnMut(u64, &Output),
) -> Result<ReplaySummary, ReplayError> {
    check_speed(opts)?;
    let (vehicle, source) = match opts.vehicle_system_id {
        Some(v) => (Some(v), VehicleIdSource::Configured),
        None => match detect_vehicle_system_id(log) {
            Some(v) => (Some(v), VehicleIdSource::Detected),
            None => (None, VehicleIdSource::NotFound),
        },
    };
    let mut rp = Replayer::new(engine, vehicle, opts)?;
    let pace = (opts.speed > 0.0).then(std::time::Instant::now);
    let mut first_t_us = None;
    for ev in &log.events {
        if let Some(start) = pace {
            let t = ev.record().t_us;
            let t0 = *first_t_us.get_or_insert(t);
            let due =
                std::time::Duration::from_secs_f64(t.saturating_sub(t0) as f64 * 1e-6 / opts.speed);
            let now = start.elapsed();
            if due > now {
                std::thread::sleep(due - now);
            }
        }
        rp.feed(ev, on_output)?;
    }
    let mut summary = rp.finish(&log.stats)?;
    summary.file = log.path.display().to_string();
    summary.bytes = log.bytes_read;
    summary.vehicle_id_source = Some(source);
    Ok(summary)
}
