//! Dataset replay: a real flight's IMU and ground truth instead of a simulated vehicle (ANSFL outdoor CSV), with the one ANSFL sensor-frame → FRD conversion.
//!
//! ANSFL (Hurwitz & Klein 2023, CC BY 4.0) `IMU_k.csv` is 120 Hz Xsens DOT data in the sensor
//! frame, x forward and **z up** (so y left), specific force in m/s² with `Acc_Z ≈ +9.8` when
//! level, gyro in **deg/s**. `GT.csv` is 10 Hz RTK NED relative to the first row (Down = 0
//! there, at `height_above_takeoff` h₀ above the take-off point) plus DJI attitude in degrees.
//! [`ansfl_sensor_to_frd`] rotates sensor → body FRD (180° about x: y and z flip) and turns
//! deg/s into rad/s; nothing else converts ANSFL units. IMU time is the row index / 120 Hz
//! (some files repeat or wrap a time stamp; the sample count is right). The replay's local
//! NED origin is the take-off point: z = Down − h₀.

use super::TruthState;
use crate::engine::interp::lerp;
use std::path::{Path, PathBuf};

/// ANSFL IMU sample rate, Hz.
pub const ANSFL_IMU_RATE_HZ: f64 = 120.0;

/// The bundled demo excerpt: ANSFL `Horizontal/path_4`, `IMU_1.csv` (columns trimmed).
pub const DEMO_IMU_CSV: &str = include_str!("../../data/demo/IMU_1.csv");
/// The bundled demo excerpt: ANSFL `Horizontal/path_4`, `GT.csv` (columns trimmed).
pub const DEMO_GT_CSV: &str = include_str!("../../data/demo/GT.csv");
/// Name of the bundled trajectory.
pub const DEMO_NAME: &str = "ANSFL Horizontal/path_4 (IMU_1)";

/// Why a dataset could not be read.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    /// The file could not be read.
    #[error("{path}: cannot read: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// A header is missing a column we need.
    #[error("{file}: header has no column `{column}`")]
    MissingColumn {
        /// The file.
        file: String,
        /// The column.
        column: String,
    },
    /// A row is malformed.
    #[error("{file}:{line}: {reason}")]
    BadRow {
        /// The file.
        file: String,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        reason: String,
    },
    /// Too little data to replay.
    #[error("{file}: {reason}")]
    TooShort {
        /// The file.
        file: String,
        /// What is wrong.
        reason: String,
    },
}

/// One IMU row in body FRD, SI units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuRow {
    /// Time from the start, s (row index / 120 Hz).
    pub t_s: f64,
    /// Specific force, m/s², body FRD.
    pub acc_frd_mps2: [f64; 3],
    /// Angular rate, rad/s, body FRD.
    pub gyro_frd_rps: [f64; 3],
}

/// One ground-truth row.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GtRow {
    /// Time from the start, s.
    pub t_s: f64,
    /// Position, m, NED about the take-off point.
    pub pos_ned_m: [f64; 3],
    /// Roll, pitch, heading (yaw from north), rad.
    pub rpy_rad: [f64; 3],
}

/// ANSFL sensor frame (x forward, y left, z up; deg/s) → body FRD (m/s², rad/s).
pub fn ansfl_sensor_to_frd(
    acc_sensor_mps2: [f64; 3],
    gyro_sensor_dps: [f64; 3],
) -> ([f64; 3], [f64; 3]) {
    let d = std::f64::consts::PI / 180.0;
    (
        [acc_sensor_mps2[0], -acc_sensor_mps2[1], -acc_sensor_mps2[2]],
        [
            gyro_sensor_dps[0] * d,
            -gyro_sensor_dps[1] * d,
            -gyro_sensor_dps[2] * d,
        ],
    )
}

struct Csv<'a> {
    file: &'a str,
    cols: Vec<String>,
}

impl<'a> Csv<'a> {
    fn col(&self, name: &str) -> Result<usize, DatasetError> {
        self.cols
            .iter()
            .position(|c| c.trim() == name)
            .ok_or_else(|| DatasetError::MissingColumn {
                file: self.file.into(),
                column: name.into(),
            })
    }
}

