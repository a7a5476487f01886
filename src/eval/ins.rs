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

/// Strapdown position at every sample (index `i` is the position at the time of sample `i`).
pub fn strapdown(t: &Trajectory) -> Vec<[f64; 3]> {
    let dt = 1.0 / t.rate_hz;
    let [r, p, y] = t.att0_rpy_rad;
    let mut q = UnitQuaternion::from_euler_angles(r, p, y);
    let v0 = initial_velocity(t);
    let mut v = Vector3::new(v0[0], v0[1], v0[2]);
    let p0 = t.pos_ned_m.first().copied().unwrap_or([0.0; 3]);
    let mut pos = Vector3::new(p0[0], p0[1], p0[2]);
    let g = Vector3::new(0.0, 0.0, G0_MPS2);
    let mut out = Vec::with_capacity(t.len());
    for (f, w) in t.acc_frd_mps2.iter().zip(&t.gyro_frd_rps) {
        out.push([pos.x, pos.y, pos.z]);
        let f_b = Vector3::new(f[0] as f64, f[1] as f64, f[2] as f64);
        let a_n = q * f_b + g;
        pos += v * dt + a_n * (0.5 * dt * dt);
        v += a_n * dt;
        q *= UnitQuaternion::from_scaled_axis(
            Vector3::new(w[0] as f64, w[1] as f64, w[2] as f64) * dt,
        );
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
