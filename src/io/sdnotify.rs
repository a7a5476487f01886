//! systemd's notify protocol, by hand: `READY=1`, `WATCHDOG=1` and `STOPPING=1` as datagrams
//! to the unix socket named by `$NOTIFY_SOCKET` (a path, or `@name` in the abstract namespace).
//!
//! The unit runs with `Type=notify` and `WatchdogSec=`: systemd sets `WATCHDOG_USEC` and
//! restarts the daemon (`Restart=on-failure`) when no `WATCHDOG=1` arrives in time. The ping
//! is gated on progress: [`watchdog_task`] sends one every half period only if the progress
//! counter it is given (live mode: inputs the engine has stepped, ticks included, so at least
//! 10 per second while it runs) moved since the last ping. A hung engine (a loop that never
//! returns, a deadlock) therefore stops the pings even when the runtime still has threads to
//! run this task, and a stopped process (SIGSTOP) stops them too. Without `NOTIFY_SOCKET`
//! (not under systemd) nothing is sent. A few lines of `std` instead of a crate: the protocol is
//! one `sendto` of a short text.

use std::io;
use std::os::unix::net::{SocketAddr, UnixDatagram};
use std::time::Duration;

use tokio_util::sync::CancellationToken;
use tracing::{debug, info, warn};

/// A connection to systemd's notification socket.
#[derive(Debug)]
pub struct Notifier {
    socket: UnixDatagram,
    addr: SocketAddr,
    /// The socket as named in the environment, for logs.
    name: String,
}

impl Notifier {
    /// The notifier for `$NOTIFY_SOCKET`, if set and usable.
    pub fn from_env() -> Option<Self> {
        let name = std::env::var("NOTIFY_SOCKET").ok()?;
        match Self::new(&name) {
            Ok(n) => Some(n),
            Err(e) => {
                warn!(socket = %name, error = %e, "NOTIFY_SOCKET is set but unusable");
                None
            }
        }
    }

    /// A notifier for the socket `name`: a filesystem path, or `@abstract`.
    pub fn new(name: &str) -> io::Result<Self> {
        let addr = if let Some(abs) = name.strip_prefix('@') {
            #[cfg(target_os = "linux")]
            {
                use std::os::linux::net::SocketAddrExt;
                SocketAddr::from_abstract_name(abs.as_bytes())?
            }
            #[cfg(not(target_os = "linux"))]
            {
                let _ = abs;
                return Err(io::Error::new(
                    io::ErrorKind::Unsupported,
                    "abstract sockets need Linux",
                ));
            }
        } else if name.starts_with('/') {
            SocketAddr::from_pathname(name)?
        } else {
            return Err(io::Error::new(
                io::ErrorKind::InvalidInput,
                "NOTIFY_SOCKET must be an absolute path or start with @",
            ));
        };
        let socket = UnixDatagram::unbound()?;
        // a full receive queue must never block the daemon
        socket.set_nonblocking(true)?;
        Ok(Self {
            socket,
            addr,
            name: name.to_string(),
        })
    }

    /// Send one state string (e.g. `"READY=1"`).
    pub fn notify(&self, state: &str) -> io::Result<()> {
        self.socket
            .send_to_addr(state.as_bytes(), &self.addr)
            .map(|_| ())
    }
}

/// The watchdog period systemd asked for (`WATCHDOG_USEC`, for this process per
/// `WATCHDOG_PID` when that is set).
pub fn watchdog_period_from_env() -> Option<Duration> {
    let usec: u64 = std::env::var("WATCHDOG_USEC").ok()?.parse().ok()?;
    if let Ok(pid) = std::env::var("WATCHDOG_PID") {
        if pid.parse::<u32>().ok() != Some(std::process::id()) {
            return None;
        }
    }
    (usec > 0).then(|| Duration::from_micros(usec))
}

/// What to do at one watchdog tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Feed {
    /// The engine progressed: send `WATCHDOG=1`.
    Ping,
    /// The engine progressed again after a stall: ping, and say so.
    Resumed,
    /// No progress since the last ping (the first such tick: warn).
    Stalled,
    /// Still no progress.
    Quiet,
}

