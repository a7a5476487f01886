//! Unit tests of link addresses and the transports.

use super::*;

#[test]
fn parses_every_scheme_and_alias() {
    let cases = [
        (
            "serial:/dev/ttyAMA0:921600",
            LinkAddress::Serial {
                path: "/dev/ttyAMA0".into(),
                baud: 921600,
            },
        ),
        (
            "/dev/ttyACM0",
            LinkAddress::Serial {
                path: "/dev/ttyACM0".into(),
                baud: DEFAULT_SERIAL_BAUD,
            },
        ),
        (
            "udpin:0.0.0.0:14550",
            LinkAddress::UdpIn {
                host: "0.0.0.0".into(),
                port: 14550,
            },
        ),
        (
            "udp:0.0.0.0:14550",
            LinkAddress::UdpIn {
                host: "0.0.0.0".into(),
                port: 14550,
            },
        ),
        (
            "udpout:127.0.0.1:14550",
            LinkAddress::UdpOut {
                host: "127.0.0.1".into(),
                port: 14550,
            },
        ),
        (
            "tcpout:127.0.0.1:5760",
            LinkAddress::TcpOut {
                host: "127.0.0.1".into(),
                port: 5760,
            },
        ),
        (
            "tcp:localhost:5760",
            LinkAddress::TcpOut {
                host: "localhost".into(),
                port: 5760,
            },
        ),
        (
            "udpout:[::1]:14550",
            LinkAddress::UdpOut {
                host: "::1".into(),
                port: 14550,
            },
        ),
        (
            "serial:/dev/serial/by-id/usb-ArduPilot:fmu-if00:57600",
            LinkAddress::Serial {
                path: "/dev/serial/by-id/usb-ArduPilot:fmu-if00".into(),
                baud: 57600,
            },
        ),
        (
            "tcpin:0.0.0.0:5760",
            LinkAddress::TcpIn {
                host: "0.0.0.0".into(),
                port: 5760,
            },
        ),
    ];
    for (s, want) in cases {
        let got = LinkAddress::parse(s).unwrap_or_else(|e| panic!("{s}: {e}"));
        assert_eq!(got, want, "{s}");
        // canonical form round-trips
        assert_eq!(LinkAddress::parse(&got.to_string()).unwrap(), want);
    }
    assert_eq!(
        LinkAddress::parse("UDP:1.2.3.4:5").unwrap().to_string(),
        "udpin:1.2.3.4:5"
    );
}

#[test]
fn errors_say_what_is_wrong() {
    let cases = [
        ("", "missing scheme"),
        ("dev/ttyUSB0", "missing scheme"),
        ("serial:/dev/ttyUSB0", "missing ':BAUD'"),
        ("serial:/dev/ttyUSB0:fast", "\"fast\" is not a number"),
        ("serial:/dev/ttyUSB0:0", "above 0"),
        ("serial::57600", "path is empty"),
        ("udpin:14550", "missing ':PORT'"),
        ("udpin:0.0.0.0:70000", "not a number from 0 to 65535"),
        ("udpout:127.0.0.1:0", "port 0"),
        ("tcpout::5760", "host is empty"),
        ("udpout:::1:14550", "brackets"),
        ("udpout:[::1:14550", "closing ']'"),
        ("file:/tmp/flight.tlog", "quadposnet replay"),
        ("udpbcast:192.168.1.255:14550", "not supported"),
        ("bluetooth:aa:bb", "unknown scheme"),
    ];
    for (s, needle) in cases {
        let e = LinkAddress::parse(s).expect_err(s).to_string();
        assert!(e.contains(needle), "{s:?}: {e:?} lacks {needle:?}");
        assert!(e.contains(&format!("{s:?}")), "{e} should quote the input");
    }
}

#[tokio::test]
async fn udpin_drops_sends_before_a_peer_and_then_replies_to_it() {
    let addr = LinkAddress::parse("udpin:127.0.0.1:0").unwrap();
    let mut conn = Connection::open(&addr, 1000).await.unwrap();
    assert_eq!(conn.send(b"x").await.unwrap(), SendOutcome::NoPeer);
    let local = conn.local_addr().unwrap();
    let peer = UdpSocket::bind("127.0.0.1:0").await.unwrap();
    peer.send_to(b"hello", local).await.unwrap();
    let mut buf = [0u8; 64];
    assert_eq!(conn.read(&mut buf).await.unwrap(), ReadOutcome::Datagram(5));
    // not a peer until the link loop found a valid frame in what it sent
    assert_eq!(conn.send(b"x").await.unwrap(), SendOutcome::NoPeer);
    conn.accept_last_sender();
    assert_eq!(conn.send(b"back").await.unwrap(), SendOutcome::Sent);
    let (n, _) = peer.recv_from(&mut buf).await.unwrap();
    assert_eq!(&buf[..n], b"back");
}

#[tokio::test]
async fn udpout_to_nobody_is_not_an_error() {
    // bind then drop to find a port nobody listens on
    let port = {
        let s = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        s.local_addr().unwrap().port()
    };
    let addr = LinkAddress::parse(&format!("udpout:127.0.0.1:{port}")).unwrap();
    let mut conn = Connection::open(&addr, 1000).await.unwrap();
    for _ in 0..3 {
        assert_eq!(conn.send(b"hb").await.unwrap(), SendOutcome::Sent);
    }
}

#[tokio::test]
async fn missing_serial_device_is_an_open_error_naming_the_address() {
    let addr = LinkAddress::parse("serial:/nonexistent/ttyQPN0:57600").unwrap();
    let e = Connection::open(&addr, 1000).await.unwrap_err().to_string();
    assert!(e.contains("serial:/nonexistent/ttyQPN0:57600"), "{e}");
}
