//! Resamples the autopilot's IMU stream onto the model's uniform grid and cuts windows.
//!
//! Method (documented for users): samples are kept in their own sensor time (`time_usec` /
//! `time_boot_ms`) and linearly interpolated onto a grid at the model's `rate_hz`, component by
//! component. ArduPilot sends its IMU already low-pass filtered (INS_ACCEL_FILTER /
//! INS_GYRO_FILTER, 20 Hz by default) at 50–400 Hz, so interpolating to 120 Hz neither aliases
//! nor needs a further filter; a 50 Hz stream is up-sampled the same way. Only one IMU message
//! source is used at a time (the first seen; another is taken after 1 s of silence), so
//! RAW_IMU and SCALED_IMU2 are never mixed. A gap longer than `max_gap_us`, or sensor time
//! going backwards, empties the buffer; non-finite samples are dropped and counted. A window is
//! emitted every `stride` grid samples once `len` are buffered.
//!
//! Bounded work: one sample never produces more than `len + 1` grid points. A gap that would
//! need more (a whole window interpolated across one gap, or a grid step that no longer
//! advances, as with a non-finite `rate_hz`) empties the buffer like any other gap, and sensor
//! times above [`MAX_SENSOR_T_US`] (2^53 µs, where an f64 grid stops resolving 1 µs) are dropped
//! and counted, so no input makes `push` loop for long.

use crate::regressor::{ImuWindow, WindowSpec};
use crate::types::{ImuSample, ImuSource};
use std::collections::VecDeque;

/// One window ready for the model, with its grid times (sensor clock, µs).
#[derive(Debug, Clone, PartialEq)]
pub struct TimedWindow {
    /// Grid time of the first sample, µs.
    pub start_sensor_us: u64,
    /// Grid time of the last sample, µs.
    pub end_sensor_us: u64,
    /// The samples.
    pub window: ImuWindow,
}

/// Why the window buffer was emptied or a sample dropped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct WindowStats {
    /// Input samples accepted.
    pub samples_in: u64,
    /// Grid samples produced.
    pub grid_samples: u64,
    /// Windows emitted.
    pub windows: u64,
    /// Non-finite samples dropped.
    pub non_finite: u64,
    /// Gaps longer than the limit (buffer emptied).
    pub gaps: u64,
    /// Sensor time went backwards (buffer emptied).
    pub time_reversals: u64,
    /// Samples from a second IMU source, ignored.
    pub other_source: u64,
    /// Samples with a sensor time above [`MAX_SENSOR_T_US`], dropped.
    pub bad_time: u64,
}

/// Latest sensor time a sample may carry, µs (2^53, about 285 years: beyond it the f64 grid
/// cannot step by one sample any more). RAW_IMU `time_usec` is boot or UNIX time, far below.
pub const MAX_SENSOR_T_US: u64 = 1 << 53;

/// Streaming resampler + windower.
#[derive(Debug, Clone)]
pub struct Windower {
    spec: WindowSpec,
    dt_us: f64,
    max_gap_us: u64,
    source: Option<ImuSource>,
    last_source_us: u64,
    prev: Option<ImuSample>,
    next_grid_us: f64,
    buf: VecDeque<(u64, [f32; 3], [f32; 3])>,
    since_emit: usize,
    stats: WindowStats,
}

/// Another IMU source is adopted after the current one is silent this long (sensor µs).
const SOURCE_SWITCH_US: u64 = 1_000_000;

impl Windower {
    /// A windower for `spec`; a gap above `max_gap_us` between samples restarts it.
    pub fn new(spec: WindowSpec, max_gap_us: u64) -> Self {
        Self {
            spec,
            dt_us: 1e6 / spec.rate_hz,
            max_gap_us,
            source: None,
            last_source_us: 0,
            prev: None,
            next_grid_us: 0.0,
            // the sidecar bounds `len`; never reserve more than a modest buffer up front
            buf: VecDeque::with_capacity(spec.len.saturating_add(1).min(1 << 16)),
            since_emit: 0,
            stats: WindowStats::default(),
        }
    }

    /// Counters.
    pub fn stats(&self) -> WindowStats {
        self.stats
    }

    /// The window shape.
    pub fn spec(&self) -> WindowSpec {
        self.spec
    }

    /// Forget everything buffered (e.g. after an autopilot reboot).
    pub fn reset(&mut self) {
        self.prev = None;
        self.buf.clear();
        self.since_emit = 0;
    }

    /// The IMU source in use (the first seen, until it falls silent).
    pub fn source(&self) -> Option<ImuSource> {
        self.source
    }

