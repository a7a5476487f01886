//! Online calibration of the network's horizontal velocity against the EKF while GNSS is good.
//!
//! For the flight in progress the navigator keeps, per window, the model's mean velocity `m`
//! and the EKF's `v` over the same span (north/east). This module fits
//!
//! ```text
//! v_n = a·m_n − c·m_e + b_n
//! v_e = c·m_n + a·m_e + b_e
//! ```
//!
//! — a scale `s = |(a, c)|` and a rotation `θ = atan2(c, a)` (the same in the heading frame and
//! in NED: plane rotations commute), and a velocity bias `b` (mostly the wind, for a network
//! that reads rotor drag). The fit is a regularised, robust least squares over the last
//! `window_us` of windows (the forgetting window): a Gaussian prior pulls `(a, c, b)` toward
//! identity `(1, 0, 0)` with the configured σ, so data that cannot tell scale from bias (a
//! hover, one straight leg) leaves the scale and rotation at identity; Huber weights keep a
//! transient (a model lagging a stop, a gust) from dragging it. Overlapping windows are
//! weighted by the share of their span that is new, so the covariance is not overconfident.
//! The covariance of the four parameters is kept: with the residual scatter it gives each
//! calibrated window velocity its own σ.
//!
//! The navigator freezes the fit at the anchor (windows before it only: after it the EKF was
//! coasting) and applies the frozen calibration to every dead-reckoned window. A drag-like term
//! is not fitted: the filter already fuses a rotor-drag velocity fitted against the EKF
//! ([`crate::drag`]).

use nalgebra::{Matrix4, Vector4};
use std::collections::VecDeque;

/// What corrects the network's velocity while dead reckoning.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CalibMode {
    /// The median velocity residual before the loss (the navigator's constant bias).
    Bias,
    /// Bias, scale and rotation fitted online ([`OnlineCalib`]).
    Online,
}

/// Online calibration settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CalibConfig {
    /// Which correction is applied.
    pub mode: CalibMode,
    /// Forgetting window: windows ending longer than this before the newest are dropped, µs
    /// of the autopilot's clock (see [`OnlineCalib::set_clock_rate`]).
    pub window_us: u64,
    /// Fewest µs (autopilot clock) of window spans before a calibration is applied (identity
    /// until then).
    pub min_us: u64,
    /// Prior σ of the scale about 1 (dimensionless).
    pub scale_sigma: f64,
    /// Prior σ of the rotation about 0, rad.
    pub rotation_sigma_rad: f64,
    /// Prior σ of each bias component about 0, m/s.
    pub bias_sigma_mps: f64,
    /// Huber threshold in units of the residual's robust σ.
    pub huber_k: f64,
}

impl Default for CalibConfig {
    fn default() -> Self {
        Self {
            mode: CalibMode::Bias,
            window_us: 120_000_000,
            min_us: 5_000_000,
            scale_sigma: 0.01,
            rotation_sigma_rad: 1f64.to_radians(),
            bias_sigma_mps: 5.0,
            huber_k: 2.0,
        }
    }
}

/// One fitted calibration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Calibration {
    /// `s·cos θ`.
    pub a: f64,
    /// `s·sin θ`.
    pub c: f64,
    /// Velocity bias (north, east), m/s of engine time (as the velocities fitted).
    pub bias_ne_mps: [f64; 2],
    /// Covariance of `(a, c, b_n, b_e)`.
    pub cov: [[f64; 4]; 4],
    /// Robust per-axis σ of the residual velocity after calibration, m/s.
    pub residual_sigma_mps: f64,
    /// Windows the fit used.
    pub windows: usize,
}

impl Calibration {
    /// No correction.
    pub const IDENTITY: Calibration = Calibration {
        a: 1.0,
        c: 0.0,
        bias_ne_mps: [0.0; 2],
        cov: [[0.0; 4]; 4],
        residual_sigma_mps: 0.0,
        windows: 0,
    };

    /// The scale `s`.
    pub fn scale(&self) -> f64 {
        self.a.hypot(self.c)
    }

    /// The rotation `θ`, rad (positive: the EKF's velocity is clockwise of the model's seen
    /// from above, i.e. toward east from north).
    pub fn rotation_rad(&self) -> f64 {
        self.c.atan2(self.a)
    }

