//! TCP and UDP links over real loopback sockets: drop and reconnect, silence and reconnect,
//! udpin reply-to-last-sender, garbage counted and skipped, MAVLink 1 and 2 received.

use crate::link_support;

use std::time::Duration;

use link_support::{
    fc_heartbeat, fc_raw_imu, our_heartbeat, start_link, test_settings, wait_for, wait_frames,
    RESUME_BOUND,
};
use mavlink::dialects::ardupilotmega::{MavMessage, RAW_IMU_DATA};
use quadposnet::io::reconnect::{DownReason, LinkRx};
use quadposnet::mav::frame::{encode_v1, FrameEvent, MavVersion};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, UdpSocket};
use tokio::time::Instant;

#[tokio::test]
async fn tcp_drop_reconnects_and_streams_again() {
    let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
    let port = listener.local_addr().unwrap().port();
    let mut link = start_link(&format!("tcpout:127.0.0.1:{port}"), test_settings(2000));

    // first connection: stream, then the server drops it
    let (mut s1, _) = tokio::time::timeout(RESUME_BOUND, listener.accept())
        .await
        .expect("no connect")
        .unwrap();
    for i in 0..10u8 {
        s1.write_all(&fc_raw_imu(i, i as u64 * 5000)).await.unwrap();
    }
    wait_for(&mut link.events, RESUME_BOUND, "up", |e| {
        matches!(e, LinkRx::Up)
    })
    .await;
    wait_frames(&mut link.events, 10, RESUME_BOUND).await;
    // the link writes back on the same stream
    let hb = our_heartbeat(1);
    link.send.send(hb.clone()).await.unwrap();
    let mut got = vec![0u8; hb.len()];
    tokio::time::timeout(RESUME_BOUND, s1.read_exact(&mut got))
        .await
        .expect("no heartbeat over TCP")
        .unwrap();
    assert_eq!(got, hb);

    let t_drop = Instant::now();
    drop(s1);
    let down = wait_for(&mut link.events, RESUME_BOUND, "down", |e| {
        matches!(e, LinkRx::Down(_))
    })
    .await;
    assert_eq!(down, LinkRx::Down(DownReason::Eof));

    // the client comes back on its own
    let (mut s2, _) = tokio::time::timeout(RESUME_BOUND, listener.accept())
        .await
        .expect("no reconnect")
        .unwrap();
    let reconnected = t_drop.elapsed();
    s2.write_all(&fc_heartbeat(1)).await.unwrap();
    wait_for(&mut link.events, RESUME_BOUND, "up again", |e| {
        matches!(e, LinkRx::Up)
    })
    .await;
    eprintln!(
        "tcp reconnected {reconnected:?} after the drop, streaming {:?} after it",
        t_drop.elapsed()
    );
    assert!(t_drop.elapsed() < RESUME_BOUND);
    let c = link.counters.snapshot();
    assert_eq!((c.ups, c.downs), (2, 1), "{c:?}");
    link.cancel.cancel();
    link.task.await.unwrap();
}

#[tokio::test]
async fn tcp_server_absent_at_start_is_retried_until_it_appears() {
    // find a free port, then start the listener only later
    let port = {
        let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        l.local_addr().unwrap().port()
    };
    let mut link = start_link(&format!("tcp:127.0.0.1:{port}"), test_settings(2000));
    tokio::time::sleep(Duration::from_millis(300)).await;
    assert!(link.counters.snapshot().open_failures >= 1);
    let listener = TcpListener::bind(("127.0.0.1", port)).await.unwrap();
    let t0 = Instant::now();
    let (mut s, _) = tokio::time::timeout(RESUME_BOUND, listener.accept())
        .await
        .expect("never connected")
        .unwrap();
    s.write_all(&fc_heartbeat(0)).await.unwrap();
    wait_for(&mut link.events, RESUME_BOUND, "up", |e| {
        matches!(e, LinkRx::Up)
    })
    .await;
    eprintln!("tcp server appeared; link up after {:?}", t0.elapsed());
    link.cancel.cancel();
    link.task.await.unwrap();
}

