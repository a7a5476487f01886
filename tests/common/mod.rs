//! Builders for engine inputs and a scripted vehicle, shared by the integration tests.
#![allow(dead_code)]

use quadposnet::engine::regressor::{
    ImuWindow, OutputFrame, Prediction, Regressor, RegressorError, WindowSpec,
};
use quadposnet::engine::types::{
    Attitude, AutopilotKind, EkfStatus, FixType, GnssFix, ImuSample, ImuSource, Input,
    LocalPosition, VehicleHeartbeat,
};

/// A regressor that answers a fixed velocity times the window length (a test double that
/// stands for a perfect model of a vehicle flying at constant velocity).
pub struct ConstantVelocity {
    pub vel_ned_mps: [f64; 3],
    pub spec: WindowSpec,
    pub calls: usize,
    /// Answer NaN on these call numbers.
    pub fail_on: Vec<usize>,
    /// From this call number on, answer this velocity instead (a model that goes wrong).
    pub change_after: Option<(usize, [f64; 3])>,
    /// The training input statistics it reports (None: unknown, as a bare ONNX).
    pub input_stats: Option<quadposnet::engine::ood::InputStats>,
}

impl ConstantVelocity {
    pub fn new(vel_ned_mps: [f64; 3]) -> Self {
        Self {
            vel_ned_mps,
            spec: WindowSpec {
                len: 120,
                stride: 60,
                rate_hz: 120.0,
            },
            calls: 0,
            fail_on: Vec::new(),
            change_after: None,
            input_stats: None,
        }
    }
}

impl Regressor for ConstantVelocity {
    fn spec(&self) -> WindowSpec {
        self.spec
    }
    fn output_frame(&self) -> OutputFrame {
        OutputFrame::Ned
    }
    fn input_stats(&self) -> Option<quadposnet::engine::ood::InputStats> {
        self.input_stats
    }
    fn predict(&mut self, w: &ImuWindow) -> Result<Prediction, RegressorError> {
        self.calls += 1;
        if w.len() != self.spec.len {
            return Err(RegressorError::WrongLength {
                expected: self.spec.len,
                got: w.len(),
            });
        }
        if self.fail_on.contains(&self.calls) {
            return Ok(Prediction {
                dp_m: [f64::NAN; 3],
                sigma_m: None,
            });
        }
        // the window spans (len − 1) sample intervals
        let span_s = (self.spec.len - 1) as f64 / self.spec.rate_hz;
        let v = match self.change_after {
            Some((n, v)) if self.calls >= n => v,
            _ => self.vel_ned_mps,
        };
        Ok(Prediction {
            dp_m: v.map(|v| v * span_s),
            sigma_m: None,
        })
    }
}

pub fn heartbeat(ap: AutopilotKind) -> Input {
    Input::Heartbeat(VehicleHeartbeat {
        mav_type: 2,
        autopilot: ap,
        base_mode: 128 | 1,
        custom_mode: 4,
        system_status: 4,
    })
}

pub fn imu(sensor_t_us: u64) -> Input {
    Input::Imu(ImuSample {
        sensor_t_us,
        acc_frd_mps2: [0.0, 0.0, -9.80665],
        gyro_frd_rps: [0.0; 3],
        source: ImuSource::RawImu,
    })
}

pub fn gps(good: bool) -> Input {
    Input::Gnss(GnssFix {
        sensor_t_us: 0,
        fix: if good { FixType::Fix3d } else { FixType::NoFix },
        satellites: Some(if good { 12 } else { 0 }),
        lat_deg: -35.363261,
        lon_deg: 149.165230,
        alt_msl_m: 594.0,
        h_acc_m: Some(if good { 0.7 } else { 99.0 }),
        hdop: Some(0.8),
        ground_speed_mps: Some(2.0),
    })
}

pub fn gps_at(lat_deg: f64, lon_deg: f64) -> Input {
    let Input::Gnss(mut f) = gps(true) else {
        unreachable!()
    };
    f.lat_deg = lat_deg;
    f.lon_deg = lon_deg;
    Input::Gnss(f)
}

pub fn attitude(boot_us: u64, yaw_rad: f64) -> Input {
    Input::Attitude(Attitude {
        boot_t_us: boot_us,
        roll_rad: 0.01,
        pitch_rad: -0.02,
        yaw_rad,
        rate_frd_rps: [0.0; 3],
    })
}

pub fn local_position(boot_us: u64, pos: [f64; 3], vel: [f64; 3]) -> Input {
    Input::LocalPosition(LocalPosition {
        boot_t_us: boot_us,
        pos_ned_m: pos,
        vel_ned_mps: vel,
    })
}

pub fn ekf(flags: u16, var: f64) -> Input {
    Input::EkfStatus(EkfStatus {
        flags,
        velocity_variance: 0.1,
        pos_horiz_variance: var,
        pos_vert_variance: 0.1,
    })
}

/// A vehicle flying north at constant speed; emits inputs in time order.
/// Returns (rx time µs, input) pairs; the autopilot's boot clock equals rx time − 5 s.
pub fn straight_flight(
    duration_s: f64,
    speed_mps: f64,
    gps_ok: impl Fn(f64) -> bool,
    lpn_follows_truth: bool,
) -> Vec<(u64, Input)> {
    let mut v = Vec::new();
    let t0_us = 1_700_000_000_000_000u64; // UNIX µs, like a tlog
    let boot_off = 5_000_000u64;
    let n = (duration_s * 200.0) as u64;
    let mut ekf_north = 0.0;
    for k in 0..=n {
        let rel_us = k * 5_000;
        let t = t0_us + rel_us;
        let boot = boot_off + rel_us;
        let ts = rel_us as f64 * 1e-6;
        v.push((t + 300, imu(boot)));
        if k % 4 == 0 {
            v.push((t + 400, attitude(boot, 0.0)));
        }
        if k % 7 == 0 {
            // without aiding the EKF's position stalls (it slowly loses the motion)
            if lpn_follows_truth || gps_ok(ts) {
                ekf_north = speed_mps * ts;
            } else {
                ekf_north += 0.3 * speed_mps * 0.035;
            }
            v.push((
                t + 500,
                local_position(boot, [ekf_north, 0.0, -10.0], [speed_mps, 0.0, 0.0]),
            ));
        }
        if k % 40 == 0 {
            v.push((t + 600, heartbeat(AutopilotKind::ArduPilot)));
            // 5 Hz GPS: position moves north with the vehicle
            let good = gps_ok(ts);
            let dlat_deg = (speed_mps * ts / 6_378_137.0).to_degrees();
            v.push((
                t + 700,
                if good {
                    gps_at(-35.363261 + dlat_deg, 149.165230)
                } else {
                    gps(false)
                },
            ));
            v.push((
                t + 800,
                ekf(
                    if good { 0x033f } else { 0x0025 },
                    0.01 + (k % 80) as f64 * 1e-3,
                ),
            ));
        }
    }
    v
}
