//! The link loop: open, frame, watch, reconnect with backoff; never gives up until cancelled.
//!
//! [`run_link`] owns one [`Connection`] at a time. It reads bytes, frames them with
//! [`FrameDecoder`] (garbage counted and skipped, v1 and v2 accepted), stamps each read once
//! with the wall-clock receive time and hands every frame upward with that stamp, and writes
//! the frames it is given. The link is *up* once a valid frame has arrived on the current
//! connection; it goes *down* on EOF (TCP drop, serial device gone), a read or write error,
//! or when no valid frame has arrived for `silence_timeout_ms` (the watchdog: a yanked
//! USB-serial can leave a read pending forever, and UDP has no other way to notice a dead
//! peer). Then it closes, waits (exponential backoff from `reconnect_min_ms` to
//! `reconnect_max_ms`; none for a silent UDP socket, which is simply rebound) and reopens.
//! `reconnect_max_ms` bounds how long after a replug the port is noticed, so keep it at or
//! below ~500 ms to stream again within 1 s. Open failures are logged once at WARN and then quietly
//! retried; they never reach the caller. This module knows bytes, not message contents.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

use tokio::sync::mpsc;
use tokio::time::Instant;
use tokio_util::sync::CancellationToken;
use tracing::{debug, info, warn};

use crate::io::clock;
use crate::io::link::{
    Connection, LinkAddress, LinkError, ReadOutcome, SendOutcome, TcpInListener,
};
use crate::mav::frame::{FrameDecoder, FrameEvent, FrameStats};

/// Timing of the link loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LinkSettings {
    /// First delay before reopening after a failure, ms.
    pub reconnect_min_ms: u64,
    /// Largest delay between reopen attempts, ms (bounds how late we notice a replug).
    pub reconnect_max_ms: u64,
    /// No valid frame for this long on an open link ⇒ drop and reopen, ms.
    pub silence_timeout_ms: u64,
    /// TCP connect timeout, ms.
    pub connect_timeout_ms: u64,
    /// A single write that takes longer than this drops the link, ms.
    pub write_timeout_ms: u64,
}

impl Default for LinkSettings {
    fn default() -> Self {
        Self {
            reconnect_min_ms: 100,
            reconnect_max_ms: 500,
            silence_timeout_ms: 3000,
            connect_timeout_ms: 2000,
            write_timeout_ms: 1000,
        }
    }
}

/// Exponential backoff between `min_ms` and `max_ms` (doubling).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Backoff {
    min_ms: u64,
    max_ms: u64,
    next_ms: u64,
}

impl Backoff {
    /// Start at `min_ms`; `max_ms` below `min_ms` is raised to it.
    pub fn new(min_ms: u64, max_ms: u64) -> Self {
        let min_ms = min_ms.max(1);
        Self {
            min_ms,
            max_ms: max_ms.max(min_ms),
            next_ms: min_ms,
        }
    }

    /// The delay to wait now, ms; the following one doubles, up to the maximum.
    pub fn next_delay_ms(&mut self) -> u64 {
        let d = self.next_ms;
        self.next_ms = self.next_ms.saturating_mul(2).min(self.max_ms);
        d
    }

    /// Back to the minimum (after a connection that worked).
    pub fn reset(&mut self) {
        self.next_ms = self.min_ms;
    }
}

pub use crate::io::recorder::Direction;

/// Where raw frames go for recording (the tlog recorder). Must not block: implementations
/// use a `try_send` into their own queue and count what they drop.
pub trait FrameSink: Send + Sync {
    /// One frame, exactly as on the wire, with its time (wall-clock UNIX µs).
    fn record(&self, t_us: u64, direction: Direction, frame: &[u8]);
}

impl FrameSink for crate::io::recorder::RecorderHandle {
    fn record(&self, t_us: u64, direction: Direction, frame: &[u8]) {
        // a full queue or a failing disk drops the frame and is counted by the recorder
        let _ = crate::io::recorder::RecorderHandle::record(self, direction, t_us, frame);
    }
}

