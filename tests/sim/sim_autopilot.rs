//! The simulated autopilot reproduces the ArduCopter 4.5.5 behaviours measured in SITL (ardupilot-externalnav.md): 42007 ACKs, loss timing, failsafe, VPE following, VisOdom health, stream rates.

use mavlink::dialects::ardupilotmega::{self as apm, MavCmd, MavMessage};
use num_traits::FromPrimitive;
use quadposnet::mav::frame::encode_v2;
use quadposnet::sim::autopilot::{
    mode, ApEvent, AutopilotConfig, Interval, EKF_FLAGS_AIDING, EKF_FLAGS_LOST,
};
use quadposnet::sim::vehicle::{VehicleGains, VehicleLimits};
use quadposnet::sim::{Scenario, Sim, SimConfig};

fn hover_sim(ap: AutopilotConfig) -> Sim {
    let cfg = SimConfig {
        autopilot: ap,
        ..Default::default()
    };
    Sim::new(
        cfg,
        Scenario::Vehicle {
            start_pos_ned_m: [0.0, 0.0, -10.0],
            start_yaw_rad: 0.0,
            limits: VehicleLimits::default(),
            gains: VehicleGains::default(),
        },
    )
}

fn command(sim: &mut Sim, command: u32, p1: f32, p2: f32) -> Vec<MavMessage> {
    let mut out = Vec::new();
    let msg = MavMessage::COMMAND_LONG(apm::COMMAND_LONG_DATA {
        param1: p1,
        param2: p2,
        command: MavCmd::from_u32(command).unwrap(),
        target_system: 1,
        target_component: 1,
        ..Default::default()
    });
    sim.handle(1, 197, &msg, &mut out);
    out
}

fn ack(out: &[MavMessage], command: u32) -> Option<u8> {
    out.iter().find_map(|m| match m {
        MavMessage::COMMAND_ACK(a) if a.command as u32 == command => Some(a.result as u8),
        _ => None,
    })
}

fn vpe(sim: &mut Sim, pos: [f32; 3], reset: u8) {
    let mut out = Vec::new();
    let m = MavMessage::VISION_POSITION_ESTIMATE(apm::VISION_POSITION_ESTIMATE_DATA {
        usec: sim.t_us(),
        x: pos[0],
        y: pos[1],
        z: pos[2],
        reset_counter: reset,
        ..Default::default()
    });
    sim.handle(1, 197, &m, &mut out);
}

/// Advance in 10 ms steps, collecting messages; `each` runs before every step.
fn run(sim: &mut Sim, until_s: f64, mut each: impl FnMut(&mut Sim)) -> Vec<(f64, MavMessage)> {
    let mut got = Vec::new();
    let mut out = Vec::new();
    while (sim.t_us() as f64) < until_s * 1e6 {
        each(sim);
        let t = sim.t_us() + 10_000;
        sim.advance(t, &mut out);
        for m in out.drain(..) {
            got.push((sim.t_us() as f64 * 1e-6, m));
        }
    }
    got
}

fn ekf_flags(got: &[(f64, MavMessage)]) -> Vec<(f64, u16)> {
    got.iter()
        .filter_map(|(t, m)| match m {
            MavMessage::EKF_STATUS_REPORT(e) => Some((*t, e.flags.bits())),
            _ => None,
        })
        .collect()
}

#[test]
fn source_set_ack_is_always_accepted_for_1_to_3_and_denied_otherwise() {
    let mut sim = hover_sim(AutopilotConfig::default());
    run(&mut sim, 0.5, |_| {});
    for (p, want) in [(2.0, 0), (1.0, 0), (3.0, 0), (0.0, 2), (4.0, 2)] {
        assert_eq!(
            ack(&command(&mut sim, 42007, p, 0.0), 42007),
            Some(want),
            "param1 {p}"
        );
    }
    // also when the ExtNav buffers were never allocated: ACK 0 proves nothing
    let mut sim = hover_sim(AutopilotConfig {
        extnav_buffers: false,
        ..Default::default()
    });
    assert_eq!(ack(&command(&mut sim, 42007, 2.0, 0.0), 42007), Some(0));
}

