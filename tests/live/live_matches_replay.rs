//! Live mode and replay give identical outputs: a bundled SITL tlog is played over UDP loopback
//! into the running daemon (recording the session), with GNSS denied part-way by a ground
//! station command so the model dead-reckons; replaying the session recording must reproduce
//! every live output exactly, in order, at the same engine times.

use crate::common;

use common::ConstantVelocity;
use quadposnet::app::live::{run_live, LiveOptions, LiveTaps};
use quadposnet::app::replay::{replay_file, ReplayOptions};
use quadposnet::engine::types::{Input, LinkEvent, Output};
use quadposnet::engine::{Engine, EngineConfig};
use quadposnet::io::link::LinkAddress;
use quadposnet::io::reconnect::LinkSettings;
use quadposnet::io::recorder::RecorderSettings;
use quadposnet::io::tlog::{TlogEvent, TlogReader};
use quadposnet::mav::decode::Addressing;
use std::path::Path;
use std::time::Duration;
use tokio::net::UdpSocket;
use tokio_util::sync::CancellationToken;

fn engine_config() -> EngineConfig {
    EngineConfig::default()
}

/// A ground station's "deny GNSS" command (31010, param1 = 1) to our component, as a frame.
fn deny_command_frame() -> Vec<u8> {
    use mavlink::dialects::ardupilotmega::{MavCmd, MavMessage, COMMAND_LONG_DATA};
    let msg = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: 1.0,
        command: MavCmd::MAV_CMD_USER_1,
        target_system: 1,
        target_component: 197,
        ..Default::default()
    });
    quadposnet::mav::frame::encode_v2(255, 190, 0, &msg)
}

