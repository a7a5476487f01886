//! Links to the flight controller: address grammar, opening, and the byte transport.
//!
//! A [`LinkAddress`] is parsed from the MAVProxy / rust-mavlink grammar (`serial:PATH:BAUD`,
//! `udpin:HOST:PORT`, `udpout:HOST:PORT`, `tcpout:HOST:PORT`, `tcpin:HOST:PORT`, plus
//! MAVProxy's `udp:` = udpin and `tcp:` = tcpout). [`Connection`] owns the socket or serial port and moves raw bytes;
//! framing is done by [`crate::mav::frame::FrameDecoder`] in [`crate::io::reconnect`], so
//! every frame is available raw for recording and garbage is counted. This module decides
//! nothing about MAVLink content and never touches the engine.
//!
//! UDP semantics follow mavlink-router / rust-mavlink, with one restriction: on `udpin`
//! replies go to the sender of the latest datagram that held a valid (CRC-checked) frame — the
//! link loop confirms it with [`Connection::accept_last_sender`] — so garbage, unknown ids or a
//! bad CRC from anyone else never redirect our replies (unsigned MAVLink cannot tell a forged
//! valid frame from a real one). A send before any peer is known is reported as
//! [`SendOutcome::NoPeer`] (the caller counts it as dropped), not as an error. UDP sockets are left unconnected so an
//! ICMP "port unreachable" from an absent peer never surfaces as a link error.
//!
//! Manual serial check on hardware: run `quadposnet run --link serial:/dev/ttyACM0:921600`,
//! pull the USB cable, watch for `link down`, plug it back and expect `link up` within 1 s.

use std::fmt;
use std::io;
use std::net::SocketAddr;
use std::str::FromStr;
use std::time::Duration;

use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpStream, UdpSocket};
use tokio_serial::{SerialPortBuilderExt, SerialStream};

/// Where the flight controller is, in the MAVProxy / rust-mavlink address grammar.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum LinkAddress {
    /// `serial:PATH:BAUD`: a serial device (UART or USB CDC-ACM).
    Serial {
        /// Device path, e.g. `/dev/ttyAMA0`.
        path: String,
        /// Baud rate, bit/s.
        baud: u32,
    },
    /// `udpin:HOST:PORT` (alias `udp:`): listen on HOST:PORT; reply to the last sender.
    UdpIn {
        /// Local address to bind (e.g. `0.0.0.0`).
        host: String,
        /// Local port (0 = any free port).
        port: u16,
    },
    /// `udpout:HOST:PORT`: send to HOST:PORT from an ephemeral local port.
    UdpOut {
        /// Remote host.
        host: String,
        /// Remote port.
        port: u16,
    },
    /// `tcpout:HOST:PORT` (alias `tcp:`): connect as a TCP client (e.g. SITL on 5760).
    TcpOut {
        /// Remote host.
        host: String,
        /// Remote port.
        port: u16,
    },
    /// `tcpin:HOST:PORT`: listen as a TCP server and serve one client at a time (e.g.
    /// mavlink-router's TCP client, or a flight controller's network port that connects out).
    TcpIn {
        /// Local address to bind (e.g. `0.0.0.0`).
        host: String,
        /// Local port.
        port: u16,
    },
}

/// Why an address string is not a valid link address.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("invalid link address {input:?}: {reason}")]
pub struct AddressError {
    /// The string as given.
    pub input: String,
    /// What is wrong with it.
    pub reason: String,
}

/// The accepted forms, for error messages.
const GRAMMAR: &str =
    "expected serial:PATH:BAUD, udpin:HOST:PORT, udpout:HOST:PORT, tcpout:HOST:PORT or \
     tcpin:HOST:PORT (udp: = udpin, tcp: = tcpout; a bare /dev/PATH = serial at 921600 baud)";

fn bad(input: &str, reason: impl Into<String>) -> AddressError {
    AddressError {
        input: input.to_string(),
        reason: reason.into(),
    }
}

