//! The daemon's engine against the simulated flight controller on one virtual clock, every message as MAVLink bytes: rate requests, GNSS loss → 42007 set 2 within 1 s, VPE fused, failsafe avoided, switch back.

use crate::common;

use common::ConstantVelocity;
use quadposnet::engine::event::Event;
use quadposnet::engine::types::{Output, Severity};
use quadposnet::engine::{Engine, EngineConfig};
use quadposnet::feed::{FeedConfig, Feeder, TICK_PERIOD_US};
use quadposnet::mav::decode::Addressing;
use quadposnet::sim::autopilot::{mode, ApEvent, AutopilotConfig, Interval};
use quadposnet::sim::lockstep::{Lockstep, ENGINE_EPOCH_US};
use quadposnet::sim::vehicle::{VehicleGains, VehicleLimits};
use quadposnet::sim::{Scenario, Sim, SimConfig};

const IDS: Addressing = Addressing {
    vehicle_system_id: 1,
    vehicle_component_id: 1,
    our_system_id: 1,
    our_component_id: 197,
};

fn hover(outage: Interval, extnav_buffers: bool) -> Lockstep {
    hover_with(AutopilotConfig {
        gps_outages: vec![outage],
        extnav_buffers,
        ..Default::default()
    })
}

fn hover_with(autopilot: AutopilotConfig) -> Lockstep {
    let sim = Sim::new(
        SimConfig {
            autopilot,
            ..Default::default()
        },
        Scenario::Vehicle {
            start_pos_ned_m: [3.0, -2.0, -10.0],
            start_yaw_rad: 0.5,
            limits: VehicleLimits::default(),
            gains: VehicleGains::default(),
        },
    );
    let engine = Engine::new(
        EngineConfig::default(),
        Some(Box::new(ConstantVelocity::new([0.0; 3]))),
    );
    Lockstep::new(sim, engine, IDS)
}

fn source_sets(events: &[ApEvent]) -> Vec<(f64, u8)> {
    events
        .iter()
        .filter_map(|e| match e {
            ApEvent::SourceSet { t_s, set } => Some((*t_s, *set)),
            _ => None,
        })
        .collect()
}

#[test]
fn gnss_loss_switches_to_extnav_within_a_second_and_back_after_recovery() {
    let mut ls = hover(
        Interval {
            start_s: 10.0,
            end_s: 25.0,
        },
        true,
    );
    ls.run_until(40_000_000, |_, _| {});
    let events = ls.sim.take_events();
    let sets = source_sets(&events);
    assert!(!sets.is_empty(), "no 42007 reached the simulator");
    let (t2, s2) = sets[0];
    assert_eq!(s2, 2);
    assert!(
        t2 > 10.0 && t2 < 11.0,
        "42007 set 2 at {t2} s, GNSS lost at 10 s"
    );
    // back on GPS after the outage (hysteresis + blend), before the end
    let back = sets.iter().find(|(t, s)| *t > 25.0 && *s == 1);
    assert!(back.is_some(), "{sets:?}");
    // rate requests were accepted and the IMU streams at the requested 200 Hz
    assert_eq!(ls.sim.autopilot().stream_interval_us(27), Some(5000));
    let acks: Vec<_> = events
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
    assert!(acks.len() >= 5 && acks.iter().all(|&r| r == 0), "{acks:?}");
    // no failsafe: the copter stayed in GUIDED, the VPE kept the EKF aiding
    assert_eq!(ls.sim.autopilot().mode(), mode::GUIDED);
    assert!(!events
        .iter()
        .any(|e| matches!(e, ApEvent::Mode { mode: m, .. } if *m == mode::LAND)));
    // the VPE stream was received from the start and is close to truth while hovering
    let vpe = ls.sim.report().vpe;
    assert!(vpe.count > 30 * 35, "{} VPEs", vpe.count);
    assert!(vpe.max_err_h_m < 1.0, "max VPE error {}", vpe.max_err_h_m);
    // the engine told the GCS it switched
    let texts: Vec<_> = ls
        .outputs
        .iter()
        .filter_map(|(_, o)| match o {
            Output::StatusText { text, .. } => Some(text.clone()),
            _ => None,
        })
        .collect();
    assert!(texts.iter().any(|t| t.contains("set 2")), "{texts:?}");
    assert_eq!(ls.decode_errors, 0);
    // VPE timestamps are monotonic µs on the engine clock
    let usecs: Vec<u64> = ls
        .outputs
        .iter()
        .filter_map(|(_, o)| match o {
            Output::Vision(v) => Some(v.usec),
            _ => None,
        })
        .collect();
    assert!(usecs.windows(2).all(|w| w[1] > w[0]));
    assert!(usecs[0] >= ENGINE_EPOCH_US);
}

