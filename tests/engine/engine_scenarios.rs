//! Scripted GNSS-loss scenarios driven through `Engine::step` (no I/O): loss, DR, recovery.

use crate::common;

use common::{straight_flight, ConstantVelocity};
use quadposnet::engine::calib::CalibMode;
use quadposnet::engine::gnss::GnssState;
use quadposnet::engine::nav::NavMode;
use quadposnet::engine::types::{CommandAck, Input, Output, VisionEstimate};
use quadposnet::engine::{Engine, EngineConfig, RecoveryPolicy};

struct Run {
    outputs: Vec<(u64, Output)>,
    engine: Engine,
}

fn run(cfg: EngineConfig, model: Option<ConstantVelocity>, inputs: &[(u64, Input)]) -> Run {
    let mut e = Engine::new(cfg, model.map(|m| Box::new(m) as _));
    let mut outputs = Vec::new();
    let mut out = Vec::new();
    for (t, input) in inputs {
        e.step(*t, input, &mut out);
        // answer our own commands like ArduCopter does: always ACCEPTED, 6 ms later
        for o in out.drain(..) {
            if let Output::Command(c) = &o {
                let mut ack_out = Vec::new();
                e.step(
                    t + 6_000,
                    &Input::CommandAck(CommandAck {
                        command: c.command,
                        result: 0,
                    }),
                    &mut ack_out,
                );
                outputs.extend(ack_out.into_iter().map(|a| (t + 6_000, a)));
            }
            outputs.push((*t, o));
        }
    }
    Run { outputs, engine: e }
}

fn vpes(r: &Run) -> Vec<(u64, VisionEstimate)> {
    r.outputs
        .iter()
        .filter_map(|(t, o)| match o {
            Output::Vision(v) => Some((*t, *v)),
            _ => None,
        })
        .collect()
}

fn all_source_set_commands(r: &Run) -> Vec<(u64, f32)> {
    r.outputs
        .iter()
        .filter_map(|(t, o)| match o {
            Output::Command(c) if c.command == 42007 => Some((*t, c.params[0])),
            _ => None,
        })
        .collect()
}

/// The source-set commands after the start-up "make sure it is on GPS" request(s).
fn source_set_commands(r: &Run) -> Vec<(u64, f32)> {
    let all = all_source_set_commands(r);
    let skip = all.iter().take_while(|c| c.1 == 1.0).count();
    all[skip..].to_vec()
}

const T0: u64 = 1_700_000_000_000_000;

/// The default configuration with the estimate carried by the network alone: rotor drag off
/// (these flights' IMU reads no force at a constant velocity, which the drag fit reads as a wind
/// that holds the velocity exactly) and the network's σ unscaled (at the default scale the IMU's
/// constant velocity, the truth here, outweighs a drifting model). For the scenarios that test
/// what the engine does when the network drifts or fails.
fn network_only() -> EngineConfig {
    let mut cfg = EngineConfig::default();
    cfg.nav.drag.enabled = false;
    cfg.nav.network_sigma_scale = 1.0;
    cfg
}

#[test]
fn gnss_loss_switches_to_set_2_within_a_second_and_dr_tracks_the_vehicle() {
    let speed = 3.0;
    // GNSS lost from 20 s to 40 s; the EKF's own LPN freezes (as if it had no aiding)
    let inputs = straight_flight(60.0, speed, |t| !(20.0..40.0).contains(&t), false);
    let r = run(
        EngineConfig {
            recovery: RecoveryPolicy::Immediate,
            ..EngineConfig::default()
        },
        Some(ConstantVelocity::new([speed, 0.0, 0.0])),
        &inputs,
    );
    let sets = source_set_commands(&r);
    assert!(!sets.is_empty(), "no 42007 sent");
    let (t_switch, set) = sets[0];
    assert_eq!(set, 2.0);
    let loss_t = T0 + 20_000_000;
    assert!(
        t_switch >= loss_t && t_switch - loss_t <= 1_000_000 + 300_000,
        "switch at +{} µs",
        t_switch - loss_t
    );
    // ... and back to set 1 after recovery (3 s hysteresis)
    let back: Vec<_> = sets.iter().filter(|s| s.1 == 1.0).collect();
    assert!(!back.is_empty(), "never switched back: {sets:?}");
    assert!(back[0].0 >= T0 + 43_000_000);

    // VPE during the outage follows the true motion (the model is perfect here)
    let v = vpes(&r);
    let mut max_err: f64 = 0.0;
    for (t, e) in &v {
        let ts = (t - T0) as f64 * 1e-6;
        if (22.0..39.0).contains(&ts) {
            let truth = speed * ts;
            max_err = max_err.max((e.pos_ned_m[0] as f64 - truth).abs());
            assert!((e.pos_ned_m[2] + 10.0).abs() < 1e-3, "z is the EKF's");
        }
    }
    assert!(max_err < 0.5, "DR error {max_err} m");
    // VPE rate ≈ 30 Hz, timestamps monotonic
    let span_s = (v.last().unwrap().0 - v[0].0) as f64 * 1e-6;
    let hz = v.len() as f64 / span_s;
    assert!((hz - 30.0).abs() < 1.5, "VPE rate {hz}");
    assert!(v.windows(2).all(|w| w[1].1.usec > w[0].1.usec));
    // reset_counter: bumped at anchor and at re-anchor
    let first = v[0].1.reset_counter;
    let last = v.last().unwrap().1.reset_counter;
    assert_eq!(last.wrapping_sub(first), 2, "anchors: {first} → {last}");
    // covariance grows during DR, all finite
    let cov_at = |ts: f64| {
        v.iter()
            .find(|(t, _)| (*t - T0) as f64 * 1e-6 >= ts)
            .map(|(_, e)| e.covariance[0])
            .unwrap()
    };
    assert!(cov_at(38.0) > cov_at(22.0));
    assert!(v
        .iter()
        .all(|(_, e)| e.covariance.iter().all(|c| c.is_finite())));
    assert_eq!(r.engine.gnss().state(), GnssState::Healthy);
    assert_eq!(r.engine.nav().mode(), NavMode::Tracking);
}

#[test]
fn health_texts_and_named_values_are_sent() {
    let inputs = straight_flight(30.0, 2.0, |t| t < 10.0, false);
    let r = run(
        EngineConfig::default(),
        Some(ConstantVelocity::new([2.0, 0.0, 0.0])),
        &inputs,
    );
    let texts: Vec<&str> = r
        .outputs
        .iter()
        .filter_map(|(_, o)| match o {
            Output::StatusText { text, .. } => Some(text.as_str()),
            _ => None,
        })
        .collect();
    assert!(texts.iter().any(|t| t.contains("GNSS lost")), "{texts:?}");
    assert!(texts.iter().all(|t| t.len() <= 50));
    let names: std::collections::BTreeSet<&str> = r
        .outputs
        .iter()
        .filter_map(|(_, o)| match o {
            Output::NamedValue { name, .. } => Some(name.as_str()),
            _ => None,
        })
        .collect();
    for n in ["QPN_DRT", "QPN_SIG", "QPN_RES"] {
        assert!(names.contains(n), "{n} missing from {names:?}");
    }
    // heartbeat announces Active while dead reckoning
    let active = r.outputs.iter().any(|(_, o)| {
        matches!(
            o,
            Output::Heartbeat(quadposnet::engine::types::DaemonState::Active)
        )
    });
    assert!(active);
}

