//! Rotor drag is fitted from flight only: blocks on the ground (disarmed, or within a metre of
//! where the vehicle stood) say "no wind" and must not enter the fit.

use crate::common::{attitude, gps, heartbeat, local_position, ConstantVelocity};
use quadposnet::engine::nav::NavMode;
use quadposnet::engine::types::{AutopilotKind, ImuSample, ImuSource, Input, VehicleHeartbeat};
use quadposnet::engine::{Engine, EngineConfig};

const MU: f64 = 0.21;
const BETA: f64 = 0.038;
const WIND_NE: [f64; 2] = [2.0, -1.0];

/// Per-axis momentum + bluff-body drag at yaw 0 (body x north, y east).
fn drag_force(v: [f64; 2]) -> [f64; 2] {
    drag_force_in(v, WIND_NE)
}

/// ... in the wind `w`.
fn drag_force_in(v: [f64; 2], w: [f64; 2]) -> [f64; 2] {
    [0, 1].map(|k| {
        let a = v[k] - w[k];
        -(MU + BETA * a.abs()) * a
    })
}

/// The wind at `t_s`: [`WIND_NE`] swinging by `gust_mps` over about 25–30 s.
fn wind_at(t_s: f64, gust_mps: f64) -> [f64; 2] {
    [
        WIND_NE[0] + gust_mps * (0.25 * t_s).sin(),
        WIND_NE[1] + gust_mps * (0.21 * t_s).cos(),
    ]
}

/// 40 s standing disarmed in the wind (the legs hold it: no drag), then armed: 10 s climbing
/// to 10 m, then a horizontal sinusoid, its accelerometer reading `−(μ + β|a|)·a` in x/y with
/// `a = v − w` per axis.
fn flight(flying_s: f64) -> Vec<(u64, Input)> {
    flight_ext(flying_s, None)
}

/// [`flight`], then GNSS lost: `outage.0` s more of the sinusoid, a hover while descending for
/// `outage.1` s, and `outage.2` s standing on the ground, still armed (after LAND).
fn flight_ext(flying_s: f64, outage: Option<(f64, f64, f64)>) -> Vec<(u64, Input)> {
    flight_in_wind(flying_s, outage, 0.0)
}

/// [`flight_ext`] in a wind that swings by `gust_mps` ([`wind_at`]).
fn flight_in_wind(
    flying_s: f64,
    outage: Option<(f64, f64, f64)>,
    gust_mps: f64,
) -> Vec<(u64, Input)> {
    flight_timed(flying_s, outage, gust_mps, 0.0, 0, 0)
}

/// [`flight_in_wind`] with the accelerometer's force `force_lag_s` behind the velocity it
/// comes from, the EKF's reports reaching us `lpn_latency_us` after the IMU's, and the IMU's
/// timestamps `imu_clock_offset_us` ahead of the autopilot's boot clock.
fn flight_timed(
    flying_s: f64,
    outage: Option<(f64, f64, f64)>,
    gust_mps: f64,
    force_lag_s: f64,
    lpn_latency_us: u64,
    imu_clock_offset_us: u64,
) -> Vec<(u64, Input)> {
    let t0_us = 1_700_000_000_000_000u64;
    let (ground_s, climb_s) = (40.0, 10.0);
    let (dr_s, descend_s, landed_s) = outage.unwrap_or((0.0, 0.0, 0.0));
    let loss_s = ground_s + climb_s + flying_s;
    let n = ((loss_s + dr_s + descend_s + landed_s) * 200.0) as u64;
    let motion = |ts: f64| {
        if ts < ground_s + climb_s {
            ([0.0, 0.0], -(ts - ground_s).max(0.0))
        } else if ts >= loss_s + dr_s {
            ([0.0, 0.0], -10.0 * (1.0 - (ts - loss_s - dr_s) / descend_s))
        } else {
            let f = ts - ground_s - climb_s;
            ([2.0 * (0.3 * f).sin(), 1.5 * (0.17 * f).cos()], -10.0)
        }
    };
    let mut v = Vec::new();
    for k in 0..=n {
        let rel_us = k * 5_000;
        let (t, boot) = (t0_us + rel_us, 5_000_000 + rel_us);
        let ts = rel_us as f64 * 1e-6;
        let on_ground = ts < ground_s;
        let landed = ts >= loss_s + dr_s + descend_s && outage.is_some();
        let (vel, z) = if on_ground || landed {
            ([0.0, 0.0], 0.0)
        } else {
            motion(ts)
        };
        let g = if on_ground || landed {
            [0.0, 0.0]
        } else {
            let tl = ts - force_lag_s;
            drag_force_in(motion(tl).0, wind_at(tl, gust_mps))
        };
        v.push((
            t + 300,
            Input::Imu(ImuSample {
                sensor_t_us: boot + imu_clock_offset_us,
                acc_frd_mps2: [g[0], g[1], -9.80665],
                gyro_frd_rps: [0.0; 3],
                source: ImuSource::RawImu,
            }),
        ));
        if k % 4 == 0 {
            v.push((t + 400, attitude(boot, 0.0)));
        }
        if k % 7 == 0 {
            v.push((
                t + 500 + lpn_latency_us,
                local_position(boot, [0.0, 0.0, z], [vel[0], vel[1], 0.0]),
            ));
        }
        if k % 40 == 0 {
            let hb = match heartbeat(AutopilotKind::ArduPilot) {
                Input::Heartbeat(h) if on_ground => {
                    Input::Heartbeat(VehicleHeartbeat { base_mode: 1, ..h })
                }
                armed => armed,
            };
            v.push((t + 600, hb));
            v.push((t + 700, gps(ts < loss_s)));
        }
    }
    v.sort_by_key(|(t, _)| *t);
    v
}

