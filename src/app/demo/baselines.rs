//! The demo's score: the VPE, the EKF, no aiding, constant velocity and strapdown against
//! truth over the outage (absolute NED errors: the simulated vehicle flies in truth's frame).

use super::DemoError;
use crate::app::score::{horizontal_m, ErrorStats};
use crate::sim::autopilot::Interval;
use crate::sim::dataset::Dataset;
use crate::sim::{SeriesRow, SimReport};

/// The figures of `errs`; without any, a NaN final error.
pub(super) fn stats(errs: &[f64]) -> ErrorStats {
    ErrorStats::of(errs).unwrap_or(ErrorStats {
        final_m: f64::NAN,
        rmse_m: 0.0,
        max_m: 0.0,
    })
}

/// Pure IMU integration (strapdown INS, flat-earth NED, no Earth rate) of the replayed IMU
/// from `t0_s`, started from truth: position, velocity and attitude at `t0_s`. Positions at
/// every IMU row from `t0_s` on, with their times.
pub fn strapdown(d: &Dataset, t0_s: f64, t1_s: f64) -> Vec<(f64, [f64; 3])> {
    let start = d.truth_at(t0_s);
    let mut ins =
        crate::eval::ins::Strapdown::new(start.rpy_rad, start.vel_ned_mps, start.pos_ned_m);
    let dt = 1.0 / crate::sim::dataset::ANSFL_IMU_RATE_HZ;
    let mut out = Vec::new();
    for row in d.imu.iter().filter(|r| r.t_s >= t0_s && r.t_s <= t1_s) {
        out.push((row.t_s, ins.pos_ned_m()));
        ins.step(row.acc_frd_mps2, row.gyro_frd_rps, dt);
    }
    out
}

/// Score a finished run over `outage`.
pub(super) fn score(r: &SimReport, d: &Dataset, outage: Interval) -> Result<ScoreRows, DemoError> {
    let rows: Vec<&SeriesRow> = r
        .series
        .iter()
        .filter(|s| s.t_s >= outage.start_s && s.t_s < outage.end_s)
        .collect();
    let first = rows
        .first()
        .ok_or_else(|| DemoError::Failed("no samples inside the outage".into()))?;
    let t0 = first.t_s;
    let p0 = first.truth_ned_m;
    let v0 = d.truth_at(t0).vel_ned_mps;
    let ins = strapdown(d, t0, outage.end_s);
    let ins_at = |t: f64| -> [f64; 3] {
        let k = ins.partition_point(|(ti, _)| *ti <= t).saturating_sub(1);
        ins.get(k).map(|x| x.1).unwrap_or(p0)
    };
    let mut out = ScoreRows::default();
    let mut prev = p0;
    for s in rows {
        let dt = s.t_s - t0;
        let cv = [p0[0] + v0[0] * dt, p0[1] + v0[1] * dt, p0[2] + v0[2] * dt];
        let vpe = s
            .vpe_ned_m
            .ok_or_else(|| DemoError::Failed("no VPE reached the autopilot".into()))?;
        out.t_s.push(s.t_s);
        out.vpe.push(horizontal_m(vpe, s.truth_ned_m));
        out.ekf.push(horizontal_m(s.ekf_ned_m, s.truth_ned_m));
        out.unaided.push(
            s.unaided_ned_m
                .map(|u| horizontal_m(u, s.truth_ned_m))
                .unwrap_or(0.0),
        );
        out.cv.push(horizontal_m(cv, s.truth_ned_m));
        out.cv_track.push(cv);
        let ip = ins_at(s.t_s);
        out.ins.push(horizontal_m(ip, s.truth_ned_m));
        out.ins_track.push(ip);
        out.distance_m += horizontal_m(s.truth_ned_m, prev);
        prev = s.truth_ned_m;
    }
    Ok(out)
}

#[derive(Debug, Default)]
pub(super) struct ScoreRows {
    pub(super) t_s: Vec<f64>,
    pub(super) vpe: Vec<f64>,
    pub(super) ekf: Vec<f64>,
    pub(super) unaided: Vec<f64>,
    pub(super) cv: Vec<f64>,
    pub(super) cv_track: Vec<[f64; 3]>,
    pub(super) ins: Vec<f64>,
    pub(super) ins_track: Vec<[f64; 3]>,
    pub(super) distance_m: f64,
}
