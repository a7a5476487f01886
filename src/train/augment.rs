//! Physics-respecting augmentation of training windows: the same flight as another IMU on the
//! same vehicle would have recorded it, with a slightly different mounting and its own biases.
//!
//! Per training window and per draw (every epoch anew), one small rotation `R` of the sensor
//! frame (a rotation vector with independent normal components of `rot_deg` std) is applied
//! to the specific force *and* the angular rate of every sample of the window (a rigid
//! misalignment rotates both vectors alike), then a constant bias per axis is added
//! (normal, `acc_bias_mps2` and `gyro_bias_dps` std). The label stays as it is: the vehicle
//! moved the same way, and the heading the heading-frame labels are taken in is the vehicle's
//! own, aligned to GT at the start of the run (`Trajectory::yaw_imu_rad`), which a mounting
//! yaw does not change. No time reversal or mirroring (not physical for specific force under
//! gravity and thrust). Validation and test windows are never augmented.

use super::SplitMix64;

/// Augmentation levels (all 0: off).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Augment {
    /// Std of each component of the misalignment rotation vector, degrees.
    pub rot_deg: f64,
    /// Std of the constant accelerometer bias per axis, m/s².
    pub acc_bias_mps2: f64,
    /// Std of the constant gyro bias per axis, deg/s.
    pub gyro_bias_dps: f64,
}

impl Augment {
    /// Whether anything is drawn at all.
    pub fn is_on(&self) -> bool {
        self.rot_deg > 0.0 || self.acc_bias_mps2 > 0.0 || self.gyro_bias_dps > 0.0
    }

    /// Short description for logs, e.g. `rot 1° acc bias 0.25 m/s² gyro bias 1°/s`.
    pub fn describe(&self) -> String {
        format!(
            "rot {}° acc bias {} m/s² gyro bias {}°/s",
            self.rot_deg, self.acc_bias_mps2, self.gyro_bias_dps
        )
    }

    /// Augments one normalised window in place (`6 × len`, channel-major as in
    /// [`crate::dataset::Windows::x`]), un-normalising with `mean`/`std` and normalising back.
    pub fn apply(
        &self,
        x: &mut [f32],
        len: usize,
        mean: &[f32; 6],
        std: &[f32; 6],
        rng: &mut Normal,
    ) {
        let d2r = std::f64::consts::PI / 180.0;
        let r = rotation([
            rng.sample() * self.rot_deg * d2r,
            rng.sample() * self.rot_deg * d2r,
            rng.sample() * self.rot_deg * d2r,
        ]);
        let mut bias = [0f64; 6];
        for (c, b) in bias.iter_mut().enumerate() {
            *b = rng.sample()
                * if c < 3 {
                    self.acc_bias_mps2
                } else {
                    self.gyro_bias_dps * d2r
                };
        }
        let raw =
            |x: &[f32], c: usize, k: usize| x[c * len + k] as f64 * std[c] as f64 + mean[c] as f64;
        for k in 0..len {
            for base in [0usize, 3] {
                let v = [raw(x, base, k), raw(x, base + 1, k), raw(x, base + 2, k)];
                for (i, row) in r.iter().enumerate() {
                    let c = base + i;
                    let w = row[0] * v[0] + row[1] * v[1] + row[2] * v[2] + bias[c];
                    x[c * len + k] = ((w - mean[c] as f64) / std[c] as f64) as f32;
                }
            }
        }
    }
}

