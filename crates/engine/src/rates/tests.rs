//! Unit tests of `rates`.

use super::*;
use crate::types::{CommandAck, ImuSample};

fn ack(result: u8) -> Input {
    Input::CommandAck(CommandAck {
        command: CMD_SET_MESSAGE_INTERVAL,
        result,
    })
}

fn imu(source: ImuSource) -> Input {
    Input::Imu(ImuSample {
        sensor_t_us: 0,
        acc_frd_mps2: [0.0, 0.0, -9.8],
        gyro_frd_rps: [0.0; 3],
        source,
    })
}

fn att() -> Input {
    Input::Attitude(crate::types::Attitude {
        boot_t_us: 0,
        roll_rad: 0.0,
        pitch_rad: 0.0,
        yaw_rad: 0.0,
        rate_frd_rps: [0.0; 3],
    })
}

fn check_invariants(r: &RateRequester) {
    let outstanding = r
        .requests()
        .iter()
        .filter(|q| matches!(q.state, RequestState::AwaitingAck { .. }))
        .count();
    assert!(outstanding <= 1, "more than one request outstanding");
    assert_eq!(r.requests().iter().filter(|q| q.is_imu).count(), 1);
}

/// Drive a script and return every (command message id, interval, confirmation) sent.
fn run(
    ap: AutopilotKind,
    script: &[(u64, Input)],
) -> (Vec<(u32, f32, u8)>, Vec<RateEvent>, RateRequester) {
    let mut r = RateRequester::new(RatePlan::default());
    r.start(ap);
    let (mut cmds, mut evs) = (Vec::new(), Vec::new());
    for (t, input) in script {
        r.step(*t, input, &mut cmds, &mut evs);
        check_invariants(&r);
    }
    let sent = cmds
        .iter()
        .map(|c| (c.params[0] as u32, c.params[1], c.confirmation))
        .collect();
    (sent, evs, r)
}

#[test]
fn ardupilot_happy_path_requests_raw_imu_at_200_hz_first() {
    let (sent, evs, r) = run(
        AutopilotKind::ArduPilot,
        &[
            (0, Input::Tick),
            (10_000, ack(0)),
            (20_000, imu(ImuSource::RawImu)),
            (30_000, ack(0)),
        ],
    );
    assert_eq!(sent[0], (27, 5000.0, 0));
    assert_eq!(sent[1], (30, 20000.0, 0));
    assert_eq!(sent[2].0, 32);
    assert!(evs.contains(&RateEvent::Streaming(27)));
    assert_eq!(r.requests()[0].state, RequestState::Streaming);
}

#[test]
fn px4_falls_back_from_highres_when_refused() {
    let (sent, evs, r) = run(
        AutopilotKind::Px4,
        &[(0, Input::Tick), (5_000, ack(3)), (6_000, Input::Tick)],
    );
    assert_eq!(sent[0].0, 105);
    assert!(evs.contains(&RateEvent::ImuFallback { from: 105, to: 26 }));
    assert_eq!(sent[1].0, 26, "fallback is asked next");
    assert_eq!(r.requests()[0].message_id, 26);
}

#[test]
fn retries_with_confirmation_then_falls_back() {
    let script: Vec<(u64, Input)> = (0..6).map(|k| (k * 1_000_000, Input::Tick)).collect();
    let (sent, evs, _) = run(AutopilotKind::ArduPilot, &script);
    // first send + 3 retries of RAW_IMU with confirmation 0,1,2,3
    let raw: Vec<u8> = sent.iter().filter(|s| s.0 == 27).map(|s| s.2).collect();
    assert_eq!(raw, vec![0, 1, 2, 3]);
    assert!(evs.contains(&RateEvent::Failed(27, None)));
    assert!(evs.contains(&RateEvent::ImuFallback { from: 27, to: 26 }));
}

