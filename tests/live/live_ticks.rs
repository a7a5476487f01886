//! Live mode's Tick rule is replay's rule: a Tick stamped `last input + 100 ms` only when a full
//! period passed without any input, so a recorded session replays with the same ticks.

use crate::link_support;

use std::time::Duration;

use link_support::fc_raw_imu;
use quadposnet::app::live::{run_live, LiveOptions, LiveTaps};
use quadposnet::config::Config;
use quadposnet::engine::types::Input;
use tokio::io::AsyncWriteExt;
use tokio::net::TcpListener;
use tokio::sync::mpsc;
use tokio::time::Instant;
use tokio_util::sync::CancellationToken;

fn options(address: &str) -> (LiveOptions, mpsc::UnboundedReceiver<(u64, Input)>) {
    let mut cfg = Config::default();
    cfg.link.address = address.into();
    cfg.link.reconnect_min_ms = 50;
    cfg.link.reconnect_max_ms = 200;
    cfg.record.enabled = false;
    let mut opts = LiveOptions::from_config(&cfg).unwrap();
    let (tx, rx) = mpsc::unbounded_channel();
    opts.taps = LiveTaps {
        inputs: Some(tx),
        ..LiveTaps::default()
    };
    (opts, rx)
}

#[tokio::test]
async fn with_nothing_arriving_ticks_come_exactly_every_100_ms() {
    let (opts, mut inputs) = options("serial:/nonexistent/ttyQPN1:57600");
    let token = CancellationToken::new();
    let run = tokio::spawn(run_live(opts, token.clone()));
    let mut ticks = Vec::new();
    let until = Instant::now() + Duration::from_secs(10);
    while ticks.len() < 6 {
        match tokio::time::timeout_at(until, inputs.recv()).await {
            Ok(Some((t_us, Input::Tick))) => ticks.push(t_us),
            Ok(Some((_, other))) => panic!("unexpected input {other:?}"),
            _ => panic!("only {} ticks", ticks.len()),
        }
    }
    token.cancel();
    let summary = run.await.unwrap().unwrap();
    let steps: Vec<u64> = ticks.windows(2).map(|w| w[1] - w[0]).collect();
    assert!(
        steps.iter().all(|&d| d == 100_000),
        "tick spacing {steps:?}"
    );
    assert!(summary.shell.ticks >= 6, "{summary:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn while_frames_stream_no_tick_is_sent_and_after_they_stop_ticks_resume() {
    let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
    let port = listener.local_addr().unwrap().port();
    let (opts, mut inputs) = options(&format!("tcpout:127.0.0.1:{port}"));
    let token = CancellationToken::new();
    let run = tokio::spawn(run_live(opts, token.clone()));
    let (mut s, _) = tokio::time::timeout(Duration::from_secs(5), listener.accept())
        .await
        .expect("no connection")
        .unwrap();
    // 0.6 s of RAW_IMU at 100 Hz: every gap is far below the 100 ms tick period
    let mut every = tokio::time::interval(Duration::from_millis(10));
    for i in 0..60u8 {
        every.tick().await;
        s.write_all(&fc_raw_imu(i, i as u64 * 10_000))
            .await
            .unwrap();
    }
    // then silence, with the connection open
    let mut log: Vec<(u64, bool)> = Vec::new(); // (t_us, is_tick)
    let until = Instant::now() + Duration::from_secs(10);
    let mut ticks_after = 0;
    while ticks_after < 3 {
        let (t_us, input) = tokio::time::timeout_at(until, inputs.recv())
            .await
            .expect("inputs stopped")
            .expect("tap closed");
        let is_tick = matches!(input, Input::Tick);
        let imu_seen = log.iter().filter(|(_, tick)| !tick).count();
        if is_tick && imu_seen >= 60 {
            ticks_after += 1;
        }
        if matches!(input, Input::Imu(_) | Input::Tick) {
            log.push((t_us, is_tick));
        }
    }
    token.cancel();
    run.await.unwrap().unwrap();
    let first_imu = log.iter().position(|(_, t)| !t).unwrap();
    let last_imu = log.iter().rposition(|(_, t)| !t).unwrap();
    // loaded CI can stall the writer; a tick is only legitimate after a real 100 ms gap
    for w in log[first_imu..=last_imu].windows(2) {
        if w[1].1 {
            assert!(
                w[1].0 - w[0].0 == 100_000,
                "a tick inside the stream not at last+100 ms: {w:?}"
            );
        }
    }
    let last_imu_t = log[last_imu].0;
    let after: Vec<u64> = log[last_imu + 1..].iter().map(|(t, _)| *t).collect();
    assert_eq!(
        after[..3],
        [
            last_imu_t + 100_000,
            last_imu_t + 200_000,
            last_imu_t + 300_000
        ],
        "ticks after the stream stopped"
    );
}