/// Split `HOST:PORT` (IPv6 hosts in brackets: `[::1]:14550`).
fn host_port(
    input: &str,
    rest: &str,
    allow_port_zero: bool,
) -> Result<(String, u16), AddressError> {
    let (host, port) = if let Some(stripped) = rest.strip_prefix('[') {
        let (h, after) = stripped
            .split_once(']')
            .ok_or_else(|| bad(input, "IPv6 host is missing its closing ']'"))?;
        let p = after
            .strip_prefix(':')
            .ok_or_else(|| bad(input, "missing ':PORT' after the IPv6 host"))?;
        (h, p)
    } else {
        let (h, p) = rest
            .rsplit_once(':')
            .ok_or_else(|| bad(input, format!("missing ':PORT' in {rest:?}")))?;
        if h.contains(':') {
            return Err(bad(
                input,
                "an IPv6 host must be written in brackets, e.g. [::1]:14550",
            ));
        }
        (h, p)
    };
    if host.is_empty() {
        return Err(bad(input, "the host is empty (use 0.0.0.0 or 127.0.0.1)"));
    }
    let port: u16 = port.parse().map_err(|_| {
        bad(
            input,
            format!("port {port:?} is not a number from 0 to 65535"),
        )
    })?;
    if port == 0 && !allow_port_zero {
        return Err(bad(
            input,
            "port 0 (any free port) is only valid for udpin and tcpin",
        ));
    }
    Ok((host.to_string(), port))
}

/// Baud of a serial link given as a bare device path (`/dev/ttyACM0`).
pub const DEFAULT_SERIAL_BAUD: u32 = 921_600;

impl LinkAddress {
    /// Parse an address string; the error says what is wrong.
    pub fn parse(input: &str) -> Result<Self, AddressError> {
        let s = input.trim();
        // a bare device path is a serial port at the default baud (the flight controller's
        // USB port ignores the baud; a UART needs the one its SERIALn_BAUD / SER_TELn_BAUD sets)
        if s.starts_with("/dev/") && !s.contains(':') {
            return Ok(LinkAddress::Serial {
                path: s.to_string(),
                baud: DEFAULT_SERIAL_BAUD,
            });
        }
        let (scheme, rest) = s
            .split_once(':')
            .ok_or_else(|| bad(input, format!("missing scheme; {GRAMMAR}")))?;
        match scheme.to_ascii_lowercase().as_str() {
            "serial" => {
                let (path, baud) = rest
                    .rsplit_once(':')
                    .ok_or_else(|| bad(input, "missing ':BAUD'; expected serial:PATH:BAUD"))?;
                if path.is_empty() {
                    return Err(bad(input, "the serial device path is empty"));
                }
                let baud: u32 = baud
                    .parse()
                    .map_err(|_| bad(input, format!("baud rate {baud:?} is not a number")))?;
                if baud == 0 {
                    return Err(bad(input, "baud rate must be above 0"));
                }
                Ok(LinkAddress::Serial {
                    path: path.to_string(),
                    baud,
                })
            }
            "udpin" | "udp" => {
                let (host, port) = host_port(input, rest, true)?;
                Ok(LinkAddress::UdpIn { host, port })
            }
            "udpout" => {
                let (host, port) = host_port(input, rest, false)?;
                Ok(LinkAddress::UdpOut { host, port })
            }
            "tcpout" | "tcp" => {
                let (host, port) = host_port(input, rest, false)?;
                Ok(LinkAddress::TcpOut { host, port })
            }
            "tcpin" => {
                let (host, port) = host_port(input, rest, true)?;
                Ok(LinkAddress::TcpIn { host, port })
            }
            "file" => Err(bad(
                input,
                format!(
                    "scheme \"file\" is not a link: replay a tlog with `quadposnet replay FILE`; \
                     {GRAMMAR}"
                ),
            )),
            "udpbcast" => Err(bad(
                input,
                format!("scheme {scheme:?} is not supported by this daemon; {GRAMMAR}"),
            )),
            other => Err(bad(input, format!("unknown scheme {other:?}; {GRAMMAR}"))),
        }
    }