#[test]
fn without_aiding_position_is_lost_at_7_2_s_and_failsafe_lands_at_8_s() {
    let mut sim = hover_sim(AutopilotConfig {
        gps_outages: vec![Interval {
            start_s: 5.0,
            end_s: f64::INFINITY,
        }],
        default_rates: vec![(0, 1.0), (193, 50.0), (24, 5.0)],
        ..Default::default()
    });
    // VPE flows but source set 1 stays: VPE is ignored
    let got = run(&mut sim, 14.0, |s| {
        let t = s.truth().pos_ned_m;
        vpe(s, [t[0] as f32, t[1] as f32, t[2] as f32], 0)
    });
    let flags = ekf_flags(&got);
    let lost_at = flags.iter().find(|(_, f)| *f == EKF_FLAGS_LOST).unwrap().0;
    assert!((lost_at - 12.2).abs() < 0.05, "flags dropped at {lost_at}");
    assert!(flags
        .iter()
        .filter(|(t, _)| *t < 12.15)
        .all(|(_, f)| *f == EKF_FLAGS_AIDING));
    let events = sim.take_events();
    let land = events
        .iter()
        .find_map(|e| match e {
            ApEvent::Mode { t_s, mode: m, why } if *m == mode::LAND => Some((*t_s, *why)),
            _ => None,
        })
        .expect("failsafe to LAND");
    assert!((land.0 - 13.0).abs() < 0.05, "{land:?}");
    let texts: Vec<_> = got
        .iter()
        .filter_map(|(_, m)| match m {
            MavMessage::STATUSTEXT(s) => Some(s.text.to_str().unwrap_or("").to_string()),
            _ => None,
        })
        .collect();
    assert!(
        texts
            .iter()
            .any(|t| t == "EKF Failsafe: changed to LAND Mode"),
        "{texts:?}"
    );
    // GPS fix is gone in GPS_RAW_INT from the outage on
    assert!(got
        .iter()
        .any(|(t, m)| matches!(m, MavMessage::GPS_RAW_INT(g)
        if *t > 5.0 && (g.fix_type as u8) < 3)));
}

#[test]
fn on_source_set_2_the_ekf_follows_the_vpe_frame_and_stays_healthy() {
    let mut sim = hover_sim(AutopilotConfig {
        gps_outages: vec![Interval {
            start_s: 3.0,
            end_s: f64::INFINITY,
        }],
        default_rates: vec![(0, 1.0), (193, 10.0), (32, 30.0), (251, 1.0)],
        ..Default::default()
    });
    let offset = [1.0f32, -0.5, 0.0];
    let mut sent_switch = false;
    let got = run(&mut sim, 25.0, |s| {
        let t = s.truth().pos_ned_m;
        if s.t_us() % 40_000 == 0 {
            vpe(
                s,
                [
                    t[0] as f32 + offset[0],
                    t[1] as f32 + offset[1],
                    t[2] as f32,
                ],
                0,
            );
        }
        if s.t_us() >= 4_000_000 && !sent_switch {
            sent_switch = true;
            assert_eq!(ack(&command(s, 42007, 2.0, 0.0), 42007), Some(0));
        }
    });
    let flags = ekf_flags(&got);
    assert!(
        flags.iter().all(|(_, f)| *f == EKF_FLAGS_AIDING),
        "flags changed"
    );
    // LOCAL_POSITION_NED − truth ≈ the VPE offset after the switch
    let late: Vec<_> = got
        .iter()
        .filter_map(|(t, m)| match m {
            MavMessage::LOCAL_POSITION_NED(p) if *t > 5.0 => Some([p.x, p.y]),
            _ => None,
        })
        .collect();
    let truth = sim.truth().pos_ned_m;
    let last = late.last().unwrap();
    assert!(
        (last[0] as f64 - truth[0] - 1.0).abs() < 0.1,
        "{last:?} vs {truth:?}"
    );
    assert!((last[1] as f64 - truth[1] + 0.5).abs() < 0.1);
    // pos_horiz_variance keeps changing (VPE is being fused)
    let vars: Vec<f32> = got
        .iter()
        .filter_map(|(t, m)| match m {
            MavMessage::EKF_STATUS_REPORT(e) if *t > 6.0 => Some(e.pos_horiz_variance),
            _ => None,
        })
        .collect();
    assert!(vars.windows(2).filter(|w| w[0] != w[1]).count() > vars.len() / 2);
    assert_eq!(sim.autopilot().mode(), mode::GUIDED);
    // the copter flew by minus the step to hold its GUIDED target: truth moved ≈ −offset
    assert!(
        (truth[0] + 1.0).abs() < 0.15 && (truth[1] - 0.5).abs() < 0.15,
        "{truth:?}"
    );
    // VPE scoring: each VPE is 1.1 m off truth, also told to the GCS as VPE_ERR
    let told = got.iter().rev().find_map(|(_, m)| match m {
        MavMessage::NAMED_VALUE_FLOAT(n) if n.name.to_str().unwrap_or("") == "VPE_ERR" => {
            Some(n.value)
        }
        _ => None,
    });
    assert!((told.expect("VPE_ERR") - 1.118).abs() < 0.05);
    let st = sim.autopilot().vpe_stats();
    assert!(st.count > 500);
    assert!((st.last.unwrap().err_h_m - 1.118).abs() < 0.05);
}