#[test]
fn blend_removes_the_offset_at_bounded_speed_before_switching_back() {
    // the model over-estimates speed by 10 %: an offset builds up during the outage
    let inputs = straight_flight(70.0, 3.0, |t| !(10.0..30.0).contains(&t), false);
    let r = run(
        EngineConfig::default(),
        Some(ConstantVelocity::new([3.3, 0.0, 0.0])),
        &inputs,
    );
    let v = vpes(&r);
    // VPE speed never exceeds true speed + blend speed (+ margin) after recovery
    for w in v.windows(2) {
        let ts = (w[0].0 - T0) as f64 * 1e-6;
        if ts > 33.5 {
            let dt = (w[1].0 - w[0].0) as f64 * 1e-6;
            let dx = (w[1].1.pos_ned_m[0] - w[0].1.pos_ned_m[0]) as f64;
            if w[1].1.reset_counter == w[0].1.reset_counter {
                assert!(dx / dt < 3.3 + 0.5 + 0.3, "jump at {ts}: {} m/s", dx / dt);
            }
        }
    }
    let sets = source_set_commands(&r);
    assert_eq!(sets.last().map(|s| s.1), Some(1.0), "{sets:?}");
    assert_eq!(r.engine.nav().mode(), NavMode::Tracking);
}

#[test]
fn while_blending_sigma_is_the_offset_left_not_the_dead_reckonings() {
    // right while tracking, 0.2 m/s fast in the outage: about 4 m off when GNSS returns,
    // blended out at 0.5 m/s
    let inputs = straight_flight(70.0, 3.0, |t| !(10.0..30.0).contains(&t), false);
    let mut model = ConstantVelocity::new([3.0, 0.0, 0.0]);
    model.change_after = Some((18, [3.2, 0.0, 0.0]));
    let r = run(network_only(), Some(model), &inputs);
    let set1_us = source_set_commands(&r)
        .iter()
        .rev()
        .find(|s| s.1 == 1.0)
        .map(|s| s.0)
        .expect("set 1 selected again");
    let sigma = |v: &VisionEstimate| f64::from(v.covariance[0]).sqrt();
    let v = vpes(&r);
    let dr_end = v
        .iter()
        .rfind(|(t, _)| *t < T0 + 30_000_000)
        .map(|(_, e)| sigma(e))
        .unwrap();
    // the blend: from GNSS healthy again (30 s + the 3 s hold) to the switch back
    let blend: Vec<f64> = v
        .iter()
        .filter(|(t, _)| *t > T0 + 33_500_000 && *t < set1_us)
        .map(|(_, e)| sigma(e))
        .collect();
    assert!(blend.len() > 30, "{} VPEs while blending", blend.len());
    // the offset left can grow a little while the estimate keeps drifting, then falls to 0
    let max = blend.iter().cloned().fold(0.0, f64::max);
    assert!(
        max <= blend[0] + 0.5,
        "σ grew while blending: {} -> {max}",
        blend[0]
    );
    // about the 4 m left at the start (honest: dead reckoning's own σ said 0.6 m here, and in
    // a long outage it says more than the 10 m that stop a trajectory), nothing at the end
    assert!(
        (3.0..=5.0).contains(&blend[0]),
        "σ at the blend's start {} (4 m offset)",
        blend[0]
    );
    assert!(
        *blend.last().unwrap() < 1.0,
        "σ at the blend's end {}",
        blend.last().unwrap()
    );
    eprintln!(
        "σ: DR end {dr_end:.2} m, blend {:.2} -> max {max:.2} -> {:.2} m",
        blend[0],
        blend.last().unwrap()
    );
}

#[test]
fn the_plan_moves_with_the_blend_so_the_vehicle_keeps_its_place() {
    // flying the trajectory (started by the ground station at 2 s) through a 10–30 s outage
    // in which the model runs 0.2 m/s fast: about 4 m north of the truth when GNSS returns
    let fly = |outage: bool| fly_through_an_outage(outage, 0.7);
    let (plain, blended) = (fly(false), fly(true));
    let ofs_m = return_offset_m(&blended, "blend");
    assert!((2.0..5.0).contains(&ofs_m), "offset {ofs_m} m");
    let diff = plan_shift(&plain, &blended);
    for (t, d) in &diff {
        if *t < 33.0 {
            assert!(
                d[0].abs() < 1e-3 && d[1].abs() < 1e-3,
                "moved at {t} s: {d:?}"
            );
        }
    }
    let end = diff.last().unwrap().1;
    // moved south by the offset removed (the VPE was north of the truth), never east
    assert!(
        (end[0] + ofs_m).abs() < 0.3,
        "shift {end:?} for a {ofs_m} m offset"
    );
    assert!(end[1].abs() < 0.05, "{end:?}");
    // smoothly: at most the blend's pace between two 20 Hz setpoints (≤ 5 m in ≥ 4 s), but
    // for the last step, the offset under `blend_done_m` that ends the blend (as in the VPE)
    let steps: Vec<f64> = diff
        .windows(2)
        .map(|w| (w[1].1[0] - w[0].1[0]).hypot(w[1].1[1] - w[0].1[1]))
        .filter(|s| *s > 1e-4)
        .collect();
    let (last, rest) = steps.split_last().unwrap();
    assert!(rest.len() > 40, "{} steps", rest.len());
    assert!(rest.iter().all(|s| *s < 0.15), "{rest:?}");
    let done_m = EngineConfig::default().nav.blend_done_m;
    assert!(
        *last <= done_m + 0.15,
        "last step {last} m (blend done under {done_m} m)"
    );
}

#[test]
fn the_plan_steps_with_an_immediate_switch_back() {
    // 1 m/s fast in the outage: far over the 5 m blend bound, switched at once
    let (plain, switched) = (
        fly_through_an_outage(false, 1.5),
        fly_through_an_outage(true, 1.5),
    );
    let ofs_m = return_offset_m(&switched, "switch");
    assert!(ofs_m > 8.0, "offset {ofs_m} m");
    let diff = plan_shift(&plain, &switched);
    let moved: Vec<&(f64, [f64; 2])> = diff.iter().filter(|(_, d)| d[0].abs() > 1e-3).collect();
    let (t_step, d) = *moved.first().expect("the plan moved");
    assert!((30.0..34.0).contains(t_step), "moved at {t_step} s");
    assert!(
        (d[0] + ofs_m).abs() < 0.1 && d[1].abs() < 0.05,
        "{d:?} for {ofs_m} m"
    );
    // in one step, then no more
    assert!(
        moved.iter().all(|(_, e)| (e[0] - d[0]).abs() < 1e-3),
        "{moved:?}"
    );
}