/// Rotation matrix of a rotation vector (Rodrigues), row-major.
pub fn rotation(v: [f64; 3]) -> [[f64; 3]; 3] {
    let th = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    if th < 1e-12 {
        return [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    }
    let (x, y, z) = (v[0] / th, v[1] / th, v[2] / th);
    let (s, c) = th.sin_cos();
    let t = 1.0 - c;
    [
        [t * x * x + c, t * x * y - s * z, t * x * z + s * y],
        [t * x * y + s * z, t * y * y + c, t * y * z - s * x],
        [t * x * z - s * y, t * y * z + s * x, t * z * z + c],
    ]
}

/// Standard normal draws (Box–Muller on [`SplitMix64`]), deterministic per seed.
#[derive(Debug, Clone)]
pub struct Normal {
    rng: SplitMix64,
    spare: Option<f64>,
}

impl Normal {
    pub fn new(seed: u64) -> Self {
        Normal {
            rng: SplitMix64(seed),
            spare: None,
        }
    }

    fn uniform(&mut self) -> f64 {
        // 53 random bits in (0, 1]
        ((self.rng.next_u64() >> 11) as f64 + 1.0) / (1u64 << 53) as f64
    }

    /// One N(0, 1) draw.
    pub fn sample(&mut self) -> f64 {
        if let Some(s) = self.spare.take() {
            return s;
        }
        let (u, v) = (self.uniform(), self.uniform());
        let r = (-2.0 * u.ln()).sqrt();
        let a = 2.0 * std::f64::consts::PI * v;
        self.spare = Some(r * a.sin());
        r * a.cos()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normal_draws_have_unit_variance() {
        let mut n = Normal::new(3);
        let v: Vec<f64> = (0..20_000).map(|_| n.sample()).collect();
        let m = v.iter().sum::<f64>() / v.len() as f64;
        let var = v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len() as f64;
        assert!(m.abs() < 0.03 && (var - 1.0).abs() < 0.05, "{m} {var}");
    }

    #[test]
    fn rotation_is_orthonormal_and_turns_about_its_axis() {
        let r = rotation([0.0, 0.0, std::f64::consts::FRAC_PI_2]);
        // z by 90°: x → y
        assert!((r[1][0] - 1.0).abs() < 1e-12 && r[0][0].abs() < 1e-12);
        let r = rotation([0.01, -0.02, 0.03]);
        for i in 0..3 {
            for j in 0..3 {
                let d: f64 = (0..3).map(|k| r[i][k] * r[j][k]).sum();
                assert!((d - if i == j { 1.0 } else { 0.0 }).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn one_rotation_for_both_vectors_keeps_their_norms_and_the_angle_between_them() {
        let len = 4;
        let mean = [0.1f32, -0.2, -9.8, 0.0, 0.01, -0.02];
        let std = [2.0f32, 1.5, 4.0, 0.5, 0.3, 0.1];
        let raw: Vec<f64> = (0..6 * len)
            .map(|i| ((i * 7919) % 13) as f64 - 6.0)
            .collect();
        let mut x: Vec<f32> = (0..6 * len)
            .map(|i| ((raw[i] - mean[i / len] as f64) / std[i / len] as f64) as f32)
            .collect();
        let a = Augment {
            rot_deg: 5.0,
            ..Default::default()
        };
        a.apply(&mut x, len, &mean, &std, &mut Normal::new(1));
        let back =
            |x: &[f32], c: usize, k: usize| x[c * len + k] as f64 * std[c] as f64 + mean[c] as f64;
        for k in 0..len {
            let f0 = [raw[k], raw[len + k], raw[2 * len + k]];
            let g0 = [raw[3 * len + k], raw[4 * len + k], raw[5 * len + k]];
            let f1 = [back(&x, 0, k), back(&x, 1, k), back(&x, 2, k)];
            let g1 = [back(&x, 3, k), back(&x, 4, k), back(&x, 5, k)];
            let dot = |a: [f64; 3], b: [f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
            assert!((dot(f0, f0) - dot(f1, f1)).abs() < 1e-3);
            assert!((dot(g0, g0) - dot(g1, g1)).abs() < 1e-3);
            assert!((dot(f0, g0) - dot(f1, g1)).abs() < 1e-3);
            // and it did turn them
            assert!(dot(f0, f0) < 1e-9 || (f0[0] - f1[0]).abs() + (f0[1] - f1[1]).abs() > 1e-6);
        }
        // off: untouched
        let before = x.clone();
        Augment::default().apply(&mut x, len, &mean, &std, &mut Normal::new(1));
        for (p, q) in before.iter().zip(&x) {
            assert!((p - q).abs() < 1e-5);
        }
    }
}
