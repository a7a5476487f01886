//! Statistics that can tell methods apart: mean ± sample std over seeds, the paired
//! (per test trajectory) comparison of two methods with the standard error from the seed
//! spread, and the calibration of a learned σ (share of errors within 1σ and 2σ).

/// Mean and sample standard deviation (n − 1); std 0 for one value, NaN for none.
pub fn mean_std(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    if v.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let m = v.iter().sum::<f64>() / n;
    let var = if v.len() > 1 {
        v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0)
    } else {
        0.0
    };
    (m, var.sqrt())
}

/// A difference of means between two independent sets of seeds, with its standard error
/// `sqrt(s_a²/n_a + s_b²/n_b)` (Welch). Seeds of two methods are independent trainings, so
/// they are not paired with each other; the pairing is by test trajectory.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Diff {
    /// mean(a) − mean(b), m.
    pub delta_m: f64,
    /// Standard error of `delta_m` from the seed spreads, m (0 with one seed each).
    pub se_m: f64,
}

impl Diff {
    /// Of two samples (one value per seed).
    pub fn of(a: &[f64], b: &[f64]) -> Self {
        let ((ma, sa), (mb, sb)) = (mean_std(a), mean_std(b));
        let se = (sa * sa / a.len().max(1) as f64 + sb * sb / b.len().max(1) as f64).sqrt();
        Diff {
            delta_m: ma - mb,
            se_m: se,
        }
    }
    /// The difference exceeds the seed spread: |Δ| > 2 SE (about the two-sided 95 % level;
    /// with 3–5 seeds per side Welch's t needs 2.3–2.8 for that, so this is a lenient bar),
    /// and never with a single seed on both sides (no spread known).
    pub fn exceeds_spread(&self) -> bool {
        self.se_m > 0.0 && self.delta_m.abs() > 2.0 * self.se_m
    }
}

/// Calibration counts of a learned σ: per window (the window's Δp error against its σ) and
/// over the trajectory (the position error at each window end against the accumulated
/// σ, √Σσ², i.e. assuming independent window errors), per axis.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Calibration {
    pub windows: usize,
    pub window_in_1sigma: usize,
    pub window_in_2sigma: usize,
    pub track_points: usize,
    pub track_in_1sigma: usize,
    pub track_in_2sigma: usize,
    /// Σ σ over window axes (for the mean σ), m.
    pub sum_sigma_m: f64,
    /// Σ e² over window axes (for the RMS window error), m².
    pub sum_err2_m2: f64,
}

impl Calibration {
    /// Adds one trajectory: `gt`, `pred` positions at the start and each window end (NED,
    /// m), `sigma` the per-window marginal σ in NED (m), one per window.
    pub fn add(&mut self, gt: &[[f64; 3]], pred: &[[f64; 3]], sigma: &[[f64; 3]]) {
        let mut var_acc = [0f64; 3];
        for (k, s) in sigma.iter().enumerate() {
            let (Some(g), Some(p)) = (gt.get(k + 1), pred.get(k + 1)) else {
                break;
            };
            for c in 0..3 {
                let e = (g[c] - gt[k][c]) - (p[c] - pred[k][c]);
                self.windows += 1;
                self.window_in_1sigma += usize::from(e.abs() <= s[c]);
                self.window_in_2sigma += usize::from(e.abs() <= 2.0 * s[c]);
                self.sum_sigma_m += s[c];
                self.sum_err2_m2 += e * e;
                var_acc[c] += s[c] * s[c];
                let big_e = g[c] - p[c];
                let big_s = var_acc[c].sqrt();
                self.track_points += 1;
                self.track_in_1sigma += usize::from(big_e.abs() <= big_s);
                self.track_in_2sigma += usize::from(big_e.abs() <= 2.0 * big_s);
            }
        }
    }
    /// Adds another set of counts.
    pub fn merge(&mut self, o: &Calibration) {
        self.windows += o.windows;
        self.window_in_1sigma += o.window_in_1sigma;
        self.window_in_2sigma += o.window_in_2sigma;
        self.track_points += o.track_points;
        self.track_in_1sigma += o.track_in_1sigma;
        self.track_in_2sigma += o.track_in_2sigma;
        self.sum_sigma_m += o.sum_sigma_m;
        self.sum_err2_m2 += o.sum_err2_m2;
    }
    fn pct(a: usize, n: usize) -> f64 {
        100.0 * a as f64 / n.max(1) as f64
    }
    /// Per-window shares within 1σ and 2σ, %.
    pub fn window_pct(&self) -> (f64, f64) {
        (
            Self::pct(self.window_in_1sigma, self.windows),
            Self::pct(self.window_in_2sigma, self.windows),
        )
    }
    /// Over-trajectory shares within 1σ and 2σ, %.
    pub fn track_pct(&self) -> (f64, f64) {
        (
            Self::pct(self.track_in_1sigma, self.track_points),
            Self::pct(self.track_in_2sigma, self.track_points),
        )
    }
    /// Mean σ and RMS error per window axis, m.
    pub fn mean_sigma_and_rms_m(&self) -> (f64, f64) {
        let n = self.windows.max(1) as f64;
        (self.sum_sigma_m / n, (self.sum_err2_m2 / n).sqrt())
    }
}