#[test]
fn without_extnav_buffers_the_switch_is_acked_but_never_confirmed_and_the_copter_lands() {
    let mut ls = hover(
        Interval {
            start_s: 8.0,
            end_s: f64::INFINITY,
        },
        false,
    );
    ls.run_until(26_000_000, |_, _| {});
    let events = ls.sim.take_events();
    // ACKed every time (42007 is always accepted) and retried, never confirmed
    let acks = events
        .iter()
        .filter(|e| {
            matches!(
                e,
                ApEvent::Command {
                    command: 42007,
                    result: 0,
                    ..
                }
            )
        })
        .count();
    assert!(acks >= 3, "{acks} ACKed 42007");
    assert!(source_sets(&events).iter().any(|(_, s)| *s == 2));
    assert_eq!(ls.sim.autopilot().mode(), mode::LAND);
    let texts: Vec<_> = ls
        .outputs
        .iter()
        .filter_map(|(_, o)| match o {
            Output::StatusText { text, .. } => Some(text.clone()),
            Output::Event(e @ (Event::SourceFailed { .. } | Event::SourceRefused { .. })) => {
                Some(e.to_string())
            }
            _ => None,
        })
        .collect();
    assert!(
        texts
            .iter()
            .any(|t| t.contains("EKF not on set 2") || t.contains("not on source set 2")),
        "{texts:?}"
    );
    // said (CRITICAL) within 2 s of the first 42007, and before the EKF failsafe lands it
    let first_switch_us = ls
        .outputs
        .iter()
        .find_map(|(t, o)| match o {
            Output::Command(c) if c.command == 42007 && c.params[0] == 2.0 => Some(*t),
            _ => None,
        })
        .expect("42007 set 2 sent");
    let failed_us = ls
        .outputs
        .iter()
        .find_map(|(t, o)| match o {
            Output::StatusText { severity, text }
                if *severity == Severity::Critical && text.contains("EKF not on set 2") =>
            {
                Some(*t)
            }
            _ => None,
        })
        .expect("a CRITICAL STATUSTEXT says the switch failed");
    assert!(
        failed_us - first_switch_us <= 2_000_000,
        "failure said {} ms after the first 42007",
        (failed_us - first_switch_us) / 1000
    );
    let land_s = events
        .iter()
        .find_map(|e| match e {
            ApEvent::Mode { t_s, mode: m, .. } if *m == mode::LAND => Some(*t_s),
            _ => None,
        })
        .expect("LAND");
    let failed_sim_s = (failed_us - ENGINE_EPOCH_US) as f64 * 1e-6;
    assert!(
        failed_sim_s < land_s,
        "failure said at {failed_sim_s:.1} s, LAND at {land_s:.1} s"
    );
}

#[test]
fn lockstep_runs_are_deterministic() {
    let run = || {
        let mut ls = hover(
            Interval {
                start_s: 5.0,
                end_s: 9.0,
            },
            true,
        );
        ls.run_until(12_000_000, |_, _| {});
        ls.outputs
            .iter()
            .filter_map(|(t, o)| match o {
                Output::Vision(v) => Some((*t, v.pos_ned_m, v.reset_counter)),
                _ => None,
            })
            .collect::<Vec<_>>()
    };
    assert_eq!(run(), run());
}

