//! The engine's lifecycle and the navigator as `(state, event) → state` tables, with invariants
//! checked after every single step (#13 item 4): what must hold whatever the inputs did.
//!
//! The engine table walks a scripted flight (GNSS good, lost, back; recovery blend, immediate
//! and hold) and names the state expected at each checkpoint; the navigator table drives
//! [`Navigator`] directly through every transition its API allows, including the ones that
//! must be refused.

use crate::common::{gps_at, local_position, straight_flight, ConstantVelocity};
use quadposnet::engine::gnss::GnssState;
use quadposnet::engine::nav::{NavConfig, NavMode, Navigator};
use quadposnet::engine::types::{
    CommandIn, DaemonState, GnssFix, Input, Output, ParamIn, ParamRequest,
};
use quadposnet::engine::{Engine, EngineConfig, RecoveryPolicy};

const T0: u64 = 1_700_000_000_000_000;

fn at(s: f64) -> u64 {
    T0 + (s * 1e6) as u64
}

/// What must hold after every step, whatever the state.
fn invariants(e: &Engine, step_out: &[Output], t_us: u64, vpe_seen_in_tracking: &mut u64) {
    let st = e.status();
    let nav = e.nav().mode();
    // the status agrees with the navigator and never reports nonsense
    assert_eq!(st.nav, nav, "at {t_us}");
    assert!(
        st.sigma_h_m.is_finite() && st.sigma_h_m >= 0.0,
        "σ {}",
        st.sigma_h_m
    );
    assert!(st.dr_time_s >= 0.0);
    if nav == NavMode::Tracking {
        assert_eq!(st.dr_time_s, 0.0, "dead-reckoning time while tracking");
    }
    // dead reckoning or blending means the daemon says it is active (or critical)
    if nav != NavMode::Tracking {
        assert!(
            matches!(st.state, DaemonState::Active | DaemonState::Critical),
            "{nav:?} announced as {:?}",
            st.state
        );
    }
    for o in step_out {
        match o {
            Output::Vision(v) => {
                assert!(
                    v.pos_ned_m.iter().all(|x| x.is_finite())
                        && v.covariance.iter().all(|x| x.is_finite()),
                    "non-finite VPE {v:?}"
                );
                if nav == NavMode::Tracking {
                    *vpe_seen_in_tracking += 1;
                }
            }
            // a switch to ExtNav (set 2) is only ever asked for away from GNSS
            Output::Command(c) if c.command == 42007 && c.params[0] == 2.0 => {
                assert_ne!(nav, NavMode::Tracking, "set 2 asked for while tracking");
            }
            Output::StatusText { text, .. } => assert!(text.len() <= 50, "{text}"),
            Output::NamedValue { name, value } => {
                assert!(name.len() <= 10 && value.is_finite(), "{name} = {value}")
            }
            _ => {}
        }
    }
}

/// Run `inputs` through an engine, checking the invariants after every step and the expected
/// `(GnssState, NavMode)` at each checkpoint time.
fn walk(cfg: EngineConfig, mut inputs: Vec<(u64, Input)>, table: &[(f64, GnssState, NavMode)]) {
    inputs.sort_by_key(|(t, _)| *t);
    let mut e = Engine::new(cfg, Some(Box::new(ConstantVelocity::new([3.0, 0.0, 0.0]))));
    let mut out = Vec::new();
    let mut checks = table.iter().peekable();
    let mut vpe_tracking = 0;
    for (t, i) in &inputs {
        while let Some((ts, gnss, nav)) = checks.peek() {
            if at(*ts) > *t {
                break;
            }
            assert_eq!(
                (e.gnss().state(), e.nav().mode()),
                (*gnss, *nav),
                "at {ts} s"
            );
            checks.next();
        }
        out.clear();
        e.step(*t, i, &mut out);
        invariants(&e, &out, *t, &mut vpe_tracking);
    }
    assert!(
        checks.next().is_none(),
        "the flight ended before every checkpoint"
    );
    assert!(
        vpe_tracking > 0,
        "the VPE is streamed while tracking (ArduPilot)"
    );
}

fn loss_10_to_30() -> Vec<(u64, Input)> {
    straight_flight(60.0, 3.0, |t| !(10.0..30.0).contains(&t), false)
}

#[test]
fn lifecycle_with_a_blend_back() {
    use GnssState::*;
    use NavMode::*;
    walk(
        EngineConfig::default(),
        loss_10_to_30(),
        &[
            (5.0, Healthy, Tracking),
            (12.0, Lost, DeadReckoning),
            (29.0, Lost, DeadReckoning),
            (31.0, Recovering, DeadReckoning),
            (59.0, Healthy, Tracking),
        ],
    );
}

#[test]
fn lifecycle_with_an_immediate_switch_back() {
    use GnssState::*;
    use NavMode::*;
    let cfg = EngineConfig {
        recovery: RecoveryPolicy::Immediate,
        ..EngineConfig::default()
    };
    walk(
        cfg,
        loss_10_to_30(),
        &[
            (5.0, Healthy, Tracking),
            (12.0, Lost, DeadReckoning),
            (40.0, Healthy, Tracking),
        ],
    );
}

