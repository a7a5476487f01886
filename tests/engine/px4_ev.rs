//! PX4 (no source sets; EKF2 fuses EV whenever it arrives): the engine sends VPE only while dead reckoning or blending, never the EKF's own position back (issue 14 item 7).

use crate::common;

use common::{heartbeat, straight_flight, ConstantVelocity};
use quadposnet::engine::types::{AutopilotKind, Input, Output};
use quadposnet::engine::{Engine, EngineConfig, RecoveryPolicy};

const T0: u64 = 1_700_000_000_000_000;

/// The straight flight of the engine scenarios, GNSS lost 20–40 s, flown against `ap`:
/// returns the VPE times, s from the start.
fn vpe_times_s(ap: AutopilotKind) -> Vec<f64> {
    let speed = 3.0;
    let inputs: Vec<(u64, Input)> =
        straight_flight(60.0, speed, |t| !(20.0..40.0).contains(&t), false)
            .into_iter()
            .filter_map(|(t, i)| match i {
                Input::Heartbeat(_) => Some((t, heartbeat(ap))),
                // EKF_STATUS_REPORT is ArduPilot's; PX4 reports ESTIMATOR_STATUS
                Input::EkfStatus(_) if ap == AutopilotKind::Px4 => None,
                other => Some((t, other)),
            })
            .collect();
    let mut e = Engine::new(
        EngineConfig {
            recovery: RecoveryPolicy::Immediate,
            ..EngineConfig::default()
        },
        Some(Box::new(ConstantVelocity::new([speed, 0.0, 0.0]))),
    );
    let mut out = Vec::new();
    let mut times = Vec::new();
    for (t, input) in &inputs {
        e.step(*t, input, &mut out);
        for o in out.drain(..) {
            if let Output::Vision(_) = o {
                times.push((t - T0) as f64 * 1e-6);
            }
        }
    }
    times
}

#[test]
fn on_px4_vision_goes_out_only_between_the_loss_and_the_switch_back() {
    let v = vpe_times_s(AutopilotKind::Px4);
    assert!(!v.is_empty(), "no VPE at all on PX4");
    let first = v[0];
    let last = *v.last().unwrap();
    // none while tracking: that would be EKF2's own LOCAL_POSITION_NED as a measurement
    assert!(
        (20.0..21.5).contains(&first),
        "first VPE at {first} s (GNSS lost at 20 s)"
    );
    // through the outage at 30 Hz, and no more once back on GNSS (3 s hold, immediate)
    let during = v.iter().filter(|t| (22.0..40.0).contains(*t)).count();
    assert!(during > 500, "{during} VPEs in 18 s");
    assert!(
        (40.0..44.5).contains(&last),
        "last VPE at {last} s (GNSS back at 40 s)"
    );
}

#[test]
fn on_ardupilot_the_vision_stream_is_unchanged_while_tracking() {
    let v = vpe_times_s(AutopilotKind::ArduPilot);
    // the EKF ignores it on set 1; it keeps the ExtNav source warm for the switch
    assert!(v.first().is_some_and(|t| *t < 1.0), "{:?}", v.first());
    assert!(v.iter().filter(|t| (5.0..19.0).contains(*t)).count() > 400);
    assert!(v.last().is_some_and(|t| *t > 59.0));
}
