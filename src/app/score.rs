//! Scores a dead-reckoning run against truth: our VPE and the autopilot's EKF, side by side.
//!
//! Both estimates and the truth are compared as displacements from the start of the scored
//! interval (the anchor), so a constant offset between the EKF frame and the truth's frame
//! does not count: error(t) = |(est(t) − est(t0)) − (truth(t) − truth(t0))|, horizontal.
//! Truth is SIM_STATE in SITL logs (else GPS fixes), turned into local north/east metres.

use crate::report::svg::{Plot, Series};
use std::fmt::Write as _;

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
    /// (seconds since start, our horizontal error m, EKF horizontal error m).
    pub samples: Vec<(f64, f64, Option<f64>)>,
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
    /// Truth and estimate tracks relative to the start (north, east), for plots.
    pub tracks: Tracks,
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

const EARTH_RADIUS_M: f64 = 6_378_137.0;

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
    let w = (t - a.0) as f64 / (b.0 - a.0).max(1) as f64;
    Some([0, 1, 2].map(|k| a.1[k] + (b.1[k] - a.1[k]) * w))
}

fn truth_ne(origin: &TruthSample, s: &TruthSample) -> [f64; 2] {
    [
        (s.1 - origin.1).to_radians() * EARTH_RADIUS_M,
        (s.2 - origin.2).to_radians() * EARTH_RADIUS_M * origin.1.to_radians().cos(),
    ]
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
    let mut samples = Vec::new();
    let mut tracks = Tracks::default();
    let mut path = 0.0;
    let mut prev: Option<[f64; 2]> = None;
    for s in &tr {
        let d_truth = truth_ne(t0, s);
        if let Some(p) = prev {
            path += (d_truth[0] - p[0]).hypot(d_truth[1] - p[1]);
        }
        prev = Some(d_truth);
        let Some(o) = interp_pos(ours, s.0) else {
            continue;
        };
        let d_ours = [o[0] - o0[0], o[1] - o0[1]];
        let err = (d_ours[0] - d_truth[0]).hypot(d_ours[1] - d_truth[1]);
        let ekf_err = match (e0, interp_pos(ekf, s.0)) {
            (Some(e0), Some(e)) => {
                let d = [e[0] - e0[0], e[1] - e0[1]];
                tracks.ekf.push((d[1], d[0]));
                Some((d[0] - d_truth[0]).hypot(d[1] - d_truth[1]))
            }
            _ => None,
        };
        tracks.truth.push((d_truth[1], d_truth[0]));
        tracks.ours.push((d_ours[1], d_ours[0]));
        samples.push(((s.0 - t0.0) as f64 * 1e-6, err, ekf_err));
    }
    let last = samples.last()?;
    let rms = |v: Vec<f64>| {
        (!v.is_empty()).then(|| (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt())
    };
    Some(Score {
        from_us: t0.0,
        until_us: tr.last().map(|s| s.0).unwrap_or(t0.0),
        final_m: last.1,
        rmse_m: rms(samples.iter().map(|s| s.1).collect()).unwrap_or(0.0),
        max_m: samples.iter().map(|s| s.1).fold(0.0, f64::max),
        ekf_final_m: last.2,
        ekf_rmse_m: rms(samples.iter().filter_map(|s| s.2).collect()),
        ekf_max_m: samples.iter().filter_map(|s| s.2).reduce(f64::max),
        truth_path_m: path,
        samples: samples.clone(),
        tracks,
    })
}

impl Score {
    /// A Markdown table, ours next to the EKF.
    pub fn table(&self, label: &str) -> String {
        let f = |v: Option<f64>| v.map(|x| format!("{x:.1}")).unwrap_or_else(|| "–".into());
        let mut s = String::new();
        let _ = writeln!(
            s,
            "scored {:.1} s ({:.0} m travelled), horizontal error vs truth:",
            (self.until_us - self.from_us) as f64 * 1e-6,
            self.truth_path_m
        );
        let _ = writeln!(s, "| estimate | final [m] | RMSE [m] | max [m] |");
        let _ = writeln!(s, "|---|---|---|---|");
        let _ = writeln!(
            s,
            "| {label} | {:.1} | {:.1} | {:.1} |",
            self.final_m, self.rmse_m, self.max_m
        );
        let _ = writeln!(
            s,
            "| autopilot EKF (from the log) | {} | {} | {} |",
            f(self.ekf_final_m),
            f(self.ekf_rmse_m),
            f(self.ekf_max_m)
        );
        s
    }

    /// CSV of the error over time.
    pub fn csv(&self) -> String {
        let mut s = String::from("t_s,ours_err_m,ekf_err_m\n");
        for (t, e, k) in &self.samples {
            let _ = writeln!(
                s,
                "{t:.3},{e:.3},{}",
                k.map(|v| format!("{v:.3}")).unwrap_or_default()
            );
        }
        s
    }

    /// Two SVG plots: error over time, and the tracks from above.
    pub fn plots(&self, label: &str) -> (String, String) {
        let err = Plot {
            title: "horizontal error vs truth during the denied interval".into(),
            x_label: "time since GNSS loss [s]".into(),
            y_label: "error [m]".into(),
            series: vec![
                Series::new(
                    label,
                    "#d62728",
                    self.samples.iter().map(|s| (s.0, s.1)).collect(),
                ),
                Series::new(
                    "autopilot EKF",
                    "#1f77b4",
                    self.samples
                        .iter()
                        .filter_map(|s| s.2.map(|e| (s.0, e)))
                        .collect(),
                )
                .dashed(),
            ],
            equal_aspect: false,
        };
        let map = Plot {
            title: "tracks from the GNSS loss (top view)".into(),
            x_label: "east [m]".into(),
            y_label: "north [m]".into(),
            series: vec![
                Series::new("truth", "black", self.tracks.truth.clone()),
                Series::new(label, "#d62728", self.tracks.ours.clone()),
                Series::new("autopilot EKF", "#1f77b4", self.tracks.ekf.clone()).dashed(),
            ],
            equal_aspect: true,
        };
        (err.to_svg(), map.to_svg())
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
        let deg_per_m = (1.0 / EARTH_RADIUS_M).to_degrees();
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
        assert_eq!(s.csv().lines().count(), 102);
        let (a, b) = s.plots("QuadPosNet");
        assert!(a.contains("<path") && b.contains("<path"));
    }

    #[test]
    fn no_truth_no_score() {
        assert!(score(&[], &[(0, [0.0; 3])], &[], 0, 10).is_none());
    }
}
