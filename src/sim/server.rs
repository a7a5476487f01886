//! The async shell of the simulator: MAVLink over UDP and TCP on the given addresses, time from the wall clock × a speed-up factor; it frames bytes and decides nothing.
//!
//! Endpoints: `udpout:HOST:PORT` sends to a listener (the daemon's `udpin`) and takes replies
//! from anywhere; `udpin:HOST:PORT` listens and answers the last sender (the daemon's
//! `udpout`); `tcpin:HOST:PORT` is a TCP server like ArduPilot SITL's 5760 (the daemon's
//! `tcpout`), any number of clients. Every message goes to every peer. Sockets are
//! non-blocking throughout: a full socket or slow client loses frames (counted), never stalls
//! the simulation. Bytes go through [`FrameDecoder`], so garbage is skipped, never a panic.

use super::autopilot::Interval;
use super::{Sim, SimReport};
use crate::mav::frame::{encode_v2, FrameDecoder, FrameEvent};
use mavlink::dialects::ardupilotmega::MavMessage;
use std::net::SocketAddr;
use std::time::Duration;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, UdpSocket};
use tokio::sync::{mpsc, watch};
use tokio::time::{Instant, MissedTickBehavior};
use tokio_util::sync::CancellationToken;

/// One place the simulator talks on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Endpoint {
    /// Send to a listener at this address (bind an ephemeral local port).
    UdpOut(SocketAddr),
    /// Listen here; answer the last sender.
    UdpIn(SocketAddr),
    /// TCP server here.
    TcpIn(SocketAddr),
}

impl std::str::FromStr for Endpoint {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let (kind, addr) = s
            .split_once(':')
            .ok_or_else(|| format!("`{s}`: expected udpout:|udpin:|tcpin:HOST:PORT"))?;
        let addr: SocketAddr = addr
            .parse()
            .map_err(|e| format!("`{s}`: bad address `{addr}`: {e}"))?;
        match kind {
            "udpout" => Ok(Endpoint::UdpOut(addr)),
            "udpin" => Ok(Endpoint::UdpIn(addr)),
            "tcpin" => Ok(Endpoint::TcpIn(addr)),
            _ => Err(format!(
                "`{s}`: unknown endpoint kind `{kind}` (udpout, udpin, tcpin)"
            )),
        }
    }
}

impl std::fmt::Display for Endpoint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Endpoint::UdpOut(a) => write!(f, "udpout:{a}"),
            Endpoint::UdpIn(a) => write!(f, "udpin:{a}"),
            Endpoint::TcpIn(a) => write!(f, "tcpin:{a}"),
        }
    }
}

/// How the server runs.
#[derive(Debug, Clone)]
pub struct ServerConfig {
    /// Where to talk.
    pub endpoints: Vec<Endpoint>,
    /// Simulated seconds per wall-clock second (1 = real time).
    pub speedup: f64,
    /// Wall-clock period of the simulation loop.
    pub tick: Duration,
    /// Scripted link silence (nothing sent or taken inside), sim time.
    pub silence: Vec<Interval>,
    /// Stop after this much simulated time, s (None: run until cancelled or the dataset ends).
    pub duration_s: Option<f64>,
    /// Keep serving (holding the last dataset sample) after a dataset replay ends.
    pub hold_at_end: bool,
}

impl Default for ServerConfig {
    fn default() -> Self {
        Self {
            endpoints: Vec::new(),
            speedup: 1.0,
            tick: Duration::from_millis(1),
            silence: Vec::new(),
            duration_s: None,
            hold_at_end: false,
        }
    }
}

/// Why the server could not run.
#[derive(Debug, thiserror::Error)]
pub enum ServerError {
    /// A socket could not be opened.
    #[error("{endpoint}: {source}")]
    Bind {
        /// The endpoint.
        endpoint: Endpoint,
        /// The OS error.
        source: std::io::Error,
    },
    /// No endpoint was given.
    #[error("no endpoint given (e.g. --udp-out 127.0.0.1:14550)")]
    NoEndpoint,
}

/// Live figures for progress displays.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SimProgress {
    /// Simulated time, s.
    pub t_s: f64,
    /// Replay length, s (dataset mode).
    pub duration_s: Option<f64>,
    /// GNSS fix present.
    pub gps_ok: bool,
    /// Active EKF source set.
    pub source_set: u8,
    /// Custom mode.
    pub mode: u32,
    /// VPEs received.
    pub vpe_count: u64,
    /// Horizontal error of the last VPE against truth, m.
    pub last_vpe_err_h_m: Option<f64>,
}

/// Counters of the shell.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ServerCounters {
    /// Frames sent (sum over peers).
    pub frames_sent: u64,
    /// Frames that could not be sent (socket full, client slow).
    pub frames_dropped: u64,
    /// Valid frames received.
    pub frames_received: u64,
    /// Frames whose payload did not parse.
    pub decode_errors: u64,
    /// Bytes skipped by the framer (garbage, bad CRC).
    pub skipped_bytes: u64,
}