#[tokio::test]
async fn udpin_silence_reconnects_and_replies_go_to_the_last_sender() {
    let mut link = start_link("udpin:127.0.0.1:0", test_settings(300));
    let local = match wait_for(&mut link.events, RESUME_BOUND, "opened", |e| {
        matches!(e, LinkRx::Opened { .. })
    })
    .await
    {
        LinkRx::Opened { local } => local.expect("udp local addr"),
        _ => unreachable!(),
    };

    // before any peer: our sends are dropped and counted
    link.send.send(our_heartbeat(0)).await.unwrap();
    let until = Instant::now() + RESUME_BOUND;
    while link.counters.snapshot().tx_dropped_no_peer == 0 {
        assert!(Instant::now() < until, "send before peer was not counted");
        tokio::time::sleep(Duration::from_millis(5)).await;
    }

    let fc = UdpSocket::bind("127.0.0.1:0").await.unwrap();
    fc.send_to(&fc_heartbeat(0), local).await.unwrap();
    wait_for(&mut link.events, RESUME_BOUND, "up", |e| {
        matches!(e, LinkRx::Up)
    })
    .await;
    link.send.send(our_heartbeat(1)).await.unwrap();
    let mut buf = [0u8; 512];
    let (n, _) = tokio::time::timeout(RESUME_BOUND, fc.recv_from(&mut buf))
        .await
        .expect("reply did not reach the sender")
        .unwrap();
    assert_eq!(&buf[..n], our_heartbeat(1).as_slice());

    // silence: the watchdog takes the link down and rebinds the same port
    let down = wait_for(&mut link.events, RESUME_BOUND, "down", |e| {
        matches!(e, LinkRx::Down(_))
    })
    .await;
    assert_eq!(down, LinkRx::Down(DownReason::Silence));
    let reopened = wait_for(&mut link.events, RESUME_BOUND, "reopened", |e| {
        matches!(e, LinkRx::Opened { .. })
    })
    .await;
    assert_eq!(reopened, LinkRx::Opened { local: Some(local) });

    // a different sender now: replies follow it
    let fc2 = UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let t0 = Instant::now();
    fc2.send_to(&fc_heartbeat(1), local).await.unwrap();
    wait_for(&mut link.events, RESUME_BOUND, "up again", |e| {
        matches!(e, LinkRx::Up)
    })
    .await;
    eprintln!("udpin up {:?} after traffic resumed", t0.elapsed());
    link.send.send(our_heartbeat(2)).await.unwrap();
    let (n, _) = tokio::time::timeout(RESUME_BOUND, fc2.recv_from(&mut buf))
        .await
        .expect("reply did not follow the new sender")
        .unwrap();
    assert_eq!(&buf[..n], our_heartbeat(2).as_slice());
    link.cancel.cancel();
    link.task.await.unwrap();
}