/// Marginal per-axis σ in NED of a heading-frame σ `[σx, σy, σz]` (independent components)
/// rotated by `yaw_rad`: var_N = c²σx² + s²σy², var_E = s²σx² + c²σy².
pub fn sigma_heading_to_ned(s: [f64; 3], yaw_rad: f64) -> [f64; 3] {
    let (sn, c) = yaw_rad.sin_cos();
    let (vx, vy) = (s[0] * s[0], s[1] * s[1]);
    [
        (c * c * vx + sn * sn * vy).sqrt(),
        (sn * sn * vx + c * c * vy).sqrt(),
        s[2],
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn welch_difference_and_its_verdict() {
        let d = Diff::of(&[10.0, 11.0, 12.0], &[15.0, 16.0, 17.0]);
        assert!((d.delta_m + 5.0).abs() < 1e-12);
        // s = 1 on both sides, n = 3: se = sqrt(2/3)
        assert!((d.se_m - (2.0f64 / 3.0).sqrt()).abs() < 1e-12);
        assert!(d.exceeds_spread());
        let d = Diff::of(&[10.0, 14.0, 12.0], &[11.0, 15.0, 13.0]);
        assert!(!d.exceeds_spread(), "{d:?}");
        // one seed each: no spread known, never "exceeds"
        assert!(!Diff::of(&[1.0], &[5.0]).exceeds_spread());
    }

    #[test]
    fn calibration_counts_windows_and_the_accumulated_track() {
        let mut c = Calibration::default();
        // two windows along north: errors +1 then +1 (track error 1, then 2), σ 1.5 each
        let gt = [[0.0; 3], [10.0, 0.0, 0.0], [20.0, 0.0, 0.0]];
        let pr = [[0.0; 3], [9.0, 0.0, 0.0], [18.0, 0.0, 0.0]];
        c.add(&gt, &pr, &[[1.5; 3], [1.5; 3]]);
        assert_eq!(c.windows, 6);
        // north: both windows within 1σ; east/down errors 0: within
        assert_eq!(c.window_pct(), (100.0, 100.0));
        // track north at window 2: error 2, σ √(2·2.25) = 2.12 → within 1σ
        assert_eq!(c.track_in_1sigma, 6);
        let mut tight = Calibration::default();
        tight.add(&gt, &pr, &[[0.5; 3], [0.5; 3]]);
        // north errors 1 > 0.5 but ≤ 1.0: outside 1σ, inside 2σ
        assert_eq!(tight.window_in_1sigma, 4);
        assert_eq!(tight.window_in_2sigma, 6);
        // track north at 2: error 2 > 2·0.71 → outside 2σ
        assert_eq!(tight.track_in_2sigma, 5);
    }

    #[test]
    fn heading_sigma_rotates_into_ned_marginals() {
        let s = sigma_heading_to_ned([3.0, 1.0, 2.0], std::f64::consts::FRAC_PI_2);
        assert!((s[0] - 1.0).abs() < 1e-12 && (s[1] - 3.0).abs() < 1e-12 && s[2] == 2.0);
        let s = sigma_heading_to_ned([3.0, 1.0, 2.0], 0.0);
        assert!((s[0] - 3.0).abs() < 1e-12 && (s[1] - 1.0).abs() < 1e-12);
    }
}