/// Local addresses actually bound (ports resolved), in endpoint order.
pub type Bound = Vec<SocketAddr>;

struct Udp {
    sock: UdpSocket,
    fixed_peer: Option<SocketAddr>,
    last_peer: Option<SocketAddr>,
    dec: FrameDecoder,
}

/// Bind every endpoint; returns the sockets' local addresses (for ephemeral ports).
pub async fn bind(cfg: &ServerConfig) -> Result<(Bound, Sockets), ServerError> {
    if cfg.endpoints.is_empty() {
        return Err(ServerError::NoEndpoint);
    }
    let mut udps = Vec::new();
    let mut tcps = Vec::new();
    let mut bound = Vec::new();
    for &ep in &cfg.endpoints {
        let err = |source| ServerError::Bind {
            endpoint: ep,
            source,
        };
        match ep {
            Endpoint::UdpOut(peer) => {
                // stay on loopback when the peer is there
                let local: SocketAddr = match peer {
                    SocketAddr::V4(a) if a.ip().is_loopback() => ([127, 0, 0, 1], 0).into(),
                    SocketAddr::V4(_) => ([0, 0, 0, 0], 0).into(),
                    SocketAddr::V6(a) if a.ip().is_loopback() => {
                        (std::net::Ipv6Addr::LOCALHOST, 0).into()
                    }
                    SocketAddr::V6(_) => (std::net::Ipv6Addr::UNSPECIFIED, 0).into(),
                };
                let sock = UdpSocket::bind(local).await.map_err(err)?;
                bound.push(sock.local_addr().map_err(err)?);
                udps.push(Udp {
                    sock,
                    fixed_peer: Some(peer),
                    last_peer: None,
                    dec: FrameDecoder::new(),
                });
            }
            Endpoint::UdpIn(a) => {
                let sock = UdpSocket::bind(a).await.map_err(err)?;
                bound.push(sock.local_addr().map_err(err)?);
                udps.push(Udp {
                    sock,
                    fixed_peer: None,
                    last_peer: None,
                    dec: FrameDecoder::new(),
                });
            }
            Endpoint::TcpIn(a) => {
                let l = TcpListener::bind(a).await.map_err(err)?;
                bound.push(l.local_addr().map_err(err)?);
                tcps.push(l);
            }
        }
    }
    Ok((bound, Sockets { udps, tcps }))
}

/// Bound sockets, ready for [`serve`].
pub struct Sockets {
    udps: Vec<Udp>,
    tcps: Vec<TcpListener>,
}

struct TcpClient {
    id: u64,
    tx: mpsc::Sender<Vec<u8>>,
    dec: FrameDecoder,
}

fn silent(cfg: &ServerConfig, t_us: u64) -> bool {
    cfg.silence.iter().any(|s| s.contains_us(t_us))
}

fn progress_of(sim: &Sim) -> SimProgress {
    let ap = sim.autopilot();
    SimProgress {
        t_s: sim.t_us() as f64 * 1e-6,
        duration_s: sim.duration_s(),
        gps_ok: ap.gps_ok(sim.t_us()),
        source_set: ap.source_set(),
        mode: ap.mode(),
        vpe_count: ap.vpe_stats().count,
        last_vpe_err_h_m: ap.vpe_stats().last.map(|v| v.err_h_m),
    }
}