    /// The calibrated velocity for the model's `m` (north, east).
    pub fn apply(&self, m: [f64; 2]) -> [f64; 2] {
        [
            self.a * m[0] - self.c * m[1] + self.bias_ne_mps[0],
            self.c * m[0] + self.a * m[1] + self.bias_ne_mps[1],
        ]
    }

    /// Per-axis σ of the calibrated velocity for the model's `m` that the parameters' own
    /// uncertainty contributes, m/s (the mean of the two axes' variances).
    pub fn parameter_sigma_mps(&self, m: [f64; 2]) -> f64 {
        let jn = [m[0], -m[1], 1.0, 0.0];
        let je = [m[1], m[0], 0.0, 1.0];
        let quad = |j: &[f64; 4]| {
            let mut s = 0.0;
            for (r, jr) in j.iter().enumerate() {
                for (k, jk) in j.iter().enumerate() {
                    s += jr * self.cov[r][k] * jk;
                }
            }
            s.max(0.0)
        };
        (0.5 * (quad(&jn) + quad(&je))).sqrt()
    }
}

/// One window's velocities.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Sample {
    t1_us: u64,
    span_us: u64,
    /// Weight: the share of the span not covered by the previous window (≤ 1).
    w: f64,
    m: [f64; 2],
    v: [f64; 2],
}

/// The online fit: a forgetting window of samples, the latest fit, the frozen one.
#[derive(Debug, Clone)]
pub struct OnlineCalib {
    cfg: CalibConfig,
    samples: VecDeque<Sample>,
    latest: Option<Calibration>,
    frozen: Option<Calibration>,
    /// Engine µs per autopilot µs (1 live; 1/N replaying a SITL log sped up N times).
    clock_rate: f64,
}

/// Robust σ floor, m/s: below it the Huber weights would reject ordinary noise.
const MIN_SIGMA_MPS: f64 = 0.05;

/// Reweighting passes of the robust fit.
const IRLS_PASSES: usize = 3;

impl OnlineCalib {
    /// An empty fit.
    pub fn new(cfg: CalibConfig) -> Self {
        Self {
            cfg,
            samples: VecDeque::new(),
            latest: None,
            frozen: None,
            clock_rate: 1.0,
        }
    }

    /// Engine µs per autopilot µs, as the navigator measures it: the window and the minimum
    /// are autopilot time, so a sped-up SITL log is calibrated over the seconds a live flight
    /// would be.
    pub fn set_clock_rate(&mut self, rate: f64) {
        if rate.is_finite() && rate > 0.0 {
            self.clock_rate = rate;
        }
    }

    /// The window and the minimum in engine µs.
    fn window_engine_us(&self) -> (u64, u64) {
        (
            (self.cfg.window_us as f64 * self.clock_rate) as u64,
            (self.cfg.min_us as f64 * self.clock_rate) as u64,
        )
    }

    /// Its settings.
    pub fn config(&self) -> &CalibConfig {
        &self.cfg
    }

    /// One window `[t1 − span, t1]` (engine µs): the model's mean velocity `m` and the EKF's
    /// `v`, north/east m/s. Ignored when not finite or `span_us` is 0. Refits in `Online` mode.
    pub fn observe(&mut self, t1_us: u64, span_us: u64, m: [f64; 2], v: [f64; 2]) {
        if span_us == 0 || !m.iter().chain(v.iter()).all(|x| x.is_finite()) {
            return;
        }
        let w = match self.samples.back() {
            Some(p) if t1_us > p.t1_us => (t1_us - p.t1_us) as f64 / span_us as f64,
            Some(_) => return, // not newer than the last: a replayed or reordered window
            None => 1.0,
        }
        .min(1.0);
        self.samples.push_back(Sample {
            t1_us,
            span_us,
            w,
            m,
            v,
        });
        let keep_from = t1_us.saturating_sub(self.window_engine_us().0);
        while self.samples.front().is_some_and(|s| s.t1_us <= keep_from) {
            self.samples.pop_front();
        }
        if self.cfg.mode == CalibMode::Online {
            self.latest = self.fit_before(u64::MAX);
        }
    }

