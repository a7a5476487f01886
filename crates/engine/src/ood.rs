//! Is a window of IMU inside what the model was trained on? Each window's per-channel mean
//! and spread against the training data's per-sample statistics (the sidecar's `norm_mean` /
//! `norm_std`): a window far outside them is out of distribution, and the network's answer for
//! it is a guess (issue 12 item 4).
//!
//! The check is deliberately coarse — one mean and one spread per channel — so it costs a few
//! hundred additions per window and needs nothing a model's sidecar does not already carry.
//! While dead reckoning, every out-of-range window widens σ — its velocity is assumed wrong by
//! `velocity_sigma_mps` over its step, added linearly over the run (the errors of a sustained
//! manoeuvre need not cancel) — and the first one of a run is said as a WARNING.

use crate::regressor::ImuWindow;

/// Channel names, in the order of [`InputStats`].
pub const CHANNELS: [&str; 6] = ["acc_x", "acc_y", "acc_z", "gyro_x", "gyro_y", "gyro_z"];

/// Per-sample statistics of the training inputs, body FRD, SI units: acc x, y, z (m/s²), then
/// gyro x, y, z (rad/s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InputStats {
    /// Mean per channel.
    pub mean: [f64; 6],
    /// Standard deviation per channel (> 0).
    pub std: [f64; 6],
}

/// Limits of the check.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OodConfig {
    /// Off when false.
    pub enabled: bool,
    /// A window whose channel mean is further than this many training σ from the training
    /// mean is out of range.
    pub mean_sigmas: f64,
    /// A window whose channel spread (its own standard deviation) is more than this many times
    /// the training σ is out of range.
    pub spread_ratio: f64,
    /// Velocity error assumed for an out-of-range window, m/s.
    pub velocity_sigma_mps: f64,
}

impl Default for OodConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            mean_sigmas: 4.0,
            spread_ratio: 3.0,
            velocity_sigma_mps: 1.0,
        }
    }
}

/// Which statistic left the range.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Stat {
    /// The window's mean, in training σ from the training mean.
    Mean,
    /// The window's standard deviation, as a multiple of the training σ.
    Spread,
}

/// The worst excess of one window.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct OutOfRange {
    /// Channel name ([`CHANNELS`]).
    pub channel: &'static str,
    /// Mean or spread.
    pub stat: Stat,
    /// Its value: σ from the training mean, or the spread ratio.
    pub value: f64,
    /// The limit it passed.
    pub limit: f64,
}

impl std::fmt::Display for OutOfRange {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.stat {
            Stat::Mean => write!(
                f,
                "{} mean {:.1} σ from the training data (limit {:.1})",
                self.channel, self.value, self.limit
            ),
            Stat::Spread => write!(
                f,
                "{} spread {:.1}× the training data's (limit {:.1})",
                self.channel, self.value, self.limit
            ),
        }
    }
}

impl OutOfRange {
    /// A STATUSTEXT-sized form (`gyro_z spread 5.0x`).
    pub fn short(&self) -> String {
        match self.stat {
            Stat::Mean => format!("{} mean {:.1}sd", self.channel, self.value),
            Stat::Spread => format!("{} spread {:.1}x", self.channel, self.value),
        }
    }
}

