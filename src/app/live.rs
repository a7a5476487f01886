//! Live mode: the link and the engine task that it feeds.
//!
//! ```text
//!  link (io::reconnect) ─LinkRx─► engine task ──────────────────────────────────────► link
//!        │ raw frames + rx stamp   mpsc(256)   feed::Feeder (decode, ticks, step),  frames, mpsc(256),
//!        │                         awaits      encode (mav), seq                    try_send
//!        └──► recorder (io::recorder, try_send; a failing disk never blocks)
//! ```
//!
//! Each received frame is stamped once by the link with wall-clock UNIX µs; that stamp goes to
//! the recorder and, as `rx_t_us`, to [`Feeder::on_frame`], so a replay of the recorded tlog
//! hands the feeder the same frames at the same times. The feeder is stepped inside the task
//! that receives from the link, and its outputs are encoded and queued to the link there
//! too: an input reaches the wire without crossing a thread (one wake-up per datagram; the
//! daemon's runtime is single threaded). A window's inference (a fraction of a millisecond
//! every half second) delays the next reads by as much; the kernel buffers the frames
//! meanwhile and nothing is lost. Ingress is bounded and the link waits when it is full (the
//! engine queue's high-water mark is counted); egress uses `try_send` so a stuck link can
//! never block the engine (drops counted).
//!
//! Ticks follow the feeder's one rule ([`crate::feed`]); this shell only tells it the time:
//! [`TICK_GRACE_US`] after a tick's deadline, after draining the frames already received, it
//! calls [`Feeder::idle`] with `now − grace`, so a frame stamped before the deadline is never
//! overtaken by the tick (unless it took longer than the grace from stamp to engine). Live
//! mode also has inputs a tlog cannot hold: ticks before the vehicle's first frame (our
//! HEARTBEAT goes out meanwhile) and link up/down events; across those live and replay can
//! differ.
//!
//! Shutdown: the [`CancellationToken`] stops the link and engine tasks (the engine task also
//! fires it when it ends on its own, e.g. after a panic, so the session ends with it). This
//! module decides nothing: all decisions are the engine's and the feeder's, all unit
//! conversions `mav`'s.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

use tokio::sync::mpsc;
use tokio::time::{Instant, MissedTickBehavior};
use tokio_util::sync::CancellationToken;
use tracing::{debug, info, warn};

use crate::config::Config;
use crate::engine::regressor::Regressor;
use crate::engine::types::{Input, LinkEvent, Output};
use crate::engine::{Engine, EngineConfig};
use crate::feed::{FeedConfig, FeedCounters, Feeder, TICK_PERIOD_US};
use crate::io::clock;
use crate::io::link::{AddressError, LinkAddress};
use crate::io::reconnect::{
    run_link, FrameSink, LinkCounters, LinkCountersSnapshot, LinkRx, LinkSettings, LinkWiring,
};
use crate::io::recorder::{spawn_dir_recorder, RecorderHandle, RecorderSettings, RecorderStats};
use crate::mav::decode::Addressing;
use crate::mav::encode::encode;
use crate::mav::frame::{encode_v2, FrameEvent};

/// Capacity of the engine's input queue, link to engine task (the link waits when it is full).
pub const ENGINE_QUEUE_LEN: usize = 256;
/// Capacity of the output queue, engine task to link (the engine drops when it is full).
pub const OUTPUT_QUEUE_LEN: usize = 256;
/// A Tick is issued this long after its deadline (so late frames stamped before it go first).
pub const TICK_GRACE_US: u64 = 20_000;

/// Observers for tests and diagnostics: copies of what the engine got and produced.
#[derive(Debug, Clone, Default)]
pub struct LiveTaps {
    /// Every `(t_us, input)` handed to the engine.
    pub inputs: Option<mpsc::UnboundedSender<(u64, Input)>>,
    /// Every output the engine produced, with the time of the step that made it.
    pub outputs: Option<mpsc::UnboundedSender<(u64, Output)>>,
    /// The local socket address of every link connection opened (UDP/TCP; `None` for serial).
    pub opened: Option<mpsc::UnboundedSender<Option<std::net::SocketAddr>>>,
}

/// Everything live mode needs, resolved from [`Config`] (or built directly by tests).
pub struct LiveOptions {
    /// Where the flight controller is.
    pub address: LinkAddress,
    /// Reconnect and watchdog timing.
    pub link: LinkSettings,
    /// Our identity and the vehicle's system id.
    pub ids: Addressing,
    /// Engine settings.
    pub engine: EngineConfig,
    /// The dead-reckoning network; without one the engine tracks and reports only.
    pub regressor: Option<Box<dyn Regressor>>,
    /// `Tick` period, ms: a Tick after this long without any input (the feeder's 100 ms).
    pub tick_period_ms: u64,
    /// Period of the INFO stats line, ms (0 = never).
    pub stats_interval_ms: u64,
    /// Record the session to rotating tlogs with these settings (`[record]`); ignored when
    /// `recorder` is set.
    pub record: Option<RecorderSettings>,
    /// Where every received and sent frame goes instead (tests), if anywhere.
    pub recorder: Option<Arc<dyn FrameSink>>,
    /// Observers.
    pub taps: LiveTaps,
    /// MAVLink 2 signing (key loaded from `[mavlink] signing_key_file`), if any.
    pub signing: Option<crate::mav::signing::Signing>,
    /// With signing: drop unsigned frames too (`[mavlink] require_signing`).
    pub require_signing: bool,
}

