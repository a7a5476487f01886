//! The engine task: the only owner of the [`Feeder`]. Link events and the passing of time in
//! (the tick timer fires [`TICK_GRACE_US`] after the feeder's deadline), outputs encoded,
//! signed and queued to the link, the journal told.

use std::sync::atomic::Ordering;
use std::sync::Arc;

use tokio::sync::mpsc;
use tokio::time::Instant;
use tokio_util::sync::CancellationToken;
use tracing::{debug, warn};

use super::counters::{bump, ShellCounters};
use super::{LiveTaps, ENGINE_QUEUE_LEN, LOG_TARGET, TICK_GRACE_US};
use crate::engine::regressor::Regressor;
use crate::engine::types::{LinkEvent, Output};
use crate::engine::{Engine, EngineConfig};
use crate::feed::{FeedConfig, Feeder};
use crate::io::clock;
use crate::io::reconnect::LinkRx;
use crate::mav::decode::Addressing;
use crate::mav::encode::encode;
use crate::mav::frame::{encode_v2, FrameEvent};

/// What the engine task needs besides its channels.
pub(super) struct EngineSpec {
    pub(super) cfg: EngineConfig,
    pub(super) regressor: Option<Box<dyn Regressor>>,
    pub(super) ids: Addressing,
    pub(super) tick_period_us: u64,
    pub(super) signing: Option<crate::mav::signing::Signing>,
    pub(super) require_signing: bool,
}

/// The feeder and what goes around each call: taps, counters, event logging, encoding.
struct Stepper {
    feeder: Feeder,
    fed: Vec<(u64, Output)>,
    frames_tx: mpsc::Sender<Vec<u8>>,
    ids: Addressing,
    shell: Arc<ShellCounters>,
    taps: LiveTaps,
    started: Instant,
    sequence: u8,
    warned_full: bool,
    /// The link came up: stepped at the receive stamp of the frame that brought it up (the
    /// link sends `Up` just before that frame), so that frame's time is not clamped to ours.
    up_pending: bool,
}

impl Stepper {
    /// Hand one link event to the feeder and queue what the engine produced to the link.
    fn handle(&mut self, ev: LinkRx) {
        match ev {
            LinkRx::Opened { local } => {
                debug!(target: LOG_TARGET, ?local, "link opened");
                if let Some(t) = &self.taps.opened {
                    let _ = t.send(local);
                }
                return;
            }
            LinkRx::Up => {
                self.up_pending = true;
                return;
            }
            LinkRx::Down(_) => {
                self.up_pending = false;
                self.feeder
                    .on_link(clock::now_us(), LinkEvent::Down, &mut self.fed);
            }
            LinkRx::Frame { rx_t_us, event } => {
                if std::mem::take(&mut self.up_pending) {
                    self.feeder.on_link(rx_t_us, LinkEvent::Up, &mut self.fed);
                }
                match event {
                    // unknown message ids are counted by the link; they still show time passed
                    FrameEvent::Unknown(_) => self.feeder.idle(rx_t_us, &mut self.fed),
                    FrameEvent::Frame(frame) => {
                        self.feeder.on_frame(rx_t_us, &frame, &mut self.fed);
                    }
                }
            }
        }
        self.flush();
    }

    /// Nothing stamped before `now_us` is still to come: the ticks due go out.
    fn idle(&mut self, now_us: u64) {
        self.feeder.idle(now_us, &mut self.fed);
        self.flush();
    }

    fn flush(&mut self) {
        self.shell.sync(self.feeder.counters());
        if let Some(tap) = &self.taps.inputs {
            for i in self.feeder.take_inputs() {
                let _ = tap.send(i);
            }
        }
        let mut fed = std::mem::take(&mut self.fed);
        for (t_us, o) in fed.drain(..) {
            self.emit(t_us, o);
        }
        self.fed = fed;
    }