/// An engine with a model that reads 0 m/s, after `inputs`.
fn flown(cfg: EngineConfig, inputs: &[(u64, Input)]) -> Engine {
    let mut e = Engine::new(cfg, Some(Box::new(ConstantVelocity::new([0.0; 3]))));
    let mut out = Vec::new();
    for (t, i) in inputs {
        e.step(*t, i, &mut out);
    }
    e
}

#[test]
fn the_drag_fit_pairs_each_force_block_with_the_ekf_velocity_on_the_autopilots_clock() {
    // the force lags the velocity by 50 ms (as ArduCopter SITL's RAW_IMU does its
    // LOCAL_POSITION_NED), and the EKF's reports reach us 250 ms after the IMU's: the fit must
    // take each block's velocity 50 ms before its middle by the autopilot's timestamps, not
    // the latest report, or it reads μ, β and the wind off
    let fit = |delay_ms: u64| {
        let mut cfg = EngineConfig::default();
        cfg.nav.drag.velocity_delay_us = delay_ms * 1000;
        let e = flown(cfg, &flight_timed(60.0, None, 0.0, 0.05, 250_000, 0));
        let d = e.nav().drag();
        assert!(d.ready(), "delay {delay_ms} ms: 60 s of flight is enough");
        // what the velocity it reads wanders from the EKF's: the pairing's timing error on
        // the sinusoid, as nothing else changes here
        let drift = d.drift_sigma_mps(25).expect("ready");
        let unmatched = e.nav().stats().drag_blocks_unmatched;
        (drift, d.mu(), d.wind_ne_mps(), unmatched)
    };
    let (drift_50, mu, w, unmatched) = fit(50);
    assert!(
        (mu - MU).abs() < 0.01
            && (w[0] - WIND_NE[0]).abs() < 0.05
            && (w[1] - WIND_NE[1]).abs() < 0.05,
        "μ {mu} wind {w:?} (truth {MU}, {WIND_NE:?})"
    );
    // at the block's middle, and 150 ms before it (the latest report at the block's end
    // with this latency, the pairing before)
    let (drift_0, drift_150) = (fit(0).0, fit(150).0);
    assert!(
        drift_50 < 0.005 && drift_50 < 0.3 * drift_0 && drift_50 < 0.1 * drift_150,
        "drift σ {drift_50:.4} m/s at the right delay, {drift_0:.4} at the middle, {drift_150:.4} 150 ms before"
    );
    // the blocks of the climb before the first report are the only ones without a velocity
    assert!(unmatched < 20, "{unmatched} blocks without an EKF velocity");
}

#[test]
fn with_the_imu_on_another_clock_the_drag_fit_takes_the_latest_ekf_report() {
    // IMU timestamps on a Unix-epoch clock, the EKF's on the boot clock: they cannot be paired
    // by time, so each block takes the latest report (within 300 ms), as before
    let inputs = flight_timed(60.0, None, 0.0, 0.0, 0, 1_700_000_000_000_000);
    let e = flown(EngineConfig::default(), &inputs);
    let d = e.nav().drag();
    assert!(d.ready(), "fitted from the latest reports");
    let w = d.wind_ne_mps();
    assert!(
        (d.mu() - MU).abs() < 0.03
            && (w[0] - WIND_NE[0]).abs() < 0.15
            && (w[1] - WIND_NE[1]).abs() < 0.15,
        "μ {} wind {w:?} (truth {MU}, {WIND_NE:?})",
        d.mu()
    );
    let unmatched = e.nav().stats().drag_blocks_unmatched;
    assert!(unmatched < 5, "{unmatched} blocks without an EKF velocity");
}

