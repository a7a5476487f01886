//! The live shell's counters (the feeder's copied in, plus the queues' own) and the periodic
//! INFO stats line.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

use tokio::time::MissedTickBehavior;
use tokio_util::sync::CancellationToken;
use tracing::{info, warn};

use super::LOG_TARGET;
use crate::feed::FeedCounters;
use crate::io::reconnect::LinkCounters;
use crate::io::recorder::RecorderHandle;
use crate::mav::decode::Addressing;

/// Counters of the live shell (the link keeps its own in [`LinkCounters`]).
#[derive(Debug, Default)]
pub struct ShellCounters {
    /// Inputs handed to the engine (frames, link events, ticks).
    pub engine_inputs: AtomicU64,
    /// Times the engine task found its input queue full (the link was waiting on it).
    pub engine_queue_full: AtomicU64,
    /// Highest engine input queue depth seen.
    pub engine_queue_high_water: AtomicU64,
    /// Ticks sent (periods with no other input).
    pub ticks: AtomicU64,
    /// Frames from systems other than the vehicle (counted and ignored).
    pub other_system: AtomicU64,
    /// Commands/acks addressed to someone else.
    pub not_for_us: AtomicU64,
    /// Message types the engine does not use.
    pub unused: AtomicU64,
    /// Messages with invalid content (e.g. HIGHRES_IMU without its accel/gyro bits).
    pub invalid: AtomicU64,
    /// Frames whose payload would not parse.
    pub decode_errors: AtomicU64,
    /// Vehicle (autopilot) HEARTBEATs handed to the engine.
    pub vehicle_heartbeats: AtomicU64,
    /// Frames dropped for their signature.
    pub signature_refused: AtomicU64,
    /// Frames with a valid signature.
    pub signed_valid: AtomicU64,
    /// Outputs the engine produced.
    pub outputs: AtomicU64,
    /// Outputs dropped because the tx queue was full.
    pub outputs_dropped: AtomicU64,
    /// Outputs with no MAVLink encoding.
    pub outputs_unencodable: AtomicU64,
    /// Frames encoded and handed to the link.
    pub frames_encoded: AtomicU64,
}

/// A plain copy of [`ShellCounters`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ShellCountersSnapshot {
    /// Inputs handed to the engine.
    pub engine_inputs: u64,
    /// Engine queue full events.
    pub engine_queue_full: u64,
    /// Engine queue high-water mark.
    pub engine_queue_high_water: u64,
    /// Ticks sent.
    pub ticks: u64,
    /// Other-system frames ignored.
    pub other_system: u64,
    /// Not addressed to us.
    pub not_for_us: u64,
    /// Unused message types.
    pub unused: u64,
    /// Invalid content.
    pub invalid: u64,
    /// Unparseable payloads.
    pub decode_errors: u64,
    /// Vehicle HEARTBEATs.
    pub vehicle_heartbeats: u64,
    /// Dropped for their signature.
    pub signature_refused: u64,
    /// Validly signed.
    pub signed_valid: u64,
    /// Engine outputs.
    pub outputs: u64,
    /// Outputs dropped (tx queue full).
    pub outputs_dropped: u64,
    /// Outputs that are not messages.
    pub outputs_unencodable: u64,
    /// Frames encoded.
    pub frames_encoded: u64,
}

impl ShellCounters {
    /// Read all counters.
    pub fn snapshot(&self) -> ShellCountersSnapshot {
        let g = |a: &AtomicU64| a.load(Ordering::Relaxed);
        ShellCountersSnapshot {
            engine_inputs: g(&self.engine_inputs),
            engine_queue_full: g(&self.engine_queue_full),
            engine_queue_high_water: g(&self.engine_queue_high_water),
            ticks: g(&self.ticks),
            other_system: g(&self.other_system),
            not_for_us: g(&self.not_for_us),
            unused: g(&self.unused),
            invalid: g(&self.invalid),
            decode_errors: g(&self.decode_errors),
            vehicle_heartbeats: g(&self.vehicle_heartbeats),
            signature_refused: g(&self.signature_refused),
            signed_valid: g(&self.signed_valid),
            outputs: g(&self.outputs),
            outputs_dropped: g(&self.outputs_dropped),
            outputs_unencodable: g(&self.outputs_unencodable),
            frames_encoded: g(&self.frames_encoded),
        }
    }
}