    fn emit(&mut self, t_us: u64, o: Output) {
        if let Some(tap) = &self.taps.outputs {
            let _ = tap.send((t_us, o.clone()));
        }
        // the engine never logs: its events (and what the ground station hears) are logged here
        crate::app::journal::log_output(&o);
        if let Output::Event(_) = &o {
            return;
        }
        let boot_t_ms = self.started.elapsed().as_millis() as u32;
        let Some(msg) = encode(&o, &self.ids, boot_t_ms) else {
            bump(&self.shell.outputs_unencodable);
            return;
        };
        let mut frame = encode_v2(
            self.ids.our_system_id,
            self.ids.our_component_id,
            self.sequence,
            &msg,
        );
        self.feeder.sign(&mut frame, clock::now_us());
        match self.frames_tx.try_send(frame) {
            Ok(()) => {
                self.sequence = self.sequence.wrapping_add(1);
                bump(&self.shell.frames_encoded);
                self.warned_full = false;
            }
            Err(mpsc::error::TrySendError::Full(_)) => {
                bump(&self.shell.outputs_dropped);
                if !self.warned_full {
                    warn!(target: LOG_TARGET, "link tx queue full: dropping engine outputs");
                    self.warned_full = true;
                }
            }
            Err(mpsc::error::TrySendError::Closed(_)) => {}
        }
    }
}

/// The engine task: the only owner of the [`Feeder`] (and so of the [`Engine`]). Hands it
/// link events and the passing of time, and queues the outputs to the link. Cancels `cancel`
/// when it ends, so an engine panic ends the whole session.
pub(super) async fn engine_task(
    mut link_rx: mpsc::Receiver<LinkRx>,
    frames_tx: mpsc::Sender<Vec<u8>>,
    spec: EngineSpec,
    shell: Arc<ShellCounters>,
    taps: LiveTaps,
    cancel: CancellationToken,
) {
    let _end_session = cancel.clone().drop_guard();
    let mut feeder = Feeder::new(
        Engine::new(spec.cfg, spec.regressor),
        FeedConfig {
            ids: spec.ids,
            tick_period_us: spec.tick_period_us,
        },
    );
    feeder.keep_inputs(taps.inputs.is_some());
    feeder.set_signing(spec.signing, spec.require_signing);
    // our HEARTBEAT goes out before the vehicle is heard: ticks count from now
    feeder.start(clock::now_us());
    let mut st = Stepper {
        feeder,
        fed: Vec::with_capacity(16),
        frames_tx,
        ids: spec.ids,
        shell,
        taps,
        started: Instant::now(),
        sequence: 0,
        warned_full: false,
        up_pending: false,
    };
    // the timer fires TICK_GRACE_US after the feeder's next tick deadline
    let tick_deadline = |feeder: &Feeder| {
        let due_us = feeder.next_tick_us().unwrap_or(0) + TICK_GRACE_US;
        Instant::from_std(clock::process_clock().instant_at(due_us))
    };
    // One timer, re-armed only when it fires early (inputs moved the deadline meanwhile), not
    // on every input: the timer wheel is touched about once per tick period.
    let timer = tokio::time::sleep_until(tick_deadline(&st.feeder));
    tokio::pin!(timer);
    // one cancellation future for the whole loop (a fresh one per input costs a lock twice)
    let cancelled = cancel.cancelled();
    tokio::pin!(cancelled);
    loop {
        let ev = tokio::select! {
            biased;
            _ = &mut cancelled => break,
            ev = link_rx.recv() => match ev { Some(ev) => Some(ev), None => break },
            _ = &mut timer => None,
        };
        match ev {
            Some(ev) => {
                // the depth behind this event: the engine's input queue
                let depth = link_rx.len() as u64 + 1;
                if depth >= ENGINE_QUEUE_LEN as u64 {
                    bump(&st.shell.engine_queue_full);
                }
                st.shell
                    .engine_queue_high_water
                    .fetch_max(depth, Ordering::Relaxed);
                st.handle(ev);
            }
            None => {
                let now_us = clock::now_us();
                let due_us = st.feeder.next_tick_us().unwrap_or(0);
                if now_us < due_us + TICK_GRACE_US {
                    // inputs came since the timer was set: not due yet
                    timer.as_mut().reset(tick_deadline(&st.feeder));
                    continue;
                }
                // a tick is due: first take whatever the link already delivered (stamped
                // before now), then tell the feeder how far time has surely passed
                while let Ok(ev) = link_rx.try_recv() {
                    st.handle(ev);
                }
                st.idle(now_us - TICK_GRACE_US);
                timer.as_mut().reset(tick_deadline(&st.feeder));
            }
        }
    }
}
