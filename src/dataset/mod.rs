//! Flight datasets for training and evaluating position regressors: loaders, windowing, splits.
//!
//! Every loader turns its files into [`Trajectory`] values in one canonical form: IMU in SI units
//! in the body FRD frame (specific force, at rest and level z ≈ −9.81 m/s²), on a uniform time
//! grid, with ground-truth position in a local NED frame interpolated to every IMU sample. The
//! frame and unit conversion of each source happens in exactly one function of its loader.

pub mod ansfl;
pub mod crazyflie;
pub mod csv;
pub mod split;
pub mod tlog;
pub mod window;

pub use split::{DatasetId, Split};
pub use window::{make_windows, Windows};

use std::path::PathBuf;

/// Standard gravity, m/s², used to convert accelerometers that report in g.
pub const G0_MPS2: f64 = crate::engine::geo::STANDARD_GRAVITY_MPS2;

/// Why a dataset could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    /// The file could not be opened or read.
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A row of a file is malformed (1-based line number, counting the header as line 1).
    #[error("{path}:{line}: {msg}")]
    BadRow {
        path: PathBuf,
        line: usize,
        msg: String,
    },
    /// The file as a whole is unusable (missing column, too short, inconsistent lengths, …).
    #[error("{path}: {msg}")]
    BadFile { path: PathBuf, msg: String },
    /// The split file or a dataset name is wrong.
    #[error("split: {0}")]
    Split(String),
}

/// One flight, resampled to a uniform grid, in the canonical frame and units.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    /// Name as used in split files, e.g. `Horizontal/path_4` or `B2_circle_fast_rep1`.
    pub name: String,
    /// Sample rate of the uniform grid.
    pub rate_hz: f64,
    /// Specific force, m/s², body FRD, one row per sample.
    pub acc_frd_mps2: Vec<[f32; 3]>,
    /// Angular rate, rad/s, body FRD, one row per sample.
    pub gyro_frd_rps: Vec<[f32; 3]>,
    /// Ground-truth position, m, local NED, interpolated to each sample.
    pub pos_ned_m: Vec<[f64; 3]>,
    /// Heading the vehicle itself would know without GNSS (rad, NED yaw, clockwise from north):
    /// for ANSFL the DOT's own Euler_Z aligned to the GT heading at the first sample; for the
    /// Crazyflie the gyro-integrated yaw aligned to Vicon at the first sample. QuadNet and
    /// heading-frame models rotate with it.
    pub yaw_imu_rad: Vec<f64>,
    /// Initial attitude (roll, pitch, yaw in rad, body FRD to NED) for the strapdown baseline.
    pub att0_rpy_rad: [f64; 3],
}

impl Trajectory {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.acc_frd_mps2.len()
    }
    /// True when the trajectory holds no samples.
    pub fn is_empty(&self) -> bool {
        self.acc_frd_mps2.is_empty()
    }
    /// Duration in seconds, first to last sample.
    pub fn duration_s(&self) -> f64 {
        (self.len().saturating_sub(1)) as f64 / self.rate_hz
    }
    /// Checks the invariants every loader must keep (equal lengths, finite values).
    pub fn validate(&self) -> Result<(), String> {
        let n = self.len();
        if self.gyro_frd_rps.len() != n || self.pos_ned_m.len() != n || self.yaw_imu_rad.len() != n
        {
            return Err(format!("{}: column lengths differ", self.name));
        }
        let finite = self.acc_frd_mps2.iter().flatten().all(|v| v.is_finite())
            && self.gyro_frd_rps.iter().flatten().all(|v| v.is_finite())
            && self.pos_ned_m.iter().flatten().all(|v| v.is_finite())
            && self.yaw_imu_rad.iter().all(|v| v.is_finite());
        if !finite {
            return Err(format!("{}: non-finite value", self.name));
        }
        Ok(())
    }
}

/// Wraps an angle to (−π, π].
pub fn wrap_pi(a_rad: f64) -> f64 {
    let mut a = a_rad % std::f64::consts::TAU;
    if a <= -std::f64::consts::PI {
        a += std::f64::consts::TAU;
    } else if a > std::f64::consts::PI {
        a -= std::f64::consts::TAU;
    }
    a
}