fn rows<'t>(
    file: &'t str,
    text: &'t str,
) -> Result<(Csv<'t>, impl Iterator<Item = (usize, Vec<&'t str>)>), DatasetError> {
    let mut lines = text.lines().enumerate();
    let header = loop {
        match lines.next() {
            Some((_, l)) if l.trim().is_empty() => continue,
            Some((_, l)) => break l,
            None => {
                return Err(DatasetError::TooShort {
                    file: file.into(),
                    reason: "empty file".into(),
                })
            }
        }
    };
    let cols = header
        .trim_start_matches('\u{feff}')
        .split(',')
        .map(|s| s.trim().to_string())
        .collect();
    let it = lines
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| (i + 1, l.split(',').collect::<Vec<_>>()));
    Ok((Csv { file, cols }, it))
}

fn field(file: &str, line: usize, f: &[&str], idx: usize, name: &str) -> Result<f64, DatasetError> {
    let s = f.get(idx).ok_or_else(|| DatasetError::BadRow {
        file: file.into(),
        line,
        reason: format!("missing field `{name}`"),
    })?;
    let v: f64 = s.trim().parse().map_err(|_| DatasetError::BadRow {
        file: file.into(),
        line,
        reason: format!("`{name}` = `{}` is not a number", s.trim()),
    })?;
    if !v.is_finite() {
        return Err(DatasetError::BadRow {
            file: file.into(),
            line,
            reason: format!("`{name}` is not finite"),
        });
    }
    Ok(v)
}

/// Parse an ANSFL `IMU_k.csv` (needs `Acc_X..Z`, `Gyr_X..Z`); `file` names it in errors.
pub fn parse_imu_csv(file: &str, text: &str) -> Result<Vec<ImuRow>, DatasetError> {
    let (csv, it) = rows(file, text)?;
    let names = ["Acc_X", "Acc_Y", "Acc_Z", "Gyr_X", "Gyr_Y", "Gyr_Z"];
    let idx = names
        .iter()
        .map(|n| csv.col(n))
        .collect::<Result<Vec<_>, _>>()?;
    let mut out = Vec::new();
    for (line, f) in it {
        let mut v = [0.0; 6];
        for k in 0..6 {
            v[k] = field(file, line, &f, idx[k], names[k])?;
        }
        let (acc, gyro) = ansfl_sensor_to_frd([v[0], v[1], v[2]], [v[3], v[4], v[5]]);
        out.push(ImuRow {
            t_s: out.len() as f64 / ANSFL_IMU_RATE_HZ,
            acc_frd_mps2: acc,
            gyro_frd_rps: gyro,
        });
    }
    if out.len() < 2 {
        return Err(DatasetError::TooShort {
            file: file.into(),
            reason: "fewer than 2 IMU rows".into(),
        });
    }
    Ok(out)
}

/// Parse an ANSFL `GT.csv` (needs `time`, `North`, `East`, `Down`, `height_above_takeoff(meters)`,
/// `compass_heading(degrees)`, `pitch(degrees)`, `roll(degrees)`).
pub fn parse_gt_csv(file: &str, text: &str) -> Result<Vec<GtRow>, DatasetError> {
    let (csv, it) = rows(file, text)?;
    let names = [
        "time",
        "North",
        "East",
        "Down",
        "height_above_takeoff(meters)",
        "compass_heading(degrees)",
        "pitch(degrees)",
        "roll(degrees)",
    ];
    let idx = names
        .iter()
        .map(|n| csv.col(n))
        .collect::<Result<Vec<_>, _>>()?;
    let mut out: Vec<GtRow> = Vec::new();
    let mut h0 = None;
    let mut last_heading: Option<f64> = None;
    for (line, f) in it {
        let mut v = [0.0; 8];
        for k in 0..8 {
            v[k] = field(file, line, &f, idx[k], names[k])?;
        }
        let h0 = *h0.get_or_insert(v[4]);
        if let Some(prev) = out.last() {
            if v[0] <= prev.t_s {
                return Err(DatasetError::BadRow {
                    file: file.into(),
                    line,
                    reason: format!("time {} does not increase", v[0]),
                });
            }
        }
        // unwrap the heading so interpolation never swings through 360°
        let mut heading = v[5].to_radians();
        if let Some(p) = last_heading {
            while heading - p > std::f64::consts::PI {
                heading -= 2.0 * std::f64::consts::PI;
            }
            while heading - p < -std::f64::consts::PI {
                heading += 2.0 * std::f64::consts::PI;
            }
        }
        last_heading = Some(heading);
        out.push(GtRow {
            t_s: v[0],
            pos_ned_m: [v[1], v[2], v[3] - h0],
            rpy_rad: [v[7].to_radians(), v[6].to_radians(), heading],
        });
    }
    if out.len() < 3 {
        return Err(DatasetError::TooShort {
            file: file.into(),
            reason: "fewer than 3 ground-truth rows".into(),
        });
    }
    Ok(out)
}

