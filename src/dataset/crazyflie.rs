//! Loader for the NanoBench Crazyflie 2.1 subset (Ullah & Baca 2026, BSD-3-Clause), the indoor
//! stand-in for the paper's D4/D5.
//!
//! Each `<name>.csv` has Unix time `t` (about 100 Hz with occasional 20 ms gaps), Vicon position
//! `px,py,pz` and quaternion `qx,qy,qz,qw` (world z-up, scalar last), and onboard BMI088 IMU
//! (`imu_acc_*` in g, `imu_gyro_*` in rad/s, body frame x-forward / y-left / z-up).
//!
//! Resampling: the rows are put on a uniform 100 Hz grid starting at the first time stamp by
//! linear interpolation between the two neighbouring rows (acc, gyro and position). A gap
//! longer than [`MAX_GAP_S`] is an error naming the line, since interpolating across it would
//! invent motion.

use std::path::Path;

use nalgebra::{Quaternion, UnitQuaternion, Vector3};

use super::csv::read_table;
use super::{DatasetError, Trajectory, G0_MPS2};

/// The uniform grid rate.
pub const RATE_HZ: f64 = 100.0;
/// Longest tolerated gap between consecutive rows.
pub const MAX_GAP_S: f64 = 0.1;

/// Converts one Crazyflie IMU sample and Vicon pose from z-up to the canonical frames.
///
/// The only place the conversion happens: body x-fwd/y-left/z-up → FRD and world z-up → NED
/// are both a rotation by π about x, so y and z flip; acc goes from g to m/s². A quaternion
/// conjugated by that rotation keeps w and x and flips y and z.
pub fn zup_to_ned(
    acc_g: [f64; 3],
    gyro_rps: [f64; 3],
    pos_zup_m: [f64; 3],
    q_xyzw: [f64; 4],
) -> ([f32; 3], [f32; 3], [f64; 3], UnitQuaternion<f64>) {
    let acc = [
        (acc_g[0] * G0_MPS2) as f32,
        (-acc_g[1] * G0_MPS2) as f32,
        (-acc_g[2] * G0_MPS2) as f32,
    ];
    let gyro = [gyro_rps[0] as f32, -gyro_rps[1] as f32, -gyro_rps[2] as f32];
    let pos = [pos_zup_m[0], -pos_zup_m[1], -pos_zup_m[2]];
    let q = UnitQuaternion::from_quaternion(Quaternion::new(
        q_xyzw[3], q_xyzw[0], -q_xyzw[1], -q_xyzw[2],
    ));
    (acc, gyro, pos, q)
}

