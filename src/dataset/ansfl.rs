//! Loader for the ANSFL outdoor multi-IMU quadrotor set (Hurwitz & Klein 2023, CC BY 4.0).
//!
//! `Horizontal/` is the paper's D3, `Vertical/` its D2. Each `path_N/` holds `GT.csv` (10 Hz,
//! RTK NED position relative to the first row, DJI heading) and `IMU_k.csv` (Xsens DOT #k,
//! 120 Hz, acc m/s², gyro deg/s, sensor frame x-forward / y-left / z-up).
//!
//! Alignment is by row index: IMU row 12·j has the time of GT row j. The `time` column of the
//! IMU files is not used because `Vertical/path_21/IMU_1.csv` wraps to about −4289 s at data
//! row 680 and several files repeat a time stamp; the sample count is consistent with 120 Hz in
//! both cases, so the row index is the reliable clock. GT position is linearly interpolated
//! between GT rows to every IMU sample.

use std::path::Path;

use super::csv::read_table;
use super::{wrap_pi, DatasetError, Trajectory};

/// IMU sample rate of the DOT sensors.
pub const IMU_RATE_HZ: f64 = 120.0;
/// IMU samples per GT row.
pub const IMU_PER_GT: usize = 12;

/// Which DOT to read (`IMU_1` is the default, as in the paper).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ImuIndex(pub u8);

impl Default for ImuIndex {
    fn default() -> Self {
        ImuIndex(1)
    }
}

impl ImuIndex {
    /// Parses `IMU_1`..`IMU_4` or `1`..`4`.
    pub fn parse(s: &str) -> Option<Self> {
        let d = s
            .trim()
            .trim_start_matches("IMU_")
            .trim_start_matches("imu_");
        match d.parse::<u8>() {
            Ok(k @ 1..=4) => Some(ImuIndex(k)),
            _ => None,
        }
    }
    /// File stem, e.g. `IMU_1`.
    pub fn file_stem(self) -> String {
        format!("IMU_{}", self.0)
    }
}

/// One DOT sample converted to the canonical body FRD frame and SI units.
///
/// This is the only place the ANSFL sensor frame (x fwd, y left, z up; gyro in deg/s) is
/// converted: y and z flip sign, degrees become radians. Euler angles: roll keeps its sign,
/// pitch and yaw flip (a z-up yaw is counter-clockwise, NED yaw clockwise).
pub fn dot_to_frd(acc_zup_mps2: [f64; 3], gyro_zup_dps: [f64; 3]) -> ([f32; 3], [f32; 3]) {
    let d2r = std::f64::consts::PI / 180.0;
    (
        [
            acc_zup_mps2[0] as f32,
            -acc_zup_mps2[1] as f32,
            -acc_zup_mps2[2] as f32,
        ],
        [
            (gyro_zup_dps[0] * d2r) as f32,
            (-gyro_zup_dps[1] * d2r) as f32,
            (-gyro_zup_dps[2] * d2r) as f32,
        ],
    )
}

/// Loads `root/<name>` (e.g. `name = "Horizontal/path_4"`) with the given DOT.
pub fn load(root: &Path, name: &str, imu: ImuIndex) -> Result<Trajectory, DatasetError> {
    let dir = root.join(name);
    let gt = read_table(&dir.join("GT.csv"))?;
    let imu_path = dir.join(format!("{}.csv", imu.file_stem()));
    let im = read_table(&imu_path)?;
    let [gn, ge, gd, ghead] = gt.cols(["North", "East", "Down", "compass_heading(degrees)"])?;
    let [ex, ey, ez, ax, ay, az, wx, wy, wz] = im.cols([
        "Euler_X", "Euler_Y", "Euler_Z", "Acc_X", "Acc_Y", "Acc_Z", "Gyr_X", "Gyr_Y", "Gyr_Z",
    ])?;
    if gt.rows.len() < 2 {
        return Err(DatasetError::BadFile {
            path: gt.path.clone(),
            msg: format!("{} GT rows, need at least 2", gt.rows.len()),
        });
    }
    // Usable IMU samples: those that have a GT row at or after them.
    let n = im.rows.len().min(IMU_PER_GT * (gt.rows.len() - 1) + 1);
    if n < 2 {
        return Err(DatasetError::BadFile {
            path: imu_path,
            msg: format!("{} IMU rows, need at least 2", im.rows.len()),
        });
    }
    let d2r = std::f64::consts::PI / 180.0;
    let head0_rad = gt.rows[0][ghead] * d2r;
    let ez0_deg = im.rows[0][ez];
    let mut acc = Vec::with_capacity(n);
    let mut gyro = Vec::with_capacity(n);
    let mut pos = Vec::with_capacity(n);
    let mut yaw = Vec::with_capacity(n);
    for i in 0..n {
        let r = &im.rows[i];
        let (a, w) = dot_to_frd([r[ax], r[ay], r[az]], [r[wx], r[wy], r[wz]]);
        if a.iter().any(|v| v.abs() > 400.0) || w.iter().any(|v| v.abs() > 100.0) {
            return Err(im.row_error(i, format!("implausible IMU value acc={a:?} gyro={w:?}")));
        }
        acc.push(a);
        gyro.push(w);
        // Yaw: DOT z-up yaw is counter-clockwise with an arbitrary offset; align to GT at start.
        yaw.push(wrap_pi(head0_rad - (r[ez] - ez0_deg) * d2r));
        let j = i / IMU_PER_GT;
        let f = (i % IMU_PER_GT) as f64 / IMU_PER_GT as f64;
        let g0 = &gt.rows[j];
        let g1 = if f > 0.0 { &gt.rows[j + 1] } else { g0 };
        pos.push([
            g0[gn] + f * (g1[gn] - g0[gn]),
            g0[ge] + f * (g1[ge] - g0[ge]),
            g0[gd] + f * (g1[gd] - g0[gd]),
        ]);
    }
    let r0 = &im.rows[0];
    let traj = Trajectory {
        name: name.to_string(),
        rate_hz: IMU_RATE_HZ,
        acc_frd_mps2: acc,
        gyro_frd_rps: gyro,
        pos_ned_m: pos,
        yaw_imu_rad: yaw,
        att0_rpy_rad: [r0[ex] * d2r, -r0[ey] * d2r, head0_rad],
    };
    traj.validate().map_err(|msg| DatasetError::BadFile {
        path: dir.clone(),
        msg,
    })?;
    Ok(traj)
}

