//! Unit tests of `flight`.

use super::*;

fn hb(mode: u32, armed: bool) -> VehicleHeartbeat {
    VehicleHeartbeat {
        mav_type: 2,
        autopilot: AutopilotKind::ArduPilot,
        base_mode: if armed { 129 } else { 1 },
        custom_mode: mode,
        system_status: 4,
    }
}

fn ctx(t_us: u64, hb: Option<&VehicleHeartbeat>, pos: [f64; 3]) -> FlightContext {
    FlightContext {
        t_us,
        heartbeat: hb.copied(),
        autopilot: Some(AutopilotKind::ArduPilot),
        position: Some((t_us, pos, [0.0; 3])),
        yaw_rad: Some(0.3),
        estimate_ok: true,
        dead_reckoning: false,
        sigma_h_m: 0.5,
        time_scale: 1.0,
    }
}

fn enabled() -> FlightRunner {
    FlightRunner::new(FlightConfig {
        enabled: true,
        ..FlightConfig::default()
    })
}

#[test]
fn a_shifted_plan_streams_shifted_setpoints_and_judges_the_envelope_there() {
    let g = hb(4, true);
    let run = |shift: Option<[f64; 2]>| {
        let mut r = enabled();
        let mut out = Vec::new();
        r.command_start(&ctx(0, Some(&g), [0.0, 0.0, -10.0]), &mut out);
        if let Some(d) = shift {
            r.shift_plan_ne(d);
            r.shift_plan_ne([f64::NAN, 1.0]); // ignored
        }
        out.clear();
        // the vehicle is where the shifted plan starts: still inside its envelope
        let at = shift.unwrap_or([0.0; 2]);
        for k in 0..50u64 {
            r.step(&ctx(k * 10_000, Some(&g), [at[0], at[1], -10.0]), &mut out);
        }
        let sps: Vec<[f64; 3]> = out
            .iter()
            .filter_map(|o| match o {
                FlightOutput::Setpoint(s) => Some(s.pos_ned_m.map(f64::from)),
                _ => None,
            })
            .collect();
        assert!(
            !out.iter().any(|o| matches!(o, FlightOutput::Stopped(_))),
            "{out:?}"
        );
        sps
    };
    let (plain, shifted) = (run(None), run(Some([3.0, -4.0])));
    assert_eq!(plain.len(), shifted.len());
    assert!(plain.len() > 5);
    for (a, b) in plain.iter().zip(&shifted) {
        assert!((b[0] - a[0] - 3.0).abs() < 1e-4 && (b[1] - a[1] + 4.0).abs() < 1e-4);
        assert!((b[2] - a[2]).abs() < 1e-6, "{a:?} {b:?}");
    }
}

#[test]
fn refusals() {
    let mut r = FlightRunner::new(FlightConfig::default());
    let g = hb(4, true);
    let mut out = Vec::new();
    r.command_start(&ctx(0, Some(&g), [0.0; 3]), &mut out);
    assert_eq!(out, vec![FlightOutput::Refused(Refusal::Disabled)]);
    let mut r = enabled();
    for (h, want) in [
        (hb(4, false), Refusal::NotArmed),
        (hb(5, true), Refusal::WrongMode(5)),
    ] {
        out.clear();
        r.command_start(&ctx(0, Some(&h), [0.0; 3]), &mut out);
        assert_eq!(out, vec![FlightOutput::Refused(want)]);
    }
    out.clear();
    let mut c = ctx(0, Some(&g), [0.0; 3]);
    c.estimate_ok = false;
    r.command_start(&c, &mut out);
    assert_eq!(out, vec![FlightOutput::Refused(Refusal::EstimateNotReady)]);
}

#[test]
fn no_start_while_dead_reckoning_unless_configured() {
    let g = hb(4, true);
    let mut c = ctx(0, Some(&g), [0.0, 0.0, -10.0]);
    c.dead_reckoning = true;
    let mut out = Vec::new();
    enabled().command_start(&c, &mut out);
    assert_eq!(out, vec![FlightOutput::Refused(Refusal::DeadReckoning)]);
    let mut allowed = FlightRunner::new(FlightConfig {
        enabled: true,
        allow_in_dead_reckoning: true,
        ..FlightConfig::default()
    });
    out.clear();
    allowed.command_start(&c, &mut out);
    assert!(matches!(out[0], FlightOutput::Started(_)), "{out:?}");
}

#[test]
fn streams_at_rate_with_mask_2048_and_stops_on_mode_change_at_once() {
    let mut r = enabled();
    let g = hb(4, true);
    let mut out = Vec::new();
    r.command_start(&ctx(0, Some(&g), [0.0, 0.0, -10.0]), &mut out);
    assert!(matches!(out[0], FlightOutput::Started(d) if d > 10.0));
    out.clear();
    for k in 0..100u64 {
        r.step(&ctx(k * 10_000, Some(&g), [0.0, 0.0, -10.0]), &mut out);
    }
    let sps: Vec<&Setpoint> = out
        .iter()
        .filter_map(|o| match o {
            FlightOutput::Setpoint(s) => Some(s),
            _ => None,
        })
        .collect();
    assert_eq!(sps.len(), 20, "20 Hz over 1 s");
    assert!(sps
        .iter()
        .all(|s| s.type_mask == 2048 && (s.yaw_rad - 0.3).abs() < 1e-6));
    out.clear();
    let loiter = hb(5, true);
    r.step(&ctx(1_000_000, Some(&loiter), [1.0, 0.0, -10.0]), &mut out);
    assert_eq!(
        out.last(),
        Some(&FlightOutput::Stopped(StopReason::ModeChanged))
    );
    assert!(matches!(out[0], FlightOutput::Setpoint(s) if s.pos_ned_m == [1.0, 0.0, -10.0]));
    out.clear();
    r.step(&ctx(1_100_000, Some(&loiter), [1.0, 0.0, -10.0]), &mut out);
    assert!(out.is_empty(), "nothing after an abort");
}

