//! Dead-reckoning arithmetic: clock mapping, the position track, and the error-growth model.
//!
//! The network predicts Δp over a window of length L ending at `t_end`. Windows overlap
//! (stride < L); the navigator advances its estimate by each window's mean velocity over the
//! time since its previous estimate (see [`crate::nav`]), and keeps the result in a
//! [`Track`] that also holds the EKF's positions up to the anchor.

use std::collections::VecDeque;

/// Maps a sensor clock (the autopilot's `time_usec`/`time_boot_ms`) onto engine time.
///
/// The offset `engine − sensor` is tracked as a running minimum (the least-delayed sample
/// wins), allowed to creep up by `drift_ppm` to follow clock drift; a sensor clock that
/// jumps (reboot) by more than a second resets it.
///
/// Rate: a real autopilot's clock runs at the engine's rate, but a SITL log recorded at
/// `SIM_SPEEDUP` N advances the sensor clock N times faster than the receive times. After
/// [`RATE_BASELINE_US`] of sensor time the ratio is measured once; if it is more than 2 % off
/// 1 the map scales sensor time by it (otherwise it stays exactly 1, and the map is the plain
/// offset above), so window spans and velocities stay consistent with engine time.
#[derive(Debug, Clone)]
pub struct ClockMap {
    offset_us: Option<i64>,
    last_sensor_us: u64,
    first: Option<(u64, u64)>,
    rate: f64,
    rate_measured: bool,
}

impl Default for ClockMap {
    fn default() -> Self {
        Self {
            offset_us: None,
            last_sensor_us: 0,
            first: None,
            rate: 1.0,
            rate_measured: false,
        }
    }
}

/// Allowed drift between the autopilot's and our clock.
const DRIFT_PPM: i64 = 200;

/// Sensor time over which the engine/sensor clock rate is measured, µs.
pub const RATE_BASELINE_US: u64 = 20_000_000;

impl ClockMap {
    fn scaled(&self, sensor_us: u64) -> i64 {
        if self.rate == 1.0 {
            sensor_us as i64
        } else {
            (sensor_us as f64 * self.rate).round() as i64
        }
    }

    /// Observe a sample stamped `sensor_us` that arrived at engine time `t_us`.
    pub fn observe(&mut self, t_us: u64, sensor_us: u64) {
        let jumped = sensor_us.abs_diff(self.last_sensor_us) > 1_000_000_000
            || sensor_us.saturating_add(1_000_000) < self.last_sensor_us;
        if jumped || self.first.is_none() {
            self.first = Some((t_us, sensor_us));
            self.rate = 1.0;
            self.rate_measured = false;
            self.offset_us = None;
        }
        if let (false, Some((t0, s0))) = (self.rate_measured, self.first) {
            if sensor_us >= s0.saturating_add(RATE_BASELINE_US) {
                self.rate_measured = true;
                let r = t_us.saturating_sub(t0) as f64 / (sensor_us - s0) as f64;
                if r > 0.0 && (r - 1.0).abs() > 0.02 {
                    self.rate = r;
                    self.offset_us = None;
                }
            }
        }
        // saturating: sensor and engine times come from the wire and may be anything
        let sample = (t_us as i64).saturating_sub(self.scaled(sensor_us));
        self.offset_us = Some(match self.offset_us {
            Some(off) => {
                let dt = self
                    .scaled(sensor_us)
                    .saturating_sub(self.scaled(self.last_sensor_us));
                off.saturating_add(dt.max(0).saturating_mul(DRIFT_PPM) / 1_000_000)
                    .min(sample)
            }
            None => sample,
        });
        self.last_sensor_us = sensor_us;
    }
    /// Engine time of sensor time `sensor_us`, once an offset is known.
    pub fn to_engine(&self, sensor_us: u64) -> Option<u64> {
        self.offset_us
            .map(|off| self.scaled(sensor_us).saturating_add(off).max(0) as u64)
    }
    /// Engine µs per sensor µs (1 unless the log was sped up).
    pub fn rate(&self) -> f64 {
        self.rate
    }
    /// Forget the offset.
    pub fn reset(&mut self) {
        *self = Self::default();
    }
}