/// Why a link went down.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum DownReason {
    /// The stream ended (TCP closed by the peer, serial device gone).
    Eof,
    /// A read failed.
    ReadError(String),
    /// A write failed.
    WriteError(String),
    /// A write did not finish within `write_timeout_ms`.
    WriteTimeout,
    /// No valid frame for `silence_timeout_ms`.
    Silence,
    /// Shutdown was requested.
    Cancelled,
}

impl std::fmt::Display for DownReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            DownReason::Eof => write!(f, "end of stream"),
            DownReason::ReadError(e) => write!(f, "read error: {e}"),
            DownReason::WriteError(e) => write!(f, "write error: {e}"),
            DownReason::WriteTimeout => write!(f, "write timed out"),
            DownReason::Silence => write!(f, "no frames (watchdog)"),
            DownReason::Cancelled => write!(f, "shutdown"),
        }
    }
}

/// What the link reports upward, in order.
#[derive(Debug, Clone, PartialEq)]
pub enum LinkRx {
    /// A connection was opened; `local` is its socket address (UDP/TCP). Not yet "up".
    Opened {
        /// Local socket address, when there is one.
        local: Option<std::net::SocketAddr>,
    },
    /// The first valid frame arrived on a new connection.
    Up,
    /// The connection was lost (only sent after `Up`).
    Down(DownReason),
    /// One frame (known or unknown message id) with its receive time.
    Frame {
        /// Wall-clock receive time, UNIX µs; the same stamp the recorder got.
        rx_t_us: u64,
        /// The frame.
        event: FrameEvent,
    },
}

/// Link counters, shared with the stats logger. All monotonic.
#[derive(Debug, Default)]
pub struct LinkCounters {
    /// Bytes read.
    pub rx_bytes: AtomicU64,
    /// Valid frames received.
    pub rx_frames: AtomicU64,
    /// Frames with a message id the dialect does not know.
    pub rx_unknown: AtomicU64,
    /// Frames rejected for a bad CRC.
    pub rx_bad_crc: AtomicU64,
    /// Garbage bytes skipped.
    pub rx_garbage_bytes: AtomicU64,
    /// Frames sent.
    pub tx_frames: AtomicU64,
    /// Frames dropped because no udpin peer was known yet.
    pub tx_dropped_no_peer: AtomicU64,
    /// Frames dropped because the link was down.
    pub tx_dropped_down: AtomicU64,
    /// Successful opens.
    pub opens: AtomicU64,
    /// Failed opens.
    pub open_failures: AtomicU64,
    /// Up transitions.
    pub ups: AtomicU64,
    /// Down transitions (link losses; a shutdown is not counted).
    pub downs: AtomicU64,
}

/// A plain copy of [`LinkCounters`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LinkCountersSnapshot {
    /// Bytes read.
    pub rx_bytes: u64,
    /// Valid frames received.
    pub rx_frames: u64,
    /// Unknown-id frames.
    pub rx_unknown: u64,
    /// Bad-CRC frames.
    pub rx_bad_crc: u64,
    /// Garbage bytes skipped.
    pub rx_garbage_bytes: u64,
    /// Frames sent.
    pub tx_frames: u64,
    /// Dropped for lack of a udpin peer.
    pub tx_dropped_no_peer: u64,
    /// Dropped while down.
    pub tx_dropped_down: u64,
    /// Successful opens.
    pub opens: u64,
    /// Failed opens.
    pub open_failures: u64,
    /// Up transitions.
    pub ups: u64,
    /// Down transitions.
    pub downs: u64,
}

impl LinkCounters {
    /// Read all counters.
    pub fn snapshot(&self) -> LinkCountersSnapshot {
        let g = |a: &AtomicU64| a.load(Ordering::Relaxed);
        LinkCountersSnapshot {
            rx_bytes: g(&self.rx_bytes),
            rx_frames: g(&self.rx_frames),
            rx_unknown: g(&self.rx_unknown),
            rx_bad_crc: g(&self.rx_bad_crc),
            rx_garbage_bytes: g(&self.rx_garbage_bytes),
            tx_frames: g(&self.tx_frames),
            tx_dropped_no_peer: g(&self.tx_dropped_no_peer),
            tx_dropped_down: g(&self.tx_dropped_down),
            opens: g(&self.opens),
            open_failures: g(&self.open_failures),
            ups: g(&self.ups),
            downs: g(&self.downs),
        }
    }

