//! Scores a dead-reckoning run against truth: our VPE and the autopilot's EKF, side by side.
//!
//! Both estimates and the truth are compared as displacements from the start of the scored
//! interval (the anchor), so a constant offset between the EKF frame and the truth's frame
//! does not count: error(t) = |(est(t) − est(t0)) − (truth(t) − truth(t0))|, horizontal.
//! Truth is SIM_STATE in SITL logs (else GPS fixes), turned into local north/east metres.
//!
//! The one scorer: [`score`] and [`normalised_errors`] here with their [`ErrorStats`] (the
//! demo and `evaluate-outages` use them too); the figures as a table, CSV and plots in
//! `render.rs`; what a log says happened (truth, the EKF, GNSS) in `reference.rs`; the
//! `replay` subcommand with scoring in `scored.rs`.

mod reference;
mod render;
mod scored;

pub use reference::{collect_reference, detect_outage, Reference, TruthSource};
pub use scored::replay_scored;

use crate::engine::geo::ne_from_lat_lon;

/// A truth sample: engine time, latitude and longitude (deg), altitude (m).
pub type TruthSample = (u64, f64, f64, f64);
/// An estimate sample: engine time, NED position (m).
pub type PosSample = (u64, [f64; 3]);

/// The errors over one interval.
#[derive(Debug, Clone, PartialEq)]
pub struct Score {
    /// Interval start (engine µs).
    pub from_us: u64,
    /// Interval end (engine µs).
    pub until_us: u64,
    /// (seconds since start, our horizontal error m, EKF horizontal error m); None where
    /// that estimate was missing.
    pub samples: Vec<(f64, Option<f64>, Option<f64>)>,
    /// Our error at the end, m.
    pub final_m: f64,
    /// Our RMS error over the interval, m.
    pub rmse_m: f64,
    /// Our largest error, m.
    pub max_m: f64,
    /// The EKF's error at the end, m.
    pub ekf_final_m: Option<f64>,
    /// The EKF's RMS error, m.
    pub ekf_rmse_m: Option<f64>,
    /// The EKF's largest error, m.
    pub ekf_max_m: Option<f64>,
    /// Distance the truth travelled in the interval, m.
    pub truth_path_m: f64,
    /// Share of truth samples for which we had an estimate.
    pub coverage: f64,
    /// Truth and estimate tracks relative to the start (north, east), for plots.
    pub tracks: Tracks,
    /// The interval in the autopilot's (FC) time, s, once [`Score::in_fc_time`] mapped it
    /// (a SITL log recorded at a speed-up: record time runs faster than flight time).
    pub fc_duration_s: Option<f64>,
}

/// Relative tracks (north, east) in metres.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Tracks {
    /// Truth.
    pub truth: Vec<(f64, f64)>,
    /// Ours.
    pub ours: Vec<(f64, f64)>,
    /// The EKF's.
    pub ekf: Vec<(f64, f64)>,
}

/// Error figures of one estimate over an interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ErrorStats {
    /// Horizontal error at the end of the interval, m.
    pub final_m: f64,
    /// RMS horizontal error over the interval, m.
    pub rmse_m: f64,
    /// Largest horizontal error over the interval, m.
    pub max_m: f64,
}

impl ErrorStats {
    /// Of errors in time order (None when there are none): the last, the RMS, the largest.
    pub fn of(errs: &[f64]) -> Option<Self> {
        Some(Self {
            final_m: *errs.last()?,
            rmse_m: (errs.iter().map(|x| x * x).sum::<f64>() / errs.len() as f64).sqrt(),
            max_m: errs.iter().copied().fold(0.0, f64::max),
        })
    }
}