/// A bounded time series of NED positions (engine time, µs).
#[derive(Debug, Clone, Default)]
pub struct Track {
    points: VecDeque<(u64, [f64; 3])>,
    max_len: usize,
}

impl Track {
    /// A track keeping at most `max_len` points.
    pub fn new(max_len: usize) -> Self {
        Self {
            points: VecDeque::with_capacity(max_len),
            max_len,
        }
    }
    /// Append a point; points out of time order are dropped (returns false).
    pub fn push(&mut self, t_us: u64, p: [f64; 3]) -> bool {
        if self.points.back().is_some_and(|&(t, _)| t_us < t) {
            return false;
        }
        self.points.push_back((t_us, p));
        if self.points.len() > self.max_len {
            self.points.pop_front();
        }
        true
    }
    /// The last point.
    pub fn last(&self) -> Option<(u64, [f64; 3])> {
        self.points.back().copied()
    }
    /// Number of points.
    pub fn len(&self) -> usize {
        self.points.len()
    }
    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }
    /// Forget all points.
    pub fn clear(&mut self) {
        self.points.clear();
    }
    /// Drop points after `t_us` (keep the history up to the anchor).
    pub fn truncate_after(&mut self, t_us: u64) {
        while self.points.back().is_some_and(|&(t, _)| t > t_us) {
            self.points.pop_back();
        }
    }
    /// The point at `t_us`, linearly interpolated, only between two points at most `max_gap_us`
    /// apart (None outside the track or across a longer gap).
    pub fn within(&self, t_us: u64, max_gap_us: u64) -> Option<[f64; 3]> {
        let (first, last) = (self.points.front()?, self.points.back()?);
        if t_us < first.0 || t_us > last.0 {
            return None;
        }
        let i = self.points.partition_point(|&(t, _)| t <= t_us);
        let (ta, a) = self.points[i - 1];
        let Some(&(tb, b)) = self.points.get(i).filter(|_| t_us > ta) else {
            return Some(a);
        };
        if tb - ta > max_gap_us {
            return None;
        }
        let w = if tb > ta {
            (t_us - ta) as f64 / (tb - ta) as f64
        } else {
            0.0
        };
        Some(crate::interp::lerp(a, b, w))
    }
    /// Position at `t_us`, linearly interpolated; clamped to the ends.
    pub fn at(&self, t_us: u64) -> Option<[f64; 3]> {
        let (first, last) = (self.points.front()?, self.points.back()?);
        if t_us <= first.0 {
            return Some(first.1);
        }
        if t_us >= last.0 {
            return Some(last.1);
        }
        let i = self.points.partition_point(|&(t, _)| t <= t_us);
        let (ta, a) = self.points[i - 1];
        let (tb, b) = self.points[i];
        let w = if tb > ta {
            (t_us - ta) as f64 / (tb - ta) as f64
        } else {
            0.0
        };
        Some(crate::interp::lerp(a, b, w))
    }
}

/// How the estimate's uncertainty grows while dead reckoning.
///
/// Horizontal variance after `n` windows and `extra_s` of extrapolation or dropped data:
/// `σ² = σ0² + n·σw² + (v_err·extra_s)²` — independent per-window errors (a random walk over
/// windows) on top of the anchor's own error — plus, after `dr_s` of dead reckoning,
/// `(σ_b·dr_s)²`: the velocity bias (wind, scale) the correction left, constant over an outage,
/// grows the error linearly, not as a random walk (issue 12 item 4).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ErrorModel {
    /// Anchor error (1σ), m. ArduPilot floors per-axis errors at VISO_POS_M_NSE = 0.2 m.
    pub anchor_sigma_m: f64,
    /// Error of one window's Δp (1σ per horizontal axis), m.
    pub window_sigma_m: f64,
    /// Velocity error used for extrapolation and gaps, m/s.
    pub extrapolation_mps: f64,
    /// 1σ of the velocity bias left after the correction, per axis, m/s.
    pub velocity_bias_mps: f64,
    /// Vertical error (z is the EKF's own height), m.
    pub vertical_sigma_m: f64,
}

