//! The two ways to run the demo: lock-step on one virtual clock (`--fast`), or the simulator
//! and the live daemon over UDP in real time.

use super::DemoError;
use crate::config::Config;
use crate::engine::regressor::Regressor;
use crate::engine::Engine;
use crate::sim::autopilot::ApEvent;
use crate::sim::lockstep::Lockstep;
use crate::sim::{Sim, SimReport};

/// Progress of either runner, for the progress line.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Progress {
    pub(super) t_s: f64,
    pub(super) gps_ok: bool,
    pub(super) source_set: u8,
    pub(super) mode: u32,
    pub(super) vpe_count: u64,
    pub(super) vpe_err_h_m: Option<f64>,
}

pub(super) fn run_lockstep(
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

pub(super) fn run_realtime(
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
