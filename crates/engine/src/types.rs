//! Engine input and output value types, in SI units and named frames; no MAVLink structs here.
//!
//! Every quantity carries its unit in its name (`_mps2`, `_rps`, `_m`, `_us`). Body axes are
//! FRD (forward, right, down), navigation axes NED about the autopilot's EKF origin. Sensor
//! time (the autopilot's `time_usec` / `time_boot_ms`) travels inside the values; receive time
//! is the `t_us` passed beside each input to [`crate::Engine::step`].

/// Which MAVLink message an IMU sample came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum ImuSource {
    /// RAW_IMU (ArduPilot: calibrated IMU0 in mG and mrad/s).
    RawImu,
    /// SCALED_IMU (instance 1), SCALED_IMU2 (2) or SCALED_IMU3 (3): mG and mrad/s.
    ScaledImu(u8),
    /// HIGHRES_IMU: m/s² and rad/s (PX4; newer ArduPilot boards).
    HighresImu,
}

/// One IMU sample in SI units, body FRD.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuSample {
    /// Autopilot sensor time in µs (since boot, or UNIX time for some firmware).
    pub sensor_t_us: u64,
    /// Specific force in m/s², body FRD (at rest and level, z ≈ −9.81).
    pub acc_frd_mps2: [f64; 3],
    /// Angular rate in rad/s, body FRD.
    pub gyro_frd_rps: [f64; 3],
    /// Origin message.
    pub source: ImuSource,
}

/// GNSS fix type, as GPS_FIX_TYPE.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum FixType {
    /// 0: no GPS connected.
    NoGps,
    /// 1: no position information.
    NoFix,
    /// 2: 2D fix.
    Fix2d,
    /// 3: 3D fix.
    Fix3d,
    /// 4: DGPS/SBAS-aided 3D.
    Dgps,
    /// 5: RTK float.
    RtkFloat,
    /// 6: RTK fixed.
    RtkFixed,
    /// 7: static fixed.
    Static,
    /// 8: PPP 3D.
    Ppp,
}

impl FixType {
    /// From the GPS_FIX_TYPE number; unknown values map to `NoFix`.
    pub fn from_u8(v: u8) -> Self {
        match v {
            0 => FixType::NoGps,
            2 => FixType::Fix2d,
            3 => FixType::Fix3d,
            4 => FixType::Dgps,
            5 => FixType::RtkFloat,
            6 => FixType::RtkFixed,
            7 => FixType::Static,
            8 => FixType::Ppp,
            _ => FixType::NoFix,
        }
    }
    /// True for a 3D fix or better.
    pub fn is_3d(self) -> bool {
        self >= FixType::Fix3d
    }
}

/// A GNSS report (GPS_RAW_INT).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GnssFix {
    /// Sensor time, µs.
    pub sensor_t_us: u64,
    /// Fix type.
    pub fix: FixType,
    /// Satellites visible, when known.
    pub satellites: Option<u8>,
    /// Latitude, degrees.
    pub lat_deg: f64,
    /// Longitude, degrees.
    pub lon_deg: f64,
    /// Altitude above MSL, metres.
    pub alt_msl_m: f64,
    /// Horizontal accuracy (1σ), metres, from the `h_acc` extension, when sent.
    pub h_acc_m: Option<f64>,
    /// HDOP (unitless), when known. Not a distance.
    pub hdop: Option<f64>,
    /// Ground speed, m/s, when known.
    pub ground_speed_mps: Option<f64>,
}

/// Attitude (ATTITUDE), aeronautical ZYX Euler angles about NED.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Attitude {
    /// Autopilot time since boot, µs (from `time_boot_ms`).
    pub boot_t_us: u64,
    /// Roll, rad.
    pub roll_rad: f64,
    /// Pitch, rad.
    pub pitch_rad: f64,
    /// Yaw, rad (−π..π, from north).
    pub yaw_rad: f64,
    /// Body rates p, q, r in rad/s.
    pub rate_frd_rps: [f64; 3],
}