impl Default for ErrorModel {
    fn default() -> Self {
        Self {
            anchor_sigma_m: 0.2,
            window_sigma_m: 0.5,
            extrapolation_mps: 1.0,
            velocity_bias_mps: 0.0,
            vertical_sigma_m: 0.3,
        }
    }
}

impl ErrorModel {
    /// Horizontal 1σ after `windows` windows and `extra_s` seconds without a window.
    pub fn horizontal_sigma_m(&self, windows: u64, extra_s: f64) -> f64 {
        (self.anchor_sigma_m.powi(2)
            + windows as f64 * self.window_sigma_m.powi(2)
            + (self.extrapolation_mps * extra_s).powi(2))
        .sqrt()
    }

    /// `sigma_m` (a random-walk σ) with the velocity bias's linear growth after `dr_s` seconds
    /// of dead reckoning (sensor time) added in quadrature, m.
    pub fn with_bias_growth(&self, sigma_m: f64, dr_s: f64) -> f64 {
        sigma_m.hypot(self.velocity_bias_mps * dr_s.max(0.0))
    }

    /// The VPE covariance (upper-right triangle of the 6×6, row-major) for these sigmas.
    /// Diagonal indices are 0, 6, 11 (x, y, z) and 15, 18, 20 (roll, pitch, yaw).
    pub fn covariance(sigma_h_m: f64, sigma_v_m: f64, sigma_att_rad: f64) -> [f32; 21] {
        let mut c = [0.0f32; 21];
        let (h, v, a) = (
            sigma_h_m.powi(2) as f32,
            sigma_v_m.powi(2) as f32,
            sigma_att_rad.powi(2) as f32,
        );
        c[0] = h;
        c[6] = h;
        c[11] = v;
        c[15] = a;
        c[18] = a;
        c[20] = a;
        c
    }
}

/// Running RMS of the last `n` residuals (model vs EKF per window, while GNSS is good).
#[derive(Debug, Clone, Default)]
pub struct Residuals {
    values: VecDeque<f64>,
    cap: usize,
}

impl Residuals {
    /// Keep the last `cap` values.
    pub fn new(cap: usize) -> Self {
        Self {
            values: VecDeque::with_capacity(cap),
            cap,
        }
    }
    /// Add a residual magnitude, m.
    pub fn push(&mut self, v: f64) {
        if !v.is_finite() {
            return;
        }
        self.values.push_back(v);
        if self.values.len() > self.cap {
            self.values.pop_front();
        }
    }
    /// RMS over the kept values, if any.
    pub fn rms(&self) -> Option<f64> {
        if self.values.is_empty() {
            return None;
        }
        Some((self.values.iter().map(|v| v * v).sum::<f64>() / self.values.len() as f64).sqrt())
    }
    /// Number of values kept.
    pub fn len(&self) -> usize {
        self.values.len()
    }
    /// True when none.
    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clock_map_takes_the_least_delayed_sample() {
        let mut c = ClockMap::default();
        c.observe(10_000_500, 500); // 10 s offset, 0 delay
        c.observe(10_010_900, 10_500); // 400 µs late
                                       // the drift allowance lets the offset creep by 200 ppm of elapsed sensor time
        let t = c.to_engine(10_500).unwrap();
        assert!((10_010_500..=10_010_502).contains(&t), "{t}");
        // reboot: a sensor clock restarting from near zero after a minute is a jump
        c.observe(70_000_000, 60_000_000);
        c.observe(71_000_000, 100);
        assert_eq!(c.to_engine(100), Some(71_000_000));
    }

