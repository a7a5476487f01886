//! Unit tests of `dr_filter`.

use super::*;

#[test]
fn level_hover_has_no_horizontal_acceleration_and_tilt_gives_g_tan() {
    let a = horizontal_accel_ne([0.0, 0.0, -9.81], 0.0, 0.0, 1.0);
    assert!(a[0].abs() < 1e-12 && a[1].abs() < 1e-12);
    // nose down 10° while holding height: thrust tilts forward, accelerates north (yaw 0)
    let th = 10f64.to_radians();
    let f = [0.0, 0.0, -9.81 / th.cos()];
    let a = horizontal_accel_ne(f, 0.0, -th, 0.0);
    assert!((a[0] - 9.81 * th.tan()).abs() < 1e-9, "{a:?}");
    assert!(a[1].abs() < 1e-9);
    // the same at yaw 90°: east
    let a = horizontal_accel_ne(f, 0.0, -th, std::f64::consts::FRAC_PI_2);
    assert!(
        (a[1] - 9.81 * th.tan()).abs() < 1e-9 && a[0].abs() < 1e-9,
        "{a:?}"
    );
}

fn run(
    f: &mut DrFilter,
    from_us: u64,
    to_us: u64,
    acc: impl Fn(f64) -> [f64; 2],
    mut each: impl FnMut(&mut DrFilter, u64),
) {
    let mut t = from_us;
    while t < to_us {
        t += 5_000;
        f.propagate(t, acc(t as f64 * 1e-6));
        each(f, t);
    }
}

#[test]
fn learns_the_acceleration_bias_from_the_ekf_then_coasts_straight() {
    // true motion: constant 2 m/s north; the IMU-derived acceleration has a 0.3 m/s² bias
    let mut f = DrFilter::new(FilterConfig::default());
    f.ekf_update(0, [0.0, 0.0], [2.0, 0.0]);
    run(
        &mut f,
        0,
        30_000_000,
        |_| [0.3, 0.0],
        |f, t| {
            if t % 100_000 == 0 {
                let s = t as f64 * 1e-6;
                f.ekf_update(t, [2.0 * s, 0.0], [2.0, 0.0]);
            }
        },
    );
    let b = f.bias_ne_mps2().unwrap();
    assert!((b[0] - 0.3).abs() < 0.05, "bias {b:?}");
    // 10 s without any measurement: the bias is removed, so it stays close to truth
    run(&mut f, 30_000_000, 40_000_000, |_| [0.3, 0.0], |_, _| {});
    let p = f.position_ne_m(40_000_000).unwrap();
    assert!((p[0] - 80.0).abs() < 2.0, "north {p:?}");
    assert!(
        f.position_sigma_m().unwrap() > 0.5,
        "σ grew without measurements"
    );
}

#[test]
fn follows_the_imu_through_a_turnaround_the_network_misses() {
    // the vehicle flies 2 m/s north, stops and reverses over 2 s (a leg's end); the network
    // keeps saying 2 m/s north for the whole turn. The filter follows the accelerometer.
    let acc = |s: f64| {
        if (10.0..12.0).contains(&s) {
            [-2.0, 0.0]
        } else {
            [0.0, 0.0]
        }
    };
    let truth_v = |s: f64| {
        if s < 10.0 {
            2.0
        } else if s < 12.0 {
            2.0 - 2.0 * (s - 10.0)
        } else {
            -2.0
        }
    };
    let mut f = DrFilter::new(FilterConfig::default());
    f.ekf_update(0, [0.0, 0.0], [2.0, 0.0]);
    let mut nis = Vec::new();
    let mut max_run = 0;
    run(&mut f, 0, 16_000_000, acc, |f, t| {
        let s = t as f64 * 1e-6;
        if s < 8.0 && t % 100_000 == 0 {
            f.ekf_update(t, [2.0 * s, 0.0], [truth_v(s), 0.0]);
        }
        if s >= 8.0 && t % 500_000 == 0 {
            // the network: right before the turn, stuck at +2 m/s during it
            let v = if s < 10.0 { truth_v(s - 0.5) } else { 2.0 };
            if let Some(n) = f.window_update(t - 1_000_000, t, [v, 0.0], 0.3) {
                nis.push(n);
                max_run = max_run.max(f.disagreement_run());
            }
        }
    });
    let _ = f.velocity_ne_mps().unwrap();
    // a chain of the network's windows would be at +2 m/s all through the turn; the filter
    // followed the accelerometer (checked at the turn's end, below), and the disagreement
    // is seen, so the engine can stop trusting the network
    assert!(max_run >= 3, "the disagreement is seen ({max_run} windows)");
    assert!(nis.iter().any(|&n| n > 16.0));
    let v_turn_end = f
        .vel_history
        .iter()
        .find(|(t, _)| *t >= 12_000_000)
        .map(|(_, v)| v[0])
        .unwrap();
    assert!(
        v_turn_end < 0.0,
        "filter velocity {v_turn_end} m/s at the turn's end"
    );
}