#[test]
fn an_unanswered_request_for_a_stream_already_at_its_rate_stands() {
    // no ACK ever (a replayed ground-station log, or an autopilot without command 511),
    // but RAW_IMU arrives at 200 Hz and ATTITUDE at 5 Hz (under the 50 Hz asked)
    let mut script = vec![(0, Input::Tick)];
    for k in 1..=4000u64 {
        script.push((k * 5_000, imu(ImuSource::RawImu)));
        if k % 40 == 0 {
            script.push((k * 5_000 + 1, att()));
        }
    }
    let (sent, evs, r) = run(AutopilotKind::ArduPilot, &script);
    assert!(evs.contains(&RateEvent::Streaming(27)), "{evs:?}");
    assert!(!evs
        .iter()
        .any(|e| matches!(e, RateEvent::ImuFallback { .. })));
    assert!(!evs.contains(&RateEvent::NoImu));
    assert_eq!(r.requests()[0].message_id, 27);
    assert_eq!(r.requests()[0].state, RequestState::Streaming);
    // a stream under the asked rate still fails as before
    assert!(evs.contains(&RateEvent::Failed(30, None)), "{evs:?}");
    assert!(
        sent.iter().filter(|s| s.0 == 27).count() >= 4,
        "asked, retried"
    );
    // the IMU starts only after the first request failed (a log whose ground station
    // asked for it later): the chain comes back to the message that arrives
    let mut script = vec![(0, Input::Tick)];
    for k in 1..=4000u64 {
        script.push((k * 5_000, Input::Tick));
        if k > 1000 {
            script.push((k * 5_000 + 1, imu(ImuSource::RawImu)));
        }
    }
    let (_, evs, r) = run(AutopilotKind::ArduPilot, &script);
    assert!(evs.contains(&RateEvent::Failed(27, None)), "{evs:?}");
    assert!(evs.contains(&RateEvent::ImuFallback { from: 27, to: 26 }));
    assert!(
        evs.contains(&RateEvent::ImuFallback { from: 26, to: 27 }),
        "{evs:?}"
    );
    assert!(!evs.contains(&RateEvent::NoImu), "{evs:?}");
    assert_eq!(r.requests()[0].message_id, 27);
    assert_eq!(r.requests()[0].state, RequestState::Streaming);
}

#[test]
fn accepted_but_silent_stream_falls_back() {
    let (_, evs, _) = run(
        AutopilotKind::ArduPilot,
        &[(0, Input::Tick), (1_000, ack(0)), (3_100_000, Input::Tick)],
    );
    assert!(evs.contains(&RateEvent::Failed(27, Some(0))));
    assert!(evs.contains(&RateEvent::ImuFallback { from: 27, to: 26 }));
}

#[test]
fn accepted_but_silent_position_is_asked_again_until_it_arrives() {
    // ArduPilot ACKs LOCAL_POSITION_NED but sends none until its EKF has an origin
    // (measured on ArduCopter 4.5.5 SITL: 20 s after boot)
    let mut script = vec![(0, Input::Tick)];
    for k in 1..=6u64 {
        script.push((k * 1_000, ack(0))); // IMU, attitude, LPN, GPS, EKF, SYS_STATUS
    }
    script.push((10_000, imu(ImuSource::RawImu)));
    for k in 1..=40u64 {
        script.push((k * 500_000, ack(0)));
        script.push((k * 500_000 + 1, Input::Tick));
    }
    let (sent, evs, r) = run(AutopilotKind::ArduPilot, &script);
    let lpn_sends = sent.iter().filter(|s| s.0 == 32).count();
    assert!(lpn_sends >= 4, "asked {lpn_sends} times in 20 s");
    assert!(!evs.iter().any(|e| matches!(e, RateEvent::Failed(32, _))));
    assert_eq!(
        evs.iter()
            .filter(|e| **e == RateEvent::StillSilent(32))
            .count(),
        1,
        "reported once"
    );
    let mut r = r;
    let (mut c, mut e) = (Vec::new(), Vec::new());
    r.step(
        20_600_000,
        &Input::LocalPosition(crate::types::LocalPosition {
            boot_t_us: 0,
            pos_ned_m: [0.0; 3],
            vel_ned_mps: [0.0; 3],
        }),
        &mut c,
        &mut e,
    );
    let lpn = r.requests().iter().find(|q| q.message_id == 32).unwrap();
    assert!(
        matches!(
            lpn.state,
            RequestState::Streaming | RequestState::AwaitingAck { .. } | RequestState::Queued
        ),
        "{:?}",
        lpn.state
    );
}

#[test]
fn restart_asks_again_from_the_top() {
    let mut r = RateRequester::new(RatePlan::default());
    r.start(AutopilotKind::ArduPilot);
    let (mut c, mut e) = (Vec::new(), Vec::new());
    r.step(0, &Input::Tick, &mut c, &mut e);
    r.step(1, &ack(0), &mut c, &mut e);
    r.start(AutopilotKind::ArduPilot);
    c.clear();
    r.step(2, &Input::Tick, &mut c, &mut e);
    assert_eq!(c[0].params[0] as u32, 27);
}

#[test]
fn meter_reports_achieved_rate() {
    let mut m = RateMeter::default();
    for k in 0..=400u64 {
        m.count(k * 5_000, 27);
    }
    let hz = m.rates_hz()[&27];
    assert!((hz - 200.0).abs() < 1.0, "{hz}");
}