/// A loaded trajectory: IMU (body FRD, SI) and truth, replayable at any time.
#[derive(Debug, Clone)]
pub struct Dataset {
    /// Human-readable name.
    pub name: String,
    /// IMU rows at 120 Hz.
    pub imu: Vec<ImuRow>,
    /// Ground-truth rows at 10 Hz.
    pub gt: Vec<GtRow>,
    /// Velocity at each GT row (central differences), m/s NED.
    pub gt_vel_ned_mps: Vec<[f64; 3]>,
}

fn wrap_pi(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI) - std::f64::consts::PI
}

impl Dataset {
    /// Build from parsed rows.
    pub fn new(name: String, imu: Vec<ImuRow>, gt: Vec<GtRow>) -> Self {
        let n = gt.len();
        let gt_vel_ned_mps = (0..n)
            .map(|i| {
                let (a, b) = (i.saturating_sub(1), (i + 1).min(n - 1));
                let dt = gt[b].t_s - gt[a].t_s;
                let mut v = [0.0; 3];
                for (k, vk) in v.iter_mut().enumerate() {
                    *vk = (gt[b].pos_ned_m[k] - gt[a].pos_ned_m[k]) / dt;
                }
                v
            })
            .collect();
        Self {
            name,
            imu,
            gt,
            gt_vel_ned_mps,
        }
    }

    /// The bundled demo trajectory (ANSFL `Horizontal/path_4`).
    pub fn demo() -> Result<Self, DatasetError> {
        let imu = parse_imu_csv("data/demo/IMU_1.csv", DEMO_IMU_CSV)?;
        let gt = parse_gt_csv("data/demo/GT.csv", DEMO_GT_CSV)?;
        Ok(Self::new(DEMO_NAME.into(), imu, gt))
    }

    /// Load an ANSFL trajectory folder (`GT.csv` and `IMU_<imu>.csv`).
    pub fn load_ansfl_dir(dir: &Path, imu: u8) -> Result<Self, DatasetError> {
        let read = |p: PathBuf| {
            std::fs::read_to_string(&p)
                .map(|t| (p.clone(), t))
                .map_err(|source| DatasetError::Read { path: p, source })
        };
        let (ip, it) = read(dir.join(format!("IMU_{imu}.csv")))?;
        let (gp, gtext) = read(dir.join("GT.csv"))?;
        let imu_rows = parse_imu_csv(&ip.display().to_string(), &it)?;
        let gt = parse_gt_csv(&gp.display().to_string(), &gtext)?;
        Ok(Self::new(
            format!("{} (IMU_{imu})", dir.display()),
            imu_rows,
            gt,
        ))
    }

    /// Length of the replay: the shorter of IMU and truth, s.
    pub fn duration_s(&self) -> f64 {
        let imu_end = self.imu.last().map(|r| r.t_s).unwrap_or(0.0);
        let gt_end = self.gt.last().map(|r| r.t_s).unwrap_or(0.0);
        imu_end.min(gt_end)
    }

    /// IMU at `t_s`, linearly interpolated between 120 Hz rows (clamped at the ends).
    pub fn imu_at(&self, t_s: f64) -> ([f64; 3], [f64; 3]) {
        let x = (t_s * ANSFL_IMU_RATE_HZ).max(0.0);
        let i = (x.floor() as usize).min(self.imu.len() - 1);
        let j = (i + 1).min(self.imu.len() - 1);
        let w = (x - i as f64).clamp(0.0, 1.0);
        let (a, b) = (&self.imu[i], &self.imu[j]);
        (
            lerp(a.acc_frd_mps2, b.acc_frd_mps2, w),
            lerp(a.gyro_frd_rps, b.gyro_frd_rps, w),
        )
    }

