//! `replay --csv DIR`: the decoded vehicle streams as CSV files (IMU, GPS, attitude, local
//! position, SIM_STATE), units in the headers.

use super::summary::{fix_number, imu_source_name};
use super::ReplayError;
use crate::engine::types::Input;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// CSV files of the decoded vehicle streams, units in the headers.
pub(super) struct CsvExport {
    dir: PathBuf,
    files: BTreeMap<&'static str, csv::Writer<std::io::BufWriter<std::fs::File>>>,
}

/// The files and their headers (the field names of the row structs below; written first, so
/// a stream without rows still has its header).
const CSV_HEADERS: &[(&str, &str)] = &[
    ("imu.csv", "t_us,sensor_t_us,source,acc_x_mps2,acc_y_mps2,acc_z_mps2,gyro_x_rps,gyro_y_rps,gyro_z_rps"),
    ("gps.csv", "t_us,sensor_t_us,fix_type,satellites,lat_deg,lon_deg,alt_msl_m,h_acc_m,hdop,ground_speed_mps"),
    ("attitude.csv", "t_us,boot_t_us,roll_rad,pitch_rad,yaw_rad,roll_rate_rps,pitch_rate_rps,yaw_rate_rps"),
    ("local_position.csv", "t_us,boot_t_us,x_ned_m,y_ned_m,z_ned_m,vx_ned_mps,vy_ned_mps,vz_ned_mps"),
    ("sim_state.csv", "t_us,lat_deg,lon_deg,alt_m,vn_mps,ve_mps,vd_mps"),
];

/// Rows of the CSV files. Precision: IMU in m/s² and rad/s from milli-g / mrad/s integers (or
/// HIGHRES_IMU f32) to 6 decimals; degrees from degE7 to 7; metres from mm to 3; HDOP and
/// ground speed from centi-units to 2; ATTITUDE, LOCAL_POSITION_NED and SIM_STATE floats as
/// the f32 they were on the wire.
mod rows {
    use crate::report::csv::{dp3, dp6, dp7, f32_wire, opt_dp2, opt_dp3};
    use serde::Serialize;

    #[derive(Serialize)]
    pub struct Imu {
        pub t_us: u64,
        pub sensor_t_us: u64,
        pub source: String,
        #[serde(serialize_with = "dp6")]
        pub acc_x_mps2: f64,
        #[serde(serialize_with = "dp6")]
        pub acc_y_mps2: f64,
        #[serde(serialize_with = "dp6")]
        pub acc_z_mps2: f64,
        #[serde(serialize_with = "dp6")]
        pub gyro_x_rps: f64,
        #[serde(serialize_with = "dp6")]
        pub gyro_y_rps: f64,
        #[serde(serialize_with = "dp6")]
        pub gyro_z_rps: f64,
    }

    #[derive(Serialize)]
    pub struct Gps {
        pub t_us: u64,
        pub sensor_t_us: u64,
        pub fix_type: u8,
        pub satellites: Option<u8>,
        #[serde(serialize_with = "dp7")]
        pub lat_deg: f64,
        #[serde(serialize_with = "dp7")]
        pub lon_deg: f64,
        #[serde(serialize_with = "dp3")]
        pub alt_msl_m: f64,
        #[serde(serialize_with = "opt_dp3")]
        pub h_acc_m: Option<f64>,
        #[serde(serialize_with = "opt_dp2")]
        pub hdop: Option<f64>,
        #[serde(serialize_with = "opt_dp2")]
        pub ground_speed_mps: Option<f64>,
    }

    #[derive(Serialize)]
    pub struct Attitude {
        pub t_us: u64,
        pub boot_t_us: u64,
        #[serde(serialize_with = "f32_wire")]
        pub roll_rad: f64,
        #[serde(serialize_with = "f32_wire")]
        pub pitch_rad: f64,
        #[serde(serialize_with = "f32_wire")]
        pub yaw_rad: f64,
        #[serde(serialize_with = "f32_wire")]
        pub roll_rate_rps: f64,
        #[serde(serialize_with = "f32_wire")]
        pub pitch_rate_rps: f64,
        #[serde(serialize_with = "f32_wire")]
        pub yaw_rate_rps: f64,
    }

    #[derive(Serialize)]
    pub struct LocalPosition {
        pub t_us: u64,
        pub boot_t_us: u64,
        #[serde(serialize_with = "f32_wire")]
        pub x_ned_m: f64,
        #[serde(serialize_with = "f32_wire")]
        pub y_ned_m: f64,
        #[serde(serialize_with = "f32_wire")]
        pub z_ned_m: f64,
        #[serde(serialize_with = "f32_wire")]
        pub vx_ned_mps: f64,
        #[serde(serialize_with = "f32_wire")]
        pub vy_ned_mps: f64,
        #[serde(serialize_with = "f32_wire")]
        pub vz_ned_mps: f64,
    }

    #[derive(Serialize)]
    pub struct SimState {
        pub t_us: u64,
        #[serde(serialize_with = "dp7")]
        pub lat_deg: f64,
        #[serde(serialize_with = "dp7")]
        pub lon_deg: f64,
        #[serde(serialize_with = "f32_wire")]
        pub alt_m: f64,
        #[serde(serialize_with = "f32_wire")]
        pub vn_mps: f64,
        #[serde(serialize_with = "f32_wire")]
        pub ve_mps: f64,
        #[serde(serialize_with = "f32_wire")]
        pub vd_mps: f64,
    }
}

