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
//! The parts: this file wires a session (options, the tasks, shutdown); `engine_task.rs` is
//! the task that owns the feeder (stepping, encoding, the tick timer); `counters.rs` the
//! shell's counters and the periodic stats line. Their log lines keep this module's target.
//!
//! Shutdown: the [`CancellationToken`] stops the link and engine tasks (the engine task also
//! fires it when it ends on its own, e.g. after a panic, so the session ends with it). This
//! module decides nothing: all decisions are the engine's and the feeder's, all unit
//! conversions `mav`'s.

mod counters;
mod engine_task;

pub use counters::{ShellCounters, ShellCountersSnapshot};

use std::sync::atomic::Ordering;
use std::sync::Arc;

use tokio::sync::mpsc;
use tokio_util::sync::CancellationToken;
use tracing::{info, warn};

use crate::config::Config;
use crate::engine::regressor::Regressor;
use crate::engine::types::{Input, Output};
use crate::engine::EngineConfig;
use crate::feed::TICK_PERIOD_US;
use crate::io::link::{AddressError, LinkAddress};
use crate::io::reconnect::{
    run_link, FrameSink, LinkCounters, LinkCountersSnapshot, LinkRx, LinkSettings, LinkWiring,
};
use crate::io::recorder::{spawn_dir_recorder, RecorderHandle, RecorderSettings, RecorderStats};
use crate::mav::decode::Addressing;
use counters::stats_task;
use engine_task::{engine_task, EngineSpec};

/// The target of this module's log lines, kept by its parts (`RUST_LOG` filters name it).
const LOG_TARGET: &str = "quadposnet::app::live";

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