    /// The fit over the windows ending at or before `t_us` (and within the forgetting window
    /// of the newest of them); None with less than `min_us` of them.
    pub fn fit_before(&self, t_us: u64) -> Option<Calibration> {
        let newest = self.samples.iter().rev().find(|s| s.t1_us <= t_us)?.t1_us;
        let (window_us, min_us) = self.window_engine_us();
        let from = newest.saturating_sub(window_us);
        let used: Vec<&Sample> = self
            .samples
            .iter()
            .filter(|s| s.t1_us > from && s.t1_us <= newest)
            .collect();
        let covered_us: u64 = used.iter().map(|s| s.span_us).sum();
        if covered_us < min_us {
            return None;
        }
        Some(self.solve(&used))
    }

    fn solve(&self, used: &[&Sample]) -> Calibration {
        let prior_sd = [
            self.cfg.scale_sigma,
            self.cfg.rotation_sigma_rad,
            self.cfg.bias_sigma_mps,
            self.cfg.bias_sigma_mps,
        ];
        let theta0 = Vector4::new(1.0, 0.0, 0.0, 0.0);
        let mut prior = Matrix4::zeros();
        for (k, sd) in prior_sd.iter().enumerate() {
            prior[(k, k)] = 1.0 / sd.max(1e-6).powi(2);
        }
        // start: the robust σ of the plain residual v − m
        let mut abs_res: Vec<f64> = used
            .iter()
            .flat_map(|s| [(s.v[0] - s.m[0]).abs(), (s.v[1] - s.m[1]).abs()])
            .collect();
        let mut sigma = robust_sigma(&mut abs_res);
        let mut huber: Vec<[f64; 2]> = vec![[1.0; 2]; used.len()];
        let mut theta = theta0;
        let mut cov = Matrix4::zeros();
        for _ in 0..IRLS_PASSES {
            let inv_var = 1.0 / (sigma * sigma);
            let mut h = prior;
            let mut g = prior * theta0;
            for (s, hw) in used.iter().zip(&huber) {
                let rows = [
                    (Vector4::new(s.m[0], -s.m[1], 1.0, 0.0), s.v[0], hw[0]),
                    (Vector4::new(s.m[1], s.m[0], 0.0, 1.0), s.v[1], hw[1]),
                ];
                for (j, y, hw) in rows {
                    let w = s.w * hw * inv_var;
                    h += j * j.transpose() * w;
                    g += j * (y * w);
                }
            }
            let Some(hi) = h.try_inverse() else {
                break;
            };
            theta = hi * g;
            cov = hi;
            let res: Vec<[f64; 2]> = used.iter().map(|s| residual(&theta, s)).collect();
            let mut abs_res: Vec<f64> = res.iter().flat_map(|r| [r[0].abs(), r[1].abs()]).collect();
            sigma = robust_sigma(&mut abs_res);
            let k = self.cfg.huber_k.max(0.5) * sigma;
            for (hw, r) in huber.iter_mut().zip(&res) {
                *hw = r.map(|x| if x.abs() <= k { 1.0 } else { k / x.abs() });
            }
        }
        let mut c = [[0.0; 4]; 4];
        for (r, row) in c.iter_mut().enumerate() {
            for (k, v) in row.iter_mut().enumerate() {
                *v = cov[(r, k)];
            }
        }
        Calibration {
            a: theta[0],
            c: theta[1],
            bias_ne_mps: [theta[2], theta[3]],
            cov: c,
            residual_sigma_mps: sigma,
            windows: used.len(),
        }
    }

    /// The fit over every window so far (`Online` mode only; None before `min_us`).
    pub fn latest(&self) -> Option<Calibration> {
        self.latest
    }

    /// Freeze the fit of the windows ending at or before `t_us` (the anchor); an identity
    /// calibration when there are too few of them.
    pub fn freeze(&mut self, t_us: u64) {
        self.frozen = Some(self.fit_before(t_us).unwrap_or(Calibration::IDENTITY));
    }

    /// GNSS is back: fit live again.
    pub fn unfreeze(&mut self) {
        self.frozen = None;
    }

    /// The frozen calibration, while dead reckoning.
    pub fn frozen(&self) -> Option<Calibration> {
        self.frozen
    }

    /// Drop every window (an autopilot reboot).
    pub fn clear(&mut self) {
        self.samples.clear();
        self.latest = None;
    }
}