    /// Feed one sample; returns a window when one is complete.
    pub fn push(&mut self, s: &ImuSample) -> Option<TimedWindow> {
        if !(s.acc_frd_mps2.iter().chain(&s.gyro_frd_rps)).all(|v| v.is_finite()) {
            self.stats.non_finite += 1;
            return None;
        }
        if s.sensor_t_us > MAX_SENSOR_T_US {
            self.stats.bad_time += 1;
            return None;
        }
        match self.source {
            Some(src) if src != s.source => {
                if s.sensor_t_us.saturating_sub(self.last_source_us) < SOURCE_SWITCH_US
                    && s.sensor_t_us >= self.last_source_us
                {
                    self.stats.other_source += 1;
                    return None;
                }
                self.source = Some(s.source);
                self.reset();
            }
            None => self.source = Some(s.source),
            _ => {}
        }
        self.last_source_us = s.sensor_t_us;
        self.stats.samples_in += 1;
        let Some(prev) = self.prev else {
            self.prev = Some(*s);
            self.next_grid_us = s.sensor_t_us as f64;
            return self.emit_grid_point_at(s.sensor_t_us as f64, s, s);
        };
        if s.sensor_t_us <= prev.sensor_t_us {
            if s.sensor_t_us < prev.sensor_t_us {
                self.stats.time_reversals += 1;
                self.reset();
                self.prev = Some(*s);
                self.next_grid_us = s.sensor_t_us as f64;
            }
            return None; // duplicate stamp: nothing new
        }
        // grid points due in (prev, s]: at most len + 1 are produced per sample; more (or a
        // grid that does not advance) is handled as a gap
        let due = ((s.sensor_t_us as f64 - self.next_grid_us) / self.dt_us).floor() + 1.0;
        let max_due = self.spec.len as f64 + 1.0;
        let too_many = due.is_nan() || due > max_due;
        if s.sensor_t_us - prev.sensor_t_us > self.max_gap_us || too_many {
            self.stats.gaps += 1;
            self.reset();
            self.prev = Some(*s);
            self.next_grid_us = s.sensor_t_us as f64;
            return self.emit_grid_point_at(s.sensor_t_us as f64, s, s);
        }
        self.prev = Some(*s);
        let mut out = None;
        let mut budget = self.spec.len.saturating_add(1);
        while self.next_grid_us <= s.sensor_t_us as f64 && budget > 0 {
            budget -= 1;
            let g = self.next_grid_us;
            if let Some(w) = self.emit_grid_point_at(g, &prev, s) {
                out = Some(w); // at most one per stride; keep the latest
            }
        }
        out
    }