/// Decides at each tick whether to ping: only when the progress counter moved since the
/// previous tick (the first tick compares against nothing and pings).
#[derive(Debug, Clone, Default)]
pub struct ProgressGate {
    last: Option<u64>,
    stalled: bool,
}

impl ProgressGate {
    /// The decision for a tick that read `progress`.
    pub fn tick(&mut self, progress: u64) -> Feed {
        if self.last == Some(progress) {
            let first = !self.stalled;
            self.stalled = true;
            return if first { Feed::Stalled } else { Feed::Quiet };
        }
        self.last = Some(progress);
        if std::mem::take(&mut self.stalled) {
            Feed::Resumed
        } else {
            Feed::Ping
        }
    }
}

/// Tell systemd we are ready, feed the watchdog every half `period` while `progress` moves,
/// and say `STOPPING=1` when `cancel` fires. Returns after that.
pub async fn watchdog_task(
    notifier: Notifier,
    period: Option<Duration>,
    progress: impl Fn() -> u64 + Send + 'static,
    cancel: CancellationToken,
) {
    if let Err(e) = notifier.notify("READY=1") {
        warn!(socket = %notifier.name, error = %e, "sd_notify READY=1 failed");
    }
    match period {
        Some(p) => info!(socket = %notifier.name, watchdog_ms = p.as_millis() as u64,
                         "systemd notified: ready; feeding the watchdog while the engine runs"),
        None => info!(socket = %notifier.name, "systemd notified: ready"),
    }
    if let Some(period) = period {
        let mut gate = ProgressGate::default();
        let mut every = tokio::time::interval((period / 2).max(Duration::from_millis(10)));
        every.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        loop {
            tokio::select! {
                biased;
                _ = cancel.cancelled() => break,
                _ = every.tick() => match gate.tick(progress()) {
                    f @ (Feed::Ping | Feed::Resumed) => {
                        if f == Feed::Resumed {
                            info!("engine progressing again: feeding the watchdog");
                        }
                        if let Err(e) = notifier.notify("WATCHDOG=1") {
                            debug!(error = %e, "sd_notify WATCHDOG=1 failed");
                        }
                    }
                    Feed::Stalled => warn!(
                        "engine made no progress for half a watchdog period: not feeding the \
                         watchdog (systemd restarts the daemon if this lasts)"
                    ),
                    Feed::Quiet => {}
                },
            }
        }
    } else {
        cancel.cancelled().await;
    }
    let _ = notifier.notify("STOPPING=1");
}

/// Spawn [`watchdog_task`] when running under systemd (`$NOTIFY_SOCKET` set).
pub fn spawn_from_env(
    progress: impl Fn() -> u64 + Send + 'static,
    cancel: CancellationToken,
) -> Option<tokio::task::JoinHandle<()>> {
    let notifier = Notifier::from_env()?;
    Some(tokio::spawn(watchdog_task(
        notifier,
        watchdog_period_from_env(),
        progress,
        cancel,
    )))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_gate_pings_only_on_progress() {
        let mut g = ProgressGate::default();
        let got: Vec<Feed> = [0, 10, 20, 20, 20, 20, 21, 22, 22]
            .into_iter()
            .map(|p| g.tick(p))
            .collect();
        use Feed::*;
        assert_eq!(
            got,
            [Ping, Ping, Ping, Stalled, Quiet, Quiet, Resumed, Ping, Stalled]
        );
    }

    #[test]
    fn notify_socket_names_are_paths_or_abstract() {
        assert!(Notifier::new("relative/path").is_err());
        assert!(Notifier::new("/run/systemd/notify").is_ok());
        assert!(Notifier::new("@quadposnet-test").is_ok());
    }

    #[test]
    fn states_arrive_as_single_datagrams() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("notify");
        let listener = UnixDatagram::bind(&path).unwrap();
        let n = Notifier::new(path.to_str().unwrap()).unwrap();
        for state in ["READY=1", "WATCHDOG=1", "STOPPING=1"] {
            n.notify(state).unwrap();
            let mut buf = [0u8; 64];
            let len = listener.recv(&mut buf).unwrap();
            assert_eq!(&buf[..len], state.as_bytes());
        }
        // nobody listening: an error to log, never a hang
        drop(listener);
        assert!(n.notify("WATCHDOG=1").is_err());
    }
}
