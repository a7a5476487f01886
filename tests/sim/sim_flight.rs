//! The periodic-trajectory generator flown by the engine against the simulated copter in lock-step: the vehicle follows the setpoints (mask 2048, fixed yaw), and the flight aborts on a mode change, an RC override, link silence and a failing estimate.

use crate::common;

use common::ConstantVelocity;
use mavlink::dialects::ardupilotmega::{self as apm, MavMessage};
use quadposnet::engine::flight::FlightConfig;
use quadposnet::engine::trajectory::TrajectoryParams;
use quadposnet::engine::types::Output;
use quadposnet::engine::{Engine, EngineConfig};
use quadposnet::mav::decode::Addressing;
use quadposnet::sim::autopilot::{mode, AutopilotConfig, Interval};
use quadposnet::sim::lockstep::{Lockstep, ENGINE_EPOCH_US};
use quadposnet::sim::vehicle::{VehicleGains, VehicleLimits};
use quadposnet::sim::{Scenario, Sim, SimConfig};

const IDS: Addressing = Addressing {
    vehicle_system_id: 1,
    vehicle_component_id: 1,
    our_system_id: 1,
    our_component_id: 197,
};

fn flying(ap: AutopilotConfig, model: bool) -> Lockstep {
    let sim = Sim::new(
        SimConfig {
            autopilot: ap,
            ..Default::default()
        },
        Scenario::Vehicle {
            start_pos_ned_m: [0.0, 0.0, -10.0],
            start_yaw_rad: 0.4,
            limits: VehicleLimits::default(),
            gains: VehicleGains::default(),
        },
    );
    let cfg = EngineConfig {
        flight: FlightConfig {
            enabled: true,
            params: TrajectoryParams {
                speed_mps: 1.0,
                ..TrajectoryParams::preset_outdoor_horizontal()
            },
            ..FlightConfig::default()
        },
        fly_when_ready: true,
        ..EngineConfig::default()
    };
    let reg: Option<Box<dyn quadposnet::engine::regressor::Regressor>> = if model {
        Some(Box::new(ConstantVelocity::new([0.0; 3])))
    } else {
        None
    };
    Lockstep::new(sim, Engine::new(cfg, reg), IDS)
}

/// Sim times (s) of the setpoints the engine sent.
fn setpoint_times(ls: &Lockstep) -> Vec<f64> {
    ls.outputs
        .iter()
        .filter(|(_, o)| matches!(o, Output::Setpoint(_)))
        .map(|(t, _)| (t - ENGINE_EPOCH_US) as f64 * 1e-6)
        .collect()
}

fn texts(ls: &Lockstep) -> Vec<String> {
    ls.outputs
        .iter()
        .filter_map(|(_, o)| match o {
            Output::StatusText { text, .. } => Some(text.clone()),
            _ => None,
        })
        .collect()
}

#[test]
fn the_copter_flies_the_sinusoid_with_a_fixed_heading() {
    let mut ls = flying(AutopilotConfig::default(), true);
    let mut yaw = Vec::new();
    let mut lateral = Vec::new();
    ls.run_until(30_000_000, |sim, _| {
        let t = sim.truth();
        yaw.push(t.rpy_rad[2]);
        lateral.push(t.pos_ned_m);
    });
    let sp = setpoint_times(&ls);
    assert!(sp.len() > 20 * 20, "{} setpoints", sp.len());
    assert_eq!(ls.sim.report().setpoints as usize, sp.len());
    // 20 Hz stream
    let gaps: Vec<f64> = sp.windows(2).map(|w| w[1] - w[0]).collect();
    assert!(
        gaps.iter().all(|g| *g < 0.06),
        "{:?}",
        gaps.iter().cloned().fold(0.0, f64::max)
    );
    // the heading stays at the start yaw (mask 2048 carries yaw), though the velocity swings
    assert!(
        yaw.iter().skip(2).all(|y| (y - 0.4).abs() < 0.05),
        "{yaw:?}"
    );
    // it moved along the heading and swung across it
    let end = ls.sim.truth().pos_ned_m;
    assert!(end[0].hypot(end[1]) > 15.0, "{end:?}");
    let across: Vec<f64> = lateral
        .iter()
        .map(|p| -p[0] * 0.4f64.sin() + p[1] * 0.4f64.cos())
        .collect();
    let swing = across.iter().cloned().fold(f64::MIN, f64::max)
        - across.iter().cloned().fold(f64::MAX, f64::min);
    assert!(swing > 2.5, "cross-track swing {swing:.2} m");
    assert_eq!(ls.sim.autopilot().mode(), mode::GUIDED);
}

#[test]
fn a_pilot_mode_change_stops_the_stream_at_the_next_heartbeat() {
    let mut ls = flying(
        AutopilotConfig {
            mode_script: vec![(8.3, mode::LOITER)],
            ..Default::default()
        },
        true,
    );
    ls.run_until(12_000_000, |_, _| {});
    let sp = setpoint_times(&ls);
    let last = *sp.last().unwrap();
    // heartbeats at 1 Hz: the engine learns of LOITER at 9.0 s and must stop within 100 ms
    assert!(last > 8.3 && last < 9.1, "last setpoint at {last}");
    assert!(
        texts(&ls).iter().any(|t| t.to_lowercase().contains("mode")),
        "{:?}",
        texts(&ls)
    );
    assert_eq!(ls.sim.autopilot().mode(), mode::LOITER);
}

#[test]
fn an_rc_override_from_the_gcs_stops_the_stream_at_once() {
    let mut ls = flying(AutopilotConfig::default(), true);
    ls.run_until(6_000_000, |_, _| {});
    let before = setpoint_times(&ls).len();
    assert!(before > 20, "flight not started: {:?}", texts(&ls));
    let ovr = MavMessage::RC_CHANNELS_OVERRIDE(apm::RC_CHANNELS_OVERRIDE_DATA {
        chan1_raw: 1700,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    });
    ls.inject_to_engine(255, 190, &ovr);
    ls.run_until(8_000_000, |_, _| {});
    let sp = setpoint_times(&ls);
    let last = *sp.last().unwrap();
    assert!(last < 6.1, "last setpoint at {last}");
}

#[test]
fn link_silence_stops_the_stream_when_the_vehicle_is_lost() {
    let mut ls = flying(AutopilotConfig::default(), true);
    ls.silence = vec![Interval {
        start_s: 6.0,
        end_s: 20.0,
    }];
    ls.run_until(12_000_000, |_, _| {});
    let sp = setpoint_times(&ls);
    let last = *sp.last().unwrap();
    // nothing reaches the sim from 6 s; the engine gives up within its vehicle timeout (3 s)
    assert!(last < 6.0 + 3.0 + 1.1, "last setpoint at {last}");
    assert!(ls.sim.report().setpoints as usize <= sp.iter().filter(|t| **t < 6.0).count());
}

#[test]
fn gnss_loss_without_a_model_aborts_the_flight() {
    let mut ls = flying(
        AutopilotConfig {
            gps_outages: vec![Interval {
                start_s: 7.0,
                end_s: f64::INFINITY,
            }],
            ..Default::default()
        },
        false,
    );
    ls.run_until(10_000_000, |_, _| {});
    let sp = setpoint_times(&ls);
    let last = *sp.last().unwrap();
    // the monitor declares the loss ~0.3 s after the fix goes; the stream stops on that step
    assert!(last > 6.5 && last < 7.6, "last setpoint at {last}");
}