fn model() -> Box<ConstantVelocity> {
    Box::new(ConstantVelocity::new([0.5, -0.25, 0.0]))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_same_tlog_gives_identical_vpe_live_and_in_replay() {
    let fixture =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/sitl_gnss_outage_onset.tlog");
    let mut frames: Vec<(u64, Vec<u8>)> = TlogReader::open(&fixture)
        .unwrap()
        .filter_map(|e| match e.unwrap() {
            TlogEvent::Record(r) => Some((r.t_us, r.frame.bytes)),
            TlogEvent::Unknown(_) => None,
        })
        .collect();
    // the GCS denies GNSS 1.5 s into the flight: both runs see it in the same place
    let t_deny = frames[0].0 + 1_500_000;
    let k = frames.partition_point(|f| f.0 < t_deny);
    frames.insert(k, (t_deny, deny_command_frame()));
    // the daemon listens; the "flight controller" sends from its own socket
    let probe = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let port = probe.local_addr().unwrap().port();
    drop(probe);
    let dir = tempfile::tempdir().unwrap();
    let (out_tx, mut out_rx) = tokio::sync::mpsc::unbounded_channel();
    let (in_tx, mut in_rx) = tokio::sync::mpsc::unbounded_channel();
    let opts = LiveOptions {
        address: LinkAddress::parse(&format!("udpin:127.0.0.1:{port}")).unwrap(),
        link: LinkSettings {
            silence_timeout_ms: 5000,
            ..LinkSettings::default()
        },
        ids: Addressing {
            vehicle_system_id: 1,
            vehicle_component_id: 1,
            our_system_id: 1,
            our_component_id: 197,
        },
        engine: engine_config(),
        regressor: Some(model()),
        tick_period_ms: 100,
        stats_interval_ms: 10_000,
        record: Some(RecorderSettings {
            dir: dir.path().to_path_buf(),
            ..RecorderSettings::default()
        }),
        recorder: None,
        taps: LiveTaps {
            inputs: Some(in_tx),
            outputs: Some(out_tx),
            opened: None,
        },
        signing: None,
        require_signing: false,
    };
    let token = CancellationToken::new();
    let run = tokio::spawn(run_live(opts, token.clone()));
    let fc = UdpSocket::bind("127.0.0.1:0").await.unwrap();
    fc.connect(("127.0.0.1", port)).await.unwrap();
    tokio::time::sleep(Duration::from_millis(200)).await;
    // play at 2x the recorded pace
    let start = tokio::time::Instant::now();
    let t0 = frames[0].0;
    for (t, bytes) in &frames {
        let due = start + Duration::from_micros((t - t0) / 2);
        tokio::time::sleep_until(due).await;
        fc.send(bytes).await.unwrap();
    }
    tokio::time::sleep(Duration::from_millis(300)).await;
    token.cancel();
    run.await.unwrap().unwrap();
    let mut live: Vec<(u64, Output)> = Vec::new();
    while let Ok(o) = out_rx.try_recv() {
        live.push(o);
    }
    let mut live_inputs: Vec<(u64, Input)> = Vec::new();
    while let Ok(i) = in_rx.try_recv() {
        live_inputs.push(i);
    }
    // replay what was recorded
    let recorded: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "tlog"))
        .collect();
    assert_eq!(recorded.len(), 1, "{recorded:?}");
    let last_record_us = TlogReader::open(&recorded[0])
        .unwrap()
        .map(|e| e.unwrap().record().t_us)
        .max()
        .unwrap();
    let engine = Engine::new(engine_config(), Some(model()));
    let mut replayed: Vec<(u64, Output)> = Vec::new();
    replay_file(
        &recorded[0],
        &ReplayOptions {
            vehicle_system_id: Some(1),
            ..ReplayOptions::default()
        },
        engine,
        &mut |t, o| replayed.push((t, o.clone())),
    )
    .unwrap();

    // Live mode has inputs a tlog cannot hold: ticks before the vehicle's first frame, and
    // link events (up at the first frame's stamp; down, if ever, at the end). Their outputs
    // are HEARTBEATs while Uninit and, at the first frame's time, the cadence slots they took.
    // After the first frame every output must match, up to the last record of the recording
    // (live kept ticking until it was stopped; replay has no time after its last record).
    let first_frame_us = live_inputs
        .iter()
        .find(|(_, i)| !matches!(i, Input::Tick | Input::Link(_)))
        .map(|(t, _)| *t)
        .expect("no frame reached the engine");
    let down_us = live_inputs
        .iter()
        .find(|(_, i)| *i == Input::Link(LinkEvent::Down))
        .map_or(u64::MAX, |(t, _)| *t);
    let end_us = last_record_us.min(down_us);
    for (t, o) in live.iter().filter(|(t, _)| *t < first_frame_us) {
        assert!(
            matches!(o, Output::Heartbeat(_)),
            "before the first frame, at {t}: {o:?}"
        );
    }
    let window = |v: &[(u64, Output)]| -> Vec<(u64, Output)> {
        v.iter()
            .filter(|(t, _)| *t > first_frame_us && *t < end_us)
            .cloned()
            .collect()
    };
    let (live_w, replay_w) = (window(&live), window(&replayed));
    let vpe = |v: &[(u64, Output)]| -> Vec<quadposnet::engine::types::VisionEstimate> {
        v.iter()
            .filter_map(|(_, o)| match o {
                Output::Vision(v) => Some(*v),
                _ => None,
            })
            .collect()
    };
    let live_vpe = vpe(&live_w);
    assert!(
        live_vpe.len() > 100,
        "live sent only {} VPE",
        live_vpe.len()
    );
    // dead reckoning did happen: the anchor bumped reset_counter
    assert!(live_vpe
        .iter()
        .any(|v| v.reset_counter != live_vpe[0].reset_counter));
    // the ground station's command was answered in both
    assert!(live_w.iter().any(|(_, o)| matches!(o, Output::Ack { .. })));
    if let Some(i) = (0..live_w.len().min(replay_w.len())).find(|&i| live_w[i] != replay_w[i]) {
        panic!(
            "output #{i} differs (of {} live, {} replayed):\n live   {:?}\n replay {:?}",
            live_w.len(),
            replay_w.len(),
            live_w[i],
            replay_w[i]
        );
    }
    assert_eq!(
        live_w.len(),
        replay_w.len(),
        "same outputs, but not as many"
    );
}