    /// Truth at `t_s` (position, velocity and attitude interpolated between GT rows; body rates
    /// and specific force from the IMU). `t_us` of the result is `t_s` in µs.
    pub fn truth_at(&self, t_s: f64) -> TruthState {
        let g = &self.gt;
        let t = t_s.clamp(g[0].t_s, g[g.len() - 1].t_s);
        let j = g.partition_point(|r| r.t_s <= t).clamp(1, g.len() - 1);
        let i = j - 1;
        let w = ((t - g[i].t_s) / (g[j].t_s - g[i].t_s)).clamp(0.0, 1.0);
        let mut rpy = lerp(g[i].rpy_rad, g[j].rpy_rad, w);
        rpy[2] = wrap_pi(rpy[2]);
        let (acc, gyro) = self.imu_at(t_s);
        TruthState {
            t_us: (t_s.max(0.0) * 1e6).round() as u64,
            pos_ned_m: lerp(g[i].pos_ned_m, g[j].pos_ned_m, w),
            vel_ned_mps: lerp(self.gt_vel_ned_mps[i], self.gt_vel_ned_mps[j], w),
            rpy_rad: rpy,
            rate_frd_rps: gyro,
            specific_force_frd_mps2: acc,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sensor_z_up_and_deg_per_s_become_frd_and_rad_per_s() {
        // level and at rest: the sensor feels +g on its up axis; FRD feels −g on down
        let (acc, gyro) = ansfl_sensor_to_frd([0.1, 0.2, 9.8], [180.0, 90.0, -45.0]);
        assert_eq!(acc, [0.1, -0.2, -9.8]);
        let pi = std::f64::consts::PI;
        assert!((gyro[0] - pi).abs() < 1e-12);
        assert!((gyro[1] + pi / 2.0).abs() < 1e-12);
        assert!((gyro[2] - pi / 4.0).abs() < 1e-12);
    }

    #[test]
    fn bad_rows_name_file_and_line() {
        let text = "time,Acc_X,Acc_Y,Acc_Z,Gyr_X,Gyr_Y,Gyr_Z\n0,1,2,3,4,5,6\n0.008,1,x,3,4,5,6\n";
        let e = parse_imu_csv("IMU_1.csv", text).unwrap_err().to_string();
        assert!(e.contains("IMU_1.csv:3"), "{e}");
        assert!(e.contains("Acc_Y"), "{e}");
        let e = parse_imu_csv("IMU_1.csv", "time,Acc_X\n0,1\n").unwrap_err();
        assert!(matches!(e, DatasetError::MissingColumn { .. }), "{e}");
        let e = parse_imu_csv("IMU_1.csv", "").unwrap_err();
        assert!(matches!(e, DatasetError::TooShort { .. }));
        let short = "time,Acc_X,Acc_Y,Acc_Z,Gyr_X,Gyr_Y,Gyr_Z\n0,1,2,3,4,5\n";
        assert!(parse_imu_csv("f", short)
            .unwrap_err()
            .to_string()
            .contains("f:2"));
    }

    #[test]
    fn demo_excerpt_loads_and_is_consistent() {
        let d = Dataset::demo().unwrap();
        assert_eq!(d.imu.len(), 4801);
        assert_eq!(d.gt.len(), 401);
        assert!((d.duration_s() - 40.0).abs() < 1e-9);
        // z starts at −h₀ (17.3 m above take-off on path_4)
        assert!((d.gt[0].pos_ned_m[2] + 17.3).abs() < 1e-9);
        // mean specific force on body z ≈ −g (z up → FRD down)
        let mz = d.imu.iter().map(|r| r.acc_frd_mps2[2]).sum::<f64>() / d.imu.len() as f64;
        assert!((mz + 9.8).abs() < 1.0, "{mz}");
        // interpolation hits the rows
        let t = d.truth_at(1.0);
        assert_eq!(t.pos_ned_m, d.gt[10].pos_ned_m);
        let (a, _) = d.imu_at(0.5);
        assert_eq!(a, d.imu[60].acc_frd_mps2);
        // the path covers >100 m, speed about 3.7 m/s
        let end = d.gt.last().unwrap().pos_ned_m;
        assert!(end[0].hypot(end[1]) > 100.0);
    }
}