    fn emit_grid_point_at(&mut self, g: f64, a: &ImuSample, b: &ImuSample) -> Option<TimedWindow> {
        let (ta, tb) = (a.sensor_t_us as f64, b.sensor_t_us as f64);
        let w = if tb > ta { (g - ta) / (tb - ta) } else { 0.0 };
        let lerp = |x, y| crate::interp::lerp(x, y, w).map(|v| v as f32);
        let acc = lerp(a.acc_frd_mps2, b.acc_frd_mps2);
        let gyro = lerp(a.gyro_frd_rps, b.gyro_frd_rps);
        self.buf.push_back((g.round() as u64, acc, gyro));
        if self.buf.len() > self.spec.len {
            self.buf.pop_front();
        }
        self.next_grid_us = g + self.dt_us;
        self.stats.grid_samples += 1;
        self.since_emit += 1;
        if self.buf.len() == self.spec.len && self.since_emit >= self.spec.stride {
            self.since_emit = 0;
            self.stats.windows += 1;
            let start = self.buf.front().map(|x| x.0).unwrap_or(0);
            let end = self.buf.back().map(|x| x.0).unwrap_or(0);
            return Some(TimedWindow {
                start_sensor_us: start,
                end_sensor_us: end,
                window: ImuWindow {
                    acc_frd_mps2: self.buf.iter().map(|x| x.1).collect(),
                    gyro_frd_rps: self.buf.iter().map(|x| x.2).collect(),
                },
            });
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SPEC: WindowSpec = WindowSpec {
        len: 120,
        stride: 60,
        rate_hz: 120.0,
    };

    fn sample(t_us: u64, ax: f64) -> ImuSample {
        ImuSample {
            sensor_t_us: t_us,
            acc_frd_mps2: [ax, 0.0, -9.80665],
            gyro_frd_rps: [0.0, 0.0, 0.01],
            source: ImuSource::RawImu,
        }
    }

    fn feed(
        w: &mut Windower,
        rate_hz: f64,
        seconds: f64,
        f: impl Fn(f64) -> f64,
    ) -> Vec<TimedWindow> {
        let n = (seconds * rate_hz) as u64;
        (0..=n)
            .filter_map(|k| {
                let t_us = 1_000_000 + (k as f64 * 1e6 / rate_hz).round() as u64;
                w.push(&sample(t_us, f(t_us as f64 * 1e-6)))
            })
            .collect()
    }

    #[test]
    fn windows_have_the_spec_shape_and_stride_at_any_input_rate() {
        for rate in [50.0, 120.0, 200.0, 400.0] {
            let mut w = Windower::new(SPEC, 100_000);
            let wins = feed(&mut w, rate, 5.0, |_| 0.0);
            // 5 s at 120 Hz = 601 grid samples ⇒ windows at 120, 180, ..., 600 ⇒ 9
            assert_eq!(wins.len(), 9, "rate {rate}");
            for pair in wins.windows(2) {
                let step = pair[1].end_sensor_us - pair[0].end_sensor_us;
                assert!((step as i64 - 500_000).abs() <= 1, "stride {step}");
            }
            for win in &wins {
                assert_eq!(win.window.len(), 120);
                let span = win.end_sensor_us - win.start_sensor_us;
                assert!((span as i64 - 991_667).abs() <= 2, "span {span}");
            }
        }
    }

    #[test]
    fn linear_interpolation_reproduces_a_ramp() {
        let mut w = Windower::new(SPEC, 100_000);
        let wins = feed(&mut w, 200.0, 2.0, |t| 2.0 * t);
        let win = &wins[0];
        for (k, a) in win.window.acc_frd_mps2.iter().enumerate() {
            let t = (win.start_sensor_us as f64 + k as f64 * 1e6 / 120.0) * 1e-6;
            assert!((a[0] as f64 - 2.0 * t).abs() < 1e-4, "k={k}");
        }
    }

    #[test]
    fn gaps_reversals_nan_and_second_source_are_handled() {
        let mut w = Windower::new(SPEC, 100_000);
        w.push(&sample(1_000_000, 0.0));
        w.push(&sample(1_005_000, 0.0));
        w.push(&sample(1_400_000, 0.0)); // 395 ms gap
        assert_eq!(w.stats().gaps, 1);
        w.push(&sample(1_300_000, 0.0)); // backwards
        assert_eq!(w.stats().time_reversals, 1);
        w.push(&sample(1_305_000, f64::NAN));
        assert_eq!(w.stats().non_finite, 1);
        let mut other = sample(1_310_000, 0.0);
        other.source = ImuSource::ScaledImu(2);
        w.push(&other);
        assert_eq!(w.stats().other_source, 1);
        w.push(&sample(MAX_SENSOR_T_US + 1, 0.0));
        assert_eq!(w.stats().bad_time, 1);
        // a window still comes after enough good samples
        let wins: Vec<_> = (1..=300u64)
            .filter_map(|k| w.push(&sample(1_300_000 + k * 5_000, 0.0)))
            .collect();
        assert!(!wins.is_empty());
    }

    /// Grid points produced by one `push`: never more than `len + 1`.
    fn grid_points_of(w: &mut Windower, s: &ImuSample) -> u64 {
        let before = w.stats().grid_samples;
        w.push(s);
        w.stats().grid_samples - before
    }

    #[test]
    fn an_infinite_rate_never_loops() {
        // rate_hz = inf: the grid step is 0 µs; before, the first two samples spun for ever
        let spec = WindowSpec {
            rate_hz: f64::INFINITY,
            ..SPEC
        };
        let mut w = Windower::new(spec, 100_000);
        for k in 0..50u64 {
            let n = grid_points_of(&mut w, &sample(1_000_000 + k * 5_000, 0.0));
            assert!(n <= SPEC.len as u64 + 1, "sample {k}: {n} grid points");
        }
        assert_eq!(w.stats().windows, 0);
    }

    #[test]
    fn huge_sensor_times_on_a_1khz_model_never_loop() {
        // at 2^63 µs an f64 grid cannot step 1000 µs: before, this spun for ever
        let spec = WindowSpec {
            len: 1000,
            stride: 500,
            rate_hz: 1000.0,
        };
        let mut w = Windower::new(spec, 100_000);
        for k in 0..20u64 {
            let t_us = (1u64 << 63) + k * 1_000;
            let n = grid_points_of(&mut w, &sample(t_us, 0.0));
            assert_eq!(n, 0, "sample {k}");
        }
        assert_eq!(w.stats().bad_time, 20);
        // and just below the limit the grid still advances, one point per ms
        let base = MAX_SENSOR_T_US - 1_000_000;
        grid_points_of(&mut w, &sample(base, 0.0));
        for k in 1..20u64 {
            let n = grid_points_of(&mut w, &sample(base + k * 1_000, 0.0));
            assert!(n <= 2, "sample {k}: {n} grid points");
        }
    }

    #[test]
    fn a_gap_longer_than_a_window_restarts_instead_of_interpolating_across() {
        // max gap 10 s, window 1 s: one 5 s gap would have been 600 interpolated points
        let mut w = Windower::new(SPEC, 10_000_000);
        grid_points_of(&mut w, &sample(1_000_000, 0.0));
        grid_points_of(&mut w, &sample(1_005_000, 0.0));
        let n = grid_points_of(&mut w, &sample(6_005_000, 0.0));
        assert_eq!(n, 1, "the sample after the gap starts a new grid");
        assert_eq!(w.stats().gaps, 1);
    }
}