/// The EKF's local position (LOCAL_POSITION_NED).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalPosition {
    /// Autopilot time since boot, µs (from `time_boot_ms`).
    pub boot_t_us: u64,
    /// Position, m, NED about the EKF origin.
    pub pos_ned_m: [f64; 3],
    /// Velocity, m/s, NED.
    pub vel_ned_mps: [f64; 3],
}

/// ArduPilot EKF_STATUS_REPORT.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EkfStatus {
    /// EKF_STATUS_FLAGS bits.
    pub flags: u16,
    /// Velocity test ratio.
    pub velocity_variance: f64,
    /// Horizontal position test ratio.
    pub pos_horiz_variance: f64,
    /// Vertical position test ratio.
    pub pos_vert_variance: f64,
}

impl EkfStatus {
    /// EKF_ATTITUDE: the filter is running (an autopilot that just booted reports 0 first).
    pub const ATTITUDE: u16 = 1;
    /// EKF_POS_HORIZ_ABS.
    pub const POS_HORIZ_ABS: u16 = 16;
    /// EKF_GPS_GLITCHING.
    pub const GPS_GLITCHING: u16 = 32768;
}

/// PX4 ESTIMATOR_STATUS.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EstimatorStatus {
    /// Sensor time, µs.
    pub sensor_t_us: u64,
    /// ESTIMATOR_STATUS_FLAGS bits.
    pub flags: u16,
    /// Horizontal position accuracy, m.
    pub pos_horiz_accuracy_m: f64,
}

impl EstimatorStatus {
    /// ESTIMATOR_POS_HORIZ_ABS.
    pub const POS_HORIZ_ABS: u16 = 16;
    /// ESTIMATOR_GPS_GLITCH.
    pub const GPS_GLITCH: u16 = 1024;
}

/// Which autopilot firmware a heartbeat says it is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize)]
pub enum AutopilotKind {
    /// MAV_AUTOPILOT_ARDUPILOTMEGA (3).
    ArduPilot,
    /// MAV_AUTOPILOT_PX4 (12).
    Px4,
    /// Anything else (the number).
    Other(u8),
}

/// The vehicle's HEARTBEAT.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleHeartbeat {
    /// MAV_TYPE number.
    pub mav_type: u8,
    /// Firmware family.
    pub autopilot: AutopilotKind,
    /// MAV_MODE_FLAG bits.
    pub base_mode: u8,
    /// Autopilot-specific mode (ArduCopter GUIDED = 4).
    pub custom_mode: u32,
    /// MAV_STATE number.
    pub system_status: u8,
}

impl VehicleHeartbeat {
    /// MAV_MODE_FLAG_SAFETY_ARMED.
    pub const ARMED: u8 = 128;
    /// True when the vehicle reports itself armed.
    pub fn armed(&self) -> bool {
        self.base_mode & Self::ARMED != 0
    }
}

/// A COMMAND_ACK addressed to us.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CommandAck {
    /// The command acknowledged.
    pub command: u16,
    /// MAV_RESULT number (0 accepted, 1 temporarily rejected, 2 denied, 3 unsupported, 4 failed).
    pub result: u8,
}

/// A COMMAND_LONG / COMMAND_INT addressed to us (from a ground station).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CommandIn {
    /// Sender system id.
    pub from_system: u8,
    /// Sender component id.
    pub from_component: u8,
    /// MAV_CMD number.
    pub command: u16,
    /// param1..param7.
    pub params: [f32; 7],
    /// It carried a valid MAVLink 2 signature with our key (false when unsigned, or when no
    /// key is set: the feeder checks signatures, the decoder cannot).
    pub signed: bool,
}

/// A parameter-protocol message addressed to us (from a ground station): the settings an
/// operator changes in the field (see [`crate::params`]).
#[derive(Debug, Clone, PartialEq)]
pub struct ParamIn {
    /// Sender system id.
    pub from_system: u8,
    /// Sender component id.
    pub from_component: u8,
    /// What it asks.
    pub request: ParamRequest,
    /// It carried a valid MAVLink 2 signature with our key (set by the feeder, as for
    /// [`CommandIn::signed`]).
    pub signed: bool,
}