impl ShellCounters {
    /// Copy the feeder's counters (the feeder is the one place that counts them).
    pub(super) fn sync(&self, c: &FeedCounters) {
        let set = |a: &AtomicU64, v: u64| a.store(v, Ordering::Relaxed);
        set(&self.engine_inputs, c.inputs_total());
        set(&self.ticks, c.ticks());
        set(&self.other_system, c.other_system);
        set(&self.not_for_us, c.not_for_us);
        set(&self.unused, c.unused);
        set(&self.invalid, c.invalid);
        set(&self.decode_errors, c.decode_errors);
        set(&self.signature_refused, c.signature_refused);
        set(&self.vehicle_heartbeats, c.heartbeats());
        set(&self.signed_valid, c.signed_valid);
        set(&self.outputs, c.outputs_total());
    }
}

pub(super) fn bump(a: &AtomicU64) {
    a.fetch_add(1, Ordering::Relaxed);
}

/// Every `interval_ms` (0: never) the stats line, and a warning while no HEARTBEAT came.
pub(super) async fn stats_task(
    (address, ids): (String, Addressing),
    interval_ms: u64,
    link: Arc<LinkCounters>,
    shell: Arc<ShellCounters>,
    recorder: Option<RecorderHandle>,
    cancel: CancellationToken,
) {
    if interval_ms == 0 {
        return;
    }
    let mut every = tokio::time::interval(Duration::from_millis(interval_ms));
    every.set_missed_tick_behavior(MissedTickBehavior::Skip);
    every.tick().await;
    loop {
        tokio::select! {
            biased;
            _ = cancel.cancelled() => break,
            _ = every.tick() => {}
        }
        let l = link.snapshot();
        let s = shell.snapshot();
        if s.vehicle_heartbeats == 0 {
            warn!(
                target: LOG_TARGET,
                address = %address,
                vehicle_sysid = ids.vehicle_system_id,
                vehicle_compid = ids.vehicle_component_id,
                rx_frames = l.rx_frames,
                "waiting for a HEARTBEAT from the autopilot (system {}, component {}) on {address}: \
                 check the link and [mavlink] vehicle_system_id / vehicle_component_id",
                ids.vehicle_system_id,
                ids.vehicle_component_id
            );
        }
        info!(
            target: LOG_TARGET,
            rx_frames = l.rx_frames,
            rx_bytes = l.rx_bytes,
            garbage_bytes = l.rx_garbage_bytes,
            bad_crc = l.rx_bad_crc,
            unknown_id = l.rx_unknown,
            other_system = s.other_system,
            not_for_us = s.not_for_us,
            signature_refused = s.signature_refused,
            signed_valid = s.signed_valid,
            tx_frames = l.tx_frames,
            tx_dropped_no_peer = l.tx_dropped_no_peer,
            tx_dropped_down = l.tx_dropped_down,
            outputs_dropped = s.outputs_dropped,
            engine_queue_high_water = s.engine_queue_high_water,
            engine_queue_full = s.engine_queue_full,
            link_ups = l.ups,
            link_downs = l.downs,
            "stats"
        );
        if let Some(r) = recorder.as_ref().map(RecorderHandle::stats) {
            info!(
                target: LOG_TARGET,
                frames_written = r.frames_written,
                dropped_queue_full = r.dropped_queue_full,
                dropped_write_error = r.dropped_write_error,
                write_errors = r.write_errors,
                file = ?r.current_file,
                "recorder stats"
            );
        }
    }
}
