//! `quadposnet sim` over loopback UDP and TCP with a raw MAVLink client: heartbeats, rate requests and their ACKs, streams at the requested rate, garbage tolerated, scripted silence, dataset end.

use clap::Parser;
use mavlink::dialects::ardupilotmega::{self as apm, MavCmd, MavMessage};
use quadposnet::app::sim::{run_sim_async, SimArgs};
use quadposnet::mav::frame::{encode_v2, FrameDecoder, FrameEvent};
use quadposnet::sim::server::Endpoint;
use std::time::Duration;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpStream, UdpSocket};
use tokio_util::sync::CancellationToken;

#[derive(Parser)]
struct Wrap {
    #[command(flatten)]
    a: SimArgs,
}

fn args(extra: &[&str]) -> SimArgs {
    let mut v = vec!["sim"];
    v.extend_from_slice(extra);
    Wrap::parse_from(v).a
}

fn cmd_long(command: MavCmd, p1: f32, p2: f32) -> Vec<u8> {
    encode_v2(
        1,
        197,
        0,
        &MavMessage::COMMAND_LONG(apm::COMMAND_LONG_DATA {
            param1: p1,
            param2: p2,
            command,
            target_system: 1,
            target_component: 1,
            ..Default::default()
        }),
    )
}

fn frames(dec: &mut FrameDecoder, bytes: &[u8], got: &mut Vec<(std::time::Instant, MavMessage)>) {
    dec.push(bytes);
    while let Some(ev) = dec.next_event() {
        if let FrameEvent::Frame(f) = ev {
            if let Ok(m) = f.decode() {
                got.push((std::time::Instant::now(), m));
            }
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn udp_in_answers_rate_requests_and_streams_at_the_requested_rate() {
    let a = args(&["--udp-in", "127.0.0.1:0", "--duration", "4"]);
    let cancel = CancellationToken::new();
    let (btx, brx) = tokio::sync::oneshot::channel();
    let task = {
        let c = cancel.clone();
        tokio::spawn(async move { run_sim_async(&a, c, Some(btx), None).await })
    };
    let addr = brx.await.unwrap()[0];
    let sock = UdpSocket::bind("127.0.0.1:0").await.unwrap();
    // garbage first: must be skipped, not fatal
    sock.send_to(&[0xFD, 0x09, 0x00, 0xFF, 0x13, 0x37], addr)
        .await
        .unwrap();
    sock.send_to(
        &cmd_long(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, 27.0, 5000.0),
        addr,
    )
    .await
    .unwrap();
    sock.send_to(
        &cmd_long(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, 105.0, 5000.0),
        addr,
    )
    .await
    .unwrap();
    let mut got = Vec::new();
    let mut dec = FrameDecoder::new();
    let mut buf = vec![0u8; 65536];
    let start = std::time::Instant::now();
    while start.elapsed() < Duration::from_millis(2500) {
        if let Ok(Ok((n, _))) =
            tokio::time::timeout(Duration::from_millis(200), sock.recv_from(&mut buf)).await
        {
            frames(&mut dec, &buf[..n], &mut got);
        }
    }
    let acks: Vec<(u32, u8)> = got
        .iter()
        .filter_map(|(_, m)| match m {
            MavMessage::COMMAND_ACK(a) => Some((a.command as u32, a.result as u8)),
            _ => None,
        })
        .collect();
    assert_eq!(
        acks,
        vec![(511, 0), (511, 2)],
        "RAW_IMU accepted, HIGHRES_IMU denied"
    );
    let hb = got
        .iter()
        .find_map(|(_, m)| match m {
            MavMessage::HEARTBEAT(h) => Some(h.clone()),
            _ => None,
        })
        .expect("heartbeat");
    assert_eq!(hb.autopilot as u32, 3);
    assert_eq!(hb.custom_mode, 4);
    let imu: Vec<_> = got
        .iter()
        .filter_map(|(t, m)| matches!(m, MavMessage::RAW_IMU(_)).then_some(*t))
        .collect();
    let span = imu.last().unwrap().duration_since(imu[0]).as_secs_f64();
    let rate = (imu.len() - 1) as f64 / span;
    assert!(rate > 150.0 && rate < 250.0, "RAW_IMU at {rate:.0} Hz");
    let r = task.await.unwrap().unwrap();
    assert!(r.counters.frames_received >= 2);
    assert!(r.counters.skipped_bytes > 0);
    assert!((r.report.sim_time_s - 4.0).abs() < 0.01);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn tcp_server_serves_clients_and_goes_silent_when_scripted() {
    let a = args(&[
        "--tcp-in",
        "127.0.0.1:0",
        "--silence",
        "1.0..2.0",
        "--duration",
        "3",
    ]);
    assert_eq!(a.endpoints().len(), 1);
    assert!(matches!(a.endpoints()[0], Endpoint::TcpIn(_)));
    let cancel = CancellationToken::new();
    let (btx, brx) = tokio::sync::oneshot::channel();
    let task = {
        let c = cancel.clone();
        tokio::spawn(async move { run_sim_async(&a, c, Some(btx), None).await })
    };
    let addr = brx.await.unwrap()[0];
    let mut s = TcpStream::connect(addr).await.unwrap();
    s.write_all(&cmd_long(
        MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
        30.0,
        20_000.0,
    ))
    .await
    .unwrap();
    let t0 = std::time::Instant::now();
    let mut got = Vec::new();
    let mut dec = FrameDecoder::new();
    let mut buf = vec![0u8; 8192];
    loop {
        match tokio::time::timeout(Duration::from_secs(2), s.read(&mut buf)).await {
            Ok(Ok(0)) | Ok(Err(_)) | Err(_) => break,
            Ok(Ok(n)) => frames(&mut dec, &buf[..n], &mut got),
        }
        if t0.elapsed() > Duration::from_secs(4) {
            break;
        }
    }
    let att: Vec<f64> = got
        .iter()
        .filter(|(_, m)| matches!(m, MavMessage::ATTITUDE(_)))
        .map(|(t, _)| t.duration_since(t0).as_secs_f64())
        .collect();
    assert!(att.len() > 40, "{} ATTITUDE", att.len());
    // nothing during the scripted silence (sim time 1..2 s ≈ wall time here)
    let gap = att.windows(2).map(|w| w[1] - w[0]).fold(0.0f64, f64::max);
    assert!(gap > 0.8, "largest gap {gap:.2} s");
    let r = task.await.unwrap().unwrap();
    assert_eq!(r.counters.frames_dropped, 0);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_dataset_replay_ends_by_itself_at_a_speedup() {
    let a = args(&["--udp-out", "127.0.0.1:9", "--demo-data", "--speedup", "20"]);
    let t0 = std::time::Instant::now();
    let r = run_sim_async(&a, CancellationToken::new(), None, None)
        .await
        .unwrap();
    assert!((r.report.sim_time_s - 40.0).abs() < 0.01);
    assert!(t0.elapsed() < Duration::from_secs(20));
}
