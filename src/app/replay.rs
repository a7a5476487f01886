//! Replay: a tlog through `mav::decode` into `Engine::step`, exactly as live mode does it,
//! with a summary of what the file holds and an optional CSV export of the decoded streams.
//!
//! Every record goes to the same [`Feeder`] live mode uses, with its record time as receive
//! time (the tlog record time is the receive stamp the live recorder wrote), so decoding,
//! addressing and ticks are live mode's. Our own ids come from `[mavlink]` (as in live mode);
//! the vehicle's system id comes from the options or is detected: the system id of the first
//! HEARTBEAT whose autopilot is not `MAV_AUTOPILOT_INVALID` (ground stations, radios and
//! companions announce INVALID).
//! Replay runs as fast as possible unless a speed factor paces it by record time; pacing never
//! changes results.

use crate::engine::types::{ImuSource, Input, Output};
use crate::engine::Engine;
use crate::feed::{Fed, FeedConfig, Feeder, INPUT_KINDS, OUTPUT_KINDS};
use crate::io::tlog::{
    TlogError, TlogEvent, TlogReader, TlogStats, TruncatedTail, MAX_LISTED_UNKNOWN_IDS,
};
use crate::mav::decode::{raw_command_ack, Addressing, Ignored};
use mavlink::dialects::ardupilotmega::{MavAutopilot, MavMessage};
use mavlink::Message;
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// Largest gaps kept per stream in the summary.
pub const GAPS_KEPT: usize = 3;

/// How to replay.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayOptions {
    /// The vehicle's system id; `None` detects it from the first autopilot HEARTBEAT.
    pub vehicle_system_id: Option<u8>,
    /// The autopilot's component id (`[mavlink] vehicle_component_id`; 1; 0 = any).
    pub vehicle_component_id: u8,
    /// Our system id (`[mavlink] system_id`; 1 by default).
    pub our_system_id: u8,
    /// Our component id (`[mavlink] component_id`; 197 by default).
    pub our_component_id: u8,
    /// Pacing factor by record time: 0 = as fast as possible, 1 = real time.
    pub speed: f64,
    /// Tick period, µs.
    pub tick_period_us: u64,
    /// Write decoded IMU / GPS / attitude / local-position / SIM_STATE CSV files here.
    pub csv_dir: Option<PathBuf>,
    /// Check MAVLink 2 signatures with this key (`[mavlink] signing_key_file`), as live mode
    /// does; None: signatures are not checked.
    pub signing_key: Option<crate::mav::signing::SigningKey>,
    /// With a key: drop unsigned frames too (`[mavlink] require_signing`).
    pub require_signing: bool,
    /// Our signing link id (`[mavlink] signing_link_id`).
    pub signing_link_id: u8,
}

impl Default for ReplayOptions {
    fn default() -> Self {
        Self {
            vehicle_system_id: None,
            vehicle_component_id: 1,
            our_system_id: 1,
            our_component_id: 197,
            speed: 0.0,
            tick_period_us: crate::feed::TICK_PERIOD_US,
            csv_dir: None,
            signing_key: None,
            require_signing: false,
            signing_link_id: 0,
        }
    }
}

impl ReplayOptions {
    /// Our ids from `[mavlink]`, exactly as live mode takes them; the vehicle detected.
    pub fn from_config(cfg: &crate::config::Config) -> Self {
        Self {
            our_system_id: cfg.mavlink.system_id,
            our_component_id: cfg.mavlink.component_id,
            vehicle_component_id: cfg.mavlink.vehicle_component_id,
            require_signing: cfg.mavlink.require_signing,
            signing_link_id: cfg.mavlink.signing_link_id,
            ..Self::default()
        }
    }
}

/// Replay failed.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The tlog could not be read (or is not a tlog).
    #[error(transparent)]
    Tlog(#[from] TlogError),
    /// An output file (CSV, JSONL, stdout) could not be written.
    #[error("{}: {error}", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// What failed (shown in the message).
        error: std::io::Error,
    },
    /// A bad option value.
    #[error("invalid option: {0}")]
    Option(String),
    /// The signing key file cannot be used.
    #[error(transparent)]
    SigningKey(#[from] crate::io::keyfile::KeyFileError),
}

/// How the vehicle system id was chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum VehicleIdSource {
    /// Given in the options.
    Configured,
    /// From the first autopilot HEARTBEAT.
    Detected,
    /// No autopilot HEARTBEAT found; nothing was fed to the engine.
    NotFound,
}

/// Frames from one (system, component).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct SourceSummary {
    /// All frames.
    pub frames: u64,
    /// By message name.
    pub by_type: BTreeMap<String, u64>,
}

/// Achieved rate of one message type from the vehicle (over its own active span).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RateSummary {
    /// Messages.
    pub count: u64,
    /// First record time, µs.
    pub first_t_us: u64,
    /// Last record time, µs.
    pub last_t_us: u64,
    /// (count − 1) / span, Hz (0 for fewer than two messages).
    pub rate_hz: f64,
}

/// One inter-arrival gap.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Gap {
    /// Record time of the message before the gap, µs.
    pub after_t_us: u64,
    /// Seconds from the first record of the file to the start of the gap.
    pub after_s: f64,
    /// Gap length, ms.
    pub gap_ms: f64,
    /// Seconds of FC time from the first record to the start of the gap (None without the
    /// autopilot's clock).
    pub after_fc_s: Option<f64>,
    /// Gap length in FC time, ms (the same gap: record time mapped by the autopilot's clock).
    pub gap_fc_ms: Option<f64>,
}

/// Inter-arrival gaps (record time) of one stream from the vehicle.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct GapSummary {
    /// Messages in the stream.
    pub count: u64,
    /// Median gap, ms.
    pub median_ms: f64,
    /// Median gap in FC time, ms: the median times the log's speed-up (None without the
    /// autopilot's clock).
    pub median_fc_ms: Option<f64>,
    /// The largest gaps (by record time), largest first.
    pub largest: Vec<Gap>,
}

/// Sample spacing by the autopilot's own clock (`time_usec` / `time_boot_ms`) of one stream.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct SensorTiming {
    /// Samples.
    pub count: u64,
    /// (count − 1) / sensor-time span, Hz (the rate the autopilot produced).
    pub rate_hz: f64,
    /// Median sensor-time step, ms.
    pub median_ms: f64,
    /// Largest sensor-time step, ms.
    pub max_ms: f64,
    /// Steps where sensor time went backwards (reboot, or out-of-order frames).
    pub backwards: u64,
    /// Steps of zero: the same sample time again (GPS_RAW_INT repeats its last fix time).
    pub repeats: u64,
}