    fn add_decoder_delta(&self, now: FrameStats, before: FrameStats) {
        let add = |a: &AtomicU64, n: u64| {
            if n > 0 {
                a.fetch_add(n, Ordering::Relaxed);
            }
        };
        add(&self.rx_frames, now.frames - before.frames);
        add(&self.rx_unknown, now.unknown - before.unknown);
        add(&self.rx_bad_crc, now.bad_crc - before.bad_crc);
        add(
            &self.rx_garbage_bytes,
            now.skipped_bytes - before.skipped_bytes,
        );
    }
}

fn bump(a: &AtomicU64) {
    a.fetch_add(1, Ordering::Relaxed);
}

/// Channels and shared state of one link loop.
pub struct LinkWiring {
    /// Frames and link events go up here (bounded; the loop waits when it is full).
    pub to_app: mpsc::Sender<LinkRx>,
    /// Complete frames to send.
    pub from_app: mpsc::Receiver<Vec<u8>>,
    /// Stop request.
    pub cancel: CancellationToken,
    /// Counters.
    pub counters: Arc<LinkCounters>,
    /// Optional recorder for every frame received and sent.
    pub recorder: Option<Arc<dyn FrameSink>>,
}

/// How [`run_link`] ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LinkOutcome {
    /// The cancel token fired.
    Cancelled,
    /// The receiver of [`LinkWiring::to_app`] was dropped.
    AppGone,
}

enum ServeEnd {
    Lost(DownReason),
    Cancelled,
    AppGone,
}

/// Run the link at `addr` until cancelled: open, serve, reconnect.
pub async fn run_link(
    mut addr: LinkAddress,
    settings: LinkSettings,
    mut w: LinkWiring,
) -> LinkOutcome {
    let mut backoff = Backoff::new(settings.reconnect_min_ms, settings.reconnect_max_ms);
    let address = addr.to_string();
    let mut failing_since_warned = false;
    // udpout keeps its local port across reopens (peers reply to the last sender)
    let mut udp_local_port: Option<u16> = None;
    // tcpin keeps its listening socket across clients
    let mut tcp_listener: Option<TcpInListener> = None;
    loop {
        if w.cancel.is_cancelled() {
            return LinkOutcome::Cancelled;
        }
        let opened = if let LinkAddress::TcpIn { .. } = &addr {
            match accept_client(&addr, &mut tcp_listener, &mut w).await {
                Some(r) => r,
                None => return LinkOutcome::Cancelled,
            }
        } else {
            tokio::select! {
                biased;
                _ = w.cancel.cancelled() => return LinkOutcome::Cancelled,
                r = Connection::open_with_local(&addr, settings.connect_timeout_ms, udp_local_port) => r,
            }
        };
        let mut conn = match opened {
            Ok(c) => c,
            Err(e) => {
                bump(&w.counters.open_failures);
                if failing_since_warned {
                    debug!(address = %address, error = %e, "link open failed again");
                } else {
                    warn!(address = %address, error = %e, "link open failed; retrying");
                    failing_since_warned = true;
                }
                let delay_ms = backoff.next_delay_ms();
                if !pause(delay_ms, &mut w).await {
                    return LinkOutcome::Cancelled;
                }
                continue;
            }
        };
        failing_since_warned = false;
        bump(&w.counters.opens);
        let local = conn.local_addr();
        debug!(address = %address, local = ?local, "link open");
        // `udpin:HOST:0` binds a free port once; reopening keeps that port so peers can
        // keep sending to it.
        if let (LinkAddress::UdpIn { host, port: 0 }, Some(l)) = (&addr, local) {
            addr = LinkAddress::UdpIn {
                host: host.clone(),
                port: l.port(),
            };
        }
        if let (LinkAddress::UdpOut { .. }, Some(l)) = (&addr, local) {
            udp_local_port = Some(l.port());
        }
        if w.to_app.send(LinkRx::Opened { local }).await.is_err() {
            return LinkOutcome::AppGone;
        }
        let mut was_up = false;
        let end = serve(&mut conn, &address, &settings, &mut w, &mut was_up).await;
        drop(conn);
        let reason = match &end {
            ServeEnd::Lost(r) => r.clone(),
            ServeEnd::Cancelled => DownReason::Cancelled,
            ServeEnd::AppGone => DownReason::Cancelled,
        };
        if was_up {
            if !matches!(end, ServeEnd::Cancelled | ServeEnd::AppGone) {
                bump(&w.counters.downs);
            }
            info!(address = %address, reason = %reason, "link down");
            let _ = w.to_app.send(LinkRx::Down(reason)).await;
            backoff.reset();
        } else {
            debug!(address = %address, reason = %reason, "link closed before any frame");
        }
        match end {
            ServeEnd::Cancelled => return LinkOutcome::Cancelled,
            ServeEnd::AppGone => return LinkOutcome::AppGone,
            ServeEnd::Lost(_) => {}
        }
        // A silent UDP socket is rebound at once: a pause would only leave the port closed
        // (datagrams lost, ICMP errors at the sender) when the peer comes back.
        let udp_silence =
            addr.kind().is_datagram() && matches!(end, ServeEnd::Lost(DownReason::Silence));
        let delay_ms = if udp_silence {
            0
        } else if was_up {
            settings.reconnect_min_ms
        } else {
            backoff.next_delay_ms()
        };
        if !pause(delay_ms, &mut w).await {
            return LinkOutcome::Cancelled;
        }
    }
}