#[test]
fn set_2_without_extnav_buffers_is_acked_but_still_fails_over() {
    let mut sim = hover_sim(AutopilotConfig {
        extnav_buffers: false,
        gps_outages: vec![Interval {
            start_s: 2.0,
            end_s: f64::INFINITY,
        }],
        ..Default::default()
    });
    let mut sent = false;
    run(&mut sim, 11.0, |s| {
        let t = s.truth().pos_ned_m;
        vpe(s, [t[0] as f32, t[1] as f32, t[2] as f32], 0);
        if !sent && s.t_us() > 2_500_000 {
            sent = true;
            assert_eq!(ack(&command(s, 42007, 2.0, 0.0), 42007), Some(0));
        }
    });
    assert_eq!(sim.autopilot().mode(), mode::LAND);
    assert_eq!(sim.autopilot().ekf_flags(), EKF_FLAGS_LOST);
}

#[test]
fn visodom_health_needs_a_vpe_within_300_ms_and_gates_arming() {
    let mut sim = hover_sim(AutopilotConfig {
        armed: false,
        ..Default::default()
    });
    let mut ground = hover_sim(AutopilotConfig::default());
    let _ = &mut ground;
    run(&mut sim, 1.0, |_| {});
    let out = command(&mut sim, 400, 1.0, 0.0);
    assert_eq!(ack(&out, 400), Some(4), "arming without VisOdom must fail");
    assert!(!sim.autopilot().armed());
    vpe(&mut sim, [0.0, 0.0, -10.0], 0);
    assert!(sim.autopilot().visodom_healthy(sim.t_us()));
    assert!(!sim.autopilot().visodom_healthy(sim.t_us() + 301_000));
    assert_eq!(ack(&command(&mut sim, 400, 1.0, 0.0), 400), Some(0));
    assert!(sim.autopilot().armed());
}