/// What a parameter-protocol message asks.
#[derive(Debug, Clone, PartialEq)]
pub enum ParamRequest {
    /// PARAM_REQUEST_LIST: every parameter.
    List,
    /// PARAM_REQUEST_READ by name (its `param_index` was -1).
    ReadName(String),
    /// PARAM_REQUEST_READ by index.
    ReadIndex(u16),
    /// PARAM_SET.
    Set {
        /// Parameter name.
        name: String,
        /// New value (any `param_type`: every parameter of ours is a REAL32).
        value: f32,
    },
}

/// Simulator truth (ArduPilot SITL SIM_STATE), for scoring replays.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimTruth {
    /// Latitude, degrees.
    pub lat_deg: f64,
    /// Longitude, degrees.
    pub lon_deg: f64,
    /// Altitude, m.
    pub alt_m: f64,
    /// Velocity NED, m/s.
    pub vel_ned_mps: [f64; 3],
}

/// SYS_STATUS sensor bitmaps.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SysStatus {
    /// MAV_SYS_STATUS_SENSOR bits present.
    pub present: u32,
    /// Bits enabled.
    pub enabled: u32,
    /// Bits healthy.
    pub health: u32,
}

/// A MESSAGE_INTERVAL report.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MessageInterval {
    /// Message id.
    pub message_id: u16,
    /// Interval, µs (−1 disabled, 0 not available).
    pub interval_us: i32,
}

/// A TIMESYNC message (nanoseconds).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct Timesync {
    /// tc1, ns (0 in a request).
    pub tc1_ns: i64,
    /// ts1, ns.
    pub ts1_ns: i64,
}

/// What happened to the link, reported by the I/O shell.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LinkEvent {
    /// The link (re)connected.
    Up,
    /// The link dropped or went silent.
    Down,
}

/// One engine input. The receive time travels beside it, in `Engine::step`.
#[derive(Debug, Clone, PartialEq)]
pub enum Input {
    /// An IMU sample.
    Imu(ImuSample),
    /// A GNSS report.
    Gnss(GnssFix),
    /// An attitude report.
    Attitude(Attitude),
    /// The EKF's local position.
    LocalPosition(LocalPosition),
    /// ArduPilot EKF status.
    EkfStatus(EkfStatus),
    /// PX4 estimator status.
    EstimatorStatus(EstimatorStatus),
    /// The vehicle's heartbeat.
    Heartbeat(VehicleHeartbeat),
    /// A command acknowledgement addressed to us.
    CommandAck(CommandAck),
    /// A command addressed to us.
    Command(CommandIn),
    /// SYS_STATUS.
    SysStatus(SysStatus),
    /// MESSAGE_INTERVAL.
    MessageInterval(MessageInterval),
    /// TIMESYNC from the vehicle.
    Timesync(Timesync),
    /// Simulator truth.
    SimTruth(SimTruth),
    /// Link state from the I/O shell.
    Link(LinkEvent),
    /// Someone is overriding the vehicle's RC channels (RC_CHANNELS_OVERRIDE to the vehicle).
    RcOverride,
    /// Nothing arrived, time passed (the shell sends these at 10 Hz).
    Tick,
    /// A parameter read or write addressed to us.
    Param(ParamIn),
}

/// A command we send to the autopilot (COMMAND_LONG).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct CommandOut {
    /// MAV_CMD number.
    pub command: u16,
    /// param1..param7.
    pub params: [f32; 7],
    /// Retry counter (0 on first send).
    pub confirmation: u8,
}

/// A VISION_POSITION_ESTIMATE to send.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct VisionEstimate {
    /// Capture time, µs, in our steady clock (never goes back).
    pub usec: u64,
    /// Position, m, NED about the EKF origin (the LOCAL_POSITION_NED frame).
    pub pos_ned_m: [f32; 3],
    /// Roll, pitch, yaw in rad (echoed from the autopilot's ATTITUDE).
    pub rpy_rad: [f32; 3],
    /// Upper-right triangle of the 6×6 pose covariance, row-major.
    pub covariance: [f32; 21],
    /// Bumped (wrapping) on every jump of the estimate.
    pub reset_counter: u8,
}