/// Run `sim` on `sockets` until cancelled, the duration is reached or a dataset ends.
pub async fn serve(
    mut sim: Sim,
    cfg: ServerConfig,
    sockets: Sockets,
    cancel: CancellationToken,
    progress: Option<watch::Sender<SimProgress>>,
) -> (SimReport, ServerCounters) {
    let Sockets { mut udps, tcps } = sockets;
    let (sys, comp) = {
        let c = &sim.cfg.autopilot;
        (c.system_id, c.component_id)
    };
    let mut counters = ServerCounters::default();
    let mut seq: u8 = 0;
    let mut clients: Vec<TcpClient> = Vec::new();
    let (tcp_in_tx, mut tcp_in_rx) = mpsc::channel::<(u64, Option<Vec<u8>>)>(256);
    let (accept_tx, mut accept_rx) = mpsc::channel::<tokio::net::TcpStream>(8);
    let mut next_client = 0u64;
    for l in tcps {
        let tx = accept_tx.clone();
        let c = cancel.clone();
        tokio::spawn(async move {
            loop {
                tokio::select! {
                    _ = c.cancelled() => break,
                    r = l.accept() => match r {
                        Ok((s, _)) => { if tx.send(s).await.is_err() { break; } }
                        Err(e) => { tracing::warn!("sim tcp accept: {e}"); tokio::time::sleep(Duration::from_millis(50)).await; }
                    }
                }
            }
        });
    }
    drop(accept_tx);

    let speedup = if cfg.speedup.is_finite() && cfg.speedup > 0.0 {
        cfg.speedup
    } else {
        1.0
    };
    let start = Instant::now();
    let mut tick = tokio::time::interval(cfg.tick.max(Duration::from_micros(200)));
    tick.set_missed_tick_behavior(MissedTickBehavior::Skip);
    let mut out: Vec<MavMessage> = Vec::new();
    let mut buf = vec![0u8; 65_536];
    let mut last_progress = 0u64;

    loop {
        // wait for the next tick or for bytes; UDP sockets are polled below (non-blocking)
        tokio::select! {
            _ = cancel.cancelled() => break,
            _ = tick.tick() => {}
            Some(s) = accept_rx.recv() => {
                let id = next_client;
                next_client += 1;
                let (tx, mut rx) = mpsc::channel::<Vec<u8>>(512);
                let (mut rd, mut wr) = s.into_split();
                let in_tx = tcp_in_tx.clone();
                let c = cancel.clone();
                tokio::spawn(async move {
                    let mut b = vec![0u8; 4096];
                    loop {
                        tokio::select! {
                            _ = c.cancelled() => break,
                            r = rd.read(&mut b) => match r {
                                Ok(0) | Err(_) => { let _ = in_tx.send((id, None)).await; break; }
                                Ok(n) => { if in_tx.send((id, Some(b[..n].to_vec()))).await.is_err() { break; } }
                            }
                        }
                    }
                });
                tokio::spawn(async move {
                    while let Some(f) = rx.recv().await {
                        if wr.write_all(&f).await.is_err() { break; }
                    }
                });
                clients.push(TcpClient { id, tx, dec: FrameDecoder::new() });
            }
            Some((id, bytes)) = tcp_in_rx.recv() => {
                match bytes {
                    None => clients.retain(|c| c.id != id),
                    Some(b) => {
                        let quiet = silent(&cfg, sim.t_us());
                        if let Some(c) = clients.iter_mut().find(|c| c.id == id) {
                            c.dec.push(&b);
                            while let Some(ev) = c.dec.next_event() {
                                if let FrameEvent::Frame(f) = ev {
                                    counters.frames_received += 1;
                                    match f.decode() {
                                        Ok(m) if !quiet => sim.handle(f.system_id, f.component_id, &m, &mut out),
                                        Ok(_) => {}
                                        Err(_) => counters.decode_errors += 1,
                                    }
                                }
                            }
                        }
                    }
                }
            }
        }

        // UDP: drain whatever is waiting
        let quiet = silent(&cfg, sim.t_us());
        for u in udps.iter_mut() {
            loop {
                match u.sock.try_recv_from(&mut buf) {
                    Ok((n, from)) => {
                        u.last_peer = Some(from);
                        u.dec.push(&buf[..n]);
                        while let Some(ev) = u.dec.next_event() {
                            if let FrameEvent::Frame(f) = ev {
                                counters.frames_received += 1;
                                match f.decode() {
                                    Ok(m) if !quiet => {
                                        sim.handle(f.system_id, f.component_id, &m, &mut out)
                                    }
                                    Ok(_) => {}
                                    Err(_) => counters.decode_errors += 1,
                                }
                            }
                        }
                        u.dec.discard_pending(); // a datagram holds whole frames
                    }
                    Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => break,
                    Err(_) => break, // e.g. ICMP port unreachable on loopback: ignore
                }
            }
        }

        let now_us = (start.elapsed().as_secs_f64() * speedup * 1e6) as u64;
        let replay_end = sim.duration_s().filter(|_| !cfg.hold_at_end);
        let end_s = match (cfg.duration_s, replay_end) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        };
        let end_us = end_s.map(|d| (d * 1e6).round() as u64);
        let target = end_us.map_or(now_us, |e| now_us.min(e));
        // a finished replay holds its last sample (truth is clamped at the end)
        sim.advance(target, &mut out);

        let quiet = silent(&cfg, sim.t_us());
        for m in out.drain(..) {
            if quiet {
                continue;
            }
            let frame = encode_v2(sys, comp, seq, &m);
            seq = seq.wrapping_add(1);
            for u in udps.iter() {
                if let Some(peer) = u.fixed_peer.or(u.last_peer) {
                    match u.sock.try_send_to(&frame, peer) {
                        Ok(_) => counters.frames_sent += 1,
                        Err(_) => counters.frames_dropped += 1,
                    }
                }
            }
            for c in clients.iter() {
                match c.tx.try_send(frame.clone()) {
                    Ok(()) => counters.frames_sent += 1,
                    Err(_) => counters.frames_dropped += 1,
                }
            }
        }

        if let Some(p) = &progress {
            if sim.t_us() >= last_progress + 100_000 {
                last_progress = sim.t_us();
                let _ = p.send(progress_of(&sim));
            }
        }
        if end_us.is_some_and(|e| sim.t_us() + sim.dt_us > e) {
            break;
        }
        if sim.finished() && !cfg.hold_at_end {
            break;
        }
    }
    for u in &udps {
        counters.skipped_bytes += u.dec.stats().skipped_bytes;
    }
    for c in &clients {
        counters.skipped_bytes += c.dec.stats().skipped_bytes;
    }
    if let Some(p) = &progress {
        let _ = p.send(progress_of(&sim));
    }
    (sim.report(), counters)
}
