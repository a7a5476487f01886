//! The demo's files (CSV, two SVG plots) and its printed summary.

use super::baselines::ScoreRows;
use super::{DemoError, DemoReport};
use crate::app::score::ErrorStats;
use crate::report::svg::{Plot, Series};
use crate::sim::autopilot::{mode, Interval};
use crate::sim::{SeriesRow, SimReport};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

pub(super) fn write_outputs(
    dir: &Path,
    r: &SimReport,
    sc: &ScoreRows,
    outage: Interval,
) -> Result<Vec<PathBuf>, DemoError> {
    let w = |name: &str, text: String| -> Result<PathBuf, DemoError> {
        let p = dir.join(name);
        std::fs::write(&p, text).map_err(|e| DemoError::Io(format!("{}: {e}", p.display())))?;
        Ok(p)
    };
    let series = crate::app::sim::series_csv(r).map_err(|e| DemoError::Io(e.to_string()))?;
    let mut files = vec![w("demo.csv", series)?];
    let ne = |f: &dyn Fn(&SeriesRow) -> Option<[f64; 3]>| -> Vec<(f64, f64)> {
        r.series
            .iter()
            .filter_map(|s| f(s).map(|p| (p[1], p[0])))
            .collect()
    };
    let in_outage = |s: &SeriesRow| s.t_s >= outage.start_s && s.t_s < outage.end_s;
    let track = Plot {
        title: "ANSFL Horizontal/path_4: GNSS lost, dead reckoning (top view)".into(),
        x_label: "East (m)".into(),
        y_label: "North (m)".into(),
        equal_aspect: true,
        series: vec![
            Series::new("truth (RTK)", "#222222", ne(&|s| Some(s.truth_ned_m))),
            Series::new(
                "QuadPosNet VPE during the outage",
                "#d62728",
                ne(&|s| if in_outage(s) { s.vpe_ned_m } else { None }),
            ),
            Series::new(
                "EKF without aiding (model)",
                "#1f77b4",
                ne(&|s| if in_outage(s) { s.unaided_ned_m } else { None }),
            )
            .dashed(),
            Series::new(
                "hold last GNSS velocity",
                "#2ca02c",
                sc.cv_track.iter().map(|p| (p[1], p[0])).collect(),
            )
            .dashed(),
        ],
    };
    files.push(w("demo-track.svg", track.to_svg())?);
    let pts = |v: &[f64]| sc.t_s.iter().copied().zip(v.iter().copied()).collect();
    let cap = sc
        .vpe
        .iter()
        .chain(&sc.cv)
        .chain(&sc.unaided)
        .copied()
        .fold(1.0, f64::max);
    let err = Plot {
        title: "Horizontal error against truth during the GNSS outage".into(),
        x_label: "time (s)".into(),
        y_label: "error (m)".into(),
        equal_aspect: false,
        series: vec![
            Series::new("QuadPosNet VPE", "#d62728", pts(&sc.vpe)),
            Series::new("EKF on VPE (source set 2)", "#ff7f0e", pts(&sc.ekf)).dashed(),
            Series::new("EKF without aiding (model)", "#1f77b4", pts(&sc.unaided)),
            Series::new("hold last GNSS velocity", "#2ca02c", pts(&sc.cv)),
            Series::new(
                "pure IMU integration (shown while < 2x the others)",
                "#9467bd",
                sc.t_s
                    .iter()
                    .copied()
                    .zip(sc.ins.iter().copied())
                    .take_while(|(_, e)| *e < 2.0 * cap)
                    .collect(),
            )
            .dashed(),
        ],
    };
    files.push(w("demo-error.svg", err.to_svg())?);
    #[derive(serde::Serialize)]
    struct ErrorRow {
        #[serde(serialize_with = "crate::report::csv::dp2")]
        t_s: f64,
        #[serde(serialize_with = "crate::report::csv::dp3")]
        err_vpe_m: f64,
        #[serde(serialize_with = "crate::report::csv::dp3")]
        err_ekf_m: f64,
        #[serde(serialize_with = "crate::report::csv::dp3")]
        err_unaided_m: f64,
        #[serde(serialize_with = "crate::report::csv::dp3")]
        err_const_vel_m: f64,
        #[serde(serialize_with = "crate::report::csv::dp3")]
        err_strapdown_m: f64,
    }
    let header = [
        "t_s",
        "err_vpe_m",
        "err_ekf_m",
        "err_unaided_m",
        "err_const_vel_m",
        "err_strapdown_m",
    ];
    let rows = (0..sc.t_s.len()).map(|i| ErrorRow {
        t_s: sc.t_s[i],
        err_vpe_m: sc.vpe[i],
        err_ekf_m: sc.ekf[i],
        err_unaided_m: sc.unaided[i],
        err_const_vel_m: sc.cv[i],
        err_strapdown_m: sc.ins[i],
    });
    let csv =
        crate::report::csv::to_string(&header, rows).map_err(|e| DemoError::Io(e.to_string()))?;
    files.push(w("demo-errors.csv", csv)?);
    Ok(files)
}