/// The window's worst excess over the limits, or None when it is inside them (or the check
/// is off, or the window is empty or not finite).
pub fn check(stats: &InputStats, cfg: &OodConfig, w: &ImuWindow) -> Option<OutOfRange> {
    if !cfg.enabled || w.is_empty() || w.gyro_frd_rps.len() != w.len() {
        return None;
    }
    let n = w.len() as f64;
    let mut sum = [0.0f64; 6];
    let mut sum2 = [0.0f64; 6];
    for (a, g) in w.acc_frd_mps2.iter().zip(&w.gyro_frd_rps) {
        for k in 0..3 {
            let (x, y) = (f64::from(a[k]), f64::from(g[k]));
            sum[k] += x;
            sum2[k] += x * x;
            sum[k + 3] += y;
            sum2[k + 3] += y * y;
        }
    }
    // the worst excess, as a fraction over its limit
    let mut worst: Option<(f64, OutOfRange)> = None;
    for c in 0..6 {
        let sd_train = stats.std[c];
        if !(sd_train > 0.0 && sd_train.is_finite() && stats.mean[c].is_finite()) {
            continue;
        }
        let mean = sum[c] / n;
        let spread = (sum2[c] / n - mean * mean).max(0.0).sqrt();
        if !(mean.is_finite() && spread.is_finite()) {
            return None;
        }
        for (stat, value, limit) in [
            (
                Stat::Mean,
                (mean - stats.mean[c]).abs() / sd_train,
                cfg.mean_sigmas,
            ),
            (Stat::Spread, spread / sd_train, cfg.spread_ratio),
        ] {
            let excess = value / limit;
            if value > limit && worst.as_ref().is_none_or(|(e, _)| excess > *e) {
                worst = Some((
                    excess,
                    OutOfRange {
                        channel: CHANNELS[c],
                        stat,
                        value,
                        limit,
                    },
                ));
            }
        }
    }
    worst.map(|(_, o)| o)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stats() -> InputStats {
        InputStats {
            mean: [0.0, 0.0, -9.8, 0.0, 0.0, 0.0],
            std: [1.0, 0.5, 1.0, 0.2, 0.2, 0.1],
        }
    }

    fn window(acc: impl Fn(usize) -> [f32; 3], gyro: impl Fn(usize) -> [f32; 3]) -> ImuWindow {
        ImuWindow {
            acc_frd_mps2: (0..100).map(&acc).collect(),
            gyro_frd_rps: (0..100).map(&gyro).collect(),
        }
    }

    #[test]
    fn hover_is_inside_and_a_steady_tilt_or_a_shake_is_not() {
        let cfg = OodConfig::default();
        let hover = window(
            |i| [0.1 * (i as f32).sin(), 0.0, -9.8],
            |_| [0.0, 0.01, 0.0],
        );
        assert_eq!(check(&stats(), &cfg, &hover), None);
        // a steady 2.5 m/s² sideways: 5 training σ of acc_y from its mean
        let tilt = window(|_| [0.0, 2.5, -9.5], |_| [0.0; 3]);
        let o = check(&stats(), &cfg, &tilt).unwrap();
        assert_eq!((o.channel, o.stat), ("acc_y", Stat::Mean));
        assert!((o.value - 5.0).abs() < 1e-6, "{o:?}");
        assert!(o.to_string().contains("acc_y mean 5.0 σ"), "{o}");
        assert_eq!(o.short(), "acc_y mean 5.0sd");
        // yaw rate alternating ±0.5 rad/s: spread 5× the training σ, mean 0
        let shake = window(
            |_| [0.0, 0.0, -9.8],
            |i| [0.0, 0.0, if i % 2 == 0 { 0.5 } else { -0.5 }],
        );
        let o = check(&stats(), &cfg, &shake).unwrap();
        assert_eq!((o.channel, o.stat), ("gyro_z", Stat::Spread));
        assert!((o.value - 5.0).abs() < 1e-6, "{o:?}");
        // the worst of two excesses is reported; off means off
        let both = window(|_| [0.0, 2.5, -9.8], |_| [0.0, 0.0, 1.0]);
        assert_eq!(check(&stats(), &cfg, &both).unwrap().channel, "gyro_z");
        let off = OodConfig {
            enabled: false,
            ..cfg
        };
        assert_eq!(check(&stats(), &off, &both), None);
    }

    #[test]
    fn empty_or_non_finite_windows_are_not_judged() {
        let cfg = OodConfig::default();
        assert_eq!(check(&stats(), &cfg, &ImuWindow::default()), None);
        let nan = window(|_| [f32::NAN, 0.0, -9.8], |_| [0.0; 3]);
        assert_eq!(check(&stats(), &cfg, &nan), None);
        let mut bad = stats();
        bad.std = [0.0; 6];
        let tilt = window(|_| [0.0, 2.5, -9.5], |_| [0.0; 3]);
        assert_eq!(check(&bad, &cfg, &tilt), None);
    }
}
