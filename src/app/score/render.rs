//! The score as a Markdown table, a CSV of the error over time and two SVG plots.

use super::Score;
use crate::app::replay::SPEEDUP_REPORTED;
use crate::report::svg::{Plot, Series};
use std::fmt::Write as _;

impl Score {
    /// A Markdown table, ours next to the EKF.
    pub fn table(&self, label: &str) -> String {
        let f = |v: Option<f64>| v.map(|x| format!("{x:.1}")).unwrap_or_else(|| "–".into());
        let mut s = String::new();
        let rec_s = self.record_duration_s();
        let duration = match self.fc_duration_s {
            Some(fc_s) if rec_s > 0.0 && (fc_s / rec_s - 1.0).abs() > SPEEDUP_REPORTED => format!(
                "{fc_s:.1} s of FC time ({rec_s:.1} s of log time, recorded at ×{:.2})",
                fc_s / rec_s
            ),
            Some(fc_s) => format!("{fc_s:.1} s"),
            None => format!("{rec_s:.1} s"),
        };
        let _ = writeln!(
            s,
            "scored {duration} ({:.0} m travelled), horizontal error vs truth:",
            self.truth_path_m
        );
        let _ = writeln!(s, "| estimate | final [m] | RMSE [m] | max [m] |");
        let _ = writeln!(s, "|---|---|---|---|");
        let cov = if self.coverage < 0.999 {
            format!(" (estimate for {:.0} % of the time)", self.coverage * 100.0)
        } else {
            String::new()
        };
        let _ = writeln!(
            s,
            "| {label}{cov} | {:.1} | {:.1} | {:.1} |",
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

    /// CSV of the error over time (`t_s`: seconds since the start, FC time once
    /// [`Score::in_fc_time`] mapped it), to the millimetre.
    pub fn csv(&self) -> std::io::Result<String> {
        #[derive(serde::Serialize)]
        struct Row {
            #[serde(serialize_with = "crate::report::csv::dp3")]
            t_s: f64,
            #[serde(serialize_with = "crate::report::csv::opt_dp3")]
            ours_err_m: Option<f64>,
            #[serde(serialize_with = "crate::report::csv::opt_dp3")]
            ekf_err_m: Option<f64>,
        }
        let rows = self
            .samples
            .iter()
            .map(|&(t_s, ours_err_m, ekf_err_m)| Row {
                t_s,
                ours_err_m,
                ekf_err_m,
            });
        crate::report::csv::to_string(&["t_s", "ours_err_m", "ekf_err_m"], rows)
    }

    /// Two SVG plots: error over time, and the tracks from above.
    pub fn plots(&self, label: &str) -> (String, String) {
        let err = Plot {
            title: "horizontal error vs truth during the denied interval".into(),
            x_label: if self.fc_duration_s.is_some() {
                "time since GNSS loss [s, autopilot clock]".into()
            } else {
                "time since GNSS loss [s]".into()
            },
            y_label: "error [m]".into(),
            series: vec![
                Series::new(
                    label,
                    "#d62728",
                    self.samples
                        .iter()
                        .map(|s| (s.0, s.1.unwrap_or(f64::NAN)))
                        .collect(),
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
