//! Unit tests of `trajectory`.

use super::*;
use proptest::prelude::*;

#[test]
fn presets_fit_the_default_envelope() {
    for name in ["d4", "d5", "outdoor-horizontal", "outdoor-vertical"] {
        let p = TrajectoryParams::preset(name).unwrap();
        let t = Trajectory::plan(p, Envelope::default(), [0.0, 0.0, -10.0])
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(t.duration_s() > 0.0);
    }
}

#[test]
fn vertical_sine_has_the_asked_amplitude_and_period() {
    let p = TrajectoryParams {
        legs: 1,
        ..TrajectoryParams::preset_outdoor_vertical()
    };
    let t = Trajectory::plan(p, Envelope::default(), [0.0, 0.0, -10.0]).unwrap();
    let pts: Vec<PathPoint> = (0..=((t.duration_s() / 0.01) as usize))
        .map(|k| t.at(k as f64 * 0.01))
        .collect();
    let max_up = pts
        .iter()
        .map(|p| -10.0 - p.pos_ned_m[2])
        .fold(f64::MIN, f64::max);
    assert!((max_up - 1.0).abs() < 1e-3, "{max_up}");
    // altitude is A·sin(2πx/P) of the along-track position x (north here)
    for pp in &pts {
        let x = pp.pos_ned_m[0];
        let want = (2.0 * PI * x / 8.0).sin();
        assert!((-10.0 - pp.pos_ned_m[2] - want).abs() < 1e-9);
    }
    let end = t.at(t.duration_s());
    assert!((end.pos_ned_m[0] - 48.0).abs() < 1e-6);
    assert!(norm(end.vel_ned_mps) < 1e-9, "stops at the end");
}

#[test]
fn derivatives_are_consistent() {
    let p = TrajectoryParams::preset_outdoor_horizontal();
    let t = Trajectory::plan(p, Envelope::default(), [0.0; 3]).unwrap();
    let h = 1e-4;
    for k in 1..200 {
        let s = k as f64 * t.duration_s() / 200.0;
        let (a, b) = (t.at(s - h), t.at(s + h));
        let c = t.at(s);
        for i in 0..3 {
            let vd = (b.pos_ned_m[i] - a.pos_ned_m[i]) / (2.0 * h);
            assert!((vd - c.vel_ned_mps[i]).abs() < 1e-4, "vel at {s}");
            let ad = (b.vel_ned_mps[i] - a.vel_ned_mps[i]) / (2.0 * h);
            assert!((ad - c.acc_ned_mps2[i]).abs() < 1e-3, "acc at {s}");
        }
    }
}

#[test]
fn return_legs_keep_the_heading_and_retrace_the_path() {
    let p = TrajectoryParams {
        heading_rad: 1.0,
        ..TrajectoryParams::preset_outdoor_horizontal()
    };
    let t = Trajectory::plan(p, Envelope::default(), [5.0, -3.0, -20.0]).unwrap();
    let sp = t.setpoint_at(t.duration_s() * 0.75);
    assert_eq!(sp.yaw_rad, 1.0);
    assert_eq!(sp.type_mask, 2048);
    // back at the start at the end of an even number of legs
    let end = t.at(t.duration_s());
    assert!((end.pos_ned_m[0] - 5.0).abs() < 1e-6 && (end.pos_ned_m[1] + 3.0).abs() < 1e-6);
}

#[test]
fn refusals_name_the_problem() {
    let too_wide = TrajectoryParams {
        amplitude_m: 70.0,
        ..TrajectoryParams::preset_outdoor_horizontal()
    };
    assert!(matches!(
        Trajectory::plan(too_wide, Envelope::default(), [0.0; 3]),
        Err(EnvelopeViolation::BadParameter("amplitude_m", _))
    ));
    let too_fast = TrajectoryParams {
        speed_mps: 8.0,
        ..TrajectoryParams::preset_outdoor_horizontal()
    };
    assert!(matches!(
        Trajectory::plan(too_fast, Envelope::default(), [0.0; 3]),
        Err(EnvelopeViolation::TooFast { .. } | EnvelopeViolation::TooMuchAccel { .. })
    ));
    let too_high = TrajectoryParams {
        amplitude_m: 6.0,
        ..TrajectoryParams::preset_outdoor_vertical()
    };
    assert!(Trajectory::plan(too_high, Envelope::default(), [0.0; 3]).is_err());
}