/// `tcpin`: bind the listener if it is not (yet, or any more), then wait for a client,
/// dropping (and counting) frames offered meanwhile. None if cancelled.
async fn accept_client(
    addr: &LinkAddress,
    listener: &mut Option<TcpInListener>,
    w: &mut LinkWiring,
) -> Option<Result<Connection, LinkError>> {
    if listener.is_none() {
        match TcpInListener::bind(addr).await {
            Ok(l) => {
                info!(address = %addr, local = ?l.local_addr(), "tcpin: listening");
                *listener = Some(l);
            }
            Err(e) => return Some(Err(e)),
        }
    }
    let l = listener.as_ref()?;
    let mut tx_open = true;
    loop {
        tokio::select! {
            biased;
            _ = w.cancel.cancelled() => return None,
            r = l.accept() => {
                return Some(match r {
                    Ok((conn, from)) => {
                        info!(address = %addr, client = %from, "tcpin: client connected");
                        Ok(conn)
                    }
                    Err(source) => {
                        // a broken listener is bound again on the next attempt
                        *listener = None;
                        Err(LinkError::Open { address: addr.to_string(), source })
                    }
                });
            }
            f = w.from_app.recv(), if tx_open => match f {
                Some(_) => bump(&w.counters.tx_dropped_down),
                None => tx_open = false,
            },
        }
    }
}

/// Wait `delay_ms`, dropping (and counting) frames offered meanwhile; false if cancelled.
async fn pause(delay_ms: u64, w: &mut LinkWiring) -> bool {
    if delay_ms == 0 {
        return !w.cancel.is_cancelled();
    }
    let until = Instant::now() + Duration::from_millis(delay_ms);
    let mut tx_open = true;
    loop {
        tokio::select! {
            biased;
            _ = w.cancel.cancelled() => return false,
            _ = tokio::time::sleep_until(until) => return true,
            f = w.from_app.recv(), if tx_open => match f {
                Some(_) => bump(&w.counters.tx_dropped_down),
                None => tx_open = false,
            },
        }
    }
}

