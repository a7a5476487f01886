//! Removing the wind from training labels: a quadrotor's IMU sees the air (rotor drag), the
//! labels (GNSS/EKF positions) the ground, so in windy flights the same IMU window comes with
//! labels that differ by the wind — the network then learns a compressed drag-to-speed map.
//!
//! Method (two or more passes): train, run the model over each training trajectory in
//! non-overlapping windows, take the mean NED horizontal velocity the labels have that the
//! model does not (label − model over the whole trajectory, i.e. the constant wind the IMU
//! cannot see), subtract it from the trajectory's positions, train again. The engine adds the
//! wind back while dead reckoning from the same residual measured in flight
//! ([`crate::engine::nav`], velocity bias).

use crate::dataset::window::make_windows;
use crate::dataset::Trajectory;
use crate::nn::raw_to_ned;
use crate::nn::tract::TractRegressor;

/// The constant wind (north, east m/s) of one trajectory as seen by a model.
#[derive(Debug, Clone, PartialEq)]
pub struct LabelWind {
    /// Trajectory name.
    pub name: String,
    /// Mean label − model horizontal velocity, m/s NED.
    pub wind_ne_mps: [f64; 2],
    /// Seconds of windows it was measured over.
    pub span_s: f64,
}

/// Measures each trajectory's label wind with `reg` (windows of the model's length, no overlap).
pub fn measure(reg: &mut TractRegressor, trajs: &[Trajectory]) -> Result<Vec<LabelWind>, String> {
    let len = reg.meta().window;
    let kind = reg.meta().output;
    let mut out = Vec::with_capacity(trajs.len());
    for t in trajs {
        let w = make_windows(&[t], len, len);
        let (mut n, mut e) = (0.0, 0.0);
        for i in 0..w.count() {
            let raw = reg
                .run_raw(w.input(i))
                .map_err(|err| format!("{}: window {i}: {err}", t.name))?;
            let d = raw_to_ned(kind, &raw, w.yaw0_rad[i]);
            n += w.dp_ned_m[i][0] as f64 - d[0];
            e += w.dp_ned_m[i][1] as f64 - d[1];
        }
        let span_s = (w.count() * len) as f64 / t.rate_hz;
        let wind_ne_mps = if span_s > 0.0 {
            [n / span_s, e / span_s]
        } else {
            [0.0; 2]
        };
        out.push(LabelWind {
            name: t.name.clone(),
            wind_ne_mps,
            span_s,
        });
    }
    Ok(out)
}

/// Subtracts each trajectory's wind drift from its positions (`winds` in the same order).
pub fn remove(trajs: &mut [Trajectory], winds: &[LabelWind]) {
    for (t, w) in trajs.iter_mut().zip(winds) {
        let dt = 1.0 / t.rate_hz;
        for (k, p) in t.pos_ned_m.iter_mut().enumerate() {
            let s = k as f64 * dt;
            p[0] -= w.wind_ne_mps[0] * s;
            p[1] -= w.wind_ne_mps[1] * s;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn remove_takes_out_a_constant_drift_exactly() {
        let n = 500;
        let mut t = vec![Trajectory {
            name: "a".into(),
            rate_hz: 100.0,
            acc_frd_mps2: vec![[0.0, 0.0, -9.8]; n],
            gyro_frd_rps: vec![[0.0; 3]; n],
            pos_ned_m: (0..n)
                .map(|k| {
                    let s = k as f64 * 0.01;
                    [1.0 + 2.0 * s, -0.5 * s, -10.0]
                })
                .collect(),
            yaw_imu_rad: vec![0.0; n],
            att0_rpy_rad: [0.0; 3],
        }];
        let w = [LabelWind {
            name: "a".into(),
            wind_ne_mps: [2.0, -0.5],
            span_s: 5.0,
        }];
        remove(&mut t, &w);
        assert!(t[0]
            .pos_ned_m
            .iter()
            .all(|p| (p[0] - 1.0).abs() < 1e-12 && p[1].abs() < 1e-12 && p[2] == -10.0));
    }
}