/// Horizontal (north, east) distance between two positions, m.
pub fn horizontal_m<const N: usize>(a: [f64; N], b: [f64; N]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

fn interp_pos(s: &[PosSample], t: u64) -> Option<[f64; 3]> {
    let i = s.partition_point(|x| x.0 <= t);
    if i == 0 {
        return None; // before the first sample
    }
    if i == s.len() {
        // after the last sample: only if it is recent
        let last = s[i - 1];
        return (t - last.0 < 200_000).then_some(last.1);
    }
    let (a, b) = (s[i - 1], s[i]);
    if b.0 - a.0 > MAX_INTERP_GAP_US {
        return None; // no estimate across a gap: the sample counts as missing
    }
    let w = (t - a.0) as f64 / (b.0 - a.0).max(1) as f64;
    Some(crate::engine::interp::lerp(a.1, b.1, w))
}

/// Estimates further apart than this are not interpolated between, µs.
const MAX_INTERP_GAP_US: u64 = 1_000_000;

/// North/east metres of `s` from `origin` (local flat earth).
pub fn truth_ne(origin: &TruthSample, s: &TruthSample) -> [f64; 2] {
    ne_from_lat_lon(origin.1, origin.2, s.1, s.2)
}

/// Score `ours` (VPE) and `ekf` (LOCAL_POSITION_NED) against `truth` over `[from_us, until_us]`.
/// Samples are taken at the truth's times. Returns None when the interval holds no truth or
/// no estimate at its start.
pub fn score(
    truth: &[TruthSample],
    ours: &[PosSample],
    ekf: &[PosSample],
    from_us: u64,
    until_us: u64,
) -> Option<Score> {
    let tr: Vec<&TruthSample> = truth
        .iter()
        .filter(|s| s.0 >= from_us && s.0 <= until_us)
        .collect();
    let t0 = tr.first()?;
    let o0 = interp_pos(ours, t0.0)?;
    let e0 = interp_pos(ekf, t0.0);
    let mut samples: Vec<(f64, Option<f64>, Option<f64>)> = Vec::new();
    let mut tracks = Tracks::default();
    let mut path = 0.0;
    let mut prev: Option<[f64; 2]> = None;
    for s in &tr {
        let d_truth = truth_ne(t0, s);
        if let Some(p) = prev {
            path += horizontal_m(d_truth, p);
        }
        prev = Some(d_truth);
        tracks.truth.push((d_truth[1], d_truth[0]));
        let ours_err = interp_pos(ours, s.0).map(|o| {
            let d = [o[0] - o0[0], o[1] - o0[1]];
            tracks.ours.push((d[1], d[0]));
            horizontal_m(d, d_truth)
        });
        let ekf_err = match (e0, interp_pos(ekf, s.0)) {
            (Some(e0), Some(e)) => {
                let d = [e[0] - e0[0], e[1] - e0[1]];
                tracks.ekf.push((d[1], d[0]));
                Some(horizontal_m(d, d_truth))
            }
            _ => None,
        };
        samples.push(((s.0 - t0.0) as f64 * 1e-6, ours_err, ekf_err));
    }
    let ours_v: Vec<f64> = samples.iter().filter_map(|s| s.1).collect();
    let ekf_v: Vec<f64> = samples.iter().filter_map(|s| s.2).collect();
    let ours = ErrorStats::of(&ours_v)?;
    let ekf = ErrorStats::of(&ekf_v);
    Some(Score {
        from_us: t0.0,
        until_us: tr.last().map(|s| s.0).unwrap_or(t0.0),
        final_m: ours.final_m,
        rmse_m: ours.rmse_m,
        max_m: ours.max_m,
        ekf_final_m: ekf.map(|e| e.final_m),
        ekf_rmse_m: ekf.map(|e| e.rmse_m),
        ekf_max_m: ekf.map(|e| e.max_m),
        truth_path_m: path,
        coverage: ours_v.len() as f64 / samples.len().max(1) as f64,
        samples,
        tracks,
        fc_duration_s: None,
    })
}

/// Our per-axis (north, east) errors over `[from_us, until_us]`, each divided by the per-axis
/// 1σ the estimate carried (the VPE covariance's horizontal diagonal): one pair per truth
/// sample with an estimate, in time order. Errors are displacements from the interval's start,
/// as in [`score`]. The σ of a sample is the last one sent at or before it. If the covariance
/// tells the truth, each value is a standard normal draw: 68.3 % within ±1, 95.4 % within ±2.
pub fn normalised_errors(
    truth: &[TruthSample],
    ours: &[PosSample],
    sigma_m: &[(u64, f64)],
    from_us: u64,
    until_us: u64,
) -> Vec<[f64; 2]> {
    let tr: Vec<&TruthSample> = truth
        .iter()
        .filter(|s| s.0 >= from_us && s.0 <= until_us)
        .collect();
    let Some(t0) = tr.first() else {
        return Vec::new();
    };
    let Some(o0) = interp_pos(ours, t0.0) else {
        return Vec::new();
    };
    let mut out = Vec::with_capacity(tr.len());
    for s in &tr {
        let (Some(o), Some(sig)) = (interp_pos(ours, s.0), sigma_at(sigma_m, s.0)) else {
            continue;
        };
        if !(sig > 0.0 && sig.is_finite()) {
            continue;
        }
        let d_truth = truth_ne(t0, s);
        out.push([
            (o[0] - o0[0] - d_truth[0]) / sig,
            (o[1] - o0[1] - d_truth[1]) / sig,
        ]);
    }
    out
}

/// The last σ sent at or before `t`.
fn sigma_at(s: &[(u64, f64)], t: u64) -> Option<f64> {
    let i = s.partition_point(|x| x.0 <= t);
    (i > 0).then(|| s[i - 1].1)
}

impl Score {
    /// The interval's length in record (log) time, s.
    pub fn record_duration_s(&self) -> f64 {
        (self.until_us - self.from_us) as f64 * 1e-6
    }

    /// Sample times (`samples`, the CSV's `t_s`, the error plot's axis) and the scored
    /// duration in the autopilot's time, by `clock` (ATTITUDE `time_boot_ms` against record
    /// time).
    pub fn in_fc_time(&mut self, clock: &crate::eval::outages::FcClock) {
        let fc0 = clock.fc_s(self.from_us);
        for s in &mut self.samples {
            let t_us = self.from_us + (s.0 * 1e6).round() as u64;
            s.0 = clock.fc_s(t_us) - fc0;
        }
        self.fc_duration_s = Some(clock.fc_s(self.until_us) - fc0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn displacement_errors_ignore_frame_offsets() {
        // truth flies north 1 m/s for 10 s; ours is perfect but 100 m off in frame,
        // the EKF stops after 5 s
        let lat0 = -35.0;
        let deg_per_m = (1.0 / crate::engine::geo::EARTH_RADIUS_M).to_degrees();
        let truth: Vec<TruthSample> = (0..=100)
            .map(|k| (k * 100_000, lat0 + k as f64 * 0.1 * deg_per_m, 149.0, 600.0))
            .collect();
        let ours: Vec<PosSample> = (0..=100)
            .map(|k| (k * 100_000, [100.0 + k as f64 * 0.1, 7.0, -20.0]))
            .collect();
        let ekf: Vec<PosSample> = (0..=100)
            .map(|k| (k * 100_000, [(k as f64 * 0.1).min(5.0), 0.0, -20.0]))
            .collect();
        let s = score(&truth, &ours, &ekf, 0, 10_000_000).unwrap();
        assert!(s.final_m < 1e-6, "{}", s.final_m);
        assert!((s.ekf_final_m.unwrap() - 5.0).abs() < 1e-6);
        assert!((s.truth_path_m - 10.0).abs() < 1e-3);
        assert!(s
            .table("QuadPosNet")
            .contains("| autopilot EKF (from the log) | 5.0 |"));
        assert_eq!(s.csv().unwrap().lines().count(), 102);
        let (a, b) = s.plots("QuadPosNet");
        assert!(a.contains("<polyline") && b.contains("<polyline"));
    }

    #[test]
    fn no_truth_no_score() {
        assert!(score(&[], &[(0, [0.0; 3])], &[], 0, 10).is_none());
    }
}