    /// The link kind, for logs and counters.
    pub fn kind(&self) -> LinkKind {
        match self {
            LinkAddress::Serial { .. } => LinkKind::Serial,
            LinkAddress::UdpIn { .. } => LinkKind::UdpIn,
            LinkAddress::UdpOut { .. } => LinkKind::UdpOut,
            LinkAddress::TcpOut { .. } => LinkKind::TcpOut,
            LinkAddress::TcpIn { .. } => LinkKind::TcpIn,
        }
    }
}

impl FromStr for LinkAddress {
    type Err = AddressError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        LinkAddress::parse(s)
    }
}

fn fmt_host(host: &str) -> String {
    if host.contains(':') {
        format!("[{host}]")
    } else {
        host.to_string()
    }
}

impl fmt::Display for LinkAddress {
    /// The canonical form (aliases spelled out), which parses back to the same value.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LinkAddress::Serial { path, baud } => write!(f, "serial:{path}:{baud}"),
            LinkAddress::UdpIn { host, port } => write!(f, "udpin:{}:{port}", fmt_host(host)),
            LinkAddress::UdpOut { host, port } => write!(f, "udpout:{}:{port}", fmt_host(host)),
            LinkAddress::TcpOut { host, port } => write!(f, "tcpout:{}:{port}", fmt_host(host)),
            LinkAddress::TcpIn { host, port } => write!(f, "tcpin:{}:{port}", fmt_host(host)),
        }
    }
}

/// The link kinds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum LinkKind {
    /// Serial device.
    Serial,
    /// UDP listener.
    UdpIn,
    /// UDP sender.
    UdpOut,
    /// TCP client.
    TcpOut,
    /// TCP server (one client at a time).
    TcpIn,
}

impl LinkKind {
    /// True for the datagram links (each read is one whole datagram).
    pub fn is_datagram(self) -> bool {
        matches!(self, LinkKind::UdpIn | LinkKind::UdpOut)
    }
}

/// A failure to open or use a link. Recoverable ones are retried by the reconnect loop.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    /// The address string is invalid.
    #[error(transparent)]
    Address(#[from] AddressError),
    /// The host name did not resolve.
    #[error("cannot resolve {host}:{port}: {source}")]
    Resolve {
        /// Host as given.
        host: String,
        /// Port as given.
        port: u16,
        /// Underlying error.
        #[source]
        source: io::Error,
    },
    /// Opening the port or socket failed.
    #[error("cannot open {address}: {source}")]
    Open {
        /// Canonical address.
        address: String,
        /// Underlying error.
        #[source]
        source: io::Error,
    },
    /// Connecting timed out.
    #[error("connecting to {address} timed out after {timeout_ms} ms")]
    ConnectTimeout {
        /// Canonical address.
        address: String,
        /// The timeout, ms.
        timeout_ms: u64,
    },
}

/// What one read produced.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReadOutcome {
    /// `n` bytes of a byte stream (serial, TCP).
    Bytes(usize),
    /// One whole datagram of `n` bytes (UDP).
    Datagram(usize),
    /// The stream ended (TCP peer closed, serial device gone).
    Eof,
}

/// What one send did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SendOutcome {
    /// Handed to the OS.
    Sent,
    /// `udpin` with no peer heard yet: there is nobody to send to; dropped.
    NoPeer,
}

/// One open link: a serial port, a TCP stream or a UDP socket.
#[derive(Debug)]
pub enum Connection {
    /// Serial port.
    Serial(SerialStream),
    /// TCP client stream.
    Tcp(TcpStream),
    /// UDP socket (unconnected) and where to send.
    Udp {
        /// The bound socket.
        socket: UdpSocket,
        /// Destination: fixed for udpout; for udpin the last sender of a valid frame.
        peer: Option<SocketAddr>,
        /// True for udpin (the peer follows the sender of valid frames).
        follow_sender: bool,
        /// udpin: the sender of the latest datagram, until the link loop accepts it as peer.
        last_from: Option<SocketAddr>,
    },
}