#[test]
fn every_abort_cause_stops_on_the_same_step() {
    let g = hb(4, true);
    type Tweak = Box<dyn Fn(&mut FlightContext)>;
    let cases: Vec<(StopReason, Tweak)> = vec![
        (StopReason::Disarmed, Box::new(|_c| {})),
        (StopReason::VehicleLost, Box::new(|c| c.heartbeat = None)),
        (
            StopReason::EstimateFailed,
            Box::new(|c| c.estimate_ok = false),
        ),
        (StopReason::EstimateFailed, Box::new(|c| c.sigma_h_m = 50.0)),
        (
            StopReason::EstimateFailed,
            Box::new(|c| c.position = Some((0, [0.0; 3], [0.0; 3]))),
        ),
        (
            StopReason::Envelope,
            Box::new(|c| c.position = Some((c.t_us, [59.5, 0.0, -10.0], [0.0; 3]))),
        ),
        (
            StopReason::Envelope,
            Box::new(|c| c.position = Some((c.t_us, [50.0, 0.0, -10.0], [25.0, 0.0, 0.0]))),
        ),
    ];
    for (want, tweak) in cases {
        let mut r = enabled();
        let mut out = Vec::new();
        r.command_start(&ctx(0, Some(&g), [0.0, 0.0, -10.0]), &mut out);
        r.step(&ctx(10_000, Some(&g), [0.0, 0.0, -10.0]), &mut out);
        out.clear();
        let disarmed = hb(4, false);
        let h = if want == StopReason::Disarmed {
            &disarmed
        } else {
            &g
        };
        let mut c = ctx(20_000_000, Some(h), [0.0, 0.0, -10.0]);
        tweak(&mut c);
        r.step(&c, &mut out);
        assert_eq!(out.last(), Some(&FlightOutput::Stopped(want)), "{want:?}");
        assert!(!r.streaming());
    }
}

#[test]
fn cli_command_waits_for_guided_then_starts() {
    let mut r = enabled();
    r.command_from_cli();
    let mut out = Vec::new();
    r.step(&ctx(0, Some(&hb(5, true)), [0.0, 0.0, -10.0]), &mut out);
    assert!(out.is_empty());
    r.step(
        &ctx(100_000, Some(&hb(4, true)), [0.0, 0.0, -10.0]),
        &mut out,
    );
    assert!(matches!(out[0], FlightOutput::Started(_)));
}

#[test]
fn px4_primes_the_stream_before_offboard() {
    let mut r = enabled();
    let pos_ctl = VehicleHeartbeat {
        autopilot: AutopilotKind::Px4,
        custom_mode: 3 << 16,
        ..hb(0, true)
    };
    let offboard = VehicleHeartbeat {
        custom_mode: 6 << 16,
        ..pos_ctl
    };
    let px = |t, h| FlightContext {
        autopilot: Some(AutopilotKind::Px4),
        ..ctx(t, Some(h), [0.0, 0.0, -5.0])
    };
    let mut out = Vec::new();
    r.command_start(&px(0, &pos_ctl), &mut out);
    for k in 0..10u64 {
        r.step(&px(k * 100_000, &pos_ctl), &mut out);
    }
    let holds = out
        .iter()
        .filter(|o| matches!(o, FlightOutput::Setpoint(_)))
        .count();
    assert!(holds >= 9, "stream above 2 Hz before OFFBOARD: {holds}");
    out.clear();
    r.step(&px(1_000_000, &offboard), &mut out);
    assert!(
        out.iter()
            .any(|o| matches!(o, FlightOutput::Started(d) if *d > 0.0)),
        "{out:?}"
    );
}

#[test]
fn finishes_with_a_hold() {
    let mut r = FlightRunner::new(FlightConfig {
        enabled: true,
        params: TrajectoryParams::preset_d5(),
        ..FlightConfig::default()
    });
    let g = hb(4, true);
    let mut out = Vec::new();
    r.command_start(&ctx(0, Some(&g), [0.0, 0.0, -2.0]), &mut out);
    let FlightOutput::Started(d) = out[0] else {
        panic!()
    };
    out.clear();
    let end_us = ((d + 0.2) * 1e6) as u64;
    let mut t = 0;
    while t <= end_us {
        r.step(&ctx(t, Some(&g), [0.0, 0.0, -2.0]), &mut out);
        t += 20_000;
    }
    assert_eq!(
        out.last(),
        Some(&FlightOutput::Stopped(StopReason::Finished))
    );
}
