//! What `replay` reports about a file: the summary's types (every map ordered, so output is
//! stable), its limits, and the names it gives message ids, fix types and IMU streams.
//! Filled in by [`super::inspect`], printed by [`super::text`].

use crate::engine::types::ImuSource;
use crate::io::tlog::TruncatedTail;
use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::Message;
use serde::Serialize;
use std::collections::BTreeMap;
use std::sync::OnceLock;

/// Largest gaps kept per stream in the summary.
pub const GAPS_KEPT: usize = 3;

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
pub(super) fn type_key(message_id: u32) -> String {
    match message_name(message_id) {
        Some(n) => n.to_string(),
        None if message_id == OTHER_UNKNOWN_ID => "UNKNOWN_OTHER".to_string(),
        None => format!("UNKNOWN_{message_id}"),
    }
}

/// Stands for every unknown id beyond the first [`crate::io::tlog::MAX_LISTED_UNKNOWN_IDS`] (not a 24-bit id).
pub(super) const OTHER_UNKNOWN_ID: u32 = u32::MAX;
/// Most (system, component) sources counted one by one; the rest are summed as `other`.
pub const MAX_LISTED_SOURCES: usize = 256;

fn is_zero(n: &u64) -> bool {
    *n == 0
}

pub(super) fn fix_number(f: crate::engine::types::FixType) -> u8 {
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

pub(super) fn imu_source_name(s: ImuSource) -> String {
    match s {
        ImuSource::RawImu => "RAW_IMU".to_string(),
        ImuSource::ScaledImu(1) => "SCALED_IMU".to_string(),
        ImuSource::ScaledImu(n) => format!("SCALED_IMU{n}"),
        ImuSource::HighresImu => "HIGHRES_IMU".to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn message_names_from_ids() {
        assert_eq!(message_name(0), Some("HEARTBEAT"));
        assert_eq!(message_name(27), Some("RAW_IMU"));
        assert_eq!(message_name(0xFFFE), None);
    }
}
