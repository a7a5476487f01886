//! Unit tests of the feeder: addressing, the tick rule, counters, signing.

use super::*;
use crate::engine::EngineConfig;
use crate::mav::frame::{encode_v2, FrameDecoder, FrameEvent};
use mavlink::dialects::ardupilotmega::{self as apm, MavAutopilot, MavType};

const IDS: Addressing = Addressing {
    vehicle_system_id: 1,
    vehicle_component_id: 1,
    our_system_id: 1,
    our_component_id: 197,
};

fn frame(sys: u8, comp: u8, msg: &MavMessage) -> RawFrame {
    let mut dec = FrameDecoder::new();
    dec.push(&encode_v2(sys, comp, 0, msg));
    match dec.next_event() {
        Some(FrameEvent::Frame(f)) => f,
        other => panic!("{other:?}"),
    }
}

fn heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(apm::HEARTBEAT_DATA {
        mavtype: MavType::MAV_TYPE_QUADROTOR,
        autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
        ..Default::default()
    })
}

fn feeder(tick_period_us: u64) -> Feeder {
    let mut f = Feeder::new(
        Engine::new(EngineConfig::default(), None),
        FeedConfig {
            ids: IDS,
            tick_period_us,
        },
    );
    f.keep_inputs(true);
    f
}

fn tick_times(f: &mut Feeder) -> Vec<u64> {
    f.take_inputs()
        .into_iter()
        .filter(|(_, i)| *i == Input::Tick)
        .map(|(t, _)| t)
        .collect()
}

#[test]
fn ticks_fill_silence_and_a_frame_at_the_deadline_wins() {
    let mut f = feeder(100);
    let mut out = Vec::new();
    let hb = frame(1, 1, &heartbeat());
    assert!(matches!(f.on_frame(1_000, &hb, &mut out), Fed::Input(_)));
    f.idle(1_100, &mut out); // exactly at the deadline: not yet
    assert!(tick_times(&mut f).is_empty());
    f.idle(1_350, &mut out);
    assert_eq!(tick_times(&mut f), [1_100, 1_200, 1_300]);
    // a frame from another system shows time passed, but is no input: the base stays
    f.on_frame(1_420, &frame(9, 1, &heartbeat()), &mut out);
    assert_eq!(tick_times(&mut f), [1_400]);
    f.on_frame(1_500, &hb, &mut out); // at the deadline: the frame, no tick
    assert!(tick_times(&mut f).is_empty());
    assert_eq!(f.next_tick_us(), Some(1_600));
    assert_eq!(f.counters().other_system, 1);
    assert_eq!(f.counters().ticks(), 4);
    assert_eq!(f.counters().inputs_total(), 6);
    assert!(out.iter().all(|(t, _)| *t >= 1_000));
}

#[test]
fn no_ticks_before_the_first_input_unless_started() {
    let mut out = Vec::new();
    let mut f = feeder(100);
    f.idle(10_000, &mut out);
    assert!(tick_times(&mut f).is_empty() && out.is_empty());
    f.start(10_000);
    f.idle(10_250, &mut out);
    assert_eq!(tick_times(&mut f), [10_100, 10_200]);
    // our heartbeat goes out before the vehicle is heard
    assert!(out.iter().any(|(_, o)| matches!(o, Output::Heartbeat(_))));
}

#[test]
fn a_long_silence_is_filled_up_to_the_cap_then_ticks_resume_from_now() {
    let mut out = Vec::new();
    let mut f = feeder(TICK_PERIOD_US);
    f.on_frame(0, &frame(1, 1, &heartbeat()), &mut out);
    let now = 3 * MAX_TICK_FILL_US;
    f.idle(now, &mut out);
    let ticks = tick_times(&mut f);
    assert_eq!(ticks.len() as u64, MAX_TICK_FILL_US / TICK_PERIOD_US);
    assert_eq!(ticks.last(), Some(&MAX_TICK_FILL_US));
    assert_eq!(f.next_tick_us(), Some(now + TICK_PERIOD_US));
}

#[test]
fn kind_names_are_the_variant_names() {
    use crate::engine::types::{DaemonState, Severity};
    let outputs = [
        Output::Heartbeat(DaemonState::Standby),
        Output::StatusText {
            severity: Severity::Info,
            text: "x".into(),
        },
        Output::NamedValue {
            name: "QPN_SIG".into(),
            value: 1.0,
        },
        Output::Ack {
            to_system: 255,
            to_component: 190,
            command: 31010,
            result: 0,
        },
        Output::Event(crate::engine::event::Event::NoImu),
    ];
    for o in &outputs {
        let debug = format!("{o:?}");
        let variant = debug
            .split(|c: char| !c.is_alphanumeric() && c != '_')
            .next()
            .unwrap();
        assert_eq!(OUTPUT_KINDS[output_kind(o)], variant);
        // and the `output` tag of its JSON
        assert_eq!(serde_json::to_value(o).unwrap()["output"], variant);
    }
    for i in [Input::Tick, Input::RcOverride, Input::Link(LinkEvent::Up)] {
        let debug = format!("{i:?}");
        assert!(debug.starts_with(INPUT_KINDS[input_kind(&i)]), "{debug}");
    }
}

#[test]
fn frames_are_classified_once_for_everyone() {
    let mut out = Vec::new();
    let mut f = feeder(TICK_PERIOD_US);
    // our own transmit side (a session recording)
    assert_eq!(
        f.on_frame(0, &frame(1, 197, &heartbeat()), &mut out),
        Fed::Ignored(Ignored::Own)
    );
    assert_eq!(f.counters().not_for_us, 1);
    assert_eq!(
        classify(&IDS, &frame(2, 1, &heartbeat())).map(|c| c.input),
        Some(Err(Ignored::OtherSystem))
    );
}