#[test]
fn lifecycle_holding_for_the_operator_then_approved_by_command_or_parameter() {
    use GnssState::*;
    use NavMode::*;
    let cfg = EngineConfig {
        recovery: RecoveryPolicy::Hold,
        ..EngineConfig::default()
    };
    // held: still dead reckoning long after GNSS is healthy again
    walk(
        cfg.clone(),
        loss_10_to_30(),
        &[
            (12.0, Lost, DeadReckoning),
            (40.0, Healthy, DeadReckoning),
            (59.0, Healthy, DeadReckoning),
        ],
    );
    // approved at 40 s by 31012 (now), or by QPN_RECOVERY = 1 (immediate)
    let approve = Input::Command(CommandIn {
        from_system: 255,
        from_component: 190,
        command: 31012,
        params: [0.0; 7],
        signed: false,
    });
    let param = Input::Param(ParamIn {
        from_system: 255,
        from_component: 190,
        request: ParamRequest::Set {
            name: "QPN_RECOVERY".into(),
            value: 1.0,
        },
        signed: false,
    });
    for word in [approve, param] {
        let mut inputs = loss_10_to_30();
        inputs.push((at(40.0), word));
        walk(
            cfg.clone(),
            inputs,
            &[
                (39.0, Healthy, DeadReckoning),
                (41.0, Healthy, Tracking),
                (59.0, Healthy, Tracking),
            ],
        );
    }
}

fn fix(lat_deg: f64) -> GnssFix {
    match gps_at(lat_deg, 149.165230) {
        Input::Gnss(f) => f,
        _ => unreachable!(),
    }
}

#[test]
fn navigator_transitions_allowed_and_refused() {
    let mut n = Navigator::new(
        NavConfig::default(),
        Some(Box::new(ConstantVelocity::new([0.0; 3]))),
    );
    let lat0 = -35.363261;
    let mut t = at(0.0);
    // an EKF position to anchor at
    let feed = |n: &mut Navigator, t: u64| {
        if let Input::LocalPosition(p) =
            local_position(5_000_000 + (t - T0), [0.0, 0.0, -10.0], [0.0; 3])
        {
            n.on_local_position(t, &p);
        }
    };
    for _ in 0..20 {
        feed(&mut n, t);
        t += 50_000;
    }
    type Step = (&'static str, NavMode, NavMode);
    let mut table: Vec<Step> = Vec::new();
    let mut check = |n: &Navigator, what: &'static str, before: NavMode, t: u64| {
        let after = n.mode();
        table.push((what, before, after));
        // invariants after every transition
        assert!(n.sigma_h_m(t).is_finite(), "{what}: σ");
        if after == NavMode::Tracking {
            assert_eq!(
                n.blend_offset_m(),
                0.0,
                "{what}: a blend offset while tracking"
            );
        }
    };
    // Tracking --finish_recovery / advance_blend--> Tracking (nothing to finish)
    let b = n.mode();
    n.finish_recovery();
    check(&n, "finish_recovery while tracking", b, t);
    // Tracking --start_dead_reckoning--> DeadReckoning
    let b = n.mode();
    assert!(n.start_dead_reckoning(t, Some((t, fix(lat0)))));
    check(&n, "start_dead_reckoning", b, t);
    // DeadReckoning --start_dead_reckoning--> DeadReckoning (already: refused)
    t += 1_000_000;
    let b = n.mode();
    assert!(!n.start_dead_reckoning(t, Some((t, fix(lat0)))));
    check(&n, "start_dead_reckoning again", b, t);
    // DeadReckoning --start_recovery (small offset, blend)--> Blending
    t += 1_000_000;
    let b = n.mode();
    let ofs = n.start_recovery(t, &fix(lat0 + (2.0 / 6_378_137.0f64).to_degrees()), false);
    assert!(ofs.is_some_and(|o| (o - 2.0).abs() < 0.5), "offset {ofs:?}");
    check(&n, "start_recovery (blend)", b, t);
    // Blending --resume_dead_reckoning (GNSS lost again)--> DeadReckoning
    let b = n.mode();
    n.resume_dead_reckoning();
    check(&n, "resume_dead_reckoning", b, t);
    // DeadReckoning --start_recovery (immediate)--> Tracking after finish
    t += 1_000_000;
    let b = n.mode();
    n.start_recovery(t, &fix(lat0), true);
    check(&n, "start_recovery (immediate)", b, t);
    let b = n.mode();
    n.finish_recovery();
    check(&n, "finish_recovery", b, t);
    // and a blend that runs to its end
    t += 1_000_000;
    assert!(n.start_dead_reckoning(t, Some((t, fix(lat0)))));
    n.start_recovery(t, &fix(lat0 + (1.0 / 6_378_137.0f64).to_degrees()), false);
    let b = n.mode();
    let mut done = false;
    for _ in 0..200 {
        if n.advance_blend(0.1, None) {
            done = true;
            break;
        }
    }
    assert!(done, "the blend never ended");
    n.finish_recovery();
    check(&n, "blend to its end, finish_recovery", b, t);

    use NavMode::*;
    let want: Vec<Step> = vec![
        ("finish_recovery while tracking", Tracking, Tracking),
        ("start_dead_reckoning", Tracking, DeadReckoning),
        ("start_dead_reckoning again", DeadReckoning, DeadReckoning),
        ("start_recovery (blend)", DeadReckoning, Blending),
        ("resume_dead_reckoning", Blending, DeadReckoning),
        ("start_recovery (immediate)", DeadReckoning, Tracking),
        ("finish_recovery", Tracking, Tracking),
        ("blend to its end, finish_recovery", Blending, Tracking),
    ];
    assert_eq!(table, want);
}
