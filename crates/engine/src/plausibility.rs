//! Plausibility of dead reckoning: a clipping IMU and a speed no quadrotor of this setup flies.
//!
//! A saturated accelerometer (a hard knock, a loose mount, a ±16 g sensor pinned at its rail)
//! feeds the network windows it was never trained on, and it then regresses absurd motion with a
//! small σ. So the engine watches two things and, while dead reckoning, calls the estimate
//! untrusted (σ widened, said, VPE stopped by default) when either holds:
//! - **clipping**: the share of IMU samples with an axis at or beyond the clip limits
//!   ([`PlausibilityConfig::acc_clip_mps2`], [`PlausibilityConfig::gyro_clip_rps`]), averaged
//!   over about half a second, exceeds [`PlausibilityConfig::clip_share_limit`];
//! - **speed**: the dead-reckoned horizontal speed stays above
//!   [`PlausibilityConfig::max_speed_mps`] for [`PlausibilityConfig::hold_us`].

use crate::types::ImuSample;

/// Limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlausibilityConfig {
    /// An accelerometer axis at or beyond this is clipping, m/s² (15.5 g: a ±16 g sensor).
    pub acc_clip_mps2: f64,
    /// A gyro axis at or beyond this is clipping, rad/s (≈ 1980 °/s: a ±2000 °/s sensor).
    pub gyro_clip_rps: f64,
    /// Share of clipping samples (≈ 0.5 s average) that makes the input implausible.
    pub clip_share_limit: f64,
    /// Horizontal speed beyond which dead reckoning is implausible, m/s.
    pub max_speed_mps: f64,
    /// The speed must stay beyond the limit this long, µs.
    pub hold_us: u64,
}

impl Default for PlausibilityConfig {
    fn default() -> Self {
        Self {
            acc_clip_mps2: 15.5 * 9.80665,
            gyro_clip_rps: 34.5,
            clip_share_limit: 0.2,
            max_speed_mps: 7.5,
            hold_us: 1_000_000,
        }
    }
}

/// Time constant of the clipping share, s.
const CLIP_TAU_S: f64 = 0.5;

/// What is implausible.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Implausible {
    /// The IMU clips: this share of recent samples.
    ImuClipping {
        /// Share of clipping samples, 0–1.
        share: f64,
    },
    /// Dead reckoning says the vehicle flies this fast, m/s.
    Speed {
        /// Horizontal speed, m/s.
        speed_mps: f64,
    },
}

/// The watcher's state.
#[derive(Debug, Clone, Default)]
pub struct Plausibility {
    cfg: PlausibilityConfig,
    clip_share: f64,
    last_imu_t_us: Option<u64>,
    over_speed_since_us: Option<u64>,
    last_speed_mps: f64,
}

impl Plausibility {
    /// A watcher with these limits.
    pub fn new(cfg: PlausibilityConfig) -> Self {
        Self {
            cfg,
            ..Self::default()
        }
    }

    /// One IMU sample at engine time `t_us`.
    pub fn on_imu(&mut self, t_us: u64, s: &ImuSample) {
        let clipped = s
            .acc_frd_mps2
            .iter()
            .any(|a| a.abs() >= self.cfg.acc_clip_mps2)
            || s.gyro_frd_rps
                .iter()
                .any(|g| g.abs() >= self.cfg.gyro_clip_rps);
        let dt_s = self
            .last_imu_t_us
            .map_or(0.0, |l| t_us.saturating_sub(l) as f64 * 1e-6);
        self.last_imu_t_us = Some(t_us);
        // several samples per receive time (batched frames) still count: at least 1 ms each
        let a = 1.0 - (-(dt_s.max(1e-3)) / CLIP_TAU_S).exp();
        self.clip_share += a * (f64::from(u8::from(clipped)) - self.clip_share);
    }

    /// The dead-reckoned horizontal speed at `t_us` (None: no estimate).
    pub fn on_speed(&mut self, t_us: u64, speed_mps: Option<f64>) {
        match speed_mps.filter(|s| s.is_finite()) {
            Some(s) if s > self.cfg.max_speed_mps => {
                self.over_speed_since_us.get_or_insert(t_us);
                self.last_speed_mps = s;
            }
            _ => self.over_speed_since_us = None,
        }
    }

    /// What is implausible now, if anything.
    pub fn verdict(&self, t_us: u64) -> Option<Implausible> {
        if self.clip_share > self.cfg.clip_share_limit {
            return Some(Implausible::ImuClipping {
                share: self.clip_share,
            });
        }
        let held = self
            .over_speed_since_us
            .is_some_and(|since| t_us.saturating_sub(since) >= self.cfg.hold_us);
        held.then_some(Implausible::Speed {
            speed_mps: self.last_speed_mps,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::types::ImuSource;

    fn imu(acc_z: f64) -> ImuSample {
        ImuSample {
            sensor_t_us: 0,
            acc_frd_mps2: [0.1, -0.2, acc_z],
            gyro_frd_rps: [0.0; 3],
            source: ImuSource::RawImu,
        }
    }

    #[test]
    fn a_saturated_accelerometer_is_implausible_a_single_knock_is_not() {
        let mut p = Plausibility::new(PlausibilityConfig::default());
        let mut t = 0;
        for k in 0..400 {
            t += 5_000; // 200 Hz
            let a = if k == 200 { -32.0 * 9.80665 } else { -9.8 };
            p.on_imu(t, &imu(a));
            assert_eq!(p.verdict(t), None, "sample {k}");
        }
        for _ in 0..100 {
            t += 5_000;
            p.on_imu(t, &imu(-32.0 * 9.80665));
        }
        assert!(matches!(p.verdict(t), Some(Implausible::ImuClipping { share }) if share > 0.5));
    }

    #[test]
    fn a_speed_beyond_the_limit_must_hold() {
        let mut p = Plausibility::new(PlausibilityConfig::default());
        p.on_speed(0, Some(20.0));
        p.on_speed(900_000, Some(20.0));
        assert_eq!(p.verdict(900_000), None);
        p.on_speed(1_000_000, Some(20.0));
        assert_eq!(
            p.verdict(1_000_000),
            Some(Implausible::Speed { speed_mps: 20.0 })
        );
        p.on_speed(1_100_000, Some(3.0));
        assert_eq!(p.verdict(2_000_000), None);
        p.on_speed(2_000_000, Some(f64::NAN));
        assert_eq!(p.verdict(4_000_000), None);
    }
}
