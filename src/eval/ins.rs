//! Strapdown pure-INS baseline (eq. 1–3 of the paper): integrate attitude, velocity and
//! position from the IMU alone, starting from the GT position and velocity and the initial
//! attitude, with flat-Earth NED gravity and no Earth rate.

use nalgebra::{UnitQuaternion, Vector3};

use crate::dataset::{Trajectory, G0_MPS2};

/// Initial NED velocity from GT: the position difference over the first 0.1 s.
pub fn initial_velocity(t: &Trajectory) -> [f64; 3] {
    let k = ((0.1 * t.rate_hz).round() as usize).clamp(1, t.len().saturating_sub(1).max(1));
    if t.len() <= k {
        return [0.0; 3];
    }
    let dt = k as f64 / t.rate_hz;
    let (a, b) = (t.pos_ned_m[0], t.pos_ned_m[k]);
    [(b[0] - a[0]) / dt, (b[1] - a[1]) / dt, (b[2] - a[2]) / dt]
}

/// The strapdown state: attitude (body FRD to NED), velocity and position, integrated from
/// the IMU alone with flat-Earth NED gravity g₀ and no Earth rate. The paper's baseline here
/// and the demo's (`crate::app::demo`) both step it.
#[derive(Debug, Clone, Copy)]
pub struct Strapdown {
    q: UnitQuaternion<f64>,
    v: Vector3<f64>,
    pos: Vector3<f64>,
}

impl Strapdown {
    /// Starting at attitude `rpy_rad` (roll, pitch, yaw), velocity and position (NED).
    pub fn new(rpy_rad: [f64; 3], vel_ned_mps: [f64; 3], pos_ned_m: [f64; 3]) -> Self {
        let [r, p, y] = rpy_rad;
        Self {
            q: UnitQuaternion::from_euler_angles(r, p, y),
            v: Vector3::from(vel_ned_mps),
            pos: Vector3::from(pos_ned_m),
        }
    }

    /// The position now, m NED.
    pub fn pos_ned_m(&self) -> [f64; 3] {
        [self.pos.x, self.pos.y, self.pos.z]
    }

    /// One IMU sample held for `dt` s: specific force (m/s²) and rate (rad/s), body FRD.
    pub fn step(&mut self, acc_frd_mps2: [f64; 3], gyro_frd_rps: [f64; 3], dt: f64) {
        let a_n = self.q * Vector3::from(acc_frd_mps2) + Vector3::new(0.0, 0.0, G0_MPS2);
        self.pos += self.v * dt + a_n * (0.5 * dt * dt);
        self.v += a_n * dt;
        self.q *= UnitQuaternion::from_scaled_axis(Vector3::from(gyro_frd_rps) * dt);
    }
}

/// Strapdown position at every sample (index `i` is the position at the time of sample `i`).
pub fn strapdown(t: &Trajectory) -> Vec<[f64; 3]> {
    let dt = 1.0 / t.rate_hz;
    let p0 = t.pos_ned_m.first().copied().unwrap_or([0.0; 3]);
    let mut ins = Strapdown::new(t.att0_rpy_rad, initial_velocity(t), p0);
    let mut out = Vec::with_capacity(t.len());
    for (f, w) in t.acc_frd_mps2.iter().zip(&t.gyro_frd_rps) {
        out.push(ins.pos_ned_m());
        ins.step(f.map(f64::from), w.map(f64::from), dt);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn level_rest_stays_put_and_constant_velocity_carries_on() {
        let n = 121;
        let t = Trajectory {
            name: "rest".into(),
            rate_hz: 120.0,
            acc_frd_mps2: vec![[0.0, 0.0, -G0_MPS2 as f32]; n],
            gyro_frd_rps: vec![[0.0; 3]; n],
            pos_ned_m: (0..n).map(|i| [i as f64 / 120.0, 0.0, 0.0]).collect(),
            yaw_imu_rad: vec![0.0; n],
            att0_rpy_rad: [0.0; 3],
        };
        let p = strapdown(&t);
        // 1 m/s north from GT, no acceleration: 1 m after 1 s.
        assert!((p[120][0] - 1.0).abs() < 1e-4, "{:?}", p[120]);
        assert!(p[120][2].abs() < 1e-4, "{:?}", p[120]);
    }
}
