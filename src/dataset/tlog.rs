//! Training data from the user's own flights: MAVLink telemetry logs (`.tlog`) become
//! trajectories of IMU samples labelled with the autopilot EKF's LOCAL_POSITION_NED, kept only
//! while GNSS is healthy.
//!
//! Decoding reuses the daemon's own code: [`crate::io::tlog`] for records and
//! [`crate::mav::decode`] for every unit and frame conversion (so the IMU is already SI, body
//! FRD). One IMU stream is used (RAW_IMU = IMU0 by default). Times are the autopilot's own
//! (`time_usec` / `time_boot_ms`, both since boot), not the tlog receive times.
//!
//! Segments: GNSS is healthy while the latest GPS_RAW_INT has a 3D fix or better and is at
//! most [`MAX_GNSS_AGE_US`] old. Each healthy stretch without an IMU gap longer than
//! [`MAX_IMU_GAP_US`] and inside the span of LOCAL_POSITION_NED reports becomes one trajectory,
//! resampled to a uniform grid at `rate_hz` by linear interpolation (IMU, EKF position, and
//! ATTITUDE yaw, which plays the role of the vehicle's own heading).
//!
//! With [`TlogLabels::SimState`] (SITL tlogs, e.g. closed-loop flights) the labels are the
//! simulator's truth instead, and GNSS does not gate: the windows of a GNSS outage, where the
//! vehicle flies on a dead-reckoned estimate, are kept. SIM_STATE has no timestamp of its own;
//! its record time is put on the autopilot's clock by the ATTITUDE reports around it.

use std::path::Path;

use crate::dataset::{wrap_pi, DatasetError, Trajectory};
use crate::engine::types::{FixType, ImuSource, Input};
use crate::eval::outages::FcClock;
use crate::io::tlog::{decode_all, TlogEvent};
use crate::mav::decode::{decode, Addressing};

/// A GNSS report older than this no longer counts as healthy, µs.
pub const MAX_GNSS_AGE_US: u64 = 1_000_000;
/// An IMU gap longer than this ends a segment, µs.
pub const MAX_IMU_GAP_US: u64 = 100_000;

/// Options of [`load`].
#[derive(Debug, Clone, PartialEq)]
pub struct TlogOptions {
    /// Vehicle system id.
    pub system_id: u8,
    /// Which IMU message to use.
    pub imu: ImuSource,
    /// Grid rate, Hz (the IMU stream rate, typically 100 Hz).
    pub rate_hz: f64,
    /// Segments shorter than this many seconds are dropped.
    pub min_duration_s: f64,
    /// What labels the windows.
    pub labels: TlogLabels,
}

/// What labels a tlog's windows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum TlogLabels {
    /// The EKF's LOCAL_POSITION_NED, while GNSS is healthy (real flights).
    #[default]
    Ekf,
    /// SITL's SIM_STATE truth over the whole log, GNSS outages included.
    SimState,
}

impl Default for TlogOptions {
    fn default() -> Self {
        TlogOptions {
            system_id: 1,
            imu: ImuSource::RawImu,
            rate_hz: 100.0,
            min_duration_s: 5.0,
            labels: TlogLabels::Ekf,
        }
    }
}

#[derive(Default)]
struct Streams {
    imu: Vec<(u64, [f64; 3], [f64; 3])>,
    pos: Vec<(u64, [f64; 3])>,
    yaw: Vec<(u64, f64, f64, f64)>,
    gnss: Vec<(u64, bool)>,
    /// SIM_STATE: (record time, lat °, lon °, alt m).
    truth: Vec<(u64, f64, f64, f64)>,
    /// The autopilot's clock: (record time, ATTITUDE boot time), both µs.
    clock: Vec<(u64, u64)>,
}

/// SIM_STATE truth on the autopilot's boot clock, as NED metres from its first sample: each
/// record time is mapped by the ATTITUDE reports around it ([`FcClock`], which follows a
/// simulation's speed-up too). Samples outside those reports are dropped.
fn truth_on_boot_clock(s: &Streams) -> Vec<(u64, [f64; 3])> {
    let (Some(&(_, lat0, lon0, alt0)), Some(clock)) = (s.truth.first(), FcClock::new(&s.clock))
    else {
        return vec![];
    };
    let mut out: Vec<(u64, [f64; 3])> = Vec::with_capacity(s.truth.len());
    for &(rec_t, lat, lon, alt) in s.truth.iter().filter(|t| clock.covers(t.0)) {
        let boot_t = (clock.fc_s(rec_t) * 1e6).round() as u64;
        if out.last().is_some_and(|l| l.0 >= boot_t) {
            continue;
        }
        let [n, e] = crate::engine::geo::ne_from_lat_lon(lat0, lon0, lat, lon);
        out.push((boot_t, [n, e, alt0 - alt]));
    }
    out
}