/// The trajectory (started by the ground station at 2 s) flown through a 10–30 s outage
/// (or none) in which the model runs `fast_mps` instead of the true 0.5 m/s north (rotor drag
/// off and the network's σ unscaled, so that the model's error is the offset at the return).
fn fly_through_an_outage(outage: bool, fast_mps: f64) -> Run {
    use quadposnet::engine::flight::FlightConfig;
    let gps_ok = move |t: f64| !outage || !(10.0..30.0).contains(&t);
    let mut inputs = straight_flight(60.0, 0.5, gps_ok, false);
    inputs.push((T0 + 2_000_000, trajectory_command(1.0)));
    inputs.sort_by_key(|(t, _)| *t);
    let cfg = EngineConfig {
        flight: FlightConfig {
            enabled: true,
            ..FlightConfig::default()
        },
        ..network_only()
    };
    let mut model = ConstantVelocity::new([0.5, 0.0, 0.0]);
    model.change_after = Some((18, [fast_mps, 0.0, 0.0]));
    run(cfg, Some(model), &inputs)
}

/// 31011 (start/stop the trajectory, `p1`) from the ground station (255:190).
fn trajectory_command(p1: f32) -> Input {
    Input::Command(quadposnet::engine::types::CommandIn {
        from_system: 255,
        from_component: 190,
        command: 31011,
        params: [p1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        signed: false,
    })
}

/// The offset said at GNSS return (`QPN: GNSS back, ofs 4.1m blend`), m.
fn return_offset_m(r: &Run, how: &str) -> f64 {
    let suffix = format!("m {how}");
    texts(r)
        .iter()
        .find_map(|(_, t)| {
            t.strip_prefix("QPN: GNSS back, ofs ")
                .and_then(|r| r.strip_suffix(suffix.as_str()))
                .and_then(|v| v.parse().ok())
        })
        .unwrap_or_else(|| panic!("no '{how}' at GNSS return: {:?}", texts(r)))
}

/// Setpoint by setpoint, (s, north/east difference) between two runs of one time-based plan:
/// the shift the second one's plan was given.
fn plan_shift(a: &Run, b: &Run) -> Vec<(f64, [f64; 2])> {
    let setpoints = |r: &Run| -> Vec<(u64, [f64; 3])> {
        r.outputs
            .iter()
            .filter_map(|(t, o)| match o {
                Output::Setpoint(s) => Some((*t, s.pos_ned_m.map(f64::from))),
                _ => None,
            })
            .collect()
    };
    let (a, b) = (setpoints(a), setpoints(b));
    assert!(
        a.len() > 500 && a.len() == b.len(),
        "{} / {}",
        a.len(),
        b.len()
    );
    a.iter()
        .zip(&b)
        .map(|((t, p), (_, q))| ((*t - T0) as f64 * 1e-6, [q[0] - p[0], q[1] - p[1]]))
        .collect()
}

#[test]
fn without_a_model_loss_is_critical_and_no_switch_is_sent() {
    let inputs = straight_flight(20.0, 2.0, |t| t < 10.0, false);
    let r = run(EngineConfig::default(), None, &inputs);
    assert!(source_set_commands(&r).is_empty());
    assert_eq!(
        r.engine.state(),
        quadposnet::engine::types::DaemonState::Critical
    );
}

#[test]
fn non_finite_model_output_drops_the_window_and_widens_covariance() {
    let inputs = straight_flight(30.0, 2.0, |t| t < 10.0, false);
    let mut m = ConstantVelocity::new([2.0, 0.0, 0.0]);
    m.fail_on = (25..35).collect();
    let r = run(EngineConfig::default(), Some(m), &inputs);
    let st = r.engine.status();
    assert_eq!(st.failed_windows, 10);
    let mut m2 = ConstantVelocity::new([2.0, 0.0, 0.0]);
    m2.fail_on = vec![];
    let clean = run(EngineConfig::default(), Some(m2), &inputs);
    assert!(st.sigma_h_m > clean.engine.status().sigma_h_m);
}

#[test]
fn same_inputs_same_outputs() {
    let inputs = straight_flight(25.0, 2.0, |t| t < 12.0, false);
    let a = run(
        EngineConfig::default(),
        Some(ConstantVelocity::new([2.0, 0.0, 0.0])),
        &inputs,
    );
    let b = run(
        EngineConfig::default(),
        Some(ConstantVelocity::new([2.0, 0.0, 0.0])),
        &inputs,
    );
    assert_eq!(a.outputs, b.outputs);
}
#[test]
fn gcs_denial_command_starts_dr_and_is_acked() {
    use quadposnet::engine::types::CommandIn;
    let mut inputs = straight_flight(20.0, 2.0, |_| true, true);
    let deny_at = T0 + 8_000_000;
    let pos = inputs.iter().position(|(t, _)| *t >= deny_at).unwrap();
    inputs.insert(
        pos,
        (
            deny_at,
            Input::Command(CommandIn {
                from_system: 255,
                from_component: 190,
                command: 31010,
                params: [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                signed: false,
            }),
        ),
    );
    let r = run(
        EngineConfig::default(),
        Some(ConstantVelocity::new([2.0, 0.0, 0.0])),
        &inputs,
    );
    let ack = r.outputs.iter().find_map(|(_, o)| match o {
        Output::Ack {
            to_system,
            to_component,
            command,
            result,
        } => Some((*to_system, *to_component, *command, *result)),
        _ => None,
    });
    assert_eq!(ack, Some((255, 190, 31010, 0)));
    let sets = source_set_commands(&r);
    assert!(
        sets[0].0 >= deny_at && sets[0].0 - deny_at < 100_000,
        "{sets:?}"
    );
    // GNSS stays good, but the denial holds DR until lifted
    assert_eq!(r.engine.nav().mode(), NavMode::DeadReckoning);
}

/// #14 item 2: a stranger's 31010 (system 42, component 42) and an unsigned one when a key is
/// set are refused (MAV_RESULT_DENIED, said), and change nothing.
#[test]
fn commands_from_strangers_or_unsigned_with_a_key_are_refused() {
    use quadposnet::engine::authority::CommandPolicy;
    use quadposnet::engine::types::CommandIn;
    let deny_at = T0 + 8_000_000;
    let with = |from_system: u8, from_component: u8, signed: bool| {
        let mut inputs = straight_flight(20.0, 2.0, |_| true, true);
        let pos = inputs.iter().position(|(t, _)| *t >= deny_at).unwrap();
        inputs.insert(
            pos,
            (
                deny_at,
                Input::Command(CommandIn {
                    from_system,
                    from_component,
                    command: 31010,
                    params: [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                    signed,
                }),
            ),
        );
        inputs
    };
    let keyed = EngineConfig {
        commands: CommandPolicy {
            require_signature: true,
            ..CommandPolicy::default()
        },
        ..EngineConfig::default()
    };
    for (cfg, inputs, who) in [
        (EngineConfig::default(), with(42, 42, false), "42/42"),
        (keyed.clone(), with(255, 190, false), "255/190"),
        (keyed.clone(), with(42, 42, true), "42/42"),
    ] {
        let r = run(cfg, Some(ConstantVelocity::new([2.0, 0.0, 0.0])), &inputs);
        let acks: Vec<(u16, u8)> = r
            .outputs
            .iter()
            .filter_map(|(_, o)| match o {
                Output::Ack {
                    command, result, ..
                } => Some((*command, *result)),
                _ => None,
            })
            .collect();
        assert_eq!(acks, vec![(31010, 2)], "{who}");
        assert!(source_set_commands(&r).is_empty(), "{who}: a source switch");
        assert_eq!(r.engine.nav().mode(), NavMode::Tracking, "{who}");
        assert!(
            r.outputs.iter().any(|(_, o)| matches!(o,
                Output::StatusText { text, .. } if text.contains("refused") && text.contains(who))),
            "{who}: the refusal is said"
        );
    }
    // the same command, signed, from the ground station: acted on
    let r = run(
        keyed,
        Some(ConstantVelocity::new([2.0, 0.0, 0.0])),
        &with(255, 190, true),
    );
    assert_eq!(r.engine.nav().mode(), NavMode::DeadReckoning);
}

#[test]
fn scheduled_denial_with_until_recovers() {
    use quadposnet::engine::DenySchedule;
    let inputs = straight_flight(40.0, 2.0, |_| true, true);
    let cfg = EngineConfig {
        deny: Some(DenySchedule {
            from_us: 10_000_000,
            until_us: Some(20_000_000),
        }),
        ..EngineConfig::default()
    };
    let r = run(cfg, Some(ConstantVelocity::new([2.0, 0.0, 0.0])), &inputs);
    let sets: Vec<f32> = source_set_commands(&r).iter().map(|s| s.1).collect();
    assert_eq!(sets.first(), Some(&2.0));
    assert_eq!(sets.last(), Some(&1.0));
    assert_eq!(r.engine.nav().mode(), NavMode::Tracking);
}

#[test]
fn timesync_requests_are_answered() {
    use quadposnet::engine::types::Timesync;
    let mut e = Engine::new(EngineConfig::default(), None);
    let mut out = Vec::new();
    e.step(
        5_000_000,
        &Input::Timesync(Timesync {
            tc1_ns: 0,
            ts1_ns: 777,
        }),
        &mut out,
    );
    assert!(out.contains(&Output::Timesync(Timesync {
        tc1_ns: 5_000_000_000,
        ts1_ns: 777
    })));
    out.clear();
    // a response (tc1 != 0) is not answered
    e.step(
        5_100_000,
        &Input::Timesync(Timesync {
            tc1_ns: 9,
            ts1_ns: 777,
        }),
        &mut out,
    );
    assert!(!out.iter().any(|o| matches!(o, Output::Timesync(_))));
}

#[test]
fn receive_time_going_backwards_and_imu_gaps_do_not_break_dr() {
    let mut inputs = straight_flight(40.0, 2.0, |t| t < 10.0, false);
    // drop 1.5 s of IMU (longer than a window) in the outage
    inputs.retain(|(t, i)| {
        let ts = (*t - T0) as f64 * 1e-6;
        !(matches!(i, Input::Imu(_)) && (20.0..21.5).contains(&ts))
    });
    // and a receive stamp that goes back 2 s
    let k = inputs.len() / 2;
    inputs[k].0 -= 2_000_000;
    let r = run(
        EngineConfig::default(),
        Some(ConstantVelocity::new([2.0, 0.0, 0.0])),
        &inputs,
    );
    let v = vpes(&r);
    assert!(
        v.windows(2).all(|w| w[1].1.usec >= w[0].1.usec),
        "usec must not go back"
    );
    let (t_last, e) = v.last().unwrap();
    let truth = 2.0 * (*t_last - T0) as f64 * 1e-6;
    // the gap is bridged by extrapolation at the last velocity: small error
    assert!(
        (e.pos_ned_m[0] as f64 - truth).abs() < 1.0,
        "{} vs {truth}",
        e.pos_ned_m[0]
    );
    assert!(r.engine.nav().window_stats().unwrap().gaps >= 1);
}

/// A reboot mid dead reckoning: the new EKF has no position of its own (no LOCAL_POSITION_NED
/// for 5 s, EKF_STATUS_REPORT flags 0 for 3 s). Dead reckoning goes on in the old frame without
/// a gap or a reset, and set 2 is selected again only once the new EKF runs (a 42007 sent into
/// a booting autopilot is ACKed and lost: seen on ArduCopter 4.5.5 SITL).
#[test]
fn autopilot_reboot_mid_dr_keeps_the_frame_and_reselects_extnav_once_the_ekf_runs() {
    let reboot_us = T0 + 20_000_000;
    let mut inputs = straight_flight(30.0, 2.0, |t| t < 10.0, false);
    inputs.retain(|(t, i)| {
        !(matches!(i, Input::LocalPosition(_)) && (reboot_us..reboot_us + 5_000_000).contains(t))
    });
    for (t, i) in inputs.iter_mut() {
        if *t >= reboot_us {
            // the autopilot's boot clock restarts near zero
            let shift = 24_000_000u64;
            match i {
                Input::Imu(s) => s.sensor_t_us -= shift,
                Input::Attitude(a) => a.boot_t_us -= shift,
                Input::LocalPosition(p) => p.boot_t_us -= shift,
                Input::EkfStatus(e) if *t < reboot_us + 3_000_000 => e.flags = 0,
                _ => {}
            }
        }
    }
    let r = run(
        EngineConfig::default(),
        Some(ConstantVelocity::new([2.0, 0.0, 0.0])),
        &inputs,
    );
    let said = texts(&r);
    assert!(said.iter().any(|(_, t)| t.contains("rebooted")), "{said:?}");
    let v = vpes(&r);
    let before = v.iter().rev().find(|(t, _)| *t < reboot_us).unwrap().1;
    // no VPE gap through the reboot, and no reset: the EKF takes our frame
    assert!(v.windows(2).all(|w| w[1].0 - w[0].0 < 200_000));
    assert!(v
        .iter()
        .filter(|(t, _)| *t >= reboot_us)
        .all(|(_, e)| e.reset_counter == before.reset_counter));
    let (t_mid, mid) = v
        .iter()
        .rev()
        .find(|(t, _)| *t < reboot_us + 5_000_000)
        .unwrap();
    let truth = 2.0 * (*t_mid - T0) as f64 * 1e-6;
    assert!(
        (mid.pos_ned_m[0] as f64 - truth).abs() < 2.0,
        "{} vs {truth}",
        mid.pos_ned_m[0]
    );
    let sets: Vec<(u64, f32)> = source_set_commands(&r)
        .into_iter()
        .filter(|(t, _)| *t >= reboot_us)
        .collect();
    assert!(
        !sets.is_empty()
            && sets
                .iter()
                .all(|(t, s)| *s == 2.0 && *t >= reboot_us + 3_000_000),
        "set 2 once the new EKF runs (3 s after the reboot): {sets:?}"
    );
    assert_eq!(r.engine.nav().mode(), NavMode::DeadReckoning);
}

#[test]
fn trajectory_by_gcs_command_streams_and_aborts_on_mode_change() {
    use quadposnet::engine::flight::FlightConfig;
    use quadposnet::engine::types::{AutopilotKind, VehicleHeartbeat};
    let cmd = trajectory_command;
    let mut inputs = straight_flight(12.0, 0.0, |_| true, true);
    inputs.push((T0 + 5_000_000, cmd(1.0)));
    // at 8 s the pilot switches to LOITER (5)
    inputs.push((
        T0 + 8_000_000,
        Input::Heartbeat(VehicleHeartbeat {
            mav_type: 2,
            autopilot: AutopilotKind::ArduPilot,
            base_mode: 129,
            custom_mode: 5,
            system_status: 4,
        }),
    ));
    inputs.sort_by_key(|(t, _)| *t);
    // the scripted heartbeats say GUIDED (4) until then; drop the later GUIDED ones
    inputs.retain(|(t, i)| !(*t > T0 + 8_000_000 && matches!(i, Input::Heartbeat(_))));
    let cfg = EngineConfig {
        flight: FlightConfig {
            enabled: true,
            ..FlightConfig::default()
        },
        ..EngineConfig::default()
    };
    let r = run(cfg, Some(ConstantVelocity::new([0.0; 3])), &inputs);
    let sps: Vec<u64> = r
        .outputs
        .iter()
        .filter_map(|(t, o)| matches!(o, Output::Setpoint(_)).then_some(*t))
        .collect();
    assert!(sps.len() >= 55, "about 20 Hz for 3 s: {}", sps.len());
    let last_sp = *sps.last().unwrap();
    assert!(
        last_sp <= T0 + 8_000_000 + 100_000,
        "stopped within 100 ms of the mode change"
    );
    assert!(last_sp >= T0 + 8_000_000, "hold setpoint sent at the abort");
    let texts: Vec<String> = r
        .outputs
        .iter()
        .filter_map(|(_, o)| match o {
            Output::StatusText { text, .. } => Some(text.clone()),
            _ => None,
        })
        .collect();
    assert!(texts.iter().any(|t| t.contains("ModeChanged")), "{texts:?}");
    let acks: Vec<u8> = r
        .outputs
        .iter()
        .filter_map(|(_, o)| match o {
            Output::Ack {
                command: 31011,
                result,
                ..
            } => Some(*result),
            _ => None,
        })
        .collect();
    assert_eq!(acks, vec![0]);
}

#[test]
fn trajectory_refused_when_disabled_with_reason() {
    let mut inputs = straight_flight(3.0, 0.0, |_| true, true);
    inputs.push((T0 + 2_000_000, trajectory_command(1.0)));
    inputs.sort_by_key(|(t, _)| *t);
    let r = run(EngineConfig::default(), None, &inputs);
    assert!(!r
        .outputs
        .iter()
        .any(|(_, o)| matches!(o, Output::Setpoint(_))));
    assert!(r.outputs.iter().any(|(_, o)| matches!(
        o,
        Output::Ack {
            command: 31011,
            result: 4,
            ..
        }
    )));
    assert!(r
        .outputs
        .iter()
        .any(|(_, o)| matches!(o, Output::StatusText { text, .. } if text.contains("disabled"))));
}

#[test]
fn at_start_with_good_gnss_the_ekf_is_put_on_gps() {
    let inputs = straight_flight(5.0, 1.0, |_| true, true);
    let r = run(EngineConfig::default(), None, &inputs);
    let sets = all_source_set_commands(&r);
    assert_eq!(
        sets.len(),
        1,
        "once, then confirmed from telemetry: {sets:?}"
    );
    assert_eq!(sets[0].1, 1.0);
    assert!(sets[0].0 < T0 + 100_000, "at the first good fix");
}

/// Max |north error| of the VPE against the true 3 m/s flight over 22–39 s.
fn dr_north_error(r: &Run, speed: f64) -> f64 {
    vpes(r)
        .iter()
        .filter(|(t, _)| (22.0..39.0).contains(&((*t - T0) as f64 * 1e-6)))
        .map(|(t, e)| (e.pos_ned_m[0] as f64 - speed * (*t - T0) as f64 * 1e-6).abs())
        .fold(0.0, f64::max)
}

#[test]
fn a_consistent_model_velocity_bias_is_learned_while_tracking_and_removed_in_dr() {
    // the model sees the air, the vehicle flies in a 1.2 m/s tail wind: it reports 1.8 of the
    // 3 m/s (and a 0.4 m/s east drift that is not there)
    let speed = 3.0;
    let inputs = straight_flight(60.0, speed, |t| !(20.0..40.0).contains(&t), false);
    let model = || Some(ConstantVelocity::new([1.8, 0.4, 0.0]));
    let corrected = run(EngineConfig::default(), model(), &inputs);
    let e = dr_north_error(&corrected, speed);
    assert!(e < 0.5, "with the bias correction the DR error is {e} m");
    // the bias is the residual: +1.2 north, −0.4 east, frozen through the outage
    let mut at_30s = Engine::new(EngineConfig::default(), model().map(|m| Box::new(m) as _));
    let mut out = Vec::new();
    for (t, i) in inputs.iter().take_while(|(t, _)| *t < T0 + 30_000_000) {
        at_30s.step(*t, i, &mut out);
    }
    assert_eq!(at_30s.nav().mode(), NavMode::DeadReckoning);
    let b = at_30s.nav().velocity_bias_mps();
    assert!(
        (b[0] - 1.2).abs() < 0.05 && (b[1] + 0.4).abs() < 0.05,
        "{b:?}"
    );
    assert!(out.iter().any(|o| matches!(o,
        Output::NamedValue { name, value } if name == "QPN_BIAS" && (value - 1.265).abs() < 0.05)));

    // switched off, the same model drifts by the bias: 1.2 m/s × ~19 s (rotor drag off: in
    // this flight's IMU, which reads no force at a constant velocity, drag would hold it)
    let mut cfg = network_only();
    cfg.nav.bias_window_us = 0;
    let raw = run(cfg, model(), &inputs);
    let e = dr_north_error(&raw, speed);
    assert!(e > 15.0, "without the correction the error is only {e} m");
}

#[test]
fn the_online_calibration_is_frozen_at_the_loss_and_applied_in_dr() {
    // the model of the test above (1.8 of 3 m/s north, 0.4 east that is not there); only the
    // online calibration corrects it (the constant bias is off)
    let speed = 3.0;
    let inputs = straight_flight(60.0, speed, |t| !(20.0..40.0).contains(&t), false);
    let model = || Some(ConstantVelocity::new([1.8, 0.4, 0.0]));
    let mut cfg = EngineConfig::default();
    cfg.nav.bias_window_us = 0;
    cfg.nav.calib.mode = CalibMode::Online;
    let corrected = run(cfg.clone(), model(), &inputs);
    let e = dr_north_error(&corrected, speed);
    assert!(e < 0.5, "with the online calibration the DR error is {e} m");
    let calib_at = |t_s: f64| {
        let mut en = Engine::new(cfg.clone(), model().map(|m| Box::new(m) as _));
        let mut out = Vec::new();
        let until = T0 + (t_s * 1e6) as u64;
        for (t, i) in inputs.iter().take_while(|(t, _)| *t < until) {
            en.step(*t, i, &mut out);
        }
        (en.nav().mode(), en.nav().calibration().unwrap())
    };
    let (m25, c25) = calib_at(25.0);
    let (m35, c35) = calib_at(35.0);
    assert_eq!((m25, m35), (NavMode::DeadReckoning, NavMode::DeadReckoning));
    assert_eq!(c25, c35, "frozen through the outage");
    // one constant velocity cannot tell a scale from a bias: the prior keeps the scale at 1
    assert!((c25.scale() - 1.0).abs() < 0.02, "{c25:?}");
    assert!(
        (c25.bias_ne_mps[0] - 1.2).abs() < 0.05 && (c25.bias_ne_mps[1] + 0.4).abs() < 0.05,
        "{c25:?}"
    );
    // while tracking it follows the flight
    let (m15, c15) = calib_at(15.0);
    assert_eq!(m15, NavMode::Tracking);
    assert!(
        c15.windows > 0 && c15.windows < c25.windows,
        "{c15:?} {c25:?}"
    );
}

fn texts(r: &Run) -> Vec<(u64, String)> {
    r.outputs
        .iter()
        .filter_map(|(t, o)| match o {
            Output::StatusText { text, .. } => Some((*t, text.clone())),
            _ => None,
        })
        .collect()
}

#[test]
fn a_small_offset_is_blended_within_its_bound_a_large_one_switched_at_once() {
    // GNSS lost 10–30 s; healthy again (after the 3 s hold) at about 33 s
    let inputs = straight_flight(60.0, 3.0, |t| !(10.0..30.0).contains(&t), false);
    let first_set1_after = |r: &Run| {
        source_set_commands(r)
            .iter()
            .find(|c| c.1 == 1.0 && c.0 > T0 + 30_000_000)
            .map(|c| (c.0 - T0) as f64 * 1e-6)
    };
    // a model right while tracking (so no bias is learnt) and 0.1 m/s fast in the outage:
    // about 2 m off at the return, blended at 0.5 m/s in ≤ 4 s (after the 3 s hold)
    let drifting = |v: f64| {
        let mut m = ConstantVelocity::new([3.0, 0.0, 0.0]);
        m.change_after = Some((18, [v, 0.0, 0.0]));
        Some(m)
    };
    let small = run(network_only(), drifting(3.1), &inputs);
    let t_small = first_set1_after(&small).expect("set 1 after a blend");
    assert!(
        (34.0..39.0).contains(&t_small),
        "blend ended at {t_small} s"
    );
    assert!(texts(&small).iter().any(|(_, t)| t.contains("blend")));
    // 0.6 m/s fast: about 12 m off: no blend, set 1 at once with a VPE reset
    let large = run(network_only(), drifting(3.6), &inputs);
    let t_large = first_set1_after(&large).expect("set 1 at once");
    assert!(t_large < 33.6, "switched back at {t_large} s");
    assert!(texts(&large).iter().any(|(_, t)| t.contains("switch")));
    let v = vpes(&large);
    let (before, after): (Vec<&(u64, VisionEstimate)>, Vec<_>) = v
        .iter()
        .filter(|(t, _)| (31.0..36.0).contains(&((*t - T0) as f64 * 1e-6)))
        .partition(|(t, _)| *t < T0 + 33_000_000);
    assert!(after.last().unwrap().1.reset_counter != before.first().unwrap().1.reset_counter);
}

#[test]
fn the_blend_follows_the_live_offset_not_the_one_frozen_at_its_start() {
    // with a slow blend (0.1 m/s) the estimate keeps drifting while blending; the VPE must
    // still end on the GNSS position, not on the position the offset was measured from
    let inputs = straight_flight(80.0, 3.0, |t| !(10.0..30.0).contains(&t), false);
    let mut cfg = EngineConfig::default();
    cfg.nav.blend_mps = 0.1;
    let mut model = ConstantVelocity::new([3.0, 0.0, 0.0]);
    model.change_after = Some((18, [3.05, 0.0, 0.0]));
    let r = run(cfg, Some(model), &inputs);
    let sets = source_set_commands(&r);
    let set1 = sets
        .iter()
        .find(|c| c.1 == 1.0 && c.0 > T0 + 30_000_000)
        .expect("set 1 after the blend");
    // the last VPE before the switch is on the true position (3 m/s north), not 1 m+ off
    let last = vpes(&r).into_iter().rfind(|(t, _)| *t <= set1.0).unwrap();
    let truth = 3.0 * (last.0 - T0) as f64 * 1e-6;
    let err = (last.1.pos_ned_m[0] as f64 - truth).abs();
    assert!(err < 0.5, "VPE {err} m off the GNSS position at the switch");
}

#[test]
fn untrusted_dead_reckoning_stops_the_vpe_and_says_so_then_recovers() {
    // the model fails (NaN) on every window from 25 s on: σ grows with the missing time
    // past the (lowered) limit during the 20 s outage
    let inputs = straight_flight(60.0, 3.0, |t| !(20.0..40.0).contains(&t), false);
    let cfg = EngineConfig {
        untrusted_sigma_m: 3.0,
        ..network_only()
    };
    let failing = || {
        let mut m = ConstantVelocity::new([3.0, 0.0, 0.0]);
        m.fail_on = (48..80).collect();
        Some(m)
    };
    let r = run(cfg.clone(), failing(), &inputs);
    let said = texts(&r)
        .into_iter()
        .find(|(_, t)| t.contains("DR untrusted"))
        .expect("a CRITICAL text");
    assert!(said.1.contains("VPE stopped"), "{said:?}");
    let v = vpes(&r);
    let gap: Vec<_> = v
        .iter()
        .filter(|(t, _)| *t > said.0 + 100_000 && *t < T0 + 40_000_000)
        .collect();
    assert!(gap.is_empty(), "{} VPE sent while untrusted", gap.len());
    assert!(
        v.iter().any(|(t, _)| *t > T0 + 45_000_000),
        "VPE again once back on GNSS"
    );
    assert!(r.outputs.iter().any(|(_, o)| matches!(o,
        Output::Heartbeat(s) if *s == quadposnet::engine::types::DaemonState::Critical)));
    // "continue" keeps sending
    let kept = run(
        EngineConfig {
            stop_when_untrusted: false,
            ..cfg
        },
        failing(),
        &inputs,
    );
    assert!(texts(&kept).iter().any(|(_, t)| t.contains("VPE kept")));
    assert!(vpes(&kept)
        .iter()
        .any(|(t, _)| (T0 + 35_000_000..T0 + 40_000_000).contains(t)));
}

#[test]
fn a_model_that_turns_against_the_imu_in_dr_is_rejected_and_judged_untrusted() {
    // a perfect model until about 25 s, then it reports 9 m/s north while the IMU says the
    // vehicle keeps its 3 m/s: the filter rejects those windows and the engine stops trusting
    let inputs = straight_flight(50.0, 3.0, |t| !(20.0..45.0).contains(&t), false);
    let mut model = ConstantVelocity::new([3.0, 0.0, 0.0]);
    model.change_after = Some((50, [9.0, 0.0, 0.0]));
    let r = run(EngineConfig::default(), Some(model), &inputs);
    let said = texts(&r)
        .into_iter()
        .find(|(_, t)| t.contains("DR untrusted"))
        .expect("judged untrusted");
    assert!(said.1.contains("model vs IMU"), "{said:?}");
    // until then the estimate kept to the IMU: at most a window or two of the wrong speed
    let worst = vpes(&r)
        .iter()
        .filter(|(t, _)| *t < said.0 && *t > T0 + 20_000_000)
        .map(|(t, e)| (e.pos_ned_m[0] as f64 - 3.0 * (*t - T0) as f64 * 1e-6).abs())
        .fold(0.0, f64::max);
    assert!(worst < 3.0, "the VPE was {worst} m off before it stopped");
}

/// A GNSS glitch: the receiver keeps a good 3D fix but its position jumps 25 m east for 20 s,
/// while the EKF (LOCAL_POSITION_NED here) does not follow it. The daemon must see the jump
/// against its own estimate within two fixes, dead-reckon through it (not blend towards the
/// glitched fixes), and come back once the fixes agree again. ArduCopter SITL, for comparison,
/// took a 25 m `SIM_GPS_GLITCH` in within about a second.
#[test]
fn a_gnss_jump_is_a_loss_until_the_fixes_agree_again() {
    use quadposnet::engine::gnss::LossReason;
    let (glitch_from_us, glitch_to_us) = (T0 + 15_000_000, T0 + 35_000_000);
    let east_deg = (25.0f64 / (6_378_137.0 * (-35.363261f64).to_radians().cos())).to_degrees();
    let mut inputs = straight_flight(48.0, 2.0, |_| true, true);
    for (t, i) in inputs.iter_mut() {
        if let Input::Gnss(f) = i {
            if (glitch_from_us..glitch_to_us).contains(t) {
                f.lon_deg += east_deg;
            }
        }
    }
    let r = run(
        EngineConfig::default(),
        Some(ConstantVelocity::new([2.0, 0.0, 0.0])),
        &inputs,
    );
    let sets = source_set_commands(&r);
    assert!(
        sets.first().is_some_and(
            |(t, s)| *s == 2.0 && (glitch_from_us..glitch_from_us + 600_000).contains(t)
        ),
        "set 2 within two fixes of the jump: {sets:?}"
    );
    use quadposnet::engine::event::Event;
    let lost_reason = r.outputs.iter().find_map(|(_, o)| match o {
        Output::Event(Event::GnssChanged {
            to: GnssState::Lost,
            reason,
            ..
        }) => Some(*reason),
        _ => None,
    });
    assert_eq!(lost_reason, Some(Some(LossReason::Jump)));
    // through the glitch the VPE stays on the vehicle (north at 2 m/s, east 0), never east
    let v = vpes(&r);
    for (t, e) in v
        .iter()
        .filter(|(t, _)| (glitch_from_us..glitch_to_us).contains(t))
    {
        let truth_n = 2.0 * (*t - T0) as f64 * 1e-6;
        assert!(
            (e.pos_ned_m[0] as f64 - truth_n).abs() < 2.0 && (e.pos_ned_m[1] as f64).abs() < 2.0,
            "VPE {:?} at {} s",
            e.pos_ned_m,
            (*t - T0) as f64 * 1e-6
        );
    }
    // back on GNSS after the glitch (set 1 again) and tracking at the end
    assert!(
        sets.iter().any(|(t, s)| *s == 1.0 && *t > glitch_to_us),
        "back on set 1 after the glitch: {sets:?}"
    );
    assert_eq!(r.engine.nav().mode(), NavMode::Tracking);
}

/// A switch back to GPS that the EKF does not take at once (seen on ArduCopter 4.5.5 SITL after
/// a reboot without GNSS: its EKF sets an origin, and takes GPS, only about 10 s after the fix
/// returns): failed once, said once, tried again every 5 s until confirmed.
#[test]
fn a_failed_switch_back_to_gps_is_retried_until_confirmed() {
    let mut inputs = straight_flight(50.0, 2.0, |t| !(10.0..20.0).contains(&t), true);
    // nothing fused (the test ratio frozen) for 10 s after the fix returns
    for (t, i) in inputs.iter_mut() {
        if let Input::EkfStatus(e) = i {
            if (T0 + 20_000_000..T0 + 36_000_000).contains(t) {
                e.pos_horiz_variance = 0.5;
            }
        }
    }
    let r = run(
        EngineConfig::default(),
        Some(ConstantVelocity::new([2.0, 0.0, 0.0])),
        &inputs,
    );
    let t = texts(&r);
    let fails = t.iter().filter(|(_, s)| s.contains("not on set 1")).count();
    assert_eq!(fails, 1, "said once: {t:?}");
    let confirmed = t
        .iter()
        .find(|(t, s)| s.contains("EKF on GPS") && *t > T0 + 20_000_000)
        .map(|(t, _)| (*t - T0) as f64 * 1e-6);
    assert!(
        confirmed.is_some_and(|c| c > 36.0 && c < 44.0),
        "confirmed by a retry once the EKF fuses GPS: {confirmed:?} {t:?}"
    );
    let set1 = source_set_commands(&r)
        .iter()
        .filter(|(_, s)| *s == 1.0)
        .count();
    assert!(
        set1 >= 5,
        "first attempt (up to 4 sends) and retries: {set1}"
    );
}

/// On the ground, disarmed, the EKF's "GPS glitch" flag is not a GNSS loss: after landing in
/// wind ArduCopter SITL switched EKF lanes, reset yaw and raised it every few seconds, and dead
/// reckoning there (a model on a landed airframe) fed a loop of switches. A real loss of the fix
/// still counts (the reboot case: the ground is where an autopilot reboots).
#[test]
fn disarmed_the_ekf_glitch_flag_is_not_a_loss_but_a_lost_fix_is() {
    let inputs = |fix_lost: bool| {
        let mut v = straight_flight(30.0, 0.0, |t| !(fix_lost && t >= 15.0), true);
        for (t, i) in v.iter_mut() {
            match i {
                Input::Heartbeat(h) => h.base_mode = 1, // disarmed
                Input::EkfStatus(e) if *t >= T0 + 15_000_000 && !fix_lost => e.flags |= 0x8000,
                _ => {}
            }
        }
        v
    };
    let flags_only = run(
        EngineConfig::default(),
        Some(ConstantVelocity::new([0.0; 3])),
        &inputs(false),
    );
    assert!(
        source_set_commands(&flags_only).is_empty(),
        "{:?}",
        texts(&flags_only)
    );
    let lost = run(
        EngineConfig::default(),
        Some(ConstantVelocity::new([0.0; 3])),
        &inputs(true),
    );
    assert!(source_set_commands(&lost).iter().any(|(_, s)| *s == 2.0));
}

/// Landed but still armed (ArduCopter disarms a few seconds after LAND touches down), the
/// EKF's "GPS glitch" flag is not a loss either: the daemon knows the ground from the EKF height
/// it stood at while disarmed, and an EKF height swinging up to 1.8 m on the ground is not a
/// take-off. The same flag in flight is one (the control). Seen in SITL after the closed-loop
/// harness's LAND: "GNSS lost (EkfGlitch), DR on", then "GNSS back, ofs 5.3m switch" on the
/// ground.
#[test]
fn landed_and_still_armed_the_ekf_glitch_flag_is_not_a_loss() {
    // disarmed on the ground until 5 s, armed, up to 10 m by 10 s, back down by 20 s; the flag
    // from `flag_from_s`
    let inputs = |flag_from_s: f64| {
        let mut v = straight_flight(40.0, 0.0, |_| true, true);
        for (t, i) in v.iter_mut() {
            let ts = t.saturating_sub(T0) as f64 * 1e-6;
            match i {
                Input::Heartbeat(h) if ts < 5.0 => h.base_mode = 1,
                Input::LocalPosition(p) => {
                    p.pos_ned_m[2] = match ts {
                        s if s < 5.0 => 0.0,
                        s if s < 10.0 => -2.0 * (s - 5.0),
                        s if s < 15.0 => -10.0,
                        s if s < 20.0 => -10.0 + 2.0 * (s - 15.0),
                        // on the ground the EKF height swings (SITL after LAND: −1.1 … +5.9 m)
                        // and jumps 3 m for a second at its lane switches
                        s if (s as u64).is_multiple_of(7) => -3.2,
                        s if !(s as u64).is_multiple_of(4) => -1.8,
                        _ => 0.05,
                    }
                }
                Input::EkfStatus(e) if ts >= flag_from_s => e.flags |= 0x8000,
                _ => {}
            }
        }
        v
    };
    let model = || Some(ConstantVelocity::new([0.0; 3]));
    let landed = run(EngineConfig::default(), model(), &inputs(25.0));
    assert!(
        source_set_commands(&landed).iter().all(|(_, s)| *s != 2.0),
        "{:?}",
        texts(&landed)
    );
    let flying = run(EngineConfig::default(), model(), &inputs(11.0));
    assert!(
        source_set_commands(&flying).iter().any(|(_, s)| *s == 2.0),
        "{:?}",
        texts(&flying)
    );
}

/// #14 item 5: an accelerometer pinned at ±32 g during dead reckoning (the case that drove the
/// VPE to about 110 m/s with σ 0.44 m) makes the estimate untrusted within a second: said, and
/// the VPE stops (the default), instead of feeding the EKF absurd motion.
#[test]
fn a_saturated_imu_during_dead_reckoning_is_untrusted_and_the_vpe_stops() {
    let lost_s = 8.0;
    let clip_from_s = 12.0;
    let mut inputs = straight_flight(30.0, 2.0, |t| t < lost_s, false);
    let t_clip = T0 + (clip_from_s * 1e6) as u64;
    for (t, input) in inputs.iter_mut() {
        if let Input::Imu(s) = input {
            if *t >= t_clip {
                let sign = if (*t / 5_000) % 2 == 0 { 1.0 } else { -1.0 };
                s.acc_frd_mps2 = [sign * 32.0 * 9.80665, -sign * 32.0 * 9.80665, -9.8];
            }
        }
    }
    let r = run(
        EngineConfig::default(),
        Some(ConstantVelocity::new([2.0, 0.0, 0.0])),
        &inputs,
    );
    let said = r.outputs.iter().find_map(|(t, o)| match o {
        Output::StatusText { text, .. } if text.contains("IMU clipping") => Some(*t),
        _ => None,
    });
    let said = said.expect("the clipping is said");
    eprintln!(
        "clipping said {:.2} s after it began",
        (said - t_clip) as f64 * 1e-6
    );
    assert!(
        said >= t_clip && said - t_clip < 1_000_000,
        "said {} s after the clipping began",
        (said - t_clip) as f64 * 1e-6
    );
    let vpe_after = r
        .outputs
        .iter()
        .filter(|(t, o)| *t > said && matches!(o, Output::Vision(_)))
        .count();
    assert_eq!(vpe_after, 0, "VPE kept flowing after the untrusted verdict");
    assert!(r.engine.untrusted());
}

/// The VPE's per-axis horizontal σ at the last VPE before `t_us`.
fn sigma_before(r: &Run, t_us: u64) -> f64 {
    vpes(r)
        .iter()
        .rev()
        .find(|(t, _)| *t < t_us)
        .map(|(_, v)| f64::from(v.covariance[0]).sqrt())
        .expect("a VPE")
}

#[test]
fn the_velocity_bias_term_grows_sigma_linearly_with_the_outage() {
    // 30 s outage from 20 s on; σ near its end with and without the velocity-bias term
    let inputs = straight_flight(60.0, 3.0, |t| !(20.0..50.0).contains(&t), false);
    let with = |vb: f64| {
        let mut cfg = EngineConfig::default();
        cfg.nav.error.velocity_bias_mps = vb;
        let r = run(cfg, Some(ConstantVelocity::new([3.0, 0.0, 0.0])), &inputs);
        (
            sigma_before(&r, T0 + 35_000_000),
            sigma_before(&r, T0 + 49_000_000),
        )
    };
    let (a0, b0) = with(0.0);
    let (a1, b1) = with(0.12);
    // the term alone: 0.12 m/s × ~15 s and × ~29 s of dead reckoning, in quadrature
    let term = |s_with: f64, s_without: f64| (s_with.powi(2) - s_without.powi(2)).sqrt();
    assert!((term(a1, a0) - 0.12 * 15.0).abs() < 0.4, "{a0} {a1}");
    assert!((term(b1, b0) - 0.12 * 29.0).abs() < 0.5, "{b0} {b1}");
    assert!(b1 > a1 && b0 < 0.12 * 29.0, "{a0} {b0} {a1} {b1}");
}

#[test]
fn windows_unlike_the_training_inputs_widen_sigma_and_are_said_once_per_run() {
    use quadposnet::engine::ood::InputStats;
    // two outages; the flight's IMU reads level hover (acc z −9.81, nothing else)
    let inputs = straight_flight(
        80.0,
        3.0,
        |t| !(20.0..35.0).contains(&t) && !(50.0..65.0).contains(&t),
        false,
    );
    let with = |stats: Option<InputStats>| {
        let mut m = ConstantVelocity::new([3.0, 0.0, 0.0]);
        m.input_stats = stats;
        run(EngineConfig::default(), Some(m), &inputs)
    };
    // trained on a vehicle that always leant forward (acc x mean −3, σ 0.5): hover is 6 σ off
    let leaning = InputStats {
        mean: [-3.0, 0.0, -9.8, 0.0, 0.0, 0.0],
        std: [0.5, 0.5, 0.5, 0.1, 0.1, 0.1],
    };
    let like = InputStats {
        mean: [0.0, 0.0, -9.8, 0.0, 0.0, 0.0],
        ..leaning
    };
    let unknown = with(None);
    let unlike = with(Some(leaning));
    let alike = with(Some(like));
    let said: Vec<_> = texts(&unlike)
        .into_iter()
        .filter(|(_, t)| t.contains("IMU off training"))
        .collect();
    assert_eq!(said.len(), 2, "once per dead-reckoning run: {said:?}");
    assert!(said[0].1.contains("acc_x mean 6.0sd"), "{said:?}");
    assert!(said[0].1.len() <= 50, "fits a STATUSTEXT: {:?}", said[0].1);
    let events = unlike
        .outputs
        .iter()
        .filter(|(_, o)| {
            matches!(
                o,
                Output::Event(quadposnet::engine::event::Event::InputsOutOfRange { .. })
            )
        })
        .count();
    assert_eq!(events, 2);
    assert!(texts(&alike).iter().all(|(_, t)| !t.contains("IMU off")));
    assert!(texts(&unknown).iter().all(|(_, t)| !t.contains("IMU off")));
    // every unlike window adds 1 m/s × its 0.5 s step, two a second: σ grows by ~14 m over
    // the ~14 s of dead reckoning, linearly
    let t = T0 + 34_000_000;
    let (s_unknown, s_alike, s_unlike) = (
        sigma_before(&unknown, t),
        sigma_before(&alike, t),
        sigma_before(&unlike, t),
    );
    assert_eq!(s_unknown, s_alike);
    let added = (s_unlike.powi(2) - s_alike.powi(2)).sqrt();
    assert!((12.0..15.0).contains(&added), "{s_alike} → {s_unlike}");
    // counted while tracking too, without widening anything
    let n = unlike.engine.nav().stats().ood_windows;
    assert!(n > 100, "{n}");
    assert_eq!(alike.engine.nav().stats().ood_windows, 0);
}