#[test]
fn a_sped_up_sensor_clock_integrates_in_physical_time() {
    // SITL at speed-up 4: 1 s of engine (host) time is 4 s of the vehicle's physics
    let mut f = DrFilter::new(FilterConfig::default());
    f.set_time_scale(4.0);
    f.ekf_update(0, [0.0, 0.0], [0.0, 0.0]);
    run(&mut f, 0, 1_000_000, |_| [1.0, 0.0], |_, _| {});
    let v = f.velocity_ne_mps().unwrap()[0];
    assert!((v - 4.0).abs() < 0.05, "1 m/s² for 4 physical s: {v} m/s");
    let p = f.position_ne_m(1_000_000).unwrap()[0];
    assert!((p - 8.0).abs() < 0.1, "½·1·4² = 8 m: {p}");
}

#[test]
fn an_ekf_position_jump_is_held_off_then_taken_over_if_it_lasts() {
    let mut f = DrFilter::new(FilterConfig::default());
    f.ekf_update(0, [0.0, 0.0], [0.0, 0.0]);
    run(
        &mut f,
        0,
        6_000_000,
        |_| [0.0, 0.0],
        |f, t| {
            if t % 100_000 == 0 {
                // the EKF jumps 25 m east at 1 s and stays there
                let east = if t >= 1_000_000 { 25.0 } else { 0.0 };
                f.ekf_update(t, [0.0, east], [0.0, 0.0]);
                if (1_100_000..3_900_000).contains(&t) {
                    assert!(f.ekf_jumped());
                    assert!(f.position_ne_m(t).unwrap()[1].abs() < 1.0, "held at {t}");
                }
            }
        },
    );
    assert!(!f.ekf_jumped());
    assert!((f.position_ne_m(6_000_000).unwrap()[1] - 25.0).abs() < 0.5);
    // a jump we asked for (switch back to GNSS) is followed at once
    f.follow_next_ekf();
    f.ekf_update(6_100_000, [40.0, 25.0], [0.0, 0.0]);
    assert!((f.position_ne_m(6_100_000).unwrap()[0] - 40.0).abs() < 0.5);
}

/// Each axis' P is a covariance: positive diagonal, correlations within ±1.
fn assert_covariance(f: &DrFilter, when: &str) {
    for ax in f.axes.as_ref().unwrap() {
        for i in 0..3 {
            assert!(
                ax.p[i][i] > 0.0 && ax.p[i][i].is_finite(),
                "{when}: {:?}",
                ax.p
            );
            for j in 0..i {
                let c = ax.p[i][j] / (ax.p[i][i] * ax.p[j][j]).sqrt();
                assert!(c.abs() <= 1.0, "{when}: correlation {c} in {:?}", ax.p);
            }
        }
    }
}