#[test]
fn rate_requests_are_honoured_and_highres_imu_is_refused_by_ardupilot() {
    let mut sim = hover_sim(AutopilotConfig::default());
    assert_eq!(ack(&command(&mut sim, 511, 105.0, 5000.0), 511), Some(2));
    assert_eq!(ack(&command(&mut sim, 511, 27.0, 5000.0), 511), Some(0));
    assert_eq!(ack(&command(&mut sim, 511, 30.0, 20000.0), 511), Some(0));
    assert_eq!(ack(&command(&mut sim, 511, 33.0, -1.0), 511), Some(0));
    let got = run(&mut sim, 2.0, |_| {});
    let n = |f: fn(&MavMessage) -> bool| got.iter().filter(|(t, m)| *t >= 1.0 && f(m)).count();
    let raw = n(|m| matches!(m, MavMessage::RAW_IMU(_)));
    let att = n(|m| matches!(m, MavMessage::ATTITUDE(_)));
    assert!((195..=205).contains(&raw), "RAW_IMU {raw}/s");
    assert!((49..=51).contains(&att), "ATTITUDE {att}/s");
    assert_eq!(n(|m| matches!(m, MavMessage::GLOBAL_POSITION_INT(_))), 0);
    assert_eq!(n(|m| matches!(m, MavMessage::HIGHRES_IMU(_))), 0);
    // hovering level: RAW_IMU z ≈ −1000 mG, gyro ≈ 0 (noise, bias and the 20 Hz filter applied)
    let (z, gx): (Vec<i16>, Vec<i16>) = got
        .iter()
        .filter_map(|(_, m)| match m {
            MavMessage::RAW_IMU(r) => Some((r.zacc, r.xgyro)),
            _ => None,
        })
        .unzip();
    let mz = z.iter().map(|&v| v as f64).sum::<f64>() / z.len() as f64;
    assert!((mz + 1000.0).abs() < 15.0, "{mz}");
    let bad: Vec<_> = gx
        .iter()
        .enumerate()
        .filter(|(_, g)| g.abs() >= 25)
        .take(10)
        .collect();
    assert!(bad.is_empty(), "{bad:?} of {}", gx.len());
}

#[test]
fn guided_setpoints_move_the_vehicle_in_the_ekf_frame() {
    let mut sim = hover_sim(AutopilotConfig::default());
    let sp = MavMessage::SET_POSITION_TARGET_LOCAL_NED(apm::SET_POSITION_TARGET_LOCAL_NED_DATA {
        x: 10.0,
        y: 5.0,
        z: -12.0,
        yaw: 1.0,
        type_mask: apm::PositionTargetTypemask::from_bits_truncate(2048 | 0x38 | 0x1c0),
        target_system: 1,
        target_component: 1,
        coordinate_frame: apm::MavFrame::MAV_FRAME_LOCAL_NED,
        ..Default::default()
    });
    let mut out = Vec::new();
    sim.handle(1, 197, &sp, &mut out);
    run(&mut sim, 20.0, |_| {});
    let t = sim.truth();
    assert!((t.pos_ned_m[0] - 10.0).abs() < 0.2, "{:?}", t.pos_ned_m);
    assert!((t.pos_ned_m[1] - 5.0).abs() < 0.2);
    assert!((t.pos_ned_m[2] + 12.0).abs() < 0.2);
    assert!((t.rpy_rad[2] - 1.0).abs() < 0.01);
    assert_eq!(sim.report().setpoints, 1);
    // outside GUIDED, setpoints are ignored
    assert_eq!(
        ack(&command(&mut sim, 176, 1.0, mode::LOITER as f32), 176),
        Some(0)
    );
    sim.handle(1, 197, &sp, &mut out);
    assert_eq!(sim.report().setpoints, 1);
}

#[test]
fn the_same_seed_gives_the_same_bytes() {
    let bytes = |seed: u64| {
        let mut sim = Sim::new(
            SimConfig {
                seed,
                autopilot: AutopilotConfig {
                    default_rates: vec![(27, 200.0), (32, 30.0), (24, 5.0)],
                    ..Default::default()
                },
                ..Default::default()
            },
            Scenario::Vehicle {
                start_pos_ned_m: [0.0, 0.0, -10.0],
                start_yaw_rad: 0.3,
                limits: VehicleLimits::default(),
                gains: VehicleGains::default(),
            },
        );
        let mut all = Vec::new();
        for (i, (_, m)) in run(&mut sim, 3.0, |_| {}).iter().enumerate() {
            all.extend(encode_v2(1, 1, i as u8, m));
        }
        all
    };
    assert_eq!(bytes(5), bytes(5));
    assert_ne!(bytes(5), bytes(6));
}