#[test]
fn drag_is_fitted_from_flight_not_from_standing_on_the_ground() {
    let model = ConstantVelocity::new([0.0; 3]);
    let mut e = Engine::new(EngineConfig::default(), Some(Box::new(model)));
    let mut out = Vec::new();
    let inputs = flight(30.0);
    for (t, i) in &inputs {
        e.step(*t, i, &mut out);
    }
    assert!(!out.is_empty());
    let drag = e.nav().drag();
    assert!(drag.ready(), "30 s of flight is enough to use the fit");
    let w = drag.wind_ne_mps();
    assert!(
        (drag.mu() - MU).abs() < 0.03
            && (drag.beta() - BETA).abs() < 0.015
            && (w[0] - WIND_NE[0]).abs() < 0.15
            && (w[1] - WIND_NE[1]).abs() < 0.15,
        "μ {} β {} wind {w:?} (truth {MU}, {BETA}, {WIND_NE:?}): the 40 s on the ground pulled it",
        drag.mu(),
        drag.beta()
    );
    // it read a velocity the fit never saw, 4 m/s north, through the air at (2, 1)
    let (v, _) = drag
        .velocity(
            {
                let [fx, fy] = drag_force([4.0, 0.0]);
                [fx, fy, -9.80665]
            },
            [1.0, 0.0],
        )
        .expect("fit ready");
    assert!((v[0] - 4.0).abs() < 0.3 && v[1].abs() < 0.3, "{v:?}");
}

#[test]
fn landed_while_dead_reckoning_the_estimate_stands_still_instead_of_flying_with_the_wind() {
    // on the ground the force is 0, which the drag fit reads as "moving with the wind" (2.2 m/s
    // here); landed (within a metre of the take-off height, still armed) the vehicle stands
    let model = ConstantVelocity::new([0.0; 3]);
    let mut e = Engine::new(EngineConfig::default(), Some(Box::new(model)));
    let mut out = Vec::new();
    let inputs = flight_ext(30.0, Some((10.0, 10.0, 15.0)));
    let t_end = inputs.last().map(|(t, _)| *t).unwrap_or(0);
    let mut at_5s_before = None;
    for (t, i) in &inputs {
        e.step(*t, i, &mut out);
        if at_5s_before.is_none() && *t + 5_000_000 >= t_end {
            at_5s_before = e.nav().estimate_at(*t);
        }
    }
    assert_ne!(e.nav().mode(), NavMode::Tracking, "GNSS is lost");
    let v = e.nav().filter().velocity_ne_mps().expect("filtering");
    assert!(v[0].hypot(v[1]) < 0.2, "landed, velocity {v:?}");
    let (a, b) = (
        at_5s_before.expect("estimate"),
        e.nav().estimate_at(t_end).expect("estimate"),
    );
    let moved = (b[0] - a[0]).hypot(b[1] - a[1]);
    assert!(
        moved < 0.5,
        "moved {moved:.2} m over the last 5 s on the ground"
    );
}

#[test]
fn in_gusts_the_vpe_sigma_grows_with_the_drift_the_drag_fit_showed_before_the_loss() {
    // the same flight in a steady wind and in one swinging by 0.5 m/s: the drag fit's drift σ
    // (how far its velocity wandered from the EKF's between adjacent 5 s) is small in the
    // first and sets the velocity bias σ grows by in the second; 0 turns it off
    let sigma_after_20s = |gust_mps: f64, scale: f64| {
        let mut cfg = EngineConfig::default();
        cfg.nav.drift_sigma_scale = scale;
        let model = ConstantVelocity::new([0.0; 3]);
        let mut e = Engine::new(cfg, Some(Box::new(model)));
        let mut out = Vec::new();
        let inputs = flight_in_wind(60.0, Some((20.0, 0.0, 0.0)), gust_mps);
        let t_end = inputs.last().map(|(t, _)| *t).unwrap_or(0);
        for (t, i) in &inputs {
            e.step(*t, i, &mut out);
        }
        assert_ne!(e.nav().mode(), NavMode::Tracking, "GNSS is lost");
        let drift = e
            .nav()
            .stats()
            .dr_drift_sigma_mps
            .expect("the drag fit was in use");
        (drift, e.nav().sigma_h_m(t_end))
    };
    let (d_steady, s_steady) = sigma_after_20s(0.0, 0.4);
    let (d_gust, s_gust) = sigma_after_20s(0.5, 0.4);
    let (_, s_off) = sigma_after_20s(0.5, 0.0);
    // steady: what is left is the blocks' timing (the EKF velocity at a block's end against
    // its mean force, on a sinusoid)
    assert!(d_steady < 0.05, "steady wind: drift σ {d_steady}");
    assert!(
        d_gust > 0.1 && d_gust > 2.5 * d_steady,
        "swinging wind: drift σ {d_gust} (steady {d_steady})"
    );
    // 20 s at 0.4 × the drift σ, against 0.02 m/s × 20 s = 0.4 m without it
    let want = 0.4 * d_gust * 20.0;
    assert!(
        s_gust >= 0.9 * want.hypot(s_off.min(want)) && s_gust > 1.2 * s_off,
        "σ {s_gust:.2} m in gusts (drift term {want:.2} m), {s_off:.2} m with it off"
    );
    assert!(s_steady < s_off, "the filter's own σ grows in gusts too");
}