/// Loads `root/<name>.csv`.
pub fn load(root: &Path, name: &str) -> Result<Trajectory, DatasetError> {
    let path = root.join(format!("{name}.csv"));
    let tb = read_table(&path)?;
    let [ct, cpx, cpy, cpz, cqx, cqy, cqz, cqw] =
        tb.cols(["t", "px", "py", "pz", "qx", "qy", "qz", "qw"])?;
    let [cax, cay, caz, cwx, cwy, cwz] = tb.cols([
        "imu_acc_x",
        "imu_acc_y",
        "imu_acc_z",
        "imu_gyro_x",
        "imu_gyro_y",
        "imu_gyro_z",
    ])?;
    if tb.rows.len() < 2 {
        return Err(DatasetError::BadFile {
            path,
            msg: "fewer than 2 rows".into(),
        });
    }
    let mut t_s = Vec::with_capacity(tb.rows.len());
    let mut acc = Vec::with_capacity(tb.rows.len());
    let mut gyro = Vec::with_capacity(tb.rows.len());
    let mut pos = Vec::with_capacity(tb.rows.len());
    let mut q0 = UnitQuaternion::identity();
    for (i, r) in tb.rows.iter().enumerate() {
        if let Some(&prev) = t_s.last() {
            let dt = r[ct] - prev;
            if dt <= 0.0 {
                return Err(tb.row_error(i, format!("time does not increase ({prev} → {})", r[ct])));
            }
            if dt > MAX_GAP_S {
                return Err(tb.row_error(i, format!("gap of {dt:.3} s > {MAX_GAP_S} s")));
            }
        }
        let qn = (r[cqx].powi(2) + r[cqy].powi(2) + r[cqz].powi(2) + r[cqw].powi(2)).sqrt();
        if (qn - 1.0).abs() > 0.05 {
            return Err(tb.row_error(i, format!("quaternion norm {qn:.3} is not 1")));
        }
        let (a, w, p, q) = zup_to_ned(
            [r[cax], r[cay], r[caz]],
            [r[cwx], r[cwy], r[cwz]],
            [r[cpx], r[cpy], r[cpz]],
            [r[cqx], r[cqy], r[cqz], r[cqw]],
        );
        if i == 0 {
            q0 = q;
        }
        t_s.push(r[ct]);
        acc.push(a);
        gyro.push(w);
        pos.push(p);
    }
    let t0 = t_s[0];
    let n = ((t_s[t_s.len() - 1] - t0) * RATE_HZ + 1e-9).floor() as usize + 1;
    let mut racc = Vec::with_capacity(n);
    let mut rgyro = Vec::with_capacity(n);
    let mut rpos = Vec::with_capacity(n);
    let mut j = 0usize;
    for k in 0..n {
        let t = t0 + k as f64 / RATE_HZ;
        while j + 2 < t_s.len() && t_s[j + 1] < t {
            j += 1;
        }
        let f = ((t - t_s[j]) / (t_s[j + 1] - t_s[j])).clamp(0.0, 1.0);
        let l32 = |a: [f32; 3], b: [f32; 3]| {
            let f = f as f32;
            [
                a[0] + f * (b[0] - a[0]),
                a[1] + f * (b[1] - a[1]),
                a[2] + f * (b[2] - a[2]),
            ]
        };
        racc.push(l32(acc[j], acc[j + 1]));
        rgyro.push(l32(gyro[j], gyro[j + 1]));
        let (a, b) = (pos[j], pos[j + 1]);
        rpos.push([
            a[0] + f * (b[0] - a[0]),
            a[1] + f * (b[1] - a[1]),
            a[2] + f * (b[2] - a[2]),
        ]);
    }
    let yaw = integrate_yaw(q0, &rgyro, RATE_HZ);
    let (roll0, pitch0, yaw0) = q0.euler_angles();
    let traj = Trajectory {
        name: name.to_string(),
        rate_hz: RATE_HZ,
        acc_frd_mps2: racc,
        gyro_frd_rps: rgyro,
        pos_ned_m: rpos,
        yaw_imu_rad: yaw,
        att0_rpy_rad: [roll0, pitch0, yaw0],
    };
    traj.validate()
        .map_err(|msg| DatasetError::BadFile { path, msg })?;
    Ok(traj)
}

/// Yaw of the attitude obtained by integrating body rates from `q0` (an INS heading).
pub fn integrate_yaw(q0: UnitQuaternion<f64>, gyro_frd_rps: &[[f32; 3]], rate_hz: f64) -> Vec<f64> {
    let dt = 1.0 / rate_hz;
    let mut q = q0;
    let mut out = Vec::with_capacity(gyro_frd_rps.len());
    for w in gyro_frd_rps {
        out.push(q.euler_angles().2);
        let v = Vector3::new(w[0] as f64, w[1] as f64, w[2] as f64) * dt;
        q *= UnitQuaternion::from_scaled_axis(v);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hover_reads_minus_g_and_z_up_becomes_down() {
        let (a, w, p, q) = zup_to_ned(
            [0.0, 0.0, 1.0],
            [0.1, 0.2, 0.3],
            [1.0, 2.0, 1.5],
            [0.0, 0.0, 0.0, 1.0],
        );
        assert!((a[2] + 9.80665).abs() < 1e-5);
        assert_eq!(w, [0.1, -0.2, -0.3]);
        assert_eq!(p, [1.0, -2.0, -1.5]);
        assert!(q.angle() < 1e-12);
    }

    #[test]
    fn yaw_left_in_zup_is_negative_ned_yaw() {
        // +30° about world z-up (counter-clockwise seen from above) is −30° NED yaw.
        let h = (15f64.to_radians().sin(), 15f64.to_radians().cos());
        let (_, _, _, q) = zup_to_ned([0.0; 3], [0.0; 3], [0.0; 3], [0.0, 0.0, h.0, h.1]);
        assert!((q.euler_angles().2 + 30f64.to_radians()).abs() < 1e-9);
    }

    #[test]
    fn integrated_yaw_follows_constant_rate() {
        let g = vec![[0.0f32, 0.0, 0.5]; 101];
        let y = integrate_yaw(UnitQuaternion::identity(), &g, 100.0);
        assert!((y[100] - 0.5).abs() < 1e-6, "{}", y[100]);
    }
}