    #[test]
    fn clock_map_follows_a_sped_up_sensor_clock() {
        // SITL at SIM_SPEEDUP 4: 10 ms of sensor time every 2.5 ms of receive time
        let mut c = ClockMap::default();
        for k in 0..4_000u64 {
            c.observe(1_000_000 + k * 2_500, k * 10_000);
        }
        assert!((c.rate() - 0.25).abs() < 1e-3, "{}", c.rate());
        // a 1 s sensor span maps to 0.25 s of engine time
        let (a, b) = (
            c.to_engine(30_000_000).unwrap(),
            c.to_engine(31_000_000).unwrap(),
        );
        assert!((b - a).abs_diff(250_000) < 500, "{}", b - a);
        // real time stays exactly 1
        let mut r = ClockMap::default();
        for k in 0..4_000u64 {
            r.observe(5_000_000 + k * 10_000 + (k % 3) * 700, k * 10_000);
        }
        assert_eq!(r.rate(), 1.0);
        assert_eq!(r.to_engine(10_000), Some(5_010_000));
    }

    #[test]
    fn track_interpolates_and_clamps() {
        let mut t = Track::new(10);
        t.push(0, [0.0, 0.0, 0.0]);
        t.push(1_000_000, [10.0, -2.0, 1.0]);
        assert_eq!(t.at(500_000), Some([5.0, -1.0, 0.5]));
        assert_eq!(t.at(2_000_000), Some([10.0, -2.0, 1.0]));
        assert!(!t.push(10, [0.0; 3]), "out of order refused");
        t.truncate_after(0);
        assert_eq!(t.len(), 1);
    }

    #[test]
    fn track_within_interpolates_only_inside_it_and_across_short_gaps() {
        let mut t = Track::new(10);
        t.push(1_000, [0.0; 3]);
        t.push(2_000, [1.0, 2.0, 3.0]);
        t.push(10_000, [9.0, 0.0, 0.0]);
        assert_eq!(t.within(1_500, 1_000), Some([0.5, 1.0, 1.5]));
        assert_eq!(t.within(2_000, 1_000), Some([1.0, 2.0, 3.0]));
        assert_eq!(
            t.within(10_000, 1_000),
            Some([9.0, 0.0, 0.0]),
            "the last point"
        );
        assert_eq!(t.within(999, 1_000_000), None, "before the track");
        assert_eq!(t.within(10_001, 1_000_000), None, "after it: not clamped");
        assert_eq!(t.within(5_000, 1_000), None, "across an 8 ms gap");
        assert_eq!(t.within(6_000, 8_000), Some([5.0, 1.0, 1.5]));
    }

    #[test]
    fn overlapping_windows_integrate_without_double_counting() {
        // constant velocity 2 m/s north; L = 1 s, stride 0.5 s
        let mut track = Track::new(100);
        for k in 0..=4u64 {
            let t = k * 250_000;
            track.push(t, [2.0 * t as f64 * 1e-6, 0.0, 0.0]);
        }
        // anchor at t = 1 s; windows end at 1.5, 2.0, ... each Δp = 2 m over 1 s
        for k in 3..=20u64 {
            let t_end = k * 500_000;
            let base = track.at(t_end - 1_000_000).unwrap();
            track.push(t_end, [base[0] + 2.0, 0.0, 0.0]);
        }
        let (t, p) = track.last().unwrap();
        assert!((p[0] - 2.0 * t as f64 * 1e-6).abs() < 1e-9, "{p:?} at {t}");
    }

    #[test]
    fn error_grows_as_a_random_walk() {
        let m = ErrorModel::default();
        assert!((m.horizontal_sigma_m(0, 0.0) - 0.2).abs() < 1e-12);
        let s100 = m.horizontal_sigma_m(100, 0.0);
        assert!((s100 - (0.04f64 + 25.0).sqrt()).abs() < 1e-12);
        let c = ErrorModel::covariance(1.0, 0.5, 0.1);
        assert_eq!((c[0], c[6], c[11]), (1.0, 1.0, 0.25));
        assert!(c.iter().all(|v| v.is_finite()));
    }

    #[test]
    fn residual_rms() {
        let mut r = Residuals::new(2);
        r.push(3.0);
        r.push(4.0);
        r.push(f64::NAN);
        assert!((r.rms().unwrap() - 12.5f64.sqrt()).abs() < 1e-12);
        r.push(0.0);
        assert_eq!(r.len(), 2);
    }
}