fn raw(bytes: &[u8]) -> RawFrame {
    let mut dec = FrameDecoder::new();
    dec.push(bytes);
    match dec.next_event() {
        Some(FrameEvent::Frame(f)) => f,
        other => panic!("{other:?}"),
    }
}

#[test]
fn ardupilot_set_mode_acks_decode_as_pymavlink_does() {
    // byte for byte from arducopter-4.5.5_sitl_gnss-outage.tlog (offset 1224342): the ack of
    // a SET_MODE message, `command` 11 (no MAV_CMD), to the ground station 255/190;
    // pymavlink decodes it, `mavlink` rejects the enum value
    let bytes = [
        0xfd, 0x0a, 0x00, 0x00, 0x1e, 0x01, 0x01, 0x4d, 0x00, 0x00, 0x0b, 0x00, 0x00, 0x00, 0x00,
        0x00, 0x00, 0x00, 0xff, 0xbe, 0xb1, 0x36,
    ];
    let f = raw(&bytes);
    assert!(f.decode().is_err(), "the dialect rejects command 11");
    let mut out = Vec::new();
    let mut feed = feeder(TICK_PERIOD_US);
    assert_eq!(
        feed.on_frame(0, &f, &mut out),
        Fed::Ignored(Ignored::NotForUs)
    );
    assert_eq!(feed.counters().decode_errors, 0);
    // the same ack to us, trimmed as MAVLink 2 sends it (no target bytes would be 0 = all)
    let mut to_us = bytes[..20].to_vec();
    to_us[18] = 1;
    to_us[19] = 197;
    let crc = crate::mav::frame::mavlink_crc(&to_us[1..], 143);
    to_us.extend_from_slice(&crc.to_le_bytes());
    assert_eq!(
        feed.on_frame(1, &raw(&to_us), &mut out),
        Fed::Input(Input::CommandAck(crate::engine::types::CommandAck {
            command: 11,
            result: 0
        }))
    );
}

fn signed_frame(key: &str, sys: u8, comp: u8, msg: &MavMessage, t_us: u64) -> RawFrame {
    use crate::mav::signing::{Signing, SigningKey};
    let mut bytes = encode_v2(sys, comp, 0, msg);
    Signing::new(SigningKey::from_passphrase(key), 3).sign(&mut bytes, t_us);
    let mut dec = FrameDecoder::new();
    dec.push(&bytes);
    match dec.next_event() {
        Some(FrameEvent::Frame(f)) => f,
        other => panic!("{other:?}"),
    }
}

fn deny_command() -> MavMessage {
    MavMessage::COMMAND_LONG(apm::COMMAND_LONG_DATA {
        param1: 1.0,
        command: apm::MavCmd::MAV_CMD_USER_1,
        target_system: 1,
        target_component: 197,
        ..Default::default()
    })
}

#[test]
fn signatures_mark_commands_drop_bad_frames_and_report_once_per_period() {
    use crate::mav::signing::{Signing, SigningKey};
    const T: u64 = 1_765_000_000_000_000;
    let mut f = feeder(100_000);
    f.set_signing(
        Some(Signing::new(SigningKey::from_passphrase("k"), 0)),
        false,
    );
    let mut out = Vec::new();
    // unsigned telemetry passes; an unsigned command is an unsigned input
    assert!(matches!(
        f.on_frame(T, &frame(1, 1, &heartbeat()), &mut out),
        Fed::Input(_)
    ));
    let Fed::Input(Input::Command(c)) =
        f.on_frame(T + 1, &frame(255, 190, &deny_command()), &mut out)
    else {
        panic!("not a command")
    };
    assert!(!c.signed);
    let good = signed_frame("k", 255, 190, &deny_command(), T + 2);
    let Fed::Input(Input::Command(c)) = f.on_frame(T + 2, &good, &mut out) else {
        panic!("not a command")
    };
    assert!(c.signed);
    // the same signed frame again is a replay; another key is a bad signature
    assert_eq!(
        f.on_frame(T + 3, &good, &mut out),
        Fed::Refused(SignatureRefusal::Replayed)
    );
    let bad = signed_frame("other", 255, 190, &deny_command(), T + 4);
    for k in 0..10 {
        assert_eq!(
            f.on_frame(T + 4 + k, &bad, &mut out),
            Fed::Refused(SignatureRefusal::BadSignature)
        );
    }
    assert_eq!(f.counters().signature_refused, 11);
    assert_eq!(f.counters().signed_valid, 1);
    let reports: Vec<u64> = out
        .iter()
        .filter_map(|(_, o)| match o {
            Output::Event(Event::FramesRefused { dropped, .. }) => Some(*dropped),
            _ => None,
        })
        .collect();
    assert_eq!(reports, vec![1], "one report in the period");
    f.on_frame(T + 10_000_000, &bad, &mut out);
    let last = out.iter().rev().find_map(|(_, o)| match o {
        Output::Event(Event::FramesRefused { dropped, .. }) => Some(*dropped),
        _ => None,
    });
    assert_eq!(
        last,
        Some(11),
        "the next report counts what was dropped since"
    );
    // require_signing: unsigned frames are dropped too
    f.set_signing(
        Some(Signing::new(SigningKey::from_passphrase("k"), 0)),
        true,
    );
    assert_eq!(
        f.on_frame(T + 20_000_000, &frame(1, 1, &heartbeat()), &mut out),
        Fed::Refused(SignatureRefusal::Unsigned)
    );
    // and without a key nothing is checked
    f.set_signing(None, true);
    assert!(matches!(
        f.on_frame(T + 20_000_001, &bad, &mut out),
        Fed::Input(_)
    ));
}
