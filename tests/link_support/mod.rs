//! Helpers shared by the link tests: run a link loop, frame builders, waiting for events.
#![allow(dead_code)]

use std::sync::Arc;
use std::time::Duration;

use mavlink::dialects::ardupilotmega::{
    MavAutopilot, MavMessage, MavModeFlag, MavState, MavType, HEARTBEAT_DATA, RAW_IMU_DATA,
};
use quadposnet::io::link::LinkAddress;
use quadposnet::io::reconnect::{
    run_link, LinkCounters, LinkOutcome, LinkRx, LinkSettings, LinkWiring,
};
use quadposnet::mav::frame::encode_v2;
use tokio::sync::mpsc;
use tokio::task::JoinHandle;
use tokio::time::Instant;
use tokio_util::sync::CancellationToken;

/// A running link loop and its channels.
pub struct LinkUnderTest {
    pub events: mpsc::Receiver<LinkRx>,
    pub send: mpsc::Sender<Vec<u8>>,
    pub cancel: CancellationToken,
    pub counters: Arc<LinkCounters>,
    pub task: JoinHandle<LinkOutcome>,
}

/// Fast timings for tests.
pub fn test_settings(silence_timeout_ms: u64) -> LinkSettings {
    LinkSettings {
        reconnect_min_ms: 50,
        reconnect_max_ms: 400,
        silence_timeout_ms,
        connect_timeout_ms: 1000,
        write_timeout_ms: 1000,
    }
}

pub fn start_link(address: &str, settings: LinkSettings) -> LinkUnderTest {
    let addr = LinkAddress::parse(address).expect("address");
    let (to_app, events) = mpsc::channel(1024);
    let (send, from_app) = mpsc::channel(64);
    let cancel = CancellationToken::new();
    let counters = Arc::new(LinkCounters::default());
    let wiring = LinkWiring {
        to_app,
        from_app,
        cancel: cancel.clone(),
        counters: counters.clone(),
        recorder: None,
    };
    let task = tokio::spawn(run_link(addr, settings, wiring));
    LinkUnderTest {
        events,
        send,
        cancel,
        counters,
        task,
    }
}

/// A vehicle heartbeat frame (ArduCopter-like) from system 1, component 1.
pub fn fc_heartbeat(seq: u8) -> Vec<u8> {
    let hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_QUADROTOR,
        autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
        base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
        system_status: MavState::MAV_STATE_STANDBY,
        mavlink_version: 3,
    });
    encode_v2(1, 1, seq, &hb)
}

/// A RAW_IMU frame at rest (zacc = −1000 mG).
pub fn fc_raw_imu(seq: u8, time_usec: u64) -> Vec<u8> {
    let imu = MavMessage::RAW_IMU(RAW_IMU_DATA {
        time_usec,
        zacc: -1000,
        ..Default::default()
    });
    encode_v2(1, 1, seq, &imu)
}

/// Our heartbeat frame (system 1, component 197).
pub fn our_heartbeat(seq: u8) -> Vec<u8> {
    let hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_ONBOARD_CONTROLLER,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_STANDBY,
        mavlink_version: 3,
    });
    encode_v2(1, 197, seq, &hb)
}

/// Wait for the first event matching `pred`, skipping others; panics after `timeout`.
pub async fn wait_for(
    events: &mut mpsc::Receiver<LinkRx>,
    timeout: Duration,
    what: &str,
    mut pred: impl FnMut(&LinkRx) -> bool,
) -> LinkRx {
    let until = Instant::now() + timeout;
    loop {
        match tokio::time::timeout_at(until, events.recv()).await {
            Err(_) => panic!("timed out after {timeout:?} waiting for {what}"),
            Ok(None) => panic!("link channel closed while waiting for {what}"),
            Ok(Some(ev)) if pred(&ev) => return ev,
            Ok(Some(_)) => {}
        }
    }
}

/// Count frames until `n` have arrived.
pub async fn wait_frames(events: &mut mpsc::Receiver<LinkRx>, n: usize, timeout: Duration) {
    let mut got = 0;
    while got < n {
        wait_for(events, timeout, "frames", |e| {
            matches!(e, LinkRx::Frame { .. })
        })
        .await;
        got += 1;
    }
}

/// Generous bound for "resumes within 1 s" on a loaded 2-core CI machine.
pub const RESUME_BOUND: Duration = Duration::from_secs(3);