#[tokio::test]
async fn udpin_replies_stay_with_the_sender_of_valid_frames() {
    // before: the peer followed the last sender of anything, garbage included
    let mut link = start_link("udpin:127.0.0.1:0", test_settings(3000));
    let local = match wait_for(&mut link.events, RESUME_BOUND, "opened", |e| {
        matches!(e, LinkRx::Opened { .. })
    })
    .await
    {
        LinkRx::Opened { local } => local.expect("udp local addr"),
        _ => unreachable!(),
    };
    let fc = UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let intruder = UdpSocket::bind("127.0.0.1:0").await.unwrap();
    // garbage first, from the intruder: no peer yet, our send is dropped
    intruder.send_to(&[0xFE; 600], local).await.unwrap();
    fc.send_to(&fc_heartbeat(0), local).await.unwrap();
    wait_for(&mut link.events, RESUME_BOUND, "up", |e| {
        matches!(e, LinkRx::Up)
    })
    .await;
    // then garbage, a frame with a bad CRC and an unknown id from the intruder
    let mut bad_crc = fc_heartbeat(1);
    let last = bad_crc.len() - 1;
    bad_crc[last] ^= 0xFF;
    let unknown = [0xFD, 1, 0, 0, 7, 1, 1, 0xFE, 0xFF, 0x00, 0x42, 0xAA, 0xBB];
    for d in [&[0xFEu8; 600][..], &bad_crc, &unknown] {
        intruder.send_to(d, local).await.unwrap();
    }
    // the link has seen them once the unknown frame comes up
    wait_for(&mut link.events, RESUME_BOUND, "unknown frame", |e| {
        matches!(
            e,
            LinkRx::Frame {
                event: FrameEvent::Unknown(_),
                ..
            }
        )
    })
    .await;
    link.send.send(our_heartbeat(1)).await.unwrap();
    let mut buf = [0u8; 512];
    let (n, _) = tokio::time::timeout(RESUME_BOUND, fc.recv_from(&mut buf))
        .await
        .expect("reply did not reach the autopilot")
        .unwrap();
    assert_eq!(&buf[..n], our_heartbeat(1).as_slice());
    let mut ibuf = [0u8; 512];
    assert!(
        intruder.try_recv_from(&mut ibuf).is_err(),
        "a reply went to the intruder"
    );
    link.cancel.cancel();
    link.task.await.unwrap();
}

#[tokio::test]
async fn udpout_sends_first_and_recovers_after_silence() {
    let fc = UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let port = fc.local_addr().unwrap().port();
    let mut link = start_link(&format!("udpout:127.0.0.1:{port}"), test_settings(300));
    // udpout can talk before hearing anything (ArduPilot SITL / MAVProxy udpin style)
    link.send.send(our_heartbeat(0)).await.unwrap();
    let mut buf = [0u8; 512];
    let (n, from) = tokio::time::timeout(RESUME_BOUND, fc.recv_from(&mut buf))
        .await
        .expect("udpout heartbeat not received")
        .unwrap();
    assert_eq!(&buf[..n], our_heartbeat(0).as_slice());
    fc.send_to(&fc_heartbeat(0), from).await.unwrap();
    wait_for(&mut link.events, RESUME_BOUND, "up", |e| {
        matches!(e, LinkRx::Up)
    })
    .await;
    let down = wait_for(&mut link.events, RESUME_BOUND, "down", |e| {
        matches!(e, LinkRx::Down(_))
    })
    .await;
    assert_eq!(down, LinkRx::Down(DownReason::Silence));
    // after reopening, the same source port (the FC may only answer the last sender)
    wait_for(&mut link.events, RESUME_BOUND, "reopened", |e| {
        matches!(e, LinkRx::Opened { .. })
    })
    .await;
    link.send.send(our_heartbeat(1)).await.unwrap();
    let (_, from2) = tokio::time::timeout(RESUME_BOUND, fc.recv_from(&mut buf))
        .await
        .expect("no send after reopen")
        .unwrap();
    assert_eq!(from2, from, "udpout kept its local port across the reopen");
    fc.send_to(&fc_heartbeat(1), from2).await.unwrap();
    wait_for(&mut link.events, RESUME_BOUND, "up again", |e| {
        matches!(e, LinkRx::Up)
    })
    .await;
    link.cancel.cancel();
    link.task.await.unwrap();
}

