//! Rotor drag is fitted from flight only: blocks on the ground (disarmed, or within a metre of
//! where the vehicle stood) say "no wind" and must not enter the fit.

use crate::common::{attitude, gps, heartbeat, local_position, ConstantVelocity};
use quadposnet::engine::types::{AutopilotKind, ImuSample, ImuSource, Input, VehicleHeartbeat};
use quadposnet::engine::{Engine, EngineConfig};

const MU: f64 = 0.3;
const WIND_NE: [f64; 2] = [2.0, -1.0];

/// 40 s standing disarmed in the wind (the legs hold it: no drag), then armed: 10 s climbing
/// to 10 m, then a horizontal sinusoid, its accelerometer reading `−μ·(v − w)` in x/y.
fn flight(flying_s: f64) -> Vec<(u64, Input)> {
    let t0_us = 1_700_000_000_000_000u64;
    let (ground_s, climb_s) = (40.0, 10.0);
    let n = ((ground_s + climb_s + flying_s) * 200.0) as u64;
    let mut v = Vec::new();
    for k in 0..=n {
        let rel_us = k * 5_000;
        let (t, boot) = (t0_us + rel_us, 5_000_000 + rel_us);
        let ts = rel_us as f64 * 1e-6;
        let on_ground = ts < ground_s;
        let (vel, z) = if on_ground {
            ([0.0, 0.0], 0.0)
        } else if ts < ground_s + climb_s {
            ([0.0, 0.0], -(ts - ground_s))
        } else {
            let f = ts - ground_s - climb_s;
            ([2.0 * (0.3 * f).sin(), 1.5 * (0.17 * f).cos()], -10.0)
        };
        let g = if on_ground {
            [0.0, 0.0]
        } else {
            [-MU * (vel[0] - WIND_NE[0]), -MU * (vel[1] - WIND_NE[1])]
        };
        v.push((
            t + 300,
            Input::Imu(ImuSample {
                sensor_t_us: boot,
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
                t + 500,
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
            v.push((t + 700, gps(true)));
        }
    }
    v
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
            && (w[0] - WIND_NE[0]).abs() < 0.15
            && (w[1] - WIND_NE[1]).abs() < 0.15,
        "μ {} wind {w:?} (truth {MU}, {WIND_NE:?}): the 40 s on the ground pulled it",
        drag.mu()
    );
    // it read a velocity the fit never saw, 4 m/s north, through the air at (2, 1)
    let g = [-MU * (4.0 - WIND_NE[0]), -MU * (0.0 - WIND_NE[1])];
    let (v, _) = drag.velocity(g).expect("fit ready");
    assert!((v[0] - 4.0).abs() < 0.3 && v[1].abs() < 0.3, "{v:?}");
}