/// A span of constant GNSS fix type.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FixInterval {
    /// First report's record time, µs.
    pub from_t_us: u64,
    /// Last report's record time, µs.
    pub to_t_us: u64,
    /// `from_t_us` in seconds from the first record of the file.
    pub from_s: f64,
    /// `to_t_us` in seconds from the first record of the file.
    pub to_s: f64,
    /// `from_t_us` in FC seconds from the first record (None without the FC clock).
    pub from_fc_s: Option<f64>,
    /// `to_t_us` in FC seconds from the first record.
    pub to_fc_s: Option<f64>,
    /// GPS_FIX_TYPE number.
    pub fix_type: u8,
    /// Its name.
    pub fix_name: String,
    /// Fewest satellites seen in the span (None when never reported).
    pub satellites_min: Option<u8>,
    /// Most satellites seen in the span.
    pub satellites_max: Option<u8>,
    /// Reports in the span.
    pub reports: u64,
}

/// Frames that could not be used.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct BadFrames {
    /// Candidate records rejected for a bad CRC.
    pub bad_crc: u64,
    /// Records with message ids the dialect does not know, by id (the first 64 ids seen).
    pub unknown_by_id: BTreeMap<u32, u64>,
    /// Distinct unknown ids not listed in `unknown_by_id`.
    #[serde(skip_serializing_if = "is_zero")]
    pub unknown_ids_unlisted: u64,
    /// Records with those ids.
    #[serde(skip_serializing_if = "is_zero")]
    pub unknown_records_unlisted: u64,
    /// Bytes skipped while resyncing.
    pub skipped_bytes: u64,
    /// Number of resyncs.
    pub resyncs: u64,
    /// Offset of the first skipped byte.
    pub first_skip_offset: Option<u64>,
    /// Good frames rejected for an implausible record time.
    pub bad_time: u64,
    /// Record-time jumps of more than a day.
    pub time_jumps: u64,
    /// CRC-valid frames whose payload would not decode (e.g. an enum value the dialect lacks).
    pub decode_errors: u64,
    /// The same, by message name.
    pub decode_errors_by_type: BTreeMap<String, u64>,
    /// An incomplete last record.
    pub truncated_tail: Option<TruncatedTail>,
}

/// What reached the engine.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct EngineFeed {
    /// Inputs by kind (including ticks).
    pub inputs: BTreeMap<String, u64>,
    /// Vehicle frames the decoder does not turn into inputs, by message name.
    pub unused: BTreeMap<String, u64>,
    /// Frames from other systems.
    pub other_system: u64,
    /// Commands/acks addressed to someone else.
    pub not_for_us: u64,
    /// Invalid content (e.g. HIGHRES_IMU without accel/gyro bits).
    pub invalid: u64,
    /// Outputs by kind.
    pub outputs: BTreeMap<String, u64>,
}

/// What the model did: windows formed from the IMU stream, inferences run, what was dropped.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct ModelRun {
    /// The model's input rate, Hz.
    pub rate_hz: f64,
    /// Samples per window.
    pub window_len: usize,
    /// Samples per step between windows.
    pub stride: usize,
    /// The IMU stream the windows were built from (None: no IMU sample reached the model).
    pub imu_source: Option<String>,
    /// That stream's rate by the autopilot's clock (by record time where that clock went
    /// back), Hz.
    pub imu_rate_hz: Option<f64>,
    /// IMU samples taken.
    pub samples_in: u64,
    /// Windows formed.
    pub windows: u64,
    /// Windows run through the model.
    pub inferences: u64,
    /// Inferences that failed (their window was dropped).
    pub failed: u64,
    /// Windows unlike the model's training inputs (`[vision] input_check`).
    pub unlike_training: u64,
    /// Window buffer restarts on an IMU gap over the limit (every sample, when the stream is
    /// slower than the limit allows).
    pub gaps: u64,
    /// Window buffer restarts on sensor time going back.
    pub time_reversals: u64,
    /// Samples dropped: non-finite, implausible sensor time, or a second IMU stream.
    pub dropped_samples: u64,
}

/// The IMU must reach this share of the model's rate, else the summary warns.
pub const MIN_IMU_RATE_SHARE: f64 = 0.9;

/// The autopilot's clock against the record clock (ATTITUDE `time_boot_ms`): a SITL run at a
/// speed-up writes record times faster or slower than flight time.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FcTime {
    /// The log's span in FC time, s.
    pub duration_s: f64,
    /// FC seconds per record second (1 for a real flight; the SITL speed-up otherwise).
    pub speedup: f64,
}

/// A speed-up this far from 1 is reported (record stamps jitter by a few per cent).
pub const SPEEDUP_REPORTED: f64 = 0.05;

/// Everything `replay` reports about a file. Maps are ordered (BTreeMap): output is stable.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct ReplaySummary {
    /// The file replayed.
    pub file: String,
    /// Its size, bytes.
    pub bytes: u64,
    /// Records accepted (known and unknown ids).
    pub records: u64,
    /// MAVLink 1 frames.
    pub v1_frames: u64,
    /// MAVLink 2 frames.
    pub v2_frames: u64,
    /// Signed MAVLink 2 frames.
    pub signed_frames: u64,
    /// First record time, µs (0 if none).
    pub first_t_us: u64,
    /// Last record time, µs.
    pub last_t_us: u64,
    /// last − first, s.
    pub duration_s: f64,
    /// The vehicle's system id, if known.
    pub vehicle_system_id: Option<u8>,
    /// How it was chosen.
    pub vehicle_id_source: Option<VehicleIdSource>,
    /// Frames by message name, all sources (unknown ids as `UNKNOWN_<id>`).
    pub by_type: BTreeMap<String, u64>,
    /// Frames by source, keyed `"sysid/compid"`.
    pub by_source: BTreeMap<String, SourceSummary>,
    /// Achieved rates of the vehicle's message types.
    pub rates: BTreeMap<String, RateSummary>,
    /// Inter-arrival gaps of the important vehicle streams.
    pub gaps: BTreeMap<String, GapSummary>,
    /// IMU and GNSS sample spacing by the autopilot's clock (record times arrive in bursts).
    pub sensor_timing: BTreeMap<String, SensorTiming>,
    /// GNSS fix type over time (vehicle GPS_RAW_INT).
    pub gnss_fix: Vec<FixInterval>,
    /// Unusable frames.
    pub bad: BadFrames,
    /// What reached the engine and what came out.
    pub engine: EngineFeed,
    /// CSV files written.
    pub csv_files: Vec<String>,
    /// The autopilot's clock (None without two ATTITUDE messages from the vehicle).
    pub fc_time: Option<FcTime>,
    /// What the model did (None without a model).
    pub model: Option<ModelRun>,
    /// What the operator should know (an IMU slower than the model, a model that never ran).
    pub warnings: Vec<String>,
}

/// Streams whose gaps the summary reports.
pub const GAP_STREAMS: &[&str] = &[
    "RAW_IMU",
    "SCALED_IMU",
    "SCALED_IMU2",
    "SCALED_IMU3",
    "HIGHRES_IMU",
    "GPS_RAW_INT",
    "ATTITUDE",
    "LOCAL_POSITION_NED",
    "HEARTBEAT",
];