#[tokio::test]
async fn garbage_is_counted_and_v1_and_v2_frames_both_arrive() {
    let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
    let port = listener.local_addr().unwrap().port();
    let mut link = start_link(&format!("tcpout:127.0.0.1:{port}"), test_settings(2000));
    let (mut s, _) = listener.accept().await.unwrap();
    let v1 = encode_v1(
        1,
        1,
        9,
        &MavMessage::RAW_IMU(RAW_IMU_DATA {
            zacc: -1000,
            ..Default::default()
        }),
    );
    // non-start bytes, and a v2 start byte with an unknown incompatibility flag
    let mut stream = vec![0x00, 0x55, 0xAA, 0xFD, 0x05, 0x02, 0x11];
    stream.extend(&fc_heartbeat(1));
    stream.extend([0x13, 0x37]);
    stream.extend(&v1);
    let mut corrupt = fc_raw_imu(2, 1);
    corrupt[12] ^= 0xFF; // payload byte: CRC fails
    stream.extend(&corrupt);
    stream.extend(&fc_raw_imu(3, 2));
    // byte by byte, as a slow serial line would deliver it
    for b in &stream {
        s.write_all(std::slice::from_ref(b)).await.unwrap();
    }
    let mut versions = Vec::new();
    while versions.len() < 3 {
        if let LinkRx::Frame {
            event: FrameEvent::Frame(f),
            ..
        } = wait_for(&mut link.events, RESUME_BOUND, "frames", |e| {
            matches!(e, LinkRx::Frame { .. })
        })
        .await
        {
            versions.push((f.version, f.message_id));
        }
    }
    assert_eq!(
        versions,
        vec![
            (MavVersion::V2, 0),
            (MavVersion::V1, 27),
            (MavVersion::V2, 27)
        ]
    );
    let c = link.counters.snapshot();
    assert!(c.rx_garbage_bytes > 0, "{c:?}");
    assert!(c.rx_bad_crc >= 1, "{c:?}");
    assert_eq!(c.rx_frames, 3, "{c:?}");
    link.cancel.cancel();
    link.task.await.unwrap();
}

#[tokio::test]
async fn tcpin_serves_one_client_then_the_next_on_the_same_port() {
    // a free port: bind, read it, close (the link binds it with address reuse)
    let port = {
        let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        l.local_addr().unwrap().port()
    };
    let mut link = start_link(&format!("tcpin:127.0.0.1:{port}"), test_settings(2000));
    let connect = || async {
        let t0 = Instant::now();
        loop {
            match tokio::net::TcpStream::connect(("127.0.0.1", port)).await {
                Ok(s) => return s,
                Err(_) if t0.elapsed() < RESUME_BOUND => {
                    tokio::time::sleep(Duration::from_millis(10)).await
                }
                Err(e) => panic!("tcpin never listened on {port}: {e}"),
            }
        }
    };
    let mut c1 = connect().await;
    for i in 0..5u8 {
        c1.write_all(&fc_raw_imu(i, i as u64 * 5000)).await.unwrap();
    }
    wait_for(&mut link.events, RESUME_BOUND, "up", |e| {
        matches!(e, LinkRx::Up)
    })
    .await;
    wait_frames(&mut link.events, 5, RESUME_BOUND).await;
    // replies go back to the client
    let hb = our_heartbeat(1);
    link.send.send(hb.clone()).await.unwrap();
    let mut got = vec![0u8; hb.len()];
    tokio::time::timeout(RESUME_BOUND, c1.read_exact(&mut got))
        .await
        .expect("no heartbeat back over tcpin")
        .unwrap();
    assert_eq!(got, hb);
    // the client leaves; the next one is served on the same port
    drop(c1);
    wait_for(&mut link.events, RESUME_BOUND, "down", |e| {
        matches!(e, LinkRx::Down(DownReason::Eof))
    })
    .await;
    let mut c2 = connect().await;
    c2.write_all(&fc_heartbeat(1)).await.unwrap();
    wait_for(&mut link.events, RESUME_BOUND, "up again", |e| {
        matches!(e, LinkRx::Up)
    })
    .await;
    let c = link.counters.snapshot();
    assert_eq!((c.ups, c.downs), (2, 1), "{c:?}");
    link.cancel.cancel();
    link.task.await.unwrap();
}