async fn serve(
    conn: &mut Connection,
    address: &str,
    settings: &LinkSettings,
    w: &mut LinkWiring,
    up: &mut bool,
) -> ServeEnd {
    let datagram = matches!(conn, Connection::Udp { .. });
    let mut buf = vec![0u8; if datagram { 65_536 } else { 4096 }];
    let mut dec = FrameDecoder::new();
    let silence = Duration::from_millis(settings.silence_timeout_ms);
    let write_timeout = Duration::from_millis(settings.write_timeout_ms);
    let mut deadline = Instant::now() + silence;
    // One watchdog timer, re-armed when it fires before the (moving) deadline rather than
    // rebuilt for every read: the timer wheel is touched about once per silence period.
    let watchdog = tokio::time::sleep_until(deadline);
    tokio::pin!(watchdog);
    let mut tx_open = true;
    // one cancellation future for the whole loop: a fresh one per iteration registers and
    // unregisters a waiter under the token's lock on every datagram
    let cancel = w.cancel.clone();
    let cancelled = cancel.cancelled();
    tokio::pin!(cancelled);
    loop {
        tokio::select! {
            biased;
            _ = &mut cancelled => return ServeEnd::Cancelled,
            _ = &mut watchdog => {
                if Instant::now() >= deadline {
                    return ServeEnd::Lost(DownReason::Silence);
                }
                watchdog.as_mut().reset(deadline);
            }
            r = conn.read(&mut buf) => {
                let n = match r {
                    Ok(ReadOutcome::Eof) => return ServeEnd::Lost(DownReason::Eof),
                    Err(e) => return ServeEnd::Lost(DownReason::ReadError(e.to_string())),
                    Ok(ReadOutcome::Bytes(n)) | Ok(ReadOutcome::Datagram(n)) => n,
                };
                // one stamp per read: every frame completed by these bytes arrived now
                let rx_t_us = clock::now_us();
                w.counters.rx_bytes.fetch_add(n as u64, Ordering::Relaxed);
                let before = dec.stats();
                if datagram {
                    dec.push_bounded(&buf[..n]);
                } else {
                    dec.push(&buf[..n]);
                }
                let mut valid = false;
                while let Some(event) = dec.next_event() {
                    if let FrameEvent::Frame(_) = &event {
                        valid = true;
                        deadline = Instant::now() + silence;
                        if !*up {
                            *up = true;
                            bump(&w.counters.ups);
                            info!(address = %address, "link up");
                            if w.to_app.send(LinkRx::Up).await.is_err() {
                                return ServeEnd::AppGone;
                            }
                        }
                    }
                    if let Some(rec) = &w.recorder {
                        let bytes = match &event {
                            FrameEvent::Frame(f) | FrameEvent::Unknown(f) => &f.bytes,
                        };
                        rec.record(rx_t_us, Direction::Rx, bytes);
                    }
                    if w.to_app.send(LinkRx::Frame { rx_t_us, event }).await.is_err() {
                        return ServeEnd::AppGone;
                    }
                }
                if datagram {
                    // a datagram carries whole frames; a partial tail is garbage
                    dec.discard_pending();
                    // udpin replies go where valid frames come from, not to any sender
                    if valid {
                        conn.accept_last_sender();
                    }
                }
                w.counters.add_decoder_delta(dec.stats(), before);
            }
            f = w.from_app.recv(), if tx_open => {
                let Some(frame) = f else {
                    tx_open = false;
                    continue;
                };
                match tokio::time::timeout(write_timeout, conn.send(&frame)).await {
                    Err(_) => return ServeEnd::Lost(DownReason::WriteTimeout),
                    Ok(Err(e)) => return ServeEnd::Lost(DownReason::WriteError(e.to_string())),
                    Ok(Ok(SendOutcome::NoPeer)) => bump(&w.counters.tx_dropped_no_peer),
                    Ok(Ok(SendOutcome::Sent)) => {
                        bump(&w.counters.tx_frames);
                        if let Some(rec) = &w.recorder {
                            rec.record(clock::now_us(), Direction::Tx, &frame);
                        }
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn backoff_doubles_to_the_cap_and_resets() {
        let mut b = Backoff::new(100, 500);
        let got: Vec<u64> = (0..5).map(|_| b.next_delay_ms()).collect();
        assert_eq!(got, vec![100, 200, 400, 500, 500]);
        b.reset();
        assert_eq!(b.next_delay_ms(), 100);
        let mut odd = Backoff::new(0, 0);
        assert_eq!(odd.next_delay_ms(), 1);
        assert_eq!(odd.next_delay_ms(), 1);
    }
}