/// Found in a PX4 SITL replay: a long outage grows P's position-bias cross term; when the
/// EKF's jumped position was later taken over, only the position variance was replaced, P
/// stopped being a covariance, and σ grew to 4e66 m on the next outage.
#[test]
fn taking_over_an_ekf_jump_after_an_outage_keeps_p_a_covariance() {
    let mut f = DrFilter::new(FilterConfig::default());
    f.ekf_update(0, [0.0, 0.0], [2.0, 0.0]);
    let acc = |_| [0.0, 0.0];
    run(&mut f, 0, 10_000_000, acc, |f, t| {
        if t % 100_000 == 0 {
            f.ekf_update(t, [2.0 * t as f64 * 1e-6, 0.0], [2.0, 0.0]);
        }
    });
    // 40 s without any aiding
    run(&mut f, 10_000_000, 50_000_000, acc, |_, _| {});
    assert_covariance(&f, "after the outage");
    // the EKF is back, 90 m from where we are, and stays there: taken over after 3 s
    run(&mut f, 50_000_000, 56_000_000, acc, |f, t| {
        if t % 100_000 == 0 {
            f.ekf_update(t, [190.0 + 2.0 * t as f64 * 1e-6, 0.0], [2.0, 0.0]);
        }
    });
    assert!(!f.ekf_jumped());
    assert_covariance(&f, "after the takeover");
    // another 20 s outage: σ grows as an unaided IMU's does, not without bound
    run(&mut f, 56_000_000, 76_000_000, acc, |_, _| {});
    assert_covariance(&f, "after the second outage");
    let sigma = f.position_sigma_m().unwrap();
    assert!(sigma < 1_000.0, "σ {sigma} m after 20 s");
}

#[test]
fn rewind_drops_what_came_after_the_anchor() {
    // 2 m/s north; from 5 s the EKF drifts 4 m east (a slow GNSS glitch it took in, under
    // the jump threshold) and the filter follows; re-anchored at 4 s the estimate is the
    // true path again
    let mut f = DrFilter::new(FilterConfig::default());
    f.ekf_update(0, [0.0, 0.0], [2.0, 0.0]);
    run(
        &mut f,
        0,
        7_000_000,
        |_| [0.0, 0.0],
        |f, t| {
            if t % 100_000 == 0 {
                let s = t as f64 * 1e-6;
                let east = if s >= 5.0 { (s - 5.0) * 2.0 } else { 0.0 };
                f.ekf_update(t, [2.0 * s, east], [2.0, 0.0]);
            }
        },
    );
    assert!(
        f.position_ne_m(7_000_000).unwrap()[1] > 1.0,
        "followed the glitch"
    );
    f.rewind_to(4_000_000, [8.0, 0.0], 0.2);
    let p = f.position_ne_m(7_000_000).unwrap();
    assert!((p[0] - 14.0).abs() < 1.0 && p[1].abs() < 1.5, "{p:?}");
}

#[test]
fn speed_is_clamped_and_bad_numbers_are_ignored() {
    let mut f = DrFilter::new(FilterConfig {
        max_speed_mps: 5.0,
        ..FilterConfig::default()
    });
    f.ekf_update(0, [0.0, 0.0], [0.0, 0.0]);
    run(&mut f, 0, 5_000_000, |_| [3.0, 3.0], |_, _| {});
    let v = f.velocity_ne_mps().unwrap();
    assert!(v[0].hypot(v[1]) <= 5.0 + 1e-9, "{v:?}");
    let before = f.position_ne_m(5_000_000).unwrap();
    f.ekf_update(5_000_000, [f64::NAN, 0.0], [0.0, 0.0]);
    assert!(f.window_update(0, 1, [f64::INFINITY, 0.0], 0.3).is_none());
    f.propagate(5_005_000, [f64::NAN, 0.0]);
    let after = f.position_ne_m(5_000_000).unwrap();
    assert!(after.iter().all(|v| v.is_finite()));
    assert!((after[0] - before[0]).abs() < 1.0);
}