impl std::fmt::Debug for LiveOptions {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LiveOptions")
            .field("address", &self.address)
            .field("link", &self.link)
            .field("ids", &self.ids)
            .field("engine", &self.engine)
            .field("regressor", &self.regressor.is_some())
            .field("tick_period_ms", &self.tick_period_ms)
            .field("stats_interval_ms", &self.stats_interval_ms)
            .field("record", &self.record)
            .field("recorder", &self.recorder.is_some())
            .finish()
    }
}

/// Why live mode could not run. Link failures are not errors: they are retried.
#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    /// The configured link address is invalid.
    #[error("link.address: {0}")]
    Address(#[from] AddressError),
    /// The engine panicked (a bug; the message says where).
    #[error("the engine panicked: {0}")]
    EnginePanicked(String),
}

impl LiveOptions {
    /// Resolve a validated configuration. The regressor is attached separately (it owns the
    /// model file); recording follows `[record]`.
    pub fn from_config(cfg: &Config) -> Result<Self, LiveError> {
        let address = LinkAddress::parse(&cfg.link.address)?;
        let link = LinkSettings {
            reconnect_min_ms: cfg.link.reconnect_min_ms,
            reconnect_max_ms: cfg.link.reconnect_max_ms,
            silence_timeout_ms: cfg.link.silence_timeout_ms,
            ..LinkSettings::default()
        };
        let ids = crate::feed::addressing(cfg);
        Ok(Self {
            address,
            link,
            ids,
            engine: cfg.engine_config(),
            regressor: None,
            tick_period_ms: TICK_PERIOD_US / 1000,
            stats_interval_ms: 10_000,
            record: cfg
                .record
                .enabled
                .then(|| RecorderSettings::from(&cfg.record)),
            recorder: None,
            taps: LiveTaps::default(),
            signing: None,
            require_signing: cfg.mavlink.require_signing,
        })
    }
}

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
    fn sync(&self, c: &FeedCounters) {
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

fn bump(a: &AtomicU64) {
    a.fetch_add(1, Ordering::Relaxed);
}

/// What a live session did, returned after shutdown.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LiveSummary {
    /// Link counters.
    pub link: LinkCountersSnapshot,
    /// Shell counters.
    pub shell: ShellCountersSnapshot,
    /// The session recorder's final counters, when recording.
    pub recorder: Option<RecorderStats>,
}

/// Run live mode from a validated configuration until `token` is cancelled, without a
/// regressor or recorder (use [`LiveOptions::from_config`] + [`run_live`] to attach them).
///
/// Link problems are retried inside; the error cases are configuration and internal bugs.
pub async fn run_with_cancel(
    cfg: &Config,
    token: CancellationToken,
) -> Result<LiveSummary, LiveError> {
    let opts = LiveOptions::from_config(cfg)?;
    run_live(opts, token).await
}

/// A token cancelled on the first ctrl-c (SIGINT) or SIGTERM; a second signal exits at once.
///
/// Must be called inside a tokio runtime.
pub fn shutdown_on_signals() -> CancellationToken {
    let token = CancellationToken::new();
    let t = token.clone();
    tokio::spawn(async move {
        let mut term =
            tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()).ok();
        let term_recv = async {
            match term.as_mut() {
                Some(s) => {
                    s.recv().await;
                }
                None => std::future::pending::<()>().await,
            }
        };
        tokio::select! {
            _ = tokio::signal::ctrl_c() => info!("ctrl-c: shutting down"),
            _ = term_recv => info!("SIGTERM: shutting down"),
        }
        t.cancel();
        // a second ctrl-c means "now"
        if tokio::signal::ctrl_c().await.is_ok() {
            warn!("second ctrl-c: exiting immediately");
            std::process::exit(130);
        }
    });
    token
}

/// Run live mode until ctrl-c or SIGTERM (what `quadposnet run` does).
pub async fn run(cfg: &Config) -> Result<LiveSummary, LiveError> {
    // the release build aborts on a panic: the hook writes and fsyncs the tlog first
    crate::io::recorder::install_panic_flush();
    let token = shutdown_on_signals();
    run_with_cancel(cfg, token).await
}

