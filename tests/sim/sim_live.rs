//! The live daemon (`run_live`, real sockets, wall clock) against `quadposnet sim` over loopback UDP with ephemeral ports: link up, rate requests ACKed and streaming, GNSS loss → 42007 set 2 within 1 s, VPE received and fused, switch back to set 1 after recovery.

use crate::common;

use clap::Parser;
use common::ConstantVelocity;
use quadposnet::app::live::{run_live, LiveOptions, LiveTaps};
use quadposnet::app::sim::{run_sim_async, SimArgs};
use quadposnet::config::Config;
use quadposnet::engine::types::Output;
use quadposnet::sim::autopilot::{mode, ApEvent};
use std::time::Duration;
use tokio::sync::mpsc;
use tokio_util::sync::CancellationToken;

#[derive(Parser)]
struct Wrap {
    #[command(flatten)]
    a: SimArgs,
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn daemon_and_simulator_over_udp_switch_to_extnav_and_back() {
    // the daemon listens on an ephemeral loopback port (like udpin:0.0.0.0:14550)
    let mut cfg = Config::default();
    cfg.link.address = "udpin:127.0.0.1:0".into();
    cfg.record.enabled = false;
    let mut opts = LiveOptions::from_config(&cfg).unwrap();
    opts.regressor = Some(Box::new(ConstantVelocity::new([0.0; 3])));
    let (open_tx, mut open_rx) = mpsc::unbounded_channel();
    let (out_tx, mut out_rx) = mpsc::unbounded_channel();
    opts.taps = LiveTaps {
        opened: Some(open_tx),
        outputs: Some(out_tx),
        ..LiveTaps::default()
    };
    let daemon_token = CancellationToken::new();
    let daemon = tokio::spawn(run_live(opts, daemon_token.clone()));
    let local = tokio::time::timeout(Duration::from_secs(10), open_rx.recv())
        .await
        .expect("daemon link never opened")
        .flatten()
        .expect("a UDP address");

    // the simulator sends to it, like ArduPilot SITL to a GCS port
    let target = format!("127.0.0.1:{}", local.port());
    let args = Wrap::parse_from([
        "sim",
        "--udp-out",
        target.as_str(),
        "--gps-outage",
        "3..6",
        "--duration",
        "10.5",
    ])
    .a;
    let sim = run_sim_async(&args, CancellationToken::new(), None, None)
        .await
        .unwrap();
    daemon_token.cancel();
    let summary = daemon.await.unwrap().unwrap();

    let ev = &sim.report.events;
    let sets: Vec<(f64, u8)> = ev
        .iter()
        .filter_map(|e| match e {
            ApEvent::SourceSet { t_s, set } => Some((*t_s, *set)),
            _ => None,
        })
        .collect();
    let to2 = sets.iter().find(|(_, s)| *s == 2).expect("42007 set 2");
    assert!(
        to2.0 > 3.0 && to2.0 < 4.0,
        "set 2 at {} s, fix lost at 3 s",
        to2.0
    );
    let back = sets.iter().find(|(t, s)| *s == 1 && *t > 6.0);
    assert!(back.is_some(), "no switch back: {sets:?}");
    // the rate plan went through: every 511 ACKed, RAW_IMU streaming at 200 Hz
    let r511: Vec<u8> = ev
        .iter()
        .filter_map(|e| match e {
            ApEvent::Command {
                command: 511,
                result,
                ..
            } => Some(*result),
            _ => None,
        })
        .collect();
    assert!(r511.len() >= 5 && r511.iter().all(|&r| r == 0), "{r511:?}");
    // VPE from the start, fused through the outage: no failsafe
    assert!(sim.report.vpe.count > 200, "{} VPE", sim.report.vpe.count);
    assert!(
        sim.report.vpe.max_err_h_m < 1.0,
        "{}",
        sim.report.vpe.max_err_h_m
    );
    assert_eq!(sim.report.mode, mode::GUIDED);
    assert_eq!(sim.counters.decode_errors, 0);
    let mut outputs = Vec::new();
    while let Ok((_, o)) = out_rx.try_recv() {
        outputs.push(o);
    }
    assert!(outputs.iter().any(|o| matches!(o, Output::Vision(_))));
    assert!(summary.shell.decode_errors == 0, "{summary:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_live_daemon_flies_the_trajectory_and_stops_when_the_pilot_takes_over() {
    let mut cfg = Config::default();
    cfg.link.address = "udpin:127.0.0.1:0".into();
    cfg.record.enabled = false;
    cfg.trajectory.enabled = true;
    cfg.trajectory.speed_mps = 1.0;
    let mut opts = LiveOptions::from_config(&cfg).unwrap();
    opts.engine.fly_when_ready = true; // `quadposnet run --fly`
    opts.regressor = Some(Box::new(ConstantVelocity::new([0.0; 3])));
    let (open_tx, mut open_rx) = mpsc::unbounded_channel();
    let (out_tx, mut out_rx) = mpsc::unbounded_channel();
    opts.taps = LiveTaps {
        opened: Some(open_tx),
        outputs: Some(out_tx),
        ..LiveTaps::default()
    };
    let token = CancellationToken::new();
    let daemon = tokio::spawn(run_live(opts, token.clone()));
    let local = tokio::time::timeout(Duration::from_secs(10), open_rx.recv())
        .await
        .unwrap()
        .flatten()
        .unwrap();
    let target = format!("127.0.0.1:{}", local.port());
    let args = Wrap::parse_from([
        "sim",
        "--udp-out",
        target.as_str(),
        "--mode-at",
        "4.3:loiter",
        "--duration",
        "6",
    ])
    .a;
    let sim = run_sim_async(&args, CancellationToken::new(), None, None)
        .await
        .unwrap();
    token.cancel();
    daemon.await.unwrap().unwrap();
    let mut texts = Vec::new();
    while let Ok((_, o)) = out_rx.try_recv() {
        if let Output::StatusText { text, .. } = o {
            texts.push(text);
        }
    }
    // it flew: setpoints reached the copter in GUIDED, and it moved along the heading
    assert!(
        sim.report.setpoints > 40,
        "{} setpoints, {texts:?}",
        sim.report.setpoints
    );
    let moved = sim
        .report
        .series
        .iter()
        .filter(|r| r.t_s < 4.3)
        .map(|r| r.truth_ned_m[0].hypot(r.truth_ned_m[1]))
        .fold(0.0, f64::max);
    assert!(moved > 0.5, "moved {moved:.2} m");
    // the pilot's LOITER (seen in the 5 s heartbeat) stopped it
    let stop = texts.iter().any(|t| t.to_lowercase().contains("mode"));
    assert!(stop, "{texts:?}");
    assert_eq!(sim.report.mode, mode::LOITER);
}