/// The DOTs a stacked model reads (issue 17, `train --imu stack`): all four, in this order.
pub const STACK_IMUS: [ImuIndex; 4] = [ImuIndex(1), ImuIndex(2), ImuIndex(3), ImuIndex(4)];

/// Loads one run with several DOTs at once, for stacked-channel fusion (issue 17): one
/// trajectory per DOT of `imus`, in that order, all cut to the samples every DOT has (the
/// DOTs are aligned by row like the GT, so row `i` of each is the same instant; they have
/// equal row counts on every D3 run). The first is the reference for GT and heading. A run
/// without one of the DOTs is refused with an error naming the run and the missing file.
pub fn load_stacked(
    root: &Path,
    name: &str,
    imus: &[ImuIndex],
) -> Result<Vec<Trajectory>, DatasetError> {
    let dir = root.join(name);
    if imus.is_empty() {
        return Err(DatasetError::BadFile {
            path: dir,
            msg: "stacking needs at least one IMU".into(),
        });
    }
    for imu in imus {
        let f = dir.join(format!("{}.csv", imu.file_stem()));
        if !f.is_file() {
            let want: Vec<String> = imus.iter().map(|i| i.file_stem()).collect();
            return Err(DatasetError::BadFile {
                path: f,
                msg: format!(
                    "run {name} has no {}: a stacked model needs every one of {} on every run",
                    imu.file_stem(),
                    want.join(", ")
                ),
            });
        }
    }
    let mut v = imus
        .iter()
        .map(|&imu| load(root, name, imu))
        .collect::<Result<Vec<_>, _>>()?;
    let n = v.iter().map(Trajectory::len).min().unwrap_or(0);
    for t in &mut v {
        t.acc_frd_mps2.truncate(n);
        t.gyro_frd_rps.truncate(n);
        t.pos_ned_m.truncate(n);
        t.yaw_imu_rad.truncate(n);
    }
    Ok(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn level_dot_at_rest_reads_minus_g_on_frd_z() {
        let (a, w) = dot_to_frd([0.1, 0.2, 9.81], [0.0, 180.0, -90.0]);
        assert_eq!(a, [0.1, -0.2, -9.81]);
        assert!((w[1] + std::f32::consts::PI).abs() < 1e-6);
        assert!((w[2] - std::f32::consts::FRAC_PI_2).abs() < 1e-6);
    }

    fn fixtures() -> std::path::PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/models/mimu_qdr_outdoor")
    }

    #[test]
    fn stacked_run_is_row_aligned_with_the_first_dot_as_reference() {
        let root = fixtures();
        let v = load_stacked(&root, "Horizontal/path_4", &[ImuIndex(1), ImuIndex(2)]).unwrap();
        assert_eq!(v.len(), 2);
        let one = load(&root, "Horizontal/path_4", ImuIndex(1)).unwrap();
        let two = load(&root, "Horizontal/path_4", ImuIndex(2)).unwrap();
        let n = one.len().min(two.len());
        assert!(n > 100);
        assert!(v.iter().all(|t| t.len() == n && t.pos_ned_m.len() == n));
        // same rows as the DOTs loaded alone, in the order asked for
        assert_eq!(v[0].acc_frd_mps2[..], one.acc_frd_mps2[..n]);
        assert_eq!(v[1].gyro_frd_rps[..], two.gyro_frd_rps[..n]);
        assert_ne!(v[0].acc_frd_mps2, v[1].acc_frd_mps2);
        // GT is the run's, so it is the same on every DOT's row
        assert_eq!(v[0].pos_ned_m, v[1].pos_ned_m);
        let rev = load_stacked(&root, "Horizontal/path_4", &[ImuIndex(2), ImuIndex(1)]).unwrap();
        assert_eq!(rev[0].acc_frd_mps2, v[1].acc_frd_mps2);
    }

    #[test]
    fn stacking_a_run_without_one_of_the_dots_is_refused_naming_the_run() {
        let e = load_stacked(&fixtures(), "Horizontal/path_4", &STACK_IMUS)
            .unwrap_err()
            .to_string();
        assert!(e.contains("run Horizontal/path_4 has no IMU_3"), "{e}");
        assert!(e.contains("IMU_3.csv"), "{e}");
        let e = load_stacked(&fixtures(), "Vertical/path_21", &[ImuIndex(1), ImuIndex(2)])
            .unwrap_err()
            .to_string();
        assert!(e.contains("run Vertical/path_21 has no IMU_2"), "{e}");
    }

    #[test]
    fn imu_index_parses() {
        assert_eq!(ImuIndex::parse("IMU_3"), Some(ImuIndex(3)));
        assert_eq!(ImuIndex::parse("2"), Some(ImuIndex(2)));
        assert_eq!(ImuIndex::parse("IMU_5"), None);
    }
}
