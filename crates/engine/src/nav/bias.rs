//! The velocity calibration of the navigator: the model-vs-EKF bias (wind) or the online fit, frozen at the anchor, and the residual statistics it is judged by.

use super::*;

impl Navigator {
    /// The velocity bias (north, east m/s): frozen while dead reckoning, the running
    /// estimate while tracking ([0, 0] until enough residuals, or when disabled).
    pub fn velocity_bias_mps(&self) -> [f64; 2] {
        if self.cfg.calib.mode == CalibMode::Online {
            return self
                .calibration()
                .map(|c| c.bias_ne_mps)
                .unwrap_or([0.0; 2]);
        }
        match self.mode {
            NavMode::Tracking => self.bias_before(u64::MAX),
            _ => self.bias_ned_mps,
        }
    }

    /// The online calibration in use (`Online` mode): the live fit while tracking, the frozen
    /// one while dead reckoning (identity until enough windows).
    pub fn calibration(&self) -> Option<Calibration> {
        if self.cfg.calib.mode != CalibMode::Online {
            return None;
        }
        let c = match self.mode {
            NavMode::Tracking => self.calib.latest(),
            _ => self.calib.frozen(),
        };
        Some(c.unwrap_or(Calibration::IDENTITY))
    }

    /// Per-axis σ of one window's calibrated Δp, m, from the online fit (None in `Bias` mode
    /// or before it has windows): the residual scatter and, for the model's velocity
    /// `m_mps`, the parameters' own uncertainty, over `span_s` of engine time.
    pub(super) fn calibrated_window_sigma_m(&self, m_mps: [f64; 2], span_s: f64) -> Option<f64> {
        let c = self.calibration().filter(|c| c.windows > 0)?;
        let s = c.residual_sigma_mps.hypot(c.parameter_sigma_mps(m_mps));
        Some(s * span_s)
    }

    /// Component-wise median of the velocity residuals of windows ending at or before `t_us`
    /// and within `bias_window_us` of the newest of them (a median, so that transients — a
    /// model lagging an acceleration, a gust — do not bias the constant part).
    pub(super) fn bias_before(&self, t_us: u64) -> [f64; 2] {
        if self.cfg.bias_window_us == 0 {
            return [0.0; 2];
        }
        let Some(newest) = self
            .bias_samples
            .iter()
            .rev()
            .find(|s| s.0 <= t_us)
            .map(|s| s.0)
        else {
            return [0.0; 2];
        };
        let from = newest.saturating_sub(self.cfg.bias_window_us);
        let mut covered_us = 0u64;
        let (mut n, mut e) = (Vec::with_capacity(64), Vec::with_capacity(64));
        for &(t1, span, v) in &self.bias_samples {
            if t1 > from && t1 <= newest {
                covered_us += span;
                n.push(v[0]);
                e.push(v[1]);
            }
        }
        if covered_us < self.cfg.bias_min_us {
            return [0.0; 2];
        }
        let b = [median(&mut n), median(&mut e)];
        if b[0].hypot(b[1]) < self.cfg.bias_min_mps {
            return [0.0; 2];
        }
        b
    }

    /// RMS per-window residual left after removing the bias from the residuals it was
    /// estimated from, m (None when no bias is applied).
    pub(super) fn debiased_residual_rms_m(&self) -> Option<f64> {
        let b = self.bias_before(u64::MAX);
        if b == [0.0; 2] || self.bias_samples.len() < 10 {
            return None;
        }
        let sum: f64 = self
            .bias_samples
            .iter()
            .map(|&(_, span, v)| {
                let s = span as f64 * 1e-6;
                ((v[0] - b[0]) * s).powi(2) + ((v[1] - b[1]) * s).powi(2)
            })
            .sum();
        Some((sum / self.bias_samples.len() as f64).sqrt())
    }
}

/// Median of a non-empty slice (mean of the middle two for an even count); reorders it.
pub(super) fn median(v: &mut [f64]) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    let m = v.len() / 2;
    if v.len() % 2 == 1 {
        v[m]
    } else {
        0.5 * (v[m - 1] + v[m])
    }
}
