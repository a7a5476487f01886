//! `quadposnet fly --dry-run`: plan the configured periodic trajectory, check it against the
//! envelope, and write it as CSV and an SVG plot without sending anything.

use crate::app::Error;
use crate::config::Config;
use crate::engine::trajectory::{Shape, Trajectory, TrajectoryParams};
use crate::report::svg::{Plot, Series};
use std::path::{Path, PathBuf};

/// What a dry run wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct DryRunReport {
    /// Duration of the plan, s.
    pub duration_s: f64,
    /// Setpoints written.
    pub setpoints: usize,
    /// Peak speed, m/s.
    pub max_speed_mps: f64,
    /// Peak acceleration, m/s².
    pub max_accel_mps2: f64,
    /// The CSV file.
    pub csv: PathBuf,
    /// The SVG file.
    pub svg: PathBuf,
}

/// One setpoint of `trajectory.csv`: time to the ms, the rest as the f32 sent on the wire
/// (shortest form).
#[derive(serde::Serialize)]
struct SetpointRow {
    #[serde(serialize_with = "crate::report::csv::dp3")]
    t_s: f64,
    north_m: f32,
    east_m: f32,
    down_m: f32,
    vn_mps: f32,
    ve_mps: f32,
    vd_mps: f32,
    an_mps2: f32,
    ae_mps2: f32,
    ad_mps2: f32,
    yaw_rad: f32,
    type_mask: u16,
}

const SETPOINT_HEADER: &[&str] = &[
    "t_s",
    "north_m",
    "east_m",
    "down_m",
    "vn_mps",
    "ve_mps",
    "vd_mps",
    "an_mps2",
    "ae_mps2",
    "ad_mps2",
    "yaw_rad",
    "type_mask",
];

/// Plan `[trajectory]` (or `preset`) from the origin and write `trajectory.csv` and
/// `trajectory.svg` into `out_dir`, sampled at the configured setpoint rate.
pub fn dry_run(cfg: &Config, preset: Option<&str>, out_dir: &Path) -> Result<DryRunReport, Error> {
    let mut params = cfg.trajectory.params();
    if let Some(name) = preset {
        let p =
            TrajectoryParams::preset(name).ok_or_else(|| Error::UnknownPreset(name.to_string()))?;
        params = TrajectoryParams {
            heading_rad: params.heading_rad,
            ..p
        };
    }
    let traj = Trajectory::plan(params, cfg.trajectory.envelope(), [0.0; 3])
        .map_err(Error::TrajectoryRefused)?;
    std::fs::create_dir_all(out_dir).map_err(Error::write(out_dir))?;
    let dt = 1.0 / cfg.trajectory.setpoint_rate_hz;
    let n = (traj.duration_s() / dt).ceil() as usize;
    let mut rows: Vec<SetpointRow> = Vec::with_capacity(n + 1);
    let (mut vmax, mut amax) = (0.0f64, 0.0f64);
    let mut plan_pts = Vec::with_capacity(n + 1);
    for k in 0..=n {
        let t = (k as f64 * dt).min(traj.duration_s());
        let sp = traj.setpoint_at(t);
        let pp = traj.at(t);
        let norm = |v: [f64; 3]| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        vmax = vmax.max(norm(pp.vel_ned_mps));
        amax = amax.max(norm(pp.acc_ned_mps2));
        rows.push(SetpointRow {
            t_s: t,
            north_m: sp.pos_ned_m[0],
            east_m: sp.pos_ned_m[1],
            down_m: sp.pos_ned_m[2],
            vn_mps: sp.vel_ned_mps[0],
            ve_mps: sp.vel_ned_mps[1],
            vd_mps: sp.vel_ned_mps[2],
            an_mps2: sp.acc_ned_mps2[0],
            ae_mps2: sp.acc_ned_mps2[1],
            ad_mps2: sp.acc_ned_mps2[2],
            yaw_rad: sp.yaw_rad,
            type_mask: sp.type_mask,
        });
        plan_pts.push(pp);
    }
    let (hs, hc) = params.heading_rad.sin_cos();
    let (title, xl, yl, pts): (&str, &str, &str, Vec<(f64, f64)>) = match params.shape {
        Shape::Horizontal => (
            "planned horizontal sinusoid (top view)",
            "east [m]",
            "north [m]",
            plan_pts
                .iter()
                .map(|p| (p.pos_ned_m[1], p.pos_ned_m[0]))
                .collect(),
        ),
        Shape::Vertical => (
            "planned vertical sinusoid (side view)",
            "along track [m]",
            "altitude above start [m]",
            plan_pts
                .iter()
                .map(|p| (p.pos_ned_m[0] * hc + p.pos_ned_m[1] * hs, -p.pos_ned_m[2]))
                .collect(),
        ),
    };
    let plot = Plot {
        title: format!(
            "{title}: A {:.2} m, P {:.2} m, {:.1} m/s, {} legs",
            params.amplitude_m, params.peak_to_peak_m, params.speed_mps, params.legs
        ),
        x_label: xl.into(),
        y_label: yl.into(),
        series: vec![Series::new("setpoints", "#1f77b4", pts)],
        equal_aspect: true,
    };
    let csv_path = out_dir.join("trajectory.csv");
    let svg_path = out_dir.join("trajectory.svg");
    let csv =
        crate::report::csv::to_string(SETPOINT_HEADER, rows).map_err(Error::write(&csv_path))?;
    std::fs::write(&csv_path, csv).map_err(Error::write(&csv_path))?;
    std::fs::write(&svg_path, plot.to_svg()).map_err(Error::write(&svg_path))?;
    Ok(DryRunReport {
        duration_s: traj.duration_s(),
        setpoints: n + 1,
        max_speed_mps: vmax,
        max_accel_mps2: amax,
        csv: csv_path,
        svg: svg_path,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dry_run_writes_csv_and_svg_inside_limits() {
        let dir = tempfile::tempdir().unwrap();
        let cfg = Config::default();
        let r = dry_run(&cfg, Some("outdoor-vertical"), dir.path()).unwrap();
        let csv = std::fs::read_to_string(&r.csv).unwrap();
        assert_eq!(csv.lines().count(), r.setpoints + 1);
        assert!(csv.lines().nth(1).unwrap().ends_with(",2048"));
        assert!(r.max_speed_mps <= cfg.trajectory.max_speed_mps);
        assert!(std::fs::read_to_string(&r.svg)
            .unwrap()
            .contains("<polyline"));
        assert!(dry_run(&cfg, Some("nope"), dir.path()).is_err());
    }

    #[test]
    fn a_plan_outside_the_envelope_is_refused() {
        let mut cfg = Config::default();
        cfg.trajectory.speed_mps = 9.0;
        let dir = tempfile::tempdir().unwrap();
        let e = dry_run(&cfg, None, dir.path()).unwrap_err().to_string();
        assert!(e.contains("refused"), "{e}");
    }
}