#[test]
fn track_nose_holds_and_turns_between_legs_and_flies_every_leg_nose_first() {
    let fixed = TrajectoryParams {
        heading_rad: 0.5,
        legs: 3,
        ..TrajectoryParams::preset_outdoor_horizontal()
    };
    let track = TrajectoryParams {
        turn_s: 5.0,
        ..fixed
    };
    let tf = Trajectory::plan(fixed, Envelope::default(), [0.0; 3]).unwrap();
    let tt = Trajectory::plan(track, Envelope::default(), [0.0; 3]).unwrap();
    assert!((tt.duration_s() - tf.duration_s() - 10.0).abs() < 1e-9);
    let leg_s = tf.duration_s() / 3.0;
    // fixed nose: the same yaw everywhere
    assert_eq!(tf.setpoint_at(leg_s * 1.5).yaw_rad, 0.5);
    // track nose: leg 0 forward, hold at its end turning to leg 1's heading, leg 1 reversed
    let yaw1 = (0.5 + PI) as f32;
    assert_eq!(tt.setpoint_at(leg_s * 0.5).yaw_rad, 0.5);
    let hold = tt.at(leg_s + 2.5);
    assert_eq!(hold.vel_ned_mps, [0.0; 3]);
    assert!((hold.pos_ned_m[0] - tf.at(leg_s).pos_ned_m[0]).abs() < 1e-9);
    assert!((tt.setpoint_at(leg_s + 2.5).yaw_rad - yaw1).abs() < 1e-6);
    assert!((tt.setpoint_at(leg_s + 5.0 + leg_s * 0.5).yaw_rad - yaw1).abs() < 1e-6);
    // the same path, shifted by the turns: leg 1 of `track` = leg 1 of `fixed`
    let (a, b) = (tt.at(leg_s + 5.0 + 7.0), tf.at(leg_s + 7.0));
    assert!((0..3).all(|i| (a.pos_ned_m[i] - b.pos_ned_m[i]).abs() < 1e-9));
    // velocity along the nose is positive on every leg (nose first)
    for leg in 0..3 {
        let t = leg as f64 * (leg_s + 5.0) + leg_s * 0.5;
        let (v, yaw) = (tt.at(t).vel_ned_mps, tt.yaw_at(t));
        assert!(v[0] * yaw.cos() + v[1] * yaw.sin() > 1.0, "leg {leg}");
    }
}

#[test]
fn random_plans_are_often_accepted_so_the_property_is_not_vacuous() {
    let mut x: u64 = 7;
    let mut rnd = |lo: f64, hi: f64| {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        lo + (hi - lo) * ((x >> 11) as f64 / (1u64 << 53) as f64)
    };
    let mut accepted = 0;
    for _ in 0..200 {
        let params = TrajectoryParams {
            shape: Shape::Horizontal,
            amplitude_m: rnd(0.0, 4.0),
            peak_to_peak_m: rnd(0.3, 20.0),
            speed_mps: rnd(0.1, 6.0),
            heading_rad: rnd(-4.0, 4.0),
            leg_m: rnd(0.5, 120.0),
            legs: 2,
            turn_s: 0.0,
        };
        if Trajectory::plan(params, Envelope::default(), [0.0; 3]).is_ok() {
            accepted += 1;
        }
    }
    assert!(accepted >= 40, "only {accepted}/200 accepted");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    #[test]
    fn every_setpoint_of_an_accepted_plan_is_inside(
        vertical in any::<bool>(),
        amplitude_m in 0.0f64..4.0,
        peak_to_peak_m in 0.3f64..20.0,
        speed_mps in 0.1f64..6.0,
        heading_rad in -4.0f64..4.0,
        leg_m in 0.5f64..120.0,
        legs in 1u32..4,
        turn_s in prop_oneof![Just(0.0f64), 0.5f64..8.0],
        half_box_m in 5.0f64..100.0,
        max_accel_mps2 in 0.5f64..5.0,
        max_jerk_mps3 in 1.0f64..20.0,
        t_frac in 0.0f64..1.0,
    ) {
        let params = TrajectoryParams {
            shape: if vertical { Shape::Vertical } else { Shape::Horizontal },
            amplitude_m, peak_to_peak_m, speed_mps, heading_rad, leg_m, legs, turn_s,
        };
        let env = Envelope { half_box_m, max_accel_mps2, max_jerk_mps3, ..Envelope::default() };
        if let Ok(t) = Trajectory::plan(params, env, [1.0, 2.0, -15.0]) {
            // any instant, not only the pre-flight samples
            let s = t_frac * t.duration_s();
            let pp = t.at(s);
            // the pre-flight check samples every 10 ms; between samples allow 1 %
            let loose = Envelope {
                half_box_m: env.half_box_m * 1.01,
                min_rel_alt_m: env.min_rel_alt_m * 1.01,
                max_rel_alt_m: env.max_rel_alt_m * 1.01,
                max_speed_mps: env.max_speed_mps * 1.01,
                max_accel_mps2: env.max_accel_mps2 * 1.01,
                max_jerk_mps3: env.max_jerk_mps3 * 1.01,
            };
            let check = Trajectory { envelope: loose, ..t.clone() };
            prop_assert!(check.check_point(s, &pp).is_ok(), "{:?}", check.check_point(s, &pp));
            let sp = t.setpoint_at(s);
            prop_assert!(sp.pos_ned_m.iter().chain(&sp.vel_ned_mps).chain(&sp.acc_ned_mps2).all(|v| v.is_finite()));
        }
    }
}