/// Run live mode with resolved options until `token` is cancelled.
pub async fn run_live(
    opts: LiveOptions,
    token: CancellationToken,
) -> Result<LiveSummary, LiveError> {
    // internal token: the caller's, or our own when a task ends early (engine gone)
    let token = token.child_token();
    let address = opts.address.to_string();
    info!(address = %address, sysid = opts.ids.our_system_id, compid = opts.ids.our_component_id,
          vehicle_sysid = opts.ids.vehicle_system_id, "live mode starting");
    let link_counters = Arc::new(LinkCounters::default());
    let shell = Arc::new(ShellCounters::default());

    // the session recorder: a blocking writer task fed by non-blocking try_send
    let mut recorder_task = None;
    let mut recorder_handle: Option<RecorderHandle> = None;
    let recorder: Option<Arc<dyn FrameSink>> = match (opts.recorder.clone(), opts.record.clone()) {
        (Some(sink), _) => Some(sink),
        (None, Some(settings)) => {
            info!(dir = %settings.dir.display(), max_file_bytes = settings.max_file_bytes,
                  "recording the session");
            let (handle, task) = spawn_dir_recorder(settings);
            recorder_task = Some(task);
            recorder_handle = Some(handle.clone());
            Some(Arc::new(handle))
        }
        (None, None) => None,
    };

    let (link_up_tx, link_up_rx) = mpsc::channel::<LinkRx>(ENGINE_QUEUE_LEN);
    let (frames_tx, frames_rx) = mpsc::channel::<Vec<u8>>(OUTPUT_QUEUE_LEN);

    // No tracing spans around the two hot tasks: a span is entered and left on every poll
    // (measured: ~5 % of the daemon's CPU at 200 Hz IMU); their log lines carry the address
    // or the `quadposnet::engine` target themselves.
    let link_task = tokio::spawn(run_link(
        opts.address.clone(),
        opts.link,
        LinkWiring {
            to_app: link_up_tx,
            from_app: frames_rx,
            cancel: token.clone(),
            counters: link_counters.clone(),
            recorder,
        },
    ));

    let engine_task = tokio::spawn(engine_task(
        link_up_rx,
        frames_tx,
        EngineSpec {
            cfg: opts.engine.clone(),
            regressor: opts.regressor,
            ids: opts.ids,
            tick_period_us: opts.tick_period_ms.max(1) * 1000,
            signing: opts.signing,
            require_signing: opts.require_signing,
        },
        shell.clone(),
        opts.taps.clone(),
        token.clone(),
    ));
    // under systemd: READY=1, then WATCHDOG=1 only while the engine steps (io::sdnotify)
    let watchdog_task = crate::io::sdnotify::spawn_from_env(
        {
            let shell = shell.clone();
            move || shell.engine_inputs.load(Ordering::Relaxed)
        },
        token.clone(),
    );
    let stats_task = tokio::spawn(stats_task(
        (address.clone(), opts.ids),
        opts.stats_interval_ms,
        link_counters.clone(),
        shell.clone(),
        recorder_handle.clone(),
        token.clone(),
    ));

    // Everything below ends once the token fires (the engine task fires it when it ends,
    // panics included); order follows the data flow.
    let _ = link_task.await;
    let engine_panic = match engine_task.await {
        Ok(()) => None,
        Err(e) if e.is_panic() => {
            let panic = e.into_panic();
            Some(
                panic
                    .downcast_ref::<&str>()
                    .map(|s| s.to_string())
                    .or_else(|| panic.downcast_ref::<String>().cloned())
                    .unwrap_or_else(|| "unknown panic".into()),
            )
        }
        Err(e) => Some(e.to_string()),
    };
    // even after an engine panic: let stats and the recorder finish (the tlog is evidence).
    // This path runs where panics unwind (tests, debug builds); the release build aborts in
    // the panic hook, after `recorder::install_panic_flush` has written and fsynced the tlog.
    token.cancel();
    let _ = stats_task.await;
    if let Some(t) = watchdog_task {
        let _ = t.await;
    }
    // every handle is gone now (the link's with its task): the writer flushes and ends
    drop(recorder_handle);
    let recorder = match recorder_task {
        Some(task) => task.await.ok(),
        None => None,
    };
    if let Some(r) = &recorder {
        info!(
            frames_written = r.frames_written,
            bytes_written = r.bytes_written,
            dropped = r.dropped_queue_full + r.dropped_write_error,
            write_errors = r.write_errors,
            file = ?r.current_file,
            "recording closed"
        );
    }
    if let Some(msg) = engine_panic {
        return Err(LiveError::EnginePanicked(msg));
    }
    let summary = LiveSummary {
        link: link_counters.snapshot(),
        shell: shell.snapshot(),
        recorder,
    };
    let (l, sh) = (&summary.link, &summary.shell);
    info!(
        address = %address,
        rx_frames = l.rx_frames,
        tx_frames = l.tx_frames,
        bad_crc = l.rx_bad_crc,
        link_downs = l.downs,
        engine_inputs = sh.engine_inputs,
        outputs = sh.outputs,
        outputs_dropped = sh.outputs_dropped,
        other_system = sh.other_system,
        signature_refused = sh.signature_refused,
        recorded_frames = summary.recorder.as_ref().map_or(0, |r| r.frames_written),
        "live mode stopped"
    );
    Ok(summary)
}

/// What the engine task needs besides its channels.
struct EngineSpec {
    cfg: EngineConfig,
    regressor: Option<Box<dyn Regressor>>,
    ids: Addressing,
    tick_period_us: u64,
    signing: Option<crate::mav::signing::Signing>,
    require_signing: bool,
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
                debug!(?local, "link opened");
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
                    warn!("link tx queue full: dropping engine outputs");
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
async fn engine_task(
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

async fn stats_task(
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