async fn resolve(host: &str, port: u16) -> Result<SocketAddr, LinkError> {
    let mut addrs = tokio::net::lookup_host((host, port))
        .await
        .map_err(|source| LinkError::Resolve {
            host: host.to_string(),
            port,
            source,
        })?;
    addrs.next().ok_or_else(|| LinkError::Resolve {
        host: host.to_string(),
        port,
        source: io::Error::new(io::ErrorKind::NotFound, "no address"),
    })
}

impl Connection {
    /// Open the link at `addr`; a TCP connect gives up after `connect_timeout_ms`.
    pub async fn open(addr: &LinkAddress, connect_timeout_ms: u64) -> Result<Self, LinkError> {
        Self::open_with_local(addr, connect_timeout_ms, None).await
    }

    /// As [`Connection::open`]; a `udpout` socket binds `local_port` when given (and free),
    /// so a peer that replies to the last sender keeps reaching us across a reopen.
    pub async fn open_with_local(
        addr: &LinkAddress,
        connect_timeout_ms: u64,
        local_port: Option<u16>,
    ) -> Result<Self, LinkError> {
        let open_err = |source: io::Error| LinkError::Open {
            address: addr.to_string(),
            source,
        };
        match addr {
            LinkAddress::Serial { path, baud } => {
                let port = tokio_serial::new(path.as_str(), *baud)
                    .open_native_async()
                    .map_err(|e| open_err(io::Error::from(e)))?;
                Ok(Connection::Serial(port))
            }
            LinkAddress::TcpOut { host, port } => {
                let remote = resolve(host, *port).await?;
                let connect = TcpStream::connect(remote);
                let stream =
                    tokio::time::timeout(Duration::from_millis(connect_timeout_ms), connect)
                        .await
                        .map_err(|_| LinkError::ConnectTimeout {
                            address: addr.to_string(),
                            timeout_ms: connect_timeout_ms,
                        })?
                        .map_err(open_err)?;
                // MAVLink frames are small and latency matters more than packing.
                let _ = stream.set_nodelay(true);
                Ok(Connection::Tcp(stream))
            }
            LinkAddress::TcpIn { .. } => Err(open_err(io::Error::new(
                io::ErrorKind::Unsupported,
                "tcpin is opened by accepting on its listener (TcpInListener)",
            ))),
            LinkAddress::UdpIn { host, port } => {
                let local = resolve(host, *port).await?;
                let socket = UdpSocket::bind(local).await.map_err(open_err)?;
                Ok(Connection::Udp {
                    socket,
                    peer: None,
                    follow_sender: true,
                    last_from: None,
                })
            }
            LinkAddress::UdpOut { host, port } => {
                let remote = resolve(host, *port).await?;
                let mut any: SocketAddr = if remote.is_ipv6() {
                    SocketAddr::from((std::net::Ipv6Addr::UNSPECIFIED, 0))
                } else {
                    SocketAddr::from((std::net::Ipv4Addr::UNSPECIFIED, 0))
                };
                let mut socket = None;
                if let Some(port) = local_port {
                    any.set_port(port);
                    socket = UdpSocket::bind(any).await.ok();
                    any.set_port(0);
                }
                let socket = match socket {
                    Some(s) => s,
                    None => UdpSocket::bind(any).await.map_err(open_err)?,
                };
                Ok(Connection::Udp {
                    socket,
                    peer: Some(remote),
                    follow_sender: false,
                    last_from: None,
                })
            }
        }
    }

    /// The local socket address, for UDP and TCP (tests use it to learn an ephemeral port).
    pub fn local_addr(&self) -> Option<SocketAddr> {
        match self {
            Connection::Serial(_) => None,
            Connection::Tcp(s) => s.local_addr().ok(),
            Connection::Udp { socket, .. } => socket.local_addr().ok(),
        }
    }

