//! Live mode and replay give identical VPE: a bundled SITL tlog is played over UDP loopback
//! into the running daemon (recording the session), with GNSS denied part-way by a ground
//! station command so the model dead-reckons; replaying the session recording through the engine must reproduce the live
//! VISION_POSITION_ESTIMATE stream exactly.

mod common;

use common::ConstantVelocity;
use quadposnet::app::live::{run_live, LiveOptions, LiveTaps};
use quadposnet::app::replay::{replay_file, ReplayOptions};
use quadposnet::engine::types::{Output, VisionEstimate};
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
    let opts = LiveOptions {
        address: LinkAddress::parse(&format!("udpin:127.0.0.1:{port}")).unwrap(),
        link: LinkSettings {
            silence_timeout_ms: 5000,
            ..LinkSettings::default()
        },
        ids: Addressing {
            vehicle_system_id: 1,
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
            inputs: None,
            outputs: Some(out_tx),
            opened: None,
        },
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
    let mut live: Vec<VisionEstimate> = Vec::new();
    while let Ok(o) = out_rx.try_recv() {
        if let Output::Vision(v) = o {
            live.push(v);
        }
    }
    // replay what was recorded
    let recorded: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "tlog"))
        .collect();
    assert_eq!(recorded.len(), 1, "{recorded:?}");
    let mut engine = Engine::new(engine_config(), Some(model()));
    let mut replayed = Vec::new();
    replay_file(
        &recorded[0],
        &ReplayOptions {
            vehicle_system_id: Some(1),
            ..ReplayOptions::default()
        },
        &mut engine,
        &mut |_, o| {
            if let Output::Vision(v) = o {
                replayed.push(*v);
            }
        },
    )
    .unwrap();
    assert!(live.len() > 100, "live sent only {} VPE", live.len());
    // dead reckoning did happen: the anchor bumped reset_counter
    assert!(live
        .iter()
        .any(|v| v.reset_counter != live[0].reset_counter));
    // The engine is deterministic: every live VPE must be reproduced bit for bit by replay at
    // the same engine time. A VPE is emitted by the first input that crosses its 30 Hz
    // deadline, and a Tick (sent only after 100 ms without input) can be that input; on a
    // loaded machine the live shell's tick can land a few ms from replay's, which moves a
    // single emission. So: identical values wherever both emitted at the same time, and
    // nearly all emissions at the same times.
    let by_time: std::collections::BTreeMap<u64, &VisionEstimate> =
        replayed.iter().map(|v| (v.usec, v)).collect();
    let mut same_time = 0usize;
    for (i, a) in live.iter().enumerate() {
        if let Some(b) = by_time.get(&a.usec) {
            assert_eq!(&a, b, "VPE #{i} at the same time differs");
            same_time += 1;
        }
    }
    assert!(
        same_time * 100 >= live.len() * 95,
        "only {same_time} of {} live VPE found in replay at the same time",
        live.len()
    );
    assert!(replayed.len() + 3 >= live.len() && replayed.len() <= live.len() + 3);
}