/// The printed summary.
pub fn summary(r: &DemoReport) -> String {
    let mut s = String::new();
    let dur = r.outage.end_s - r.outage.start_s;
    let _ = writeln!(
        s,
        "\nGNSS outage {:.0}..{:.0} s ({dur:.0} s, {:.0} m flown) on {}; model {}",
        r.outage.start_s, r.outage.end_s, r.outage_distance_m, r.trajectory, r.model
    );
    let _ = writeln!(
        s,
        "  {:<44} {:>9} {:>9} {:>9}",
        "horizontal error vs RTK truth", "final", "RMSE", "max"
    );
    let row = |s: &mut String, name: &str, e: &ErrorStats| {
        let _ = writeln!(
            s,
            "  {:<44} {:>7.1} m {:>7.1} m {:>7.1} m",
            name, e.final_m, e.rmse_m, e.max_m
        );
    };
    row(&mut s, "QuadPosNet dead reckoning (VPE sent)", &r.vpe);
    row(
        &mut s,
        "autopilot EKF fusing it (source set 2)",
        &r.ekf_on_vpe,
    );
    row(
        &mut s,
        "no aiding: EKF drift (SITL-calibrated model)",
        &r.ekf_unaided,
    );
    row(
        &mut s,
        "no aiding: hold last GNSS velocity",
        &r.constant_velocity,
    );
    row(
        &mut s,
        "no aiding: pure IMU integration (strapdown)",
        &r.strapdown,
    );
    let _ = writeln!(
        s,
        "  42007 set 2 reached the autopilot {} after the loss; back on GPS {}; mode at the end {}{}",
        r.switch_after_s
            .map(|t| format!("{t:.2} s"))
            .unwrap_or_else(|| "never".into()),
        r.switch_back_at_s
            .map(|t| format!("at {t:.1} s"))
            .unwrap_or_else(|| "not yet when the flight ended (the daemon first blends its offset out at [switching] blend_mps)".into()),
        mode::name(r.final_mode),
        if r.failsafe { " (EKF failsafe fired)" } else { "" }
    );
    let _ = writeln!(
        s,
        "  (without the switch the EKF failsafe would have landed the copter {:.0} s into the outage)",
        crate::sim::autopilot::FAILSAFE_AFTER_US as f64 * 1e-6
    );
    let files: Vec<String> = r.files.iter().map(|p| p.display().to_string()).collect();
    let _ = writeln!(s, "  wrote {}", files.join(", "));
    let _ = writeln!(s, "  finished in {:.1} s wall time", r.wall_s);
    let _ = writeln!(
        s,
        "  data: ANSFL quadrotor dataset (Hurwitz & Klein 2023), CC BY 4.0; see data/demo/README.md"
    );
    s
}