/// The dialect name of a message id, if known.
pub fn message_name(message_id: u32) -> Option<&'static str> {
    static NAMES: OnceLock<BTreeMap<u32, &'static str>> = OnceLock::new();
    NAMES
        .get_or_init(|| {
            (0..65536u32)
                .filter_map(|id| {
                    MavMessage::default_message_from_id(id).map(|m| (id, m.message_name()))
                })
                .collect()
        })
        .get(&message_id)
        .copied()
}

/// The summary's name of a message id (unknown ids as `UNKNOWN_<id>`, those beyond the listed
/// ones as `UNKNOWN_OTHER`).
fn type_key(message_id: u32) -> String {
    match message_name(message_id) {
        Some(n) => n.to_string(),
        None if message_id == OTHER_UNKNOWN_ID => "UNKNOWN_OTHER".to_string(),
        None => format!("UNKNOWN_{message_id}"),
    }
}

/// Stands for every unknown id beyond the first [`MAX_LISTED_UNKNOWN_IDS`] (not a 24-bit id).
const OTHER_UNKNOWN_ID: u32 = u32::MAX;
/// Most (system, component) sources counted one by one; the rest are summed as `other`.
pub const MAX_LISTED_SOURCES: usize = 256;

fn is_zero(n: &u64) -> bool {
    *n == 0
}

fn fix_number(f: crate::engine::types::FixType) -> u8 {
    use crate::engine::types::FixType;
    match f {
        FixType::NoGps => 0,
        FixType::NoFix => 1,
        FixType::Fix2d => 2,
        FixType::Fix3d => 3,
        FixType::Dgps => 4,
        FixType::RtkFloat => 5,
        FixType::RtkFixed => 6,
        FixType::Static => 7,
        FixType::Ppp => 8,
    }
}

fn imu_source_name(s: ImuSource) -> String {
    match s {
        ImuSource::RawImu => "RAW_IMU".to_string(),
        ImuSource::ScaledImu(1) => "SCALED_IMU".to_string(),
        ImuSource::ScaledImu(n) => format!("SCALED_IMU{n}"),
        ImuSource::HighresImu => "HIGHRES_IMU".to_string(),
    }
}

/// One JSON line for an engine output: `{"t_us":…,"output":"<variant>","value":<typed fields>}`
/// (events: `"value":{"event":"<name>",…}`). Floats are written in their shortest round-trip
/// form, so lines are exact and stable.
pub fn output_jsonl(t_us: u64, output: &Output) -> String {
    #[derive(Serialize)]
    struct Line<'a> {
        t_us: u64,
        #[serde(flatten)]
        output: &'a Output,
    }
    serde_json::to_string(&Line { t_us, output })
        .unwrap_or_else(|e| format!("{{\"t_us\":{t_us},\"error\":{:?}}}", e.to_string()))
}

/// Find the vehicle: the system id of the first HEARTBEAT whose autopilot is not INVALID.
pub fn detect_vehicle_system_id(path: &Path) -> Result<Option<u8>, TlogError> {
    for ev in TlogReader::open(path)? {
        if let TlogEvent::Record(r) = ev? {
            if r.frame.message_id != 0 {
                continue;
            }
            if let Ok(MavMessage::HEARTBEAT(hb)) = r.frame.decode() {
                if hb.autopilot != MavAutopilot::MAV_AUTOPILOT_INVALID {
                    return Ok(Some(r.frame.system_id));
                }
            }
        }
    }
    Ok(None)
}