/// A position/velocity/acceleration setpoint (SET_POSITION_TARGET_LOCAL_NED, LOCAL_NED frame).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Setpoint {
    /// POSITION_TARGET_TYPEMASK (bit set = ignore); 2048 = position+velocity+accel+yaw.
    pub type_mask: u16,
    /// Position, m, NED.
    pub pos_ned_m: [f32; 3],
    /// Velocity, m/s, NED.
    pub vel_ned_mps: [f32; 3],
    /// Acceleration feed-forward, m/s², NED.
    pub acc_ned_mps2: [f32; 3],
    /// Yaw, rad.
    pub yaw_rad: f32,
    /// Yaw rate, rad/s.
    pub yaw_rate_rps: f32,
}

/// STATUSTEXT severity.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, serde::Serialize)]
pub enum Severity {
    /// 0.
    Emergency,
    /// 1.
    Alert,
    /// 2.
    Critical,
    /// 3.
    Error,
    /// 4.
    Warning,
    /// 5.
    Notice,
    /// 6.
    Info,
    /// 7.
    Debug,
}

/// Our own state as the HEARTBEAT `system_status` says it (MAV_STATE).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum DaemonState {
    /// 0: starting, no vehicle yet.
    Uninit,
    /// 3: vehicle seen, GNSS good, standing by.
    Standby,
    /// 4: dead reckoning and feeding the autopilot.
    Active,
    /// 5: degraded (no IMU, model failing).
    Critical,
}

/// One engine output. As JSON: `{"output": "<variant>", "value": <its fields>}`.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
#[serde(tag = "output", content = "value")]
pub enum Output {
    /// Send our HEARTBEAT with this state.
    Heartbeat(DaemonState),
    /// Send a COMMAND_LONG to the vehicle.
    Command(CommandOut),
    /// Send a VISION_POSITION_ESTIMATE.
    Vision(VisionEstimate),
    /// Send a SET_POSITION_TARGET_LOCAL_NED.
    Setpoint(Setpoint),
    /// Send a STATUSTEXT (text under 50 characters).
    StatusText {
        /// Severity.
        severity: Severity,
        /// Text, at most 50 bytes.
        text: String,
    },
    /// Send a NAMED_VALUE_FLOAT.
    NamedValue {
        /// Name, at most 10 bytes.
        name: String,
        /// Value.
        value: f32,
    },
    /// Answer or start a TIMESYNC.
    Timesync(Timesync),
    /// Acknowledge a command a ground station sent us.
    Ack {
        /// The sender to answer.
        to_system: u8,
        /// Its component.
        to_component: u8,
        /// The command acknowledged.
        command: u16,
        /// MAV_RESULT number.
        result: u8,
    },
    /// Something the shell should log at its level (the engine itself never logs).
    Event(crate::event::Event),
    /// Send a PARAM_VALUE (our parameters are all MAV_PARAM_TYPE_REAL32).
    ParamValue {
        /// Name, at most 16 bytes.
        name: String,
        /// Value.
        value: f32,
        /// Its index in the list.
        index: u16,
        /// How many parameters we have.
        count: u16,
    },
}

impl Output {
    /// Is every value that could steer the vehicle finite (a VISION_POSITION_ESTIMATE's
    /// position, attitude and covariance, a setpoint, a NAMED_VALUE_FLOAT)? Other outputs
    /// (where MAVLink may use NaN on purpose, e.g. a command's "unchanged") are not judged.
    pub fn is_finite(&self) -> bool {
        let finite = |v: &[f32]| v.iter().all(|x| x.is_finite());
        match self {
            Output::Vision(v) => {
                finite(&v.pos_ned_m) && finite(&v.rpy_rad) && finite(&v.covariance)
            }
            Output::Setpoint(s) => {
                finite(&s.pos_ned_m)
                    && finite(&s.vel_ned_mps)
                    && finite(&s.acc_ned_mps2)
                    && s.yaw_rad.is_finite()
                    && s.yaw_rate_rps.is_finite()
            }
            Output::NamedValue { value, .. } => value.is_finite(),
            _ => true,
        }
    }
}