fn residual(theta: &Vector4<f64>, s: &Sample) -> [f64; 2] {
    let (a, c, bn, be) = (theta[0], theta[1], theta[2], theta[3]);
    [
        s.v[0] - (a * s.m[0] - c * s.m[1] + bn),
        s.v[1] - (c * s.m[0] + a * s.m[1] + be),
    ]
}

/// 1.4826 × the median absolute value (σ of a Gaussian), floored at [`MIN_SIGMA_MPS`].
fn robust_sigma(abs: &mut [f64]) -> f64 {
    if abs.is_empty() {
        return MIN_SIGMA_MPS;
    }
    abs.sort_by(|a, b| a.total_cmp(b));
    let m = abs.len() / 2;
    let med = if abs.len() % 2 == 1 {
        abs[m]
    } else {
        0.5 * (abs[m - 1] + abs[m])
    };
    (1.4826 * med).max(MIN_SIGMA_MPS)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Online, with a weaker prior than the default (scale σ 0.1, rotation σ 0.1 rad) and a
    /// 60 s window.
    fn online() -> CalibConfig {
        CalibConfig {
            mode: CalibMode::Online,
            window_us: 60_000_000,
            scale_sigma: 0.1,
            rotation_sigma_rad: 0.1,
            ..CalibConfig::default()
        }
    }

    /// Deterministic pseudo-noise in [−1, 1].
    fn noise(k: u64) -> f64 {
        let x = (k
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407)
            >> 33) as f64
            / (1u64 << 31) as f64;
        2.0 * x - 1.0
    }

    /// Windows of 1 s every 0.5 s; the model sees `m(t)`, the EKF `R(θ)·s·m + b` (+ noise).
    fn feed(
        cal: &mut OnlineCalib,
        n: u64,
        s: f64,
        th: f64,
        b: [f64; 2],
        m: impl Fn(u64) -> [f64; 2],
    ) {
        let (sn, cs) = th.sin_cos();
        for k in 0..n {
            let mm = m(k);
            let v = [
                s * (cs * mm[0] - sn * mm[1]) + b[0] + 0.05 * noise(2 * k),
                s * (sn * mm[0] + cs * mm[1]) + b[1] + 0.05 * noise(2 * k + 1),
            ];
            cal.observe(1_000_000 + k * 500_000, 1_000_000, mm, v);
        }
    }

    /// Back and forth along a heading, then across: a periodic flight's velocities.
    fn periodic(k: u64) -> [f64; 2] {
        let t = k as f64 * 0.5;
        let along = 3.0 * (t * 0.4).sin();
        let across = 1.0 * (t * 1.3).cos();
        [along * 0.8 - across * 0.6, along * 0.6 + across * 0.8]
    }

    #[test]
    fn recovers_a_known_scale_rotation_and_bias() {
        let mut cal = OnlineCalib::new(online());
        feed(&mut cal, 120, 1.15, 0.08, [0.7, -0.4], periodic);
        let c = cal.latest().expect("60 s of windows");
        assert!((c.scale() - 1.15).abs() < 0.02, "scale {}", c.scale());
        assert!(
            (c.rotation_rad() - 0.08).abs() < 0.02,
            "rot {}",
            c.rotation_rad()
        );
        assert!((c.bias_ne_mps[0] - 0.7).abs() < 0.05, "{:?}", c.bias_ne_mps);
        assert!((c.bias_ne_mps[1] + 0.4).abs() < 0.05, "{:?}", c.bias_ne_mps);
        // applied: the model's velocity becomes the EKF's
        let v = c.apply([2.0, 0.0]);
        let want = [
            1.15 * 2.0 * 0.08f64.cos() + 0.7,
            1.15 * 2.0 * 0.08f64.sin() - 0.4,
        ];
        assert!(
            (v[0] - want[0]).abs() < 0.06 && (v[1] - want[1]).abs() < 0.06,
            "{v:?}"
        );
        // its own uncertainty is small, and grows with the speed it is applied at
        assert!(c.parameter_sigma_mps([0.0; 2]) < 0.05);
        assert!(c.parameter_sigma_mps([10.0, 0.0]) > c.parameter_sigma_mps([1.0, 0.0]));
        assert!(c.residual_sigma_mps < 0.1, "{}", c.residual_sigma_mps);
    }

    #[test]
    fn stays_at_identity_when_the_data_cannot_tell_scale_from_bias() {
        // a hover in wind: the model says 0, the EKF says 0 too, the wind is the bias alone
        let mut cal = OnlineCalib::new(online());
        feed(&mut cal, 120, 1.0, 0.0, [0.5, 0.2], |_| [0.0, 0.0]);
        let c = cal.latest().unwrap();
        assert!((c.scale() - 1.0).abs() < 1e-3, "scale {}", c.scale());
        assert!(c.rotation_rad().abs() < 1e-3, "rot {}", c.rotation_rad());
        assert!((c.bias_ne_mps[0] - 0.5).abs() < 0.03 && (c.bias_ne_mps[1] - 0.2).abs() < 0.03);
        // the unobservable scale keeps its prior: applied at speed it is the uncertain part
        assert!(c.parameter_sigma_mps([3.0, 0.0]) > 0.2);
    }

    #[test]
    fn a_transient_does_not_drag_the_fit() {
        let mut cal = OnlineCalib::new(online());
        feed(&mut cal, 120, 1.0, 0.0, [0.0, 0.0], periodic);
        // two windows where the model lags a stop by 3 m/s
        let k = 200;
        cal.observe(1_000_000 + k * 500_000, 1_000_000, [3.0, 0.0], [0.0, 0.0]);
        cal.observe(
            1_000_000 + (k + 1) * 500_000,
            1_000_000,
            [3.0, 0.0],
            [0.0, 0.0],
        );
        let c = cal.latest().unwrap();
        assert!((c.scale() - 1.0).abs() < 0.03, "scale {}", c.scale());
    }

    #[test]
    fn frozen_at_the_anchor_and_forgets_old_windows() {
        let mut cal = OnlineCalib::new(online());
        // first the model is 20 % slow, then (60 s later) exact
        feed(&mut cal, 120, 1.25, 0.0, [0.0, 0.0], periodic);
        let anchor_us = 1_000_000 + 119 * 500_000;
        cal.freeze(anchor_us);
        let frozen = cal.frozen().unwrap();
        assert!((frozen.scale() - 1.25).abs() < 0.03);
        // windows after the anchor do not move the frozen fit
        for k in 120..400u64 {
            let m = periodic(k);
            cal.observe(1_000_000 + k * 500_000, 1_000_000, m, m);
        }
        assert_eq!(cal.frozen(), Some(frozen));
        // ... but the live fit forgot the slow stretch (the window is 60 s)
        assert!((cal.latest().unwrap().scale() - 1.0).abs() < 0.02);
        cal.unfreeze();
        assert_eq!(cal.frozen(), None);
        // too little before the anchor: identity
        let mut short = OnlineCalib::new(online());
        feed(&mut short, 4, 2.0, 0.5, [1.0, 1.0], periodic);
        short.freeze(u64::MAX);
        assert_eq!(short.frozen(), Some(Calibration::IDENTITY));
    }

    #[test]
    fn the_window_is_autopilot_time() {
        // a log sped up 8 times: 60 s of autopilot time are 7.5 s of engine time
        let mut cal = OnlineCalib::new(online());
        cal.set_clock_rate(0.125);
        for k in 0..200u64 {
            let m = periodic(k);
            cal.observe(1_000_000 + k * 62_500, 125_000, m, m);
        }
        let c = cal.latest().unwrap();
        // windows every 62.5 ms over 7.5 s: 120 of them
        assert!((119..=121).contains(&c.windows), "{}", c.windows);
        // the minimum (5 s) is autopilot time too: 4 windows of 125 ms are 4 s of it
        let mut short = OnlineCalib::new(online());
        short.set_clock_rate(0.125);
        for k in 0..4u64 {
            short.observe(1_000_000 + k * 125_000, 125_000, [1.0, 0.0], [1.0, 0.0]);
        }
        assert_eq!(short.latest(), None);
        short.observe(1_500_000, 125_000, [1.0, 0.0], [1.0, 0.0]);
        assert!(short.latest().is_some());
    }

    #[test]
    fn bias_mode_does_not_fit() {
        let mut cal = OnlineCalib::new(CalibConfig::default());
        feed(&mut cal, 40, 1.2, 0.0, [0.0, 0.0], periodic);
        assert_eq!(cal.latest(), None);
        assert!(
            cal.fit_before(u64::MAX).is_some(),
            "the samples are still kept"
        );
    }
}