/// CSV files of the decoded vehicle streams, units in the headers.
struct CsvExport {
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
    fn create(dir: &Path) -> Result<Self, ReplayError> {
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

    fn row(&mut self, t_us: u64, input: &Input) -> Result<(), ReplayError> {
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

    fn finish(mut self) -> Result<Vec<String>, ReplayError> {
        let mut names = Vec::new();
        let files = std::mem::take(&mut self.files);
        for (name, mut w) in files {
            w.flush().map_err(|e| self.err(name, e))?;
            names.push(self.dir.join(name).display().to_string());
        }
        Ok(names)
    }
}

struct StreamTrack {
    /// One of [`GAP_STREAMS`]: keep its gaps.
    keep_gaps: bool,
    count: u64,
    first_t_us: u64,
    last_t_us: u64,
    gaps_us: Vec<u64>,
    largest: Vec<(u64, u64)>, // (gap_us, after_t_us)
}

impl StreamTrack {
    fn new(message_id: u32) -> Self {
        Self {
            keep_gaps: GAP_STREAMS.contains(&type_key(message_id).as_str()),
            count: 0,
            first_t_us: 0,
            last_t_us: 0,
            gaps_us: Vec::new(),
            largest: Vec::with_capacity(GAPS_KEPT + 1),
        }
    }

    fn see(&mut self, t_us: u64) {
        if self.count == 0 {
            self.first_t_us = t_us;
        } else if self.keep_gaps {
            let gap = t_us.saturating_sub(self.last_t_us);
            self.gaps_us.push(gap);
            // largest first; ties: earliest first (the order a sort of all gaps would give)
            let new = (gap, self.last_t_us);
            let at = self
                .largest
                .partition_point(|&(g, a)| g > new.0 || (g == new.0 && a <= new.1));
            if at < GAPS_KEPT {
                self.largest.insert(at, new);
                self.largest.truncate(GAPS_KEPT);
            }
        }
        self.count += 1;
        self.last_t_us = t_us;
    }
}

#[derive(Default)]
struct SensorTrack {
    first_us: Option<u64>,
    last_us: u64,
    max_us: u64,
    count: u64,
    steps_us: Vec<u64>,
    backwards: u64,
}

impl SensorTrack {
    fn see(&mut self, sensor_us: u64) {
        if self.first_us.is_none() {
            self.first_us = Some(sensor_us);
            self.max_us = sensor_us;
        } else if sensor_us < self.last_us {
            self.backwards += 1;
        } else {
            self.steps_us.push(sensor_us - self.last_us);
        }
        self.max_us = self.max_us.max(sensor_us);
        self.count += 1;
        self.last_us = sensor_us;
    }

    fn summary(&mut self) -> SensorTiming {
        self.steps_us.sort_unstable();
        let span_us = self.max_us.saturating_sub(self.first_us.unwrap_or(0));
        SensorTiming {
            count: self.count,
            rate_hz: if self.count > 1 && span_us > 0 && self.backwards == 0 {
                (self.count - 1) as f64 / (span_us as f64 * 1e-6)
            } else {
                0.0
            },
            median_ms: self
                .steps_us
                .get(self.steps_us.len() / 2)
                .map(|&g| g as f64 * 1e-3)
                .unwrap_or(0.0),
            max_ms: self
                .steps_us
                .last()
                .map(|&g| g as f64 * 1e-3)
                .unwrap_or(0.0),
            backwards: self.backwards,
            repeats: self.steps_us.iter().take_while(|&&g| g == 0).count() as u64,
        }
    }
}

/// Drives one replay; exposed so callers can feed records themselves (e.g. from a socket).
pub struct Replayer {
    /// The feeder, when the vehicle is known (else only the summary is built).
    feeder: Option<Feeder>,
    vehicle_system_id: Option<u8>,
    fed: Vec<(u64, Output)>,
    summary: ReplaySummary,
    // Per-record counters are keyed by ids and static names; the summary's String-keyed
    // maps are built from them once, in `finish`.
    by_id: BTreeMap<u32, u64>,
    by_source: BTreeMap<(u8, u8), SourceCounts>,
    /// Sources beyond the first [`MAX_LISTED_SOURCES`], together.
    other_sources: SourceCounts,
    /// Unknown ids counted one by one in `by_id` so far.
    listed_unknown: usize,
    decode_errors_by_id: BTreeMap<u32, u64>,
    unused_by_id: BTreeMap<u32, u64>,
    streams: BTreeMap<u32, StreamTrack>,
    sensor: Vec<(SensorKey, SensorTrack)>,
    csv: Option<CsvExport>,
    /// (record µs, ATTITUDE `time_boot_ms` µs) of the vehicle: the FC clock.
    fc_clock: Vec<(u64, u64)>,
}

/// Frames from one (system, component), by message id.
#[derive(Default)]
struct SourceCounts {
    frames: u64,
    by_id: BTreeMap<u32, u64>,
}

/// A stream whose sensor-clock timing the summary reports.
#[derive(Clone, Copy, PartialEq, Eq)]
enum SensorKey {
    Imu(ImuSource),
    Gps,
}

impl SensorKey {
    fn name(self) -> String {
        match self {
            SensorKey::Imu(s) => imu_source_name(s),
            SensorKey::Gps => "GPS_RAW_INT".to_string(),
        }
    }
}

/// Add one to `map[key]`.
fn bump<K: Ord>(map: &mut BTreeMap<K, u64>, key: K) {
    *map.entry(key).or_insert(0) += 1;
}

/// `by id` counts as the summary's `by name` counts.
fn named(by_id: &BTreeMap<u32, u64>) -> BTreeMap<String, u64> {
    by_id.iter().map(|(&id, &n)| (type_key(id), n)).collect()
}

impl Replayer {
    /// A replayer feeding `engine`, taking telemetry from `vehicle_system_id` (None: nothing
    /// reaches the engine, only the summary is built).
    pub fn new(
        engine: Engine,
        vehicle_system_id: Option<u8>,
        opts: &ReplayOptions,
    ) -> Result<Self, ReplayError> {
        if opts.tick_period_us == 0 {
            return Err(ReplayError::Option("tick period must be > 0".to_string()));
        }
        let feeder = vehicle_system_id.map(|v| {
            let ids = Addressing {
                vehicle_system_id: v,
                vehicle_component_id: opts.vehicle_component_id,
                our_system_id: opts.our_system_id,
                our_component_id: opts.our_component_id,
            };
            let mut f = Feeder::new(
                engine,
                FeedConfig {
                    ids,
                    tick_period_us: opts.tick_period_us,
                },
            );
            let signing = opts
                .signing_key
                .clone()
                .map(|k| crate::mav::signing::Signing::new(k, opts.signing_link_id));
            f.set_signing(signing, opts.require_signing);
            f
        });
        let csv = match &opts.csv_dir {
            Some(d) => Some(CsvExport::create(d)?),
            None => None,
        };
        Ok(Self {
            feeder,
            vehicle_system_id,
            fed: Vec::new(),
            summary: ReplaySummary {
                vehicle_system_id,
                ..Default::default()
            },
            by_id: BTreeMap::new(),
            by_source: BTreeMap::new(),
            other_sources: SourceCounts::default(),
            listed_unknown: 0,
            decode_errors_by_id: BTreeMap::new(),
            unused_by_id: BTreeMap::new(),
            streams: BTreeMap::new(),
            sensor: Vec::new(),
            csv,
            fc_clock: Vec::new(),
        })
    }

    /// The feeder (None when no vehicle was found).
    pub fn feeder(&self) -> Option<&Feeder> {
        self.feeder.as_ref()
    }

    fn see_sensor(&mut self, key: SensorKey, sensor_us: u64) {
        let i = match self.sensor.iter().position(|(k, _)| *k == key) {
            Some(i) => i,
            None => {
                self.sensor.push((key, SensorTrack::default()));
                self.sensor.len() - 1
            }
        };
        self.sensor[i].1.see(sensor_us);
    }

    /// Feed one tlog event (record time is receive time).
    pub fn feed(
        &mut self,
        ev: &TlogEvent,
        on_output: &mut dyn FnMut(u64, &Output),
    ) -> Result<(), ReplayError> {
        let rec = ev.record();
        let t_us = rec.t_us;
        let frame = &rec.frame;
        if self.summary.records == 0 {
            self.summary.first_t_us = t_us;
        }
        self.summary.records += 1;
        self.summary.last_t_us = t_us;
        let id = frame.message_id;
        // bounded: at most MAX_LISTED_UNKNOWN_IDS unknown ids and MAX_LISTED_SOURCES sources
        // are keyed one by one (a file may hold millions of distinct ones)
        let mut key = id;
        if matches!(ev, TlogEvent::Unknown(_)) && !self.by_id.contains_key(&id) {
            if self.listed_unknown < MAX_LISTED_UNKNOWN_IDS {
                self.listed_unknown += 1;
            } else {
                key = OTHER_UNKNOWN_ID;
            }
        }
        bump(&mut self.by_id, key);
        let source = (frame.system_id, frame.component_id);
        let src =
            if self.by_source.len() < MAX_LISTED_SOURCES || self.by_source.contains_key(&source) {
                self.by_source.entry(source).or_default()
            } else {
                &mut self.other_sources
            };
        src.frames += 1;
        bump(&mut src.by_id, key);

        let fed = match (self.feeder.as_mut(), ev) {
            // an unknown message id is no input, but time passed
            (Some(f), TlogEvent::Unknown(_)) => {
                f.idle(t_us, &mut self.fed);
                None
            }
            (Some(f), TlogEvent::Record(rec)) => Some(f.on_frame(t_us, &rec.frame, &mut self.fed)),
            (None, TlogEvent::Unknown(_)) => None,
            (None, TlogEvent::Record(rec)) => {
                let f = &rec.frame;
                let raw_ack = || raw_command_ack(f.message_id, f.payload()).is_some();
                (f.decode().is_err() && !raw_ack()).then_some(Fed::Undecodable)
            }
        };
        for (t, o) in self.fed.drain(..) {
            on_output(t, &o);
        }
        let Some(fed) = fed else {
            return Ok(());
        };
        if fed == Fed::Undecodable {
            self.summary.bad.decode_errors += 1;
            bump(&mut self.decode_errors_by_id, id);
            return Ok(());
        }
        if Some(frame.system_id) == self.vehicle_system_id {
            self.streams
                .entry(id)
                .or_insert_with(|| StreamTrack::new(id))
                .see(t_us);
        }
        match fed {
            Fed::Input(input) => {
                match &input {
                    Input::Imu(i) => self.see_sensor(SensorKey::Imu(i.source), i.sensor_t_us),
                    Input::Gnss(g) => {
                        self.see_sensor(SensorKey::Gps, g.sensor_t_us);
                        self.see_fix(t_us, g.fix, g.satellites);
                    }
                    Input::Attitude(a) => self.fc_clock.push((t_us, a.boot_t_us)),
                    _ => {}
                }
                if let Some(csv) = self.csv.as_mut() {
                    csv.row(t_us, &input)?;
                }
            }
            Fed::Ignored(Ignored::Unused) => bump(&mut self.unused_by_id, id),
            Fed::Ignored(_) | Fed::Undecodable | Fed::Refused(_) => {}
        }
        Ok(())
    }

    fn see_fix(&mut self, t_us: u64, fix: crate::engine::types::FixType, sats: Option<u8>) {
        let fix_type = fix_number(fix);
        let minmax = |a: Option<u8>, b: Option<u8>, f: fn(u8, u8) -> u8| match (a, b) {
            (Some(x), Some(y)) => Some(f(x, y)),
            (x, None) => x,
            (None, y) => y,
        };
        match self.summary.gnss_fix.last_mut() {
            Some(iv) if iv.fix_type == fix_type => {
                iv.to_t_us = t_us;
                iv.satellites_min = minmax(iv.satellites_min, sats, u8::min);
                iv.satellites_max = minmax(iv.satellites_max, sats, u8::max);
                iv.reports += 1;
            }
            _ => self.summary.gnss_fix.push(FixInterval {
                from_t_us: t_us,
                to_t_us: t_us,
                from_s: 0.0,
                to_s: 0.0,
                from_fc_s: None,
                to_fc_s: None,
                fix_type,
                fix_name: format!("{fix:?}"),
                satellites_min: sats,
                satellites_max: sats,
                reports: 1,
            }),
        }
    }

    /// Close the replay: fold in the decoder counters and write the CSV files.
    pub fn finish(mut self, stats: &TlogStats) -> Result<ReplaySummary, ReplayError> {
        let s = &mut self.summary;
        s.by_type = named(&self.by_id);
        s.by_source = self
            .by_source
            .iter()
            .map(|(&(sys, comp), c)| {
                let src = SourceSummary {
                    frames: c.frames,
                    by_type: named(&c.by_id),
                };
                (format!("{sys}/{comp}"), src)
            })
            .collect();
        if self.other_sources.frames > 0 {
            s.by_source.insert(
                "other".to_string(),
                SourceSummary {
                    frames: self.other_sources.frames,
                    by_type: named(&self.other_sources.by_id),
                },
            );
        }
        s.bad.decode_errors_by_type = named(&self.decode_errors_by_id);
        s.engine.unused = named(&self.unused_by_id);
        if let Some(c) = self.feeder.as_ref().map(Feeder::counters) {
            // kinds seen, by name
            let by_kind = |names: &[&str], n: &[u64]| -> BTreeMap<String, u64> {
                names
                    .iter()
                    .zip(n)
                    .filter(|(_, &n)| n > 0)
                    .map(|(k, &n)| (k.to_string(), n))
                    .collect()
            };
            s.engine.inputs = by_kind(&INPUT_KINDS, &c.inputs);
            s.engine.outputs = by_kind(&OUTPUT_KINDS, &c.outputs);
            s.engine.other_system = c.other_system;
            s.engine.not_for_us = c.not_for_us;
            s.engine.invalid = c.invalid;
        }
        s.v1_frames = stats.v1_frames;
        s.v2_frames = stats.v2_frames;
        s.signed_frames = stats.signed_frames;
        s.duration_s = (s.last_t_us.saturating_sub(s.first_t_us)) as f64 * 1e-6;
        s.bad.bad_crc = stats.bad_crc;
        s.bad.unknown_by_id = stats.unknown_by_id.clone();
        s.bad.unknown_ids_unlisted = stats.unknown_ids_unlisted;
        s.bad.unknown_records_unlisted = stats.unknown_records_unlisted;
        s.bad.skipped_bytes = stats.skipped_bytes;
        s.bad.resyncs = stats.resyncs;
        s.bad.first_skip_offset = stats.first_skip_offset;
        s.bad.bad_time = stats.bad_time;
        s.bad.time_jumps = stats.time_jumps;
        s.bad.truncated_tail = stats.truncated_tail;
        let t0 = s.first_t_us;
        let rel = |t: u64| (t.saturating_sub(t0)) as f64 * 1e-6;
        let clock = crate::eval::outages::FcClock::new(&self.fc_clock);
        let fc_rel = |t: u64| clock.as_ref().map(|c| c.fc_s(t) - c.fc_s(t0));
        if let Some(c) = &clock {
            let duration_s = c.fc_s(s.last_t_us) - c.fc_s(t0);
            if s.duration_s > 0.0 && duration_s > 0.0 {
                s.fc_time = Some(FcTime {
                    duration_s,
                    speedup: duration_s / s.duration_s,
                });
            }
        }
        let speedup = s.fc_time.map(|fc| fc.speedup);
        for iv in &mut s.gnss_fix {
            iv.from_s = rel(iv.from_t_us);
            iv.to_s = rel(iv.to_t_us);
        }
        for (&id, st) in &mut self.streams {
            let name = type_key(id);
            let span_us = st.last_t_us - st.first_t_us;
            let rate_hz = if st.count > 1 && span_us > 0 {
                (st.count - 1) as f64 / (span_us as f64 * 1e-6)
            } else {
                0.0
            };
            s.rates.insert(
                name.clone(),
                RateSummary {
                    count: st.count,
                    first_t_us: st.first_t_us,
                    last_t_us: st.last_t_us,
                    rate_hz,
                },
            );
            if st.keep_gaps && st.count > 0 {
                st.gaps_us.sort_unstable();
                let median_ms = st
                    .gaps_us
                    .get(st.gaps_us.len() / 2)
                    .map(|&g| g as f64 * 1e-3)
                    .unwrap_or(0.0);
                s.gaps.insert(
                    name,
                    GapSummary {
                        count: st.count,
                        median_ms,
                        median_fc_ms: speedup.map(|x| median_ms * x),
                        largest: st
                            .largest
                            .iter()
                            .map(|&(gap_us, after)| Gap {
                                after_t_us: after,
                                after_s: rel(after),
                                gap_ms: gap_us as f64 * 1e-3,
                                after_fc_s: fc_rel(after),
                                gap_fc_ms: fc_rel(after.saturating_add(gap_us))
                                    .zip(fc_rel(after))
                                    .map(|(b, a)| (b - a) * 1e3),
                            })
                            .collect(),
                    },
                );
            }
        }
        for (key, st) in &mut self.sensor {
            s.sensor_timing.insert(key.name(), st.summary());
        }
        for iv in &mut s.gnss_fix {
            iv.from_fc_s = fc_rel(iv.from_t_us);
            iv.to_fc_s = fc_rel(iv.to_t_us);
        }
        if let Some(engine) = self.feeder.as_ref().map(Feeder::engine) {
            s.model = model_run(engine, &s.sensor_timing, &s.rates);
        }
        s.warnings = warnings(s);
        if let Some(csv) = self.csv.take() {
            self.summary.csv_files = csv.finish()?;
        }
        Ok(self.summary)
    }
}

/// What the engine's model did, from its navigator's counters.
fn model_run(
    engine: &Engine,
    timing: &BTreeMap<String, SensorTiming>,
    rates: &BTreeMap<String, RateSummary>,
) -> Option<ModelRun> {
    let nav = engine.nav();
    let spec = nav.window_spec()?;
    let w = nav.window_stats().unwrap_or_default();
    let stats = nav.stats();
    let imu_source = nav.window_source().map(imu_source_name);
    // by the autopilot's clock; where that is unknown (its time went back: a reboot, or
    // stamps out of order), by record time
    let imu_rate_hz = imu_source.as_ref().and_then(|n| {
        let sensor = timing.get(n).map(|t| t.rate_hz).filter(|&r| r > 0.0);
        sensor.or_else(|| rates.get(n).map(|r| r.rate_hz))
    });
    Some(ModelRun {
        rate_hz: spec.rate_hz,
        window_len: spec.len,
        stride: spec.stride,
        imu_source,
        imu_rate_hz,
        samples_in: w.samples_in,
        windows: w.windows,
        inferences: stats.windows,
        failed: stats.failed_windows,
        unlike_training: stats.ood_windows,
        gaps: w.gaps,
        time_reversals: w.time_reversals,
        dropped_samples: w.non_finite + w.bad_time + w.other_source,
    })
}

/// The summary's warnings: an IMU slower than the model (the windows it needs cannot form),
/// a model that never ran or failed.
fn warnings(s: &ReplaySummary) -> Vec<String> {
    let mut out = Vec::new();
    let Some(m) = &s.model else {
        return out;
    };
    match (&m.imu_source, m.imu_rate_hz) {
        (Some(src), Some(rate)) if rate < m.rate_hz * MIN_IMU_RATE_SHARE => out.push(format!(
            "{src} runs at {rate:.2} Hz, below the model's {:.0} Hz: \
             {} of {} samples restarted the window on a gap, {} windows formed",
            m.rate_hz, m.gaps, m.samples_in, m.windows
        )),
        (None, _) => out.push("no IMU sample reached the model".to_string()),
        _ => {}
    }
    if m.samples_in > 0 && m.inferences == 0 {
        out.push(format!(
            "the model ran on no window ({} IMU samples in, a window is {} samples at {:.0} Hz)",
            m.samples_in, m.window_len, m.rate_hz
        ));
    }
    if m.failed > 0 {
        out.push(format!(
            "{} of {} inferences failed (windows dropped)",
            m.failed, m.inferences
        ));
    }
    out
}

/// Seconds from the first to the last record of a tlog (0 for one record or none).
pub fn log_span_s(path: &Path) -> Result<f64, TlogError> {
    let mut span: Option<(u64, u64)> = None;
    for ev in TlogReader::open(path)? {
        let t = ev?.record().t_us;
        let (first, _) = span.get_or_insert((t, t));
        span = Some((*first, t));
    }
    Ok(span.map_or(0.0, |(a, b)| b.saturating_sub(a) as f64 * 1e-6))
}

/// `--deny-gnss-from FROM [--until UNTIL]` (seconds after the log's first record) must lie
/// inside the log, else nothing would be denied and nothing scored.
pub fn check_denial_inside(
    path: &Path,
    from_s: f64,
    until_s: Option<f64>,
) -> Result<(), ReplayError> {
    let span_s = log_span_s(path)?;
    if from_s >= span_s {
        return Err(ReplayError::Option(format!(
            "--deny-gnss-from {from_s} s is past the end of the log: {} spans {span_s:.1} s \
             (record time, from its first record)",
            path.display()
        )));
    }
    if let Some(u) = until_s {
        if u <= from_s {
            return Err(ReplayError::Option(format!(
                "--until {u} s is not after --deny-gnss-from {from_s} s"
            )));
        }
    }
    Ok(())
}

/// `--deny-gnss-from FROM [--until UNTIL]` given in FC seconds from the log's first record
/// (`--deny-time fc`), as the record seconds from the first record that the engine's denial
/// and the score take, mapped by the autopilot's clock `clock` (ATTITUDE `time_boot_ms`). The
/// record times `first_t_us`..`last_t_us` span the log. An interval the log's FC span does not
/// hold, or a log without that clock, is an error that names the axis.
pub fn denial_fc_to_log_s(
    path: &Path,
    clock: Option<&crate::eval::outages::FcClock>,
    (first_t_us, last_t_us): (u64, u64),
    from_fc_s: f64,
    until_fc_s: Option<f64>,
) -> Result<(f64, Option<f64>), ReplayError> {
    let Some(c) = clock else {
        return Err(ReplayError::Option(format!(
            "--deny-time fc: {} has no ATTITUDE (time_boot_ms) from the vehicle, so no \
             flight-controller clock; give --deny-gnss-from/--until in record seconds \
             (--deny-time log)",
            path.display()
        )));
    };
    let fc0_s = c.fc_s(first_t_us);
    let span_fc_s = c.fc_s(last_t_us) - fc0_s;
    let span_log_s = last_t_us.saturating_sub(first_t_us) as f64 * 1e-6;
    if from_fc_s >= span_fc_s {
        return Err(ReplayError::Option(format!(
            "--deny-gnss-from {from_fc_s} s (FC time) is past the end of the log: {} spans \
             {span_fc_s:.1} s of FC time ({span_log_s:.1} s of record time), from its first \
             record",
            path.display()
        )));
    }
    if let Some(u) = until_fc_s {
        if u <= from_fc_s {
            return Err(ReplayError::Option(format!(
                "--until {u} s is not after --deny-gnss-from {from_fc_s} s (FC time)"
            )));
        }
    }
    let log_s = |fc_s: f64| c.record_us(fc0_s + fc_s).saturating_sub(first_t_us) as f64 * 1e-6;
    Ok((log_s(from_fc_s), until_fc_s.map(log_s)))
}

/// Replay `path` into `engine`: every output goes to `on_output` with its engine time.
/// This is the entry point the `replay` subcommand uses.
pub fn replay_file(
    path: &Path,
    opts: &ReplayOptions,
    engine: Engine,
    on_output: &mut dyn FnMut(u64, &Output),
) -> Result<ReplaySummary, ReplayError> {
    if !(opts.speed >= 0.0 && opts.speed.is_finite()) {
        return Err(ReplayError::Option(format!(
            "speed must be a finite number >= 0, got {}",
            opts.speed
        )));
    }
    let (vehicle, source) = match opts.vehicle_system_id {
        Some(v) => (Some(v), VehicleIdSource::Configured),
        None => match detect_vehicle_system_id(path)? {
            Some(v) => (Some(v), VehicleIdSource::Detected),
            None => (None, VehicleIdSource::NotFound),
        },
    };
    let mut reader = TlogReader::open(path)?;
    let mut rp = Replayer::new(engine, vehicle, opts)?;
    let pace = (opts.speed > 0.0).then(std::time::Instant::now);
    let mut first_t_us = None;
    for ev in reader.by_ref() {
        let ev = ev?;
        if let Some(start) = pace {
            let t = ev.record().t_us;
            let t0 = *first_t_us.get_or_insert(t);
            let due =
                std::time::Duration::from_secs_f64(t.saturating_sub(t0) as f64 * 1e-6 / opts.speed);
            let now = start.elapsed();
            if due > now {
                std::thread::sleep(due - now);
            }
        }
        rp.feed(&ev, on_output)?;
    }
    let stats = reader.stats().clone();
    let bytes = reader.bytes_read();
    let mut summary = rp.finish(&stats)?;
    summary.file = path.display().to_string();
    summary.bytes = bytes;
    summary.vehicle_id_source = Some(source);
    Ok(summary)
}

fn fmt_t(t_us: u64) -> String {
    // UTC date-time of a UNIX µs stamp, e.g. 2024-05-01T12:00:00.123Z
    let secs = t_us / 1_000_000;
    let ms = (t_us % 1_000_000) / 1000;
    match crate::io::tlog::civil_utc(secs) {
        Some((y, mo, d, h, mi, s)) => {
            format!("{y:04}-{mo:02}-{d:02}T{h:02}:{mi:02}:{s:02}.{ms:03}Z")
        }
        None => format!("{t_us} µs (past year 9999)"),
    }
}

impl ReplaySummary {
    /// Pretty JSON (the `--json` output).
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_else(|e| format!("{{\"error\":\"{e}\"}}"))
    }

    /// Human-readable summary (the default output).
    pub fn to_text(&self) -> String {
        let mut o = String::new();
        let speedup_shown = self
            .fc_time
            .is_some_and(|fc| (fc.speedup - 1.0).abs() > SPEEDUP_REPORTED);
        let _ = writeln!(o, "file        {} ({} bytes)", self.file, self.bytes);
        let _ = writeln!(
            o,
            "records     {} (v1 {}, v2 {}, signed {})",
            self.records, self.v1_frames, self.v2_frames, self.signed_frames
        );
        if self.records > 0 {
            let fc = match self.fc_time {
                Some(fc) if speedup_shown => format!(
                    "; {:.1} s of FC time: recorded at ×{:.2} (SITL speed-up)",
                    fc.duration_s, fc.speedup
                ),
                _ => String::new(),
            };
            let _ = writeln!(
                o,
                "time        {} .. {} ({:.1} s{fc})",
                fmt_t(self.first_t_us),
                fmt_t(self.last_t_us),
                self.duration_s
            );
        }
        let _ = match (self.vehicle_system_id, self.vehicle_id_source) {
            (Some(v), Some(src)) => writeln!(o, "vehicle     system {v} ({src:?})"),
            _ => writeln!(
                o,
                "vehicle     not found: no autopilot HEARTBEAT; pass --vehicle-sysid"
            ),
        };
        let _ = writeln!(o, "\nframes by source");
        for (k, s) in &self.by_source {
            let _ = writeln!(o, "  {k:<8} {:>8}", s.frames);
        }
        let _ = writeln!(o, "\nframes by type (all sources) | vehicle rate");
        for (k, n) in &self.by_type {
            match self.rates.get(k) {
                Some(r) => {
                    let _ = writeln!(o, "  {k:<28} {n:>8}   {:>8.2} Hz", r.rate_hz);
                }
                None => {
                    let _ = writeln!(o, "  {k:<28} {n:>8}");
                }
            }
        }
        if !self.gaps.is_empty() {
            // a sped-up log: the same gaps on the FC axis (the one its GNSS fix list and
            // score use, and `--deny-time fc` takes)
            let fc_axis = self.fc_time.filter(|_| speedup_shown);
            match fc_axis {
                Some(fc) => {
                    let _ = writeln!(
                        o,
                        "\ngaps (FC time; log recorded at ×{:.2})  median   largest (at FC s)",
                        fc.speedup
                    );
                }
                None => {
                    let _ = writeln!(o, "\ngaps (record time)         median   largest (at s)");
                }
            }
            for (k, g) in &self.gaps {
                let on_fc = |x: &Gap| match (fc_axis, x.gap_fc_ms, x.after_fc_s) {
                    (Some(_), Some(ms), Some(at)) => (ms, at),
                    _ => (x.gap_ms, x.after_s),
                };
                let largest: Vec<String> = g
                    .largest
                    .iter()
                    .map(|x| {
                        let (ms, at) = on_fc(x);
                        format!("{ms:.1} ms @{at:.1}")
                    })
                    .collect();
                let median_ms = match (fc_axis, g.median_fc_ms) {
                    (Some(_), Some(ms)) => ms,
                    _ => g.median_ms,
                };
                let _ = writeln!(o, "  {k:<22} {median_ms:>8.1} ms  {}", largest.join(", "));
            }
        }
        if !self.sensor_timing.is_empty() {
            let _ = writeln!(
                o,
                "\nsensor time (autopilot clock)   rate     median      max  backwards  repeats"
            );
            for (k, t) in &self.sensor_timing {
                let _ = writeln!(
                    o,
                    "  {k:<22} {:>8.2} Hz {:>7.2} ms {:>7.1} ms  {:>9}  {:>7}",
                    t.rate_hz, t.median_ms, t.max_ms, t.backwards, t.repeats
                );
            }
        }
        if !self.gnss_fix.is_empty() {
            let _ = writeln!(o, "\nGNSS fix over time");
            for iv in &self.gnss_fix {
                let sats = match (iv.satellites_min, iv.satellites_max) {
                    (Some(a), Some(b)) if a == b => format!("{a} sats"),
                    (Some(a), Some(b)) => format!("{a}-{b} sats"),
                    _ => "sats unknown".to_string(),
                };
                let fc = match (iv.from_fc_s, iv.to_fc_s) {
                    (Some(a), Some(b)) if speedup_shown => format!("  (FC {a:.1} .. {b:.1} s)"),
                    _ => String::new(),
                };
                let _ = writeln!(
                    o,
                    "  {:>8.1} .. {:>8.1} s  fix {} {:<9} {}{fc}",
                    iv.from_s, iv.to_s, iv.fix_type, iv.fix_name, sats
                );
            }
        }
        let b = &self.bad;
        let _ = writeln!(o, "\nbad frames");
        let _ = writeln!(
            o,
            "  bad CRC {}, decode errors {}, skipped bytes {} in {} resyncs, bad times {}, time jumps {}",
            b.bad_crc, b.decode_errors, b.skipped_bytes, b.resyncs, b.bad_time, b.time_jumps
        );
        if !b.decode_errors_by_type.is_empty() {
            let types: Vec<String> = b
                .decode_errors_by_type
                .iter()
                .map(|(k, n)| format!("{k}×{n}"))
                .collect();
            let _ = writeln!(o, "  undecodable: {}", types.join(", "));
        }
        if !b.unknown_by_id.is_empty() {
            let ids: Vec<String> = b
                .unknown_by_id
                .iter()
                .map(|(id, n)| format!("{id}×{n}"))
                .collect();
            let more = if b.unknown_ids_unlisted > 0 {
                format!(
                    " … and {} more ids ({} records)",
                    b.unknown_ids_unlisted, b.unknown_records_unlisted
                )
            } else {
                String::new()
            };
            let _ = writeln!(o, "  unknown ids: {}{more}", ids.join(", "));
        }
        if let Some(t) = b.truncated_tail {
            let _ = writeln!(
                o,
                "  truncated last record at byte {} ({} bytes)",
                t.offset, t.len
            );
        }
        let e = &self.engine;
        let _ = writeln!(o, "\nengine");
        let inputs: Vec<String> = e.inputs.iter().map(|(k, n)| format!("{k} {n}")).collect();
        let _ = writeln!(o, "  inputs: {}", inputs.join(", "));
        let outputs: Vec<String> = e.outputs.iter().map(|(k, n)| format!("{k} {n}")).collect();
        let _ = writeln!(o, "  outputs: {}", outputs.join(", "));
        let _ = writeln!(
            o,
            "  ignored: other systems {}, not for us {}, invalid {}, unused types {}",
            e.other_system,
            e.not_for_us,
            e.invalid,
            e.unused.values().sum::<u64>()
        );
        if let Some(m) = &self.model {
            let imu = match (&m.imu_source, m.imu_rate_hz) {
                (Some(src), Some(r)) => format!("{src} at {r:.2} Hz"),
                (Some(src), None) => src.clone(),
                _ => "no IMU".to_string(),
            };
            let _ = writeln!(
                o,
                "\nmodel       {} samples at {:.0} Hz, step {} ({imu})",
                m.window_len, m.rate_hz, m.stride
            );
            let _ = writeln!(
                o,
                "  IMU samples {}, windows {}, inferences {}, failed {}, unlike the training \
                 inputs {}",
                m.samples_in, m.windows, m.inferences, m.failed, m.unlike_training
            );
            let _ = writeln!(
                o,
                "  window restarts: gaps {}, time reversals {}; samples dropped {}",
                m.gaps, m.time_reversals, m.dropped_samples
            );
        }
        for w in &self.warnings {
            let _ = writeln!(o, "WARNING     {w}");
        }
        for f in &self.csv_files {
            let _ = writeln!(o, "csv         {f}");
        }
        o
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_denial_in_fc_seconds_maps_to_record_seconds_by_the_clock() {
        // record time runs at a quarter of FC time (speed-up 4); FC is at 40 s at the first record
        let pairs: Vec<(u64, u64)> = (0..=100u64)
            .map(|i| (1_000_000 + i * 250_000, 40_000_000 + i * 1_000_000))
            .collect();
        let c = crate::eval::outages::FcClock::new(&pairs).unwrap();
        let span = (1_000_000, 26_000_000); // 25 s of record time, 100 s of FC time
        let path = Path::new("a.tlog");
        let (from, until) = denial_fc_to_log_s(path, Some(&c), span, 20.0, Some(60.0)).unwrap();
        assert!((from - 5.0).abs() < 1e-6, "{from}");
        assert!((until.unwrap() - 15.0).abs() < 1e-6, "{until:?}");
        let e = denial_fc_to_log_s(path, Some(&c), span, 100.0, None)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("100 s (FC time) is past the end of the log: a.tlog spans 100.0 s of FC time (25.0 s of record time)"),
            "{e}"
        );
        let e = denial_fc_to_log_s(path, Some(&c), span, 20.0, Some(20.0))
            .unwrap_err()
            .to_string();
        assert!(e.contains("--until 20 s is not after"), "{e}");
        let e = denial_fc_to_log_s(path, None, span, 1.0, None)
            .unwrap_err()
            .to_string();
        assert!(e.contains("no ATTITUDE"), "{e}");
    }

    #[test]
    fn largest_gaps_match_a_full_sort() {
        // gaps with ties, out of order: the kept top 3 equal sorting all of them
        let times = [0u64, 10, 30, 40, 60, 61, 81, 100, 130, 160, 161];
        let mut st = StreamTrack::new(27); // RAW_IMU keeps gaps
        for &t in &times {
            st.see(t);
        }
        let mut all: Vec<(u64, u64)> = times.windows(2).map(|w| (w[1] - w[0], w[0])).collect();
        all.sort_by(|a, b| b.0.cmp(&a.0).then(a.1.cmp(&b.1)));
        all.truncate(GAPS_KEPT);
        assert_eq!(st.largest, all);
    }

    #[test]
    fn message_names_from_ids() {
        assert_eq!(message_name(0), Some("HEARTBEAT"));
        assert_eq!(message_name(27), Some("RAW_IMU"));
        assert_eq!(message_name(0xFFFE), None);
    }

    #[test]
    fn output_lines_are_json_objects_with_typed_fields() {
        use crate::engine::event::Event;
        use crate::engine::types::{DaemonState, VisionEstimate};
        let line = output_jsonl(
            5,
            &Output::Event(Event::TrajectoryRefused {
                reason: "a \"quoted\" word".into(),
            }),
        );
        let v: serde_json::Value = serde_json::from_str(&line).unwrap();
        assert_eq!(v["t_us"], 5);
        assert_eq!(v["output"], "Event");
        assert_eq!(v["value"]["event"], "trajectory_refused");
        assert_eq!(v["value"]["reason"], "a \"quoted\" word");
        let vpe = VisionEstimate {
            usec: 7,
            pos_ned_m: [1.5, -2.25, 0.1],
            rpy_rad: [0.0; 3],
            covariance: [0.0; 21],
            reset_counter: 3,
        };
        let v: serde_json::Value =
            serde_json::from_str(&output_jsonl(9, &Output::Vision(vpe))).unwrap();
        assert_eq!(v["output"], "Vision");
        assert_eq!(v["value"]["pos_ned_m"][1], -2.25);
        assert_eq!(v["value"]["reset_counter"], 3);
        // f32 written in its shortest form: 0.1, not 0.10000000149011612
        assert!(output_jsonl(9, &Output::Vision(vpe)).contains("[1.5,-2.25,0.1]"));
        let hb = output_jsonl(1, &Output::Heartbeat(DaemonState::Standby));
        assert_eq!(hb, r#"{"t_us":1,"output":"Heartbeat","value":"Standby"}"#);
    }
}