#[test]
fn a_perfect_model_dead_reckons_a_3_mps_flight_to_within_half_a_metre() {
    use mavlink::dialects::ardupilotmega::{self as apm, MavMessage};
    let v = [3.0, 1.0, 0.0];
    let mut ls = hover(
        Interval {
            start_s: 12.0,
            end_s: f64::INFINITY,
        },
        true,
    );
    ls.feeder = Feeder::new(
        Engine::new(
            EngineConfig::default(),
            Some(Box::new(ConstantVelocity::new(v))),
        ),
        FeedConfig {
            ids: IDS,
            tick_period_us: TICK_PERIOD_US,
        },
    );
    let sp = MavMessage::SET_POSITION_TARGET_LOCAL_NED(apm::SET_POSITION_TARGET_LOCAL_NED_DATA {
        vx: v[0] as f32,
        vy: v[1] as f32,
        vz: 0.0,
        type_mask: apm::PositionTargetTypemask::from_bits_truncate(0x0DC7),
        target_system: 1,
        target_component: 1,
        coordinate_frame: apm::MavFrame::MAV_FRAME_LOCAL_NED,
        ..Default::default()
    });
    let mut errs = Vec::new();
    for s in 1..=32u64 {
        let mut o = Vec::new();
        ls.sim.handle(255, 190, &sp, &mut o);
        ls.run_until(s * 1_000_000, |_, _| {});
        if let Some(last) = ls.sim.autopilot().vpe_stats().last {
            errs.push((s, last.err_h_m));
        }
    }
    let tr = ls.sim.truth();
    assert!(
        (tr.vel_ned_mps[0] - 3.0).abs() < 0.05,
        "{:?}",
        tr.vel_ned_mps
    );
    let worst = errs
        .iter()
        .filter(|(s, _)| *s > 12)
        .map(|(_, e)| *e)
        .fold(0.0, f64::max);
    assert!(worst < 0.5, "{errs:?}");
}

#[test]
fn against_the_px4_flavour_the_daemon_gets_highres_imu_and_sends_no_source_switch() {
    use quadposnet::sim::autopilot::Flavor;
    let sim = Sim::new(
        SimConfig {
            autopilot: AutopilotConfig {
                flavor: Flavor::Px4,
                gps_outages: vec![Interval {
                    start_s: 6.0,
                    end_s: f64::INFINITY,
                }],
                ..Default::default()
            },
            ..Default::default()
        },
        Scenario::Vehicle {
            start_pos_ned_m: [0.0, 0.0, -10.0],
            start_yaw_rad: 0.0,
            limits: VehicleLimits::default(),
            gains: VehicleGains::default(),
        },
    );
    let engine = Engine::new(
        EngineConfig::default(),
        Some(Box::new(ConstantVelocity::new([0.0; 3]))),
    );
    let mut ls = Lockstep::new(sim, engine, IDS);
    ls.run_until(12_000_000, |_, _| {});
    assert_eq!(ls.sim.autopilot().stream_interval_us(105), Some(5000));
    assert_eq!(ls.sim.autopilot().stream_interval_us(27), None);
    let events = ls.sim.take_events();
    assert!(source_sets(&events).is_empty());
    assert!(!events
        .iter()
        .any(|e| matches!(e, ApEvent::Command { command: 42007, .. })));
    // dead reckoning feeds VPE (on PX4 only from the loss at 6 s: about 5 s at 30 Hz), which
    // EKF2 fuses without a switch: no failsafe
    let n = ls.sim.report().vpe.count;
    assert!((120..=200).contains(&n), "{n} VPEs");
    assert_eq!(ls.sim.autopilot().mode(), mode::GUIDED);
    assert!(ls.engine().status().windows > 10);
}

#[test]
fn an_autopilot_reboot_mid_dead_reckoning_is_detected_and_the_streams_requested_again() {
    let sim = Sim::new(
        SimConfig {
            autopilot: AutopilotConfig {
                gps_outages: vec![Interval {
                    start_s: 6.0,
                    end_s: f64::INFINITY,
                }],
                reboots_s: vec![10.0],
                ..Default::default()
            },
            ..Default::default()
        },
        Scenario::Vehicle {
            start_pos_ned_m: [0.0, 0.0, -10.0],
            start_yaw_rad: 0.0,
            limits: VehicleLimits::default(),
            gains: VehicleGains::default(),
        },
    );
    let engine = Engine::new(
        EngineConfig::default(),
        Some(Box::new(ConstantVelocity::new([0.0; 3]))),
    );
    let mut ls = Lockstep::new(sim, engine, IDS);
    ls.run_until(20_000_000, |_, _| {});
    let events = ls.sim.take_events();
    // rate requests after the reboot (boot at 11.5 s)
    let after: Vec<_> = events
        .iter()
        .filter(
            |e| matches!(e, ApEvent::Command { t_s, command: 511, result: 0, .. } if *t_s > 11.5),
        )
        .collect();
    assert!(after.len() >= 5, "{after:?}");
    assert_eq!(ls.sim.autopilot().stream_interval_us(27), Some(5000));
    let texts: Vec<_> = ls
        .outputs
        .iter()
        .filter_map(|(_, o)| match o {
            Output::StatusText { text, .. } => Some(text.clone()),
            _ => None,
        })
        .collect();
    assert!(texts.iter().any(|t| t.contains("reboot")), "{texts:?}");
}