fn lerp_at<const N: usize>(ts: &[u64], vs: &[[f64; N]], t: u64, j: &mut usize) -> Option<[f64; N]> {
    if ts.is_empty() || t < ts[0] || t > ts[ts.len() - 1] {
        return None;
    }
    while *j + 1 < ts.len() && ts[*j + 1] < t {
        *j += 1;
    }
    if *j + 1 >= ts.len() {
        return Some(vs[*j]);
    }
    let (t0, t1) = (ts[*j] as f64, ts[*j + 1] as f64);
    let f = if t1 > t0 {
        ((t as f64 - t0) / (t1 - t0)).clamp(0.0, 1.0)
    } else {
        0.0
    };
    Some(crate::engine::interp::lerp(vs[*j], vs[*j + 1], f))
}

/// Loads one tlog into zero or more trajectories named `<file stem>#<k>`.
pub fn load(path: &Path, opts: &TlogOptions) -> Result<Vec<Trajectory>, DatasetError> {
    let bytes = std::fs::read(path).map_err(|source| DatasetError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let (events, _stats) = decode_all(&bytes);
    let addr = Addressing {
        vehicle_system_id: opts.system_id,
        vehicle_component_id: 1,
        our_system_id: opts.system_id,
        our_component_id: 197,
    };
    let mut s = Streams::default();
    for ev in &events {
        let TlogEvent::Record(rec) = ev else { continue };
        // A CRC-valid frame the dialect cannot decode (e.g. COMMAND_ACK for SET_MODE, whose
        // `command` 11 is no MAV_CMD) carries nothing we use: skip it.
        let Ok(msg) = rec.frame.decode() else {
            continue;
        };
        match decode(&addr, rec.frame.system_id, rec.frame.component_id, &msg) {
            Ok(Input::Imu(i)) if i.source == opts.imu => {
                if s.imu.last().is_some_and(|l| l.0 >= i.sensor_t_us) {
                    continue; // repeated or out-of-order sample
                }
                s.imu.push((i.sensor_t_us, i.acc_frd_mps2, i.gyro_frd_rps));
            }
            Ok(Input::LocalPosition(p)) if s.pos.last().is_none_or(|l| l.0 < p.boot_t_us) => {
                s.pos.push((p.boot_t_us, p.pos_ned_m));
            }
            Ok(Input::Attitude(a)) if s.yaw.last().is_none_or(|l| l.0 < a.boot_t_us) => {
                s.yaw
                    .push((a.boot_t_us, a.roll_rad, a.pitch_rad, a.yaw_rad));
                if s.clock.last().is_none_or(|l| l.0 < rec.t_us) {
                    s.clock.push((rec.t_us, a.boot_t_us));
                }
            }
            Ok(Input::Gnss(g)) => s.gnss.push((g.sensor_t_us, g.fix >= FixType::Fix3d)),
            Ok(Input::SimTruth(t))
                if t.lat_deg.is_finite() && t.lon_deg.is_finite() && t.alt_m.is_finite() =>
            {
                s.truth.push((rec.t_us, t.lat_deg, t.lon_deg, t.alt_m));
            }
            _ => {}
        }
    }
    if s.imu.len() < 2 {
        return Err(DatasetError::BadFile {
            path: path.to_path_buf(),
            msg: format!(
                "{} {:?} samples: nothing to train on",
                s.imu.len(),
                opts.imu
            ),
        });
    }
    if opts.labels == TlogLabels::SimState {
        s.pos = truth_on_boot_clock(&s);
        if s.pos.len() < 2 {
            return Err(DatasetError::BadFile {
                path: path.to_path_buf(),
                msg: format!(
                    "{} SIM_STATE reports on the autopilot's clock ({} ATTITUDE): SIM_STATE \
                     labels need a SITL tlog with both",
                    s.pos.len(),
                    s.clock.len()
                ),
            });
        }
    }
    if s.pos.len() < 2 || s.yaw.len() < 2 {
        return Err(DatasetError::BadFile {
            path: path.to_path_buf(),
            msg: format!(
                "{} LOCAL_POSITION_NED and {} ATTITUDE reports: need both to label windows",
                s.pos.len(),
                s.yaw.len()
            ),
        });
    }
    // Unwrap yaw so it interpolates across ±π.
    let mut yaw_un = Vec::with_capacity(s.yaw.len());
    let mut acc_turn = 0.0;
    for (k, y) in s.yaw.iter().enumerate() {
        if k > 0 {
            acc_turn += wrap_pi(y.3 - s.yaw[k - 1].3);
            yaw_un.push([y.1, y.2, s.yaw[0].3 + acc_turn]);
        } else {
            yaw_un.push([y.1, y.2, y.3]);
        }
    }
    let yaw_t: Vec<u64> = s.yaw.iter().map(|y| y.0).collect();
    let pos_t: Vec<u64> = s.pos.iter().map(|p| p.0).collect();
    let pos_v: Vec<[f64; 3]> = s.pos.iter().map(|p| p.1).collect();
    let imu_t: Vec<u64> = s.imu.iter().map(|i| i.0).collect();
    let imu_v: Vec<[f64; 6]> = s
        .imu
        .iter()
        .map(|i| [i.1[0], i.1[1], i.1[2], i.2[0], i.2[1], i.2[2]])
        .collect();
    let healthy = |t: u64, g: &mut usize| -> bool {
        while *g + 1 < s.gnss.len() && s.gnss[*g + 1].0 <= t {
            *g += 1;
        }
        match s.gnss.get(*g) {
            Some(&(tg, ok)) => tg <= t && ok && t - tg <= MAX_GNSS_AGE_US,
            None => false,
        }
    };
    let dt_us = 1e6 / opts.rate_hz;
    let (t_first, t_last) = (imu_t[0], imu_t[imu_t.len() - 1]);
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().to_string())
        .unwrap_or_default();
    let mut out = Vec::new();
    let (mut ji, mut jp, mut jy, mut jg, mut jgap) = (0, 0, 0, 0, 0);
    let mut cur: Option<Trajectory> = None;
    let mut k = 0u64;
    loop {
        let t = t_first + (k as f64 * dt_us).round() as u64;
        if t > t_last {
            break;
        }
        k += 1;
        while jgap + 1 < imu_t.len() && imu_t[jgap + 1] < t {
            jgap += 1;
        }
        let gap_ok = jgap + 1 >= imu_t.len() || imu_t[jgap + 1] - imu_t[jgap] <= MAX_IMU_GAP_US;
        let labelled = match opts.labels {
            TlogLabels::Ekf => healthy(t, &mut jg),
            TlogLabels::SimState => true,
        };
        let sample = if gap_ok && labelled {
            match (
                lerp_at(&imu_t, &imu_v, t, &mut ji),
                lerp_at(&pos_t, &pos_v, t, &mut jp),
                lerp_at(&yaw_t, &yaw_un, t, &mut jy),
            ) {
                (Some(i), Some(p), Some(a)) => Some((i, p, a)),
                _ => None,
            }
        } else {
            None
        };
        match sample {
            Some((i, p, a)) => {
                let tr = cur.get_or_insert_with(|| Trajectory {
                    name: String::new(),
                    rate_hz: opts.rate_hz,
                    acc_frd_mps2: vec![],
                    gyro_frd_rps: vec![],
                    pos_ned_m: vec![],
                    yaw_imu_rad: vec![],
                    att0_rpy_rad: [a[0], a[1], wrap_pi(a[2])],
                });
                tr.acc_frd_mps2
                    .push([i[0] as f32, i[1] as f32, i[2] as f32]);
                tr.gyro_frd_rps
                    .push([i[3] as f32, i[4] as f32, i[5] as f32]);
                tr.pos_ned_m.push(p);
                tr.yaw_imu_rad.push(wrap_pi(a[2]));
            }
            None => {
                if let Some(tr) = cur.take() {
                    out.push(tr);
                }
            }
        }
    }
    if let Some(tr) = cur.take() {
        out.push(tr);
    }
    let mut kept: Vec<Trajectory> = out
        .into_iter()
        .filter(|t| t.duration_s() >= opts.min_duration_s)
        .collect();
    for (n, t) in kept.iter_mut().enumerate() {
        t.name = format!("{stem}#{n}");
        t.validate().map_err(|msg| DatasetError::BadFile {
            path: path.to_path_buf(),
            msg,
        })?;
    }
    Ok(kept)
}