    /// Read what is available into `buf`. Cancel-safe (usable in `select!`).
    pub async fn read(&mut self, buf: &mut [u8]) -> io::Result<ReadOutcome> {
        match self {
            Connection::Serial(port) => match port.read(buf).await? {
                0 => Ok(ReadOutcome::Eof),
                n => Ok(ReadOutcome::Bytes(n)),
            },
            Connection::Tcp(stream) => match stream.read(buf).await? {
                0 => Ok(ReadOutcome::Eof),
                n => Ok(ReadOutcome::Bytes(n)),
            },
            Connection::Udp {
                socket,
                follow_sender,
                last_from,
                ..
            } => loop {
                match socket.recv_from(buf).await {
                    Ok((n, from)) => {
                        if *follow_sender {
                            *last_from = Some(from);
                        }
                        return Ok(ReadOutcome::Datagram(n));
                    }
                    // An ICMP error from an earlier send (Linux reports it on the next
                    // recv); it says nothing about incoming traffic.
                    Err(e) if is_transient_udp(&e) => continue,
                    Err(e) => return Err(e),
                }
            },
        }
    }

    /// `udpin`: the latest datagram held a valid frame, so its sender becomes the peer replies
    /// go to. No effect on other links.
    pub fn accept_last_sender(&mut self) {
        if let Connection::Udp {
            peer,
            follow_sender: true,
            last_from: Some(from),
            ..
        } = self
        {
            *peer = Some(*from);
        }
    }

    /// Send one complete frame.
    pub async fn send(&mut self, frame: &[u8]) -> io::Result<SendOutcome> {
        match self {
            Connection::Serial(port) => {
                port.write_all(frame).await?;
                Ok(SendOutcome::Sent)
            }
            Connection::Tcp(stream) => {
                stream.write_all(frame).await?;
                Ok(SendOutcome::Sent)
            }
            Connection::Udp { socket, peer, .. } => match peer {
                None => Ok(SendOutcome::NoPeer),
                Some(to) => match socket.send_to(frame, *to).await {
                    Ok(_) => Ok(SendOutcome::Sent),
                    // nobody listening (yet): a dropped datagram, not a broken link
                    Err(e) if is_transient_udp(&e) => Ok(SendOutcome::Sent),
                    Err(e) => Err(e),
                },
            },
        }
    }
}

/// The listening socket of a `tcpin` link: bound once and kept across clients, so a client
/// that reconnects never finds the port closed.
#[derive(Debug)]
pub struct TcpInListener {
    listener: tokio::net::TcpListener,
}

impl TcpInListener {
    /// Bind `host:port` (address reuse on, so a restart does not wait out TIME_WAIT).
    pub async fn bind(addr: &LinkAddress) -> Result<Self, LinkError> {
        let LinkAddress::TcpIn { host, port } = addr else {
            return Err(LinkError::Open {
                address: addr.to_string(),
                source: io::Error::new(io::ErrorKind::InvalidInput, "not a tcpin address"),
            });
        };
        let open_err = |source: io::Error| LinkError::Open {
            address: addr.to_string(),
            source,
        };
        let local = resolve(host, *port).await?;
        let socket = if local.is_ipv6() {
            tokio::net::TcpSocket::new_v6()
        } else {
            tokio::net::TcpSocket::new_v4()
        }
        .map_err(open_err)?;
        socket.set_reuseaddr(true).map_err(open_err)?;
        socket.bind(local).map_err(open_err)?;
        let listener = socket.listen(4).map_err(open_err)?;
        Ok(Self { listener })
    }

    /// The bound address.
    pub fn local_addr(&self) -> Option<SocketAddr> {
        self.listener.local_addr().ok()
    }

    /// Wait for the next client; it becomes the link.
    pub async fn accept(&self) -> io::Result<(Connection, SocketAddr)> {
        let (stream, from) = self.listener.accept().await?;
        let _ = stream.set_nodelay(true);
        Ok((Connection::Tcp(stream), from))
    }
}

fn is_transient_udp(e: &io::Error) -> bool {
    matches!(
        e.kind(),
        io::ErrorKind::ConnectionRefused
            | io::ErrorKind::ConnectionReset
            | io::ErrorKind::HostUnreachable
            | io::ErrorKind::NetworkUnreachable
    )
}

#[cfg(test)]
mod tests;