/// A rebooted ArduPilot comes back on source set 1; with GNSS still gone its EKF fails over to
/// LAND 8 s later unless the daemon selects set 2 again (found with this simulator; the engine
/// now re-sends 42007 set 2 after a reboot while dead reckoning).
#[test]
fn after_a_reboot_mid_dead_reckoning_the_daemon_selects_extnav_again() {
    let sim = Sim::new(
        SimConfig {
            autopilot: AutopilotConfig {
                gps_outages: vec![Interval {
                    start_s: 6.0,
                    end_s: f64::INFINITY,
                }],
                reboots_s: vec![10.0],
                ..Default::default()
            },
            ..Default::default()
        },
        Scenario::Vehicle {
            start_pos_ned_m: [0.0, 0.0, -10.0],
            start_yaw_rad: 0.0,
            limits: VehicleLimits::default(),
            gains: VehicleGains::default(),
        },
    );
    let engine = Engine::new(
        EngineConfig::default(),
        Some(Box::new(ConstantVelocity::new([0.0; 3]))),
    );
    let mut ls = Lockstep::new(sim, engine, IDS);
    ls.run_until(22_000_000, |_, _| {});
    let sets = source_sets(&ls.sim.take_events());
    assert!(
        sets.iter().any(|(t, s)| *t > 10.0 && *s == 2),
        "set 2 again after the reboot at 10 s: {sets:?}"
    );
    assert_eq!(ls.sim.autopilot().mode(), mode::GUIDED);
}

/// PX4 (issue 14 item 7): EKF2 fuses EV whenever it arrives, so no VPE while GNSS is good (it
/// would be the EKF's own position), EV from the loss to the recovery, then none again.
#[test]
fn on_px4_ekf2_gets_no_echo_while_gnss_is_good_and_ev_only_from_the_loss_to_the_recovery() {
    let mut ls = hover_with(AutopilotConfig {
        flavor: quadposnet::sim::autopilot::Flavor::Px4,
        gps_outages: vec![Interval {
            start_s: 10.0,
            end_s: 25.0,
        }],
        ..Default::default()
    });
    // (second, VPEs the autopilot received so far, VPEs EKF2 fused beside GNSS so far)
    let mut per_s: Vec<(u64, u64, u64)> = Vec::new();
    let mut record = |sim: &Sim, _: &Engine| {
        let ap = sim.autopilot();
        per_s.push((
            sim.t_us() / 1_000_000,
            ap.vpe_stats().count,
            ap.px4_ev_fused_with_gnss(),
        ));
    };
    ls.run_until(10_000_000, &mut record);
    // tracking: the VPE would be EKF2's own LOCAL_POSITION_NED, fused as if independent
    assert_eq!(
        ls.sim.autopilot().vpe_stats().count,
        0,
        "VPE while GNSS good"
    );
    assert_eq!(ls.sim.autopilot().px4_ev_fused_with_gnss(), 0);
    ls.run_until(45_000_000, &mut record);
    // EV starts within the loss detection (≤ 1.5 s) and carries the outage
    let first = per_s.iter().find(|p| p.1 > 0).expect("no VPE at all").0;
    assert!((10..=12).contains(&first), "first VPE in second {first}");
    let at = |s: u64| per_s.iter().find(|p| p.0 == s).unwrap();
    assert!(at(25).1 - at(12).1 > 350, "{:?} → {:?}", at(12), at(25));
    // EV held the vehicle: no failsafe, and the EKF stayed on the (perfect) dead reckoning
    assert_eq!(ls.sim.autopilot().mode(), mode::GUIDED);
    let off = ls.sim.autopilot().est_offset_ned_m();
    assert!(off[0].hypot(off[1]) < 1.0, "EKF − truth {off:?}");
    // after the recovery (3 s hold, then the blend) the VPE stops: GNSS alone again
    let stop = per_s
        .iter()
        .find(|p| p.0 > 25 && p.1 == per_s.last().unwrap().1)
        .expect("the VPE never stopped")
        .0;
    assert!(stop <= 35, "VPE until second {stop}");
    // EV beside GNSS only during the recovery hold and blend, never after
    let beside = ls.sim.autopilot().px4_ev_fused_with_gnss();
    assert!(beside < 30 * 10, "{beside} VPEs fused beside GNSS");
    assert_eq!(at(40).2, at(44).2);
}