impl CsvExport {
    pub(super) fn create(dir: &Path) -> Result<Self, ReplayError> {
        std::fs::create_dir_all(dir).map_err(|source| ReplayError::Write {
            path: dir.to_path_buf(),
            error: source,
        })?;
        let mut me = Self {
            dir: dir.to_path_buf(),
            files: BTreeMap::new(),
        };
        // the four main streams always exist (possibly header-only); SIM_STATE only if present
        for (name, _) in &CSV_HEADERS[..4] {
            me.file(name)?;
        }
        Ok(me)
    }

    fn err(&self, name: &str, source: impl Into<std::io::Error>) -> ReplayError {
        ReplayError::Write {
            path: self.dir.join(name),
            error: source.into(),
        }
    }

    fn file(
        &mut self,
        name: &'static str,
    ) -> Result<&mut csv::Writer<std::io::BufWriter<std::fs::File>>, ReplayError> {
        if !self.files.contains_key(name) {
            let path = self.dir.join(name);
            let f = std::fs::File::create(&path).map_err(|e| self.err(name, e))?;
            let mut w = csv::WriterBuilder::new()
                .has_headers(false)
                .from_writer(std::io::BufWriter::new(f));
            let header = CSV_HEADERS
                .iter()
                .find(|(n, _)| *n == name)
                .map(|(_, h)| *h)
                .unwrap_or("");
            w.write_record(header.split(','))
                .map_err(|e| self.err(name, e))?;
            self.files.insert(name, w);
        }
        let path = self.dir.join(name);
        self.files.get_mut(name).ok_or(ReplayError::Write {
            path,
            error: std::io::Error::other("csv file vanished"),
        })
    }

    fn write<R: Serialize>(&mut self, name: &'static str, row: R) -> Result<(), ReplayError> {
        let res = self.file(name)?.serialize(row);
        res.map_err(|e| self.err(name, e))
    }

    pub(super) fn row(&mut self, t_us: u64, input: &Input) -> Result<(), ReplayError> {
        match input {
            Input::Imu(s) => self.write(
                "imu.csv",
                rows::Imu {
                    t_us,
                    sensor_t_us: s.sensor_t_us,
                    source: imu_source_name(s.source),
                    acc_x_mps2: s.acc_frd_mps2[0],
                    acc_y_mps2: s.acc_frd_mps2[1],
                    acc_z_mps2: s.acc_frd_mps2[2],
                    gyro_x_rps: s.gyro_frd_rps[0],
                    gyro_y_rps: s.gyro_frd_rps[1],
                    gyro_z_rps: s.gyro_frd_rps[2],
                },
            ),
            Input::Gnss(g) => self.write(
                "gps.csv",
                rows::Gps {
                    t_us,
                    sensor_t_us: g.sensor_t_us,
                    fix_type: fix_number(g.fix),
                    satellites: g.satellites,
                    lat_deg: g.lat_deg,
                    lon_deg: g.lon_deg,
                    alt_msl_m: g.alt_msl_m,
                    h_acc_m: g.h_acc_m,
                    hdop: g.hdop,
                    ground_speed_mps: g.ground_speed_mps,
                },
            ),
            Input::Attitude(a) => self.write(
                "attitude.csv",
                rows::Attitude {
                    t_us,
                    boot_t_us: a.boot_t_us,
                    roll_rad: a.roll_rad,
                    pitch_rad: a.pitch_rad,
                    yaw_rad: a.yaw_rad,
                    roll_rate_rps: a.rate_frd_rps[0],
                    pitch_rate_rps: a.rate_frd_rps[1],
                    yaw_rate_rps: a.rate_frd_rps[2],
                },
            ),
            Input::LocalPosition(p) => self.write(
                "local_position.csv",
                rows::LocalPosition {
                    t_us,
                    boot_t_us: p.boot_t_us,
                    x_ned_m: p.pos_ned_m[0],
                    y_ned_m: p.pos_ned_m[1],
                    z_ned_m: p.pos_ned_m[2],
                    vx_ned_mps: p.vel_ned_mps[0],
                    vy_ned_mps: p.vel_ned_mps[1],
                    vz_ned_mps: p.vel_ned_mps[2],
                },
            ),
            Input::SimTruth(s) => self.write(
                "sim_state.csv",
                rows::SimState {
                    t_us,
                    lat_deg: s.lat_deg,
                    lon_deg: s.lon_deg,
                    alt_m: s.alt_m,
                    vn_mps: s.vel_ned_mps[0],
                    ve_mps: s.vel_ned_mps[1],
                    vd_mps: s.vel_ned_mps[2],
                },
            ),
            _ => Ok(()),
        }
    }

    pub(super) fn finish(mut self) -> Result<Vec<String>, ReplayError> {
        let mut names = Vec::new();
        let files = std::mem::take(&mut self.files);
        for (name, mut w) in files {
            w.flush().map_err(|e| self.err(name, e))?;
            names.push(self.dir.join(name).display().to_string());
        }
        Ok(names)
    }
}
