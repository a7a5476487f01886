//! The one validated configuration: TOML file(s) and CLI flags merged into [`Config`].
//!
//! Search order: `--config FILE`, then `$QUADPOSNET_CONFIG`, then `/etc/quadposnet/config.toml`,
//! then built-in defaults. Every key is documented with its default in `config/default.toml`.
//! Unknown keys and bad values are errors that name the file, the key and the reason.

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// A configuration error: which file, which key, why.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("{path}: cannot read: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The TOML did not parse or did not fit the schema (unknown key, wrong type).
    #[error("{path}:\n{message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// toml's message, with line, column and key.
        message: String,
    },
    /// A value is out of range or inconsistent.
    #[error("{origin}: key `{key}`: {reason}")]
    Invalid {
        /// The file, or "command line" / "defaults".
        origin: String,
        /// Dotted key, e.g. `rates.imu_hz`.
        key: String,
        /// What is wrong.
        reason: String,
    },
}

/// The whole configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    /// The flight-controller link.
    pub link: LinkConfig,
    /// MAVLink identities.
    pub mavlink: MavlinkConfig,
    /// Stream rates requested from the autopilot.
    pub rates: RatesConfig,
    /// Session recording.
    pub record: RecordConfig,
    /// Logging.
    pub log: LogConfig,
    /// GNSS-loss detection.
    pub gnss: GnssSection,
    /// The network.
    pub model: ModelConfig,
    /// VISION_POSITION_ESTIMATE output and dead reckoning.
    pub vision: VisionConfig,
    /// Autopilot source switching and recovery.
    pub switching: SwitchingConfig,
    /// The periodic-trajectory generator and its safety envelope.
    pub trajectory: TrajectoryConfig,
    /// Online calibration of the network's velocity while GNSS is good.
    pub calibration: CalibrationConfig,
}

/// Which velocity correction dead reckoning applies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CalibrationModeName {
    /// The median residual velocity before the loss (`[vision] velocity_bias_window_s`).
    Bias,
    /// Bias, scale and rotation fitted online (`crate::engine::calib`).
    Online,
}

/// `[calibration]`: what separates the network's velocity from the EKF's, fitted while GNSS is
/// good, frozen at the loss and applied while dead reckoning.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CalibrationConfig {
    /// "bias" (the constant velocity bias only) or "online" (bias, scale and rotation).
    pub mode: CalibrationModeName,
    /// Online: forgetting window, s of windows before the newest.
    pub window_s: f64,
    /// Online: fewest seconds of windows before the fit is applied (identity until then).
    pub min_s: f64,
    /// Online: prior σ of the scale about 1 (regularisation toward identity).
    pub scale_sigma: f64,
    /// Online: prior σ of the rotation about 0, degrees.
    pub rotation_sigma_deg: f64,
    /// Online: prior σ of each bias component about 0, m/s.
    pub bias_sigma_mps: f64,
}

impl Default for CalibrationConfig {
    fn default() -> Self {
        Self {
            mode: CalibrationModeName::Bias,
            window_s: 120.0,
            min_s: 5.0,
            scale_sigma: 0.01,
            rotation_sigma_deg: 1.0,
            bias_sigma_mps: 5.0,
        }
    }
}

/// `[trajectory]`: the periodic trajectory the daemon can fly, and its envelope.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrajectoryConfig {
    /// Allow flying at all (it still needs a command, armed, and GUIDED/OFFBOARD).
    pub enabled: bool,
    /// "vertical" or "horizontal".
    pub shape: String,
    /// Amplitude A, m.
    pub amplitude_m: f64,
    /// Distance between two peaks P, m.
    pub peak_to_peak_m: f64,
    /// Cruise speed, m/s.
    pub speed_mps: f64,
    /// Heading from north, degrees; ignored when `heading_from_vehicle`.
    pub heading_deg: f64,
    /// Keep the vehicle's heading at start.
    pub heading_from_vehicle: bool,
    /// Length of one leg, m.
    pub leg_m: f64,
    /// Number of legs (back and forth).
    pub legs: u32,
    /// "fixed" (the nose keeps the heading; return legs fly backwards, like the ANSFL
    /// recordings) or "track" (nose first on every leg, turning at each leg's end, like the
    /// shared SITL flights the SITL models were trained on).
    pub nose: String,
    /// With nose = "track": hold at each leg's end this long while turning, s.
    pub turn_s: f64,
    /// Setpoint rate, Hz (10–50).
    pub setpoint_rate_hz: f64,
    /// Half-size of the box around the start, m.
    pub box_half_size_m: f64,
    /// Lowest altitude relative to the start, m (negative = below).
    pub min_rel_alt_m: f64,
    /// Highest altitude relative to the start, m.
    pub max_rel_alt_m: f64,
    /// Speed limit, m/s.
    pub max_speed_mps: f64,
    /// Acceleration limit, m/s².
    pub max_accel_mps2: f64,
    /// Jerk limit, m/s³.
    pub max_jerk_mps3: f64,
    /// Abort when the estimate's horizontal σ exceeds this, m.
    pub max_sigma_m: f64,
    /// Abort this close to the envelope's edge, m.
    pub margin_m: f64,
    /// On abort: "hold" (one hold setpoint, then silence) or "stop" (silence only).
    pub abort: String,
    /// May start while the daemon is dead reckoning (GNSS lost or denied). Off: a trial starts
    /// on GNSS and then loses it; a start command during dead reckoning is refused.
    pub allow_in_dead_reckoning: bool,
}

impl Default for TrajectoryConfig {
    fn default() -> Self {
        let p = crate::engine::trajectory::TrajectoryParams::preset_outdoor_horizontal();
        let e = crate::engine::trajectory::Envelope::default();
        Self {
            enabled: false,
            shape: "horizontal".into(),
            amplitude_m: p.amplitude_m,
            peak_to_peak_m: p.peak_to_peak_m,
            speed_mps: p.speed_mps,
            heading_deg: 0.0,
            heading_from_vehicle: true,
            leg_m: p.leg_m,
            legs: p.legs,
            nose: "fixed".into(),
            turn_s: 5.0,
            setpoint_rate_hz: 20.0,
            box_half_size_m: e.half_box_m,
            min_rel_alt_m: e.min_rel_alt_m,
            max_rel_alt_m: e.max_rel_alt_m,
            max_speed_mps: e.max_speed_mps,
            max_accel_mps2: e.max_accel_mps2,
            max_jerk_mps3: e.max_jerk_mps3,
            max_sigma_m: 10.0,
            margin_m: 1.0,
            abort: "hold".into(),
            allow_in_dead_reckoning: false,
        }
    }
}

impl TrajectoryConfig {
    /// Take the shape, size, speed and legs of a named preset (d4, d5, outdoor-horizontal,
    /// outdoor-vertical); heading, envelope and the rest stay as configured. None: no such
    /// preset.
    pub fn apply_preset(&mut self, name: &str) -> Option<()> {
        use crate::engine::trajectory::{Shape, TrajectoryParams};
        let p = TrajectoryParams::preset(name)?;
        self.shape = match p.shape {
            Shape::Vertical => "vertical",
            Shape::Horizontal => "horizontal",
        }
        .into();
        self.amplitude_m = p.amplitude_m;
        self.peak_to_peak_m = p.peak_to_peak_m;
        self.speed_mps = p.speed_mps;
        self.leg_m = p.leg_m;
        self.legs = p.legs;
        if p.turn_s > 0.0 {
            self.nose = "track".into();
            self.turn_s = p.turn_s;
        } else {
            self.nose = "fixed".into();
        }
        Some(())
    }

    /// The generator's parameters.
    pub fn params(&self) -> crate::engine::trajectory::TrajectoryParams {
        use crate::engine::trajectory::{Shape, TrajectoryParams};
        TrajectoryParams {
            shape: if self.shape == "vertical" {
                Shape::Vertical
            } else {
                Shape::Horizontal
            },
            amplitude_m: self.amplitude_m,
            peak_to_peak_m: self.peak_to_peak_m,
            speed_mps: self.speed_mps,
            heading_rad: self.heading_deg.to_radians(),
            leg_m: self.leg_m,
            legs: self.legs,
            turn_s: if self.nose == "track" {
                self.turn_s
            } else {
                0.0
            },
        }
    }
    /// The envelope.
    pub fn envelope(&self) -> crate::engine::trajectory::Envelope {
        crate::engine::trajectory::Envelope {
            half_box_m: self.box_half_size_m,
            min_rel_alt_m: self.min_rel_alt_m,
            max_rel_alt_m: self.max_rel_alt_m,
            max_speed_mps: self.max_speed_mps,
            max_accel_mps2: self.max_accel_mps2,
            max_jerk_mps3: self.max_jerk_mps3,
        }
    }
}

/// `[gnss]`: when GNSS counts as lost.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GnssSection {
    /// Fewer satellites than this is bad.
    pub min_satellites: u8,
    /// GPS_RAW_INT `h_acc` above this is bad, m.
    pub max_h_acc_m: f64,
    /// HDOP above this is bad (only when `h_acc` is not sent; eph is HDOP, not metres).
    pub max_hdop: f64,
    /// No GPS_RAW_INT for this long ⇒ lost, ms.
    pub timeout_ms: u64,
    /// Bad reports for this long ⇒ lost, ms.
    pub confirm_ms: u64,
    /// EKF glitch / lost-position flags for this long ⇒ lost, ms.
    pub ekf_confirm_ms: u64,
    /// Good for this long before GNSS is trusted again, ms.
    pub recover_hold_ms: u64,
    /// A fix this far (or 3 σ of our estimate, if more) from where the inertial estimate
    /// puts it is a jump (a glitch, a spoofer), m; 0 = no check.
    pub jump_gate_m: f64,
    /// Also use EKF_STATUS_REPORT / ESTIMATOR_STATUS (GPS glitch, lost absolute position).
    pub use_estimator_flags: bool,
    /// Field trials: deny GNSS to the daemon this many seconds after start (0 = never).
    pub deny_after_s: f64,
    /// ... and lift the denial this many seconds after start (0 = never).
    pub deny_until_s: f64,
}

impl Default for GnssSection {
    fn default() -> Self {
        Self {
            min_satellites: 6,
            max_h_acc_m: 5.0,
            max_hdop: 3.0,
            timeout_ms: 1000,
            confirm_ms: 300,
            ekf_confirm_ms: 2000,
            recover_hold_ms: 3000,
            jump_gate_m: 5.0,
            use_estimator_flags: true,
            deny_after_s: 0.0,
            deny_until_s: 0.0,
        }
    }
}

/// `[model]`: which network to run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ModelConfig {
    /// ONNX file; its metadata sidecar (`.toml` beside it) is read too. Empty = no model
    /// (the daemon then tracks and reports but cannot dead-reckon).
    pub path: PathBuf,
}

impl Default for ModelConfig {
    fn default() -> Self {
        Self {
            path: PathBuf::new(),
        }
    }
}

/// Where the VPE z comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ZSourceName {
    /// The EKF's own LOCAL_POSITION_NED z (baro).
    Ekf,
    /// The network's Δz.
    Model,
}

/// Dead-reckoning estimator names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum EstimatorName {
    /// IMU-propagated filter, the network's velocities as measurements.
    Filter,
    /// Window Δp integrated on one chain.
    Chain,
}

/// What the daemon does when its dead reckoning can no longer be trusted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum UntrustedName {
    /// Stop the VPE: the autopilot's own failsafe acts as it would without the daemon.
    Stop,
    /// Keep sending (with the widened covariance).
    Continue,
}

/// `[vision]`: the VPE stream and the dead-reckoning error model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VisionConfig {
    /// VISION_POSITION_ESTIMATE rate, Hz (ArduPilot: at least 4, no use above 50).
    pub rate_hz: f64,
    /// z source: "ekf" (safe with EK3_SRCn_POSZ = baro) or "model".
    pub z_source: ZSourceName,
    /// Anchor error (1σ), m.
    pub anchor_sigma_m: f64,
    /// Error of one window's Δp (1σ per axis), m, until the live residual is known.
    pub window_sigma_m: f64,
    /// Velocity error assumed while extrapolating or bridging gaps, m/s.
    pub extrapolation_sigma_mps: f64,
    /// IMU gap that restarts the window buffer, ms.
    pub max_imu_gap_ms: u64,
    /// Seconds of model-vs-EKF residuals before the loss averaged into the velocity bias
    /// (mostly the wind) added while dead reckoning; 0 turns the correction off.
    pub velocity_bias_window_s: f64,
    /// Dead-reckoning estimator: "filter" or "chain".
    pub estimator: EstimatorName,
    /// Rotor drag, fitted online while GNSS is good, as a second velocity sensor (filter only).
    pub drag: bool,
    /// Dead reckoning counts as untrusted above this horizontal σ, m.
    pub untrusted_sigma_m: f64,
    /// ... or after this many consecutive windows disagreeing with the IMU.
    pub untrusted_windows: u32,
    /// Then: "stop" the VPE (the autopilot's failsafe acts) or "continue".
    pub on_untrusted: UntrustedName,
}

impl Default for VisionConfig {
    fn default() -> Self {
        Self {
            rate_hz: 30.0,
            z_source: ZSourceName::Ekf,
            anchor_sigma_m: 0.2,
            window_sigma_m: 0.5,
            extrapolation_sigma_mps: 1.0,
            max_imu_gap_ms: 100,
            velocity_bias_window_s: 20.0,
            estimator: EstimatorName::Filter,
            drag: true,
            untrusted_sigma_m: 15.0,
            untrusted_windows: 6,
            on_untrusted: UntrustedName::Stop,
        }
    }
}

/// What to do when GNSS returns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RecoveryName {
    /// Slide to the GNSS position at `blend_mps`, then switch back.
    Blend,
    /// Switch back at once.
    Immediate,
    /// Wait for the operator (MAVLink command 31012).
    Hold,
}

/// `[switching]`: ArduPilot EKF source sets.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SwitchingConfig {
    /// Send MAV_CMD_SET_EKF_SOURCE_SET (42007): set 2 on loss, set 1 after recovery.
    pub enabled: bool,
    /// Wait this long for COMMAND_ACK, ms.
    pub ack_timeout_ms: u64,
    /// Confirm the switch from telemetry within this long after the ACK, ms.
    pub confirm_timeout_ms: u64,
    /// Re-sends before giving up.
    pub retries: u8,
    /// Confirmed within this long of the first send, or failed (CRITICAL), ms.
    pub budget_ms: u64,
    /// When GNSS returns: "blend", "immediate" or "hold".
    pub recovery: RecoveryName,
    /// Blend speed, m/s.
    pub blend_mps: f64,
    /// Offsets larger than this at GNSS return are switched at once, not blended, m.
    pub blend_max_m: f64,
}

impl Default for SwitchingConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            ack_timeout_ms: 400,
            confirm_timeout_ms: 900,
            retries: 3,
            budget_ms: 1900,
            recovery: RecoveryName::Blend,
            blend_mps: 0.5,
            blend_max_m: 5.0,
        }
    }
}

/// `[link]`: where the flight controller is.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LinkConfig {
    /// `serial:PATH:BAUD` | `udpin:HOST:PORT` | `udpout:HOST:PORT` | `tcpout:HOST:PORT`.
    pub address: String,
    /// First reconnect delay, ms.
    pub reconnect_min_ms: u64,
    /// Longest reconnect delay (exponential backoff cap), ms: also how long a replugged port
    /// can go unnoticed.
    pub reconnect_max_ms: u64,
    /// No valid MAVLink frame for this long on an open link ⇒ drop and reopen it, ms.
    pub silence_timeout_ms: u64,
}

impl Default for LinkConfig {
    fn default() -> Self {
        Self {
            address: "udpin:0.0.0.0:14550".into(),
            reconnect_min_ms: 100,
            reconnect_max_ms: 500,
            silence_timeout_ms: 3000,
        }
    }
}

/// `[mavlink]`: who we are and whom we listen to.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MavlinkConfig {
    /// The vehicle's system id; telemetry from other systems is counted and ignored.
    pub vehicle_system_id: u8,
    /// The autopilot's component id in that system: telemetry and ACKs from its other
    /// components (a gimbal, a camera, a second companion) are ignored; 0 = any component.
    pub vehicle_component_id: u8,
    /// Our system id (normally the vehicle's).
    pub system_id: u8,
    /// Our component id (197 = MAV_COMP_ID_VISUAL_INERTIAL_ODOMETRY; 191 = ONBOARD_COMPUTER).
    pub component_id: u8,
    /// Who may command the daemon (31010–31012): `"SYSID:COMPID"`, `*` for any component.
    pub command_senders: Vec<String>,
    /// File holding the MAVLink 2 signing key (a passphrase line, or `hex:` + 64 hex digits);
    /// empty = no signing. Must not be readable by group or others.
    pub signing_key_file: PathBuf,
    /// With a key: drop every frame that is not signed with it (not only commands).
    pub require_signing: bool,
    /// The link id in our signatures.
    pub signing_link_id: u8,
}

impl Default for MavlinkConfig {
    fn default() -> Self {
        Self {
            vehicle_system_id: 1,
            vehicle_component_id: 1,
            system_id: 1,
            component_id: 197,
            command_senders: crate::engine::authority::DEFAULT_COMMAND_SENDERS
                .iter()
                .map(|s| s.to_string())
                .collect(),
            signing_key_file: PathBuf::new(),
            require_signing: false,
            signing_link_id: 0,
        }
    }
}

impl MavlinkConfig {
    /// Whether a signing key is configured.
    pub fn signing(&self) -> bool {
        !self.signing_key_file.as_os_str().is_empty()
    }

    /// The engine's command policy (senders parsed; signed commands whenever a key is set).
    /// Entries that do not parse are skipped here; `validate` reports them.
    pub fn command_policy(&self) -> crate::engine::authority::CommandPolicy {
        use crate::engine::authority::{CommandPolicy, CommandSender};
        CommandPolicy {
            senders: self
                .command_senders
                .iter()
                .filter_map(|s| CommandSender::parse(s).ok())
                .collect(),
            require_signature: self.signing(),
        }
    }
}

/// `[rates]`: message rates requested with MAV_CMD_SET_MESSAGE_INTERVAL.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RatesConfig {
    /// IMU stream (HIGHRES_IMU on PX4, RAW_IMU on ArduPilot), Hz.
    pub imu_hz: f64,
    /// ATTITUDE, Hz.
    pub attitude_hz: f64,
    /// LOCAL_POSITION_NED, Hz.
    pub local_position_hz: f64,
    /// GPS_RAW_INT, Hz.
    pub gps_hz: f64,
    /// EKF_STATUS_REPORT (ArduPilot) / ESTIMATOR_STATUS (PX4), Hz.
    pub estimator_status_hz: f64,
    /// SYS_STATUS, Hz.
    pub sys_status_hz: f64,
    /// How long to wait for COMMAND_ACK before retrying, ms.
    pub ack_timeout_ms: u64,
    /// Retries per request before giving up on it (or falling back).
    pub retries: u8,
}

impl Default for RatesConfig {
    fn default() -> Self {
        Self {
            imu_hz: 200.0,
            attitude_hz: 50.0,
            local_position_hz: 30.0,
            gps_hz: 5.0,
            estimator_status_hz: 5.0,
            sys_status_hz: 2.0,
            ack_timeout_ms: 1000,
            retries: 3,
        }
    }
}

/// `[record]`: tlog recording of every session, both directions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RecordConfig {
    /// Record sessions at all.
    pub enabled: bool,
    /// Directory for `quadposnet-NNNNNN-YYYYmmdd-HHMMSS.tlog` files (created if missing).
    pub dir: PathBuf,
    /// Start a new file after this many bytes.
    pub max_file_bytes: u64,
    /// Keep at most this many files in `dir` (lowest sequence numbers deleted first); 0 = keep all.
    pub keep_files: u32,
}

impl Default for RecordConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            dir: PathBuf::from("tlogs"),
            max_file_bytes: 64 * 1024 * 1024,
            keep_files: 50,
        }
    }
}

/// Log output format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum LogFormat {
    /// Human-readable lines.
    Text,
    /// One JSON object per line.
    Json,
}

/// `[log]`: tracing to stderr.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LogConfig {
    /// trace | debug | info | warn | error (RUST_LOG, when set, wins).
    pub level: String,
    /// text | json.
    pub format: LogFormat,
}

impl Default for LogConfig {
    fn default() -> Self {
        Self {
            level: "info".into(),
            format: LogFormat::Text,
        }
    }
}

/// A link address is valid when the link layer's one grammar ([`crate::io::link::LinkAddress`])
/// parses it: the configuration and the link can never disagree.
fn check_link_address(a: &str) -> Result<(), String> {
    crate::io::link::LinkAddress::parse(a)
        .map(|_| ())
        .map_err(|e| e.to_string())
}

/// MAV_COMP_ID_AUTOPILOT1: the autopilot's component id, which ours must differ from.
pub const AUTOPILOT_COMPONENT_ID: u8 = 1;
/// Longest duration any `*_ms` key may hold: one day.
pub const MAX_DURATION_MS: u64 = 86_400_000;
/// Latest `gnss.deny_after_s` / `deny_until_s`: 30 days (s → µs stays far from overflow).
pub const MAX_DENY_S: f64 = 30.0 * 86_400.0;
/// Longest `vision.max_imu_gap_ms`: longer gaps are not bridged by interpolation anyway.
pub const MAX_IMU_GAP_MS: u64 = 10_000;

/// Where the system-wide configuration lives.
pub const SYSTEM_CONFIG: &str = "/etc/quadposnet/config.toml";
/// Environment variable naming a configuration file.
pub const CONFIG_ENV: &str = "QUADPOSNET_CONFIG";

impl Config {
    /// Parse TOML text; `path` is only used in error messages.
    pub fn from_toml(text: &str, path: &Path) -> Result<Config, ConfigError> {
        let cfg: Config = toml::from_str(text).map_err(|e| ConfigError::Parse {
            path: path.to_path_buf(),
            // toml's own multi-line message: the line, a caret under the column, what it expected
            message: e.to_string().trim_end().to_string(),
        })?;
        cfg.validate(&path.display().to_string())?;
        Ok(cfg)
    }

    /// Read and parse one file.
    pub fn from_file(path: &Path) -> Result<Config, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_toml(&text, path)
    }

    /// Load by the search order: explicit file, `$QUADPOSNET_CONFIG`, the system file, defaults.
    /// Returns the configuration and the file it came from, if any.
    pub fn load(explicit: Option<&Path>) -> Result<(Config, Option<PathBuf>), ConfigError> {
        let candidate = explicit
            .map(Path::to_path_buf)
            .or_else(|| std::env::var_os(CONFIG_ENV).map(PathBuf::from));
        if let Some(p) = candidate {
            return Ok((Self::from_file(&p)?, Some(p)));
        }
        let sys = Path::new(SYSTEM_CONFIG);
        if sys.exists() {
            return Ok((Self::from_file(sys)?, Some(sys.to_path_buf())));
        }
        Ok((Config::default(), None))
    }

    /// Check ranges and cross-section consistency; `origin` names the source in errors.
    pub fn validate(&self, origin: &str) -> Result<(), ConfigError> {
        let bad = |key: &str, reason: String| {
            Err(ConfigError::Invalid {
                origin: origin.to_string(),
                key: key.to_string(),
                reason,
            })
        };
        if let Err(e) = check_link_address(&self.link.address) {
            return bad("link.address", e);
        }
        if self.link.reconnect_min_ms == 0
            || self.link.reconnect_min_ms > self.link.reconnect_max_ms
        {
            return bad(
                "link.reconnect_min_ms",
                format!(
                    "must be > 0 and <= link.reconnect_max_ms ({})",
                    self.link.reconnect_max_ms
                ),
            );
        }
        if self.link.silence_timeout_ms < 100 {
            return bad("link.silence_timeout_ms", "must be at least 100".into());
        }
        if self.mavlink.vehicle_system_id == 0 {
            return bad("mavlink.vehicle_system_id", "0 is the broadcast id".into());
        }
        if self.mavlink.system_id == 0 {
            return bad("mavlink.system_id", "0 is the broadcast id".into());
        }
        if self.mavlink.component_id == 0 {
            return bad("mavlink.component_id", "0 is the broadcast id".into());
        }
        for s in &self.mavlink.command_senders {
            if let Err(e) = crate::engine::authority::CommandSender::parse(s) {
                return bad("mavlink.command_senders", e);
            }
        }
        if self.mavlink.require_signing && !self.mavlink.signing() {
            return bad(
                "mavlink.require_signing",
                "needs mavlink.signing_key_file".into(),
            );
        }
        if self.mavlink.system_id == self.mavlink.vehicle_system_id
            && self.mavlink.component_id == AUTOPILOT_COMPONENT_ID
        {
            // every frame from the autopilot would read as our own echo and be ignored
            return bad(
                "mavlink.component_id",
                format!(
                    "{AUTOPILOT_COMPONENT_ID} is the autopilot's own id on system {}; use 197 \
                     (VISUAL_INERTIAL_ODOMETRY) or 191 (ONBOARD_COMPUTER)",
                    self.mavlink.system_id
                ),
            );
        }
        let rates = [
            ("rates.imu_hz", self.rates.imu_hz, 10.0, 1000.0),
            ("rates.attitude_hz", self.rates.attitude_hz, 1.0, 400.0),
            (
                "rates.local_position_hz",
                self.rates.local_position_hz,
                1.0,
                400.0,
            ),
            ("rates.gps_hz", self.rates.gps_hz, 0.5, 50.0),
            (
                "rates.estimator_status_hz",
                self.rates.estimator_status_hz,
                0.5,
                50.0,
            ),
            ("rates.sys_status_hz", self.rates.sys_status_hz, 0.1, 50.0),
        ];
        for (key, v, lo, hi) in rates {
            if !(v.is_finite() && v >= lo && v <= hi) {
                return bad(key, format!("{v} is outside {lo}..={hi} Hz"));
            }
        }
        // every duration in ms becomes µs (× 1000) and an Instant offset: bounded, so neither
        // overflows, and each with a floor below which the feature cannot work
        let imu_period_ms = (1000.0 / self.rates.imu_hz).ceil() as u64;
        for (key, v, lo) in [
            ("link.reconnect_min_ms", self.link.reconnect_min_ms, 1),
            ("link.reconnect_max_ms", self.link.reconnect_max_ms, 1),
            ("link.silence_timeout_ms", self.link.silence_timeout_ms, 100),
            ("rates.ack_timeout_ms", self.rates.ack_timeout_ms, 50),
            ("gnss.timeout_ms", self.gnss.timeout_ms, 200),
            ("gnss.confirm_ms", self.gnss.confirm_ms, 0),
            ("gnss.ekf_confirm_ms", self.gnss.ekf_confirm_ms, 0),
            ("gnss.recover_hold_ms", self.gnss.recover_hold_ms, 0),
            ("switching.ack_timeout_ms", self.switching.ack_timeout_ms, 1),
            (
                "switching.confirm_timeout_ms",
                self.switching.confirm_timeout_ms,
                1,
            ),
            ("switching.budget_ms", self.switching.budget_ms, 1),
            // a gap shorter than one IMU period restarts the windows on every sample
            (
                "vision.max_imu_gap_ms",
                self.vision.max_imu_gap_ms,
                imu_period_ms.max(5),
            ),
        ] {
            if !(lo..=MAX_DURATION_MS).contains(&v) {
                return bad(
                    key,
                    format!("{v} ms is outside {lo}..={MAX_DURATION_MS} ms"),
                );
            }
        }
        if self.vision.max_imu_gap_ms > MAX_IMU_GAP_MS {
            return bad(
                "vision.max_imu_gap_ms",
                format!(
                    "{} ms is above {MAX_IMU_GAP_MS} ms (windows are not interpolated across \
                     longer gaps)",
                    self.vision.max_imu_gap_ms
                ),
            );
        }
        if self.rates.ack_timeout_ms < 50 {
            return bad("rates.ack_timeout_ms", "must be at least 50".into());
        }
        if self.record.max_file_bytes < 4096 {
            return bad("record.max_file_bytes", "must be at least 4096".into());
        }
        if !(self.vision.rate_hz.is_finite() && (4.0..=50.0).contains(&self.vision.rate_hz)) {
            return bad(
                "vision.rate_hz",
                format!(
                    "{} is outside 4..=50 Hz (ArduPilot needs >= 4 Hz and drops samples < 20 ms apart)",
                    self.vision.rate_hz
                ),
            );
        }
        for (key, v) in [
            ("vision.anchor_sigma_m", self.vision.anchor_sigma_m),
            ("vision.window_sigma_m", self.vision.window_sigma_m),
            (
                "vision.extrapolation_sigma_mps",
                self.vision.extrapolation_sigma_mps,
            ),
            ("gnss.max_h_acc_m", self.gnss.max_h_acc_m),
            ("gnss.max_hdop", self.gnss.max_hdop),
            ("switching.blend_mps", self.switching.blend_mps),
            ("switching.blend_max_m", self.switching.blend_max_m),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(key, format!("{v} must be a positive number"));
            }
        }
        let bw = self.vision.velocity_bias_window_s;
        if !(bw.is_finite() && (0.0..=600.0).contains(&bw)) {
            return bad(
                "vision.velocity_bias_window_s",
                format!("{bw} must be between 0 (off) and 600 s"),
            );
        }
        let us = self.vision.untrusted_sigma_m;
        if !(us.is_finite() && us >= 1.0) {
            return bad(
                "vision.untrusted_sigma_m",
                format!("{us} must be at least 1 m"),
            );
        }
        if self.vision.untrusted_windows == 0 {
            return bad("vision.untrusted_windows", "must be at least 1".into());
        }
        let c = &self.calibration;
        if !(c.window_s.is_finite() && (5.0..=600.0).contains(&c.window_s)) {
            return bad(
                "calibration.window_s",
                format!("{} must be between 5 and 600 s", c.window_s),
            );
        }
        if !(c.min_s.is_finite() && c.min_s >= 0.0 && c.min_s <= c.window_s) {
            return bad(
                "calibration.min_s",
                format!("{} must be between 0 and window_s", c.min_s),
            );
        }
        for (key, v) in [
            ("calibration.scale_sigma", c.scale_sigma),
            ("calibration.rotation_sigma_deg", c.rotation_sigma_deg),
            ("calibration.bias_sigma_mps", c.bias_sigma_mps),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(key, format!("{v} must be a positive number"));
            }
        }
        let tr = &self.trajectory;
        if !["vertical", "horizontal"].contains(&tr.shape.as_str()) {
            return bad(
                "trajectory.shape",
                format!("`{}` is not vertical|horizontal", tr.shape),
            );
        }
        if !["fixed", "track"].contains(&tr.nose.as_str()) {
            return bad(
                "trajectory.nose",
                format!("`{}` is not fixed|track", tr.nose),
            );
        }
        if !(tr.turn_s.is_finite() && (0.5..=60.0).contains(&tr.turn_s)) {
            return bad(
                "trajectory.turn_s",
                format!("{} is outside 0.5..=60 s", tr.turn_s),
            );
        }
        if !["hold", "stop"].contains(&tr.abort.as_str()) {
            return bad(
                "trajectory.abort",
                format!("`{}` is not hold|stop", tr.abort),
            );
        }
        if !(tr.setpoint_rate_hz.is_finite() && (10.0..=50.0).contains(&tr.setpoint_rate_hz)) {
            return bad(
                "trajectory.setpoint_rate_hz",
                format!("{} is outside 10..=50 Hz", tr.setpoint_rate_hz),
            );
        }
        for (key, v) in [
            ("trajectory.amplitude_m", tr.amplitude_m),
            ("trajectory.heading_deg", tr.heading_deg),
            ("trajectory.min_rel_alt_m", tr.min_rel_alt_m),
            ("trajectory.max_rel_alt_m", tr.max_rel_alt_m),
            ("trajectory.margin_m", tr.margin_m),
            ("gnss.deny_until_s", self.gnss.deny_until_s),
        ] {
            if !v.is_finite() {
                return bad(key, format!("{v} must be a finite number"));
            }
        }
        if tr.amplitude_m < 0.0 {
            return bad(
                "trajectory.amplitude_m",
                format!("{} must be >= 0", tr.amplitude_m),
            );
        }
        if !(tr.margin_m >= 0.0 && tr.margin_m < tr.box_half_size_m) {
            return bad(
                "trajectory.margin_m",
                format!(
                    "{} m must be >= 0 and below trajectory.box_half_size_m ({} m)",
                    tr.margin_m, tr.box_half_size_m
                ),
            );
        }
        if tr.min_rel_alt_m >= tr.max_rel_alt_m {
            return bad(
                "trajectory.min_rel_alt_m",
                "must be below trajectory.max_rel_alt_m".into(),
            );
        }
        for (key, v) in [
            ("trajectory.box_half_size_m", tr.box_half_size_m),
            ("trajectory.max_speed_mps", tr.max_speed_mps),
            ("trajectory.max_accel_mps2", tr.max_accel_mps2),
            ("trajectory.max_jerk_mps3", tr.max_jerk_mps3),
            ("trajectory.max_sigma_m", tr.max_sigma_m),
            ("trajectory.speed_mps", tr.speed_mps),
            ("trajectory.leg_m", tr.leg_m),
            ("trajectory.peak_to_peak_m", tr.peak_to_peak_m),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(key, format!("{v} must be a positive number"));
            }
        }
        if let Err(e) =
            crate::engine::trajectory::Trajectory::plan(tr.params(), tr.envelope(), [0.0; 3])
        {
            if tr.enabled {
                return bad(
                    "trajectory",
                    format!("the configured trajectory does not fit its envelope: {e}"),
                );
            }
        }
        if self.gnss.timeout_ms < 200 {
            return bad("gnss.timeout_ms", "must be at least 200".into());
        }
        if !(self.gnss.deny_after_s.is_finite()
            && (0.0..=MAX_DENY_S).contains(&self.gnss.deny_after_s))
        {
            return bad(
                "gnss.deny_after_s",
                format!("must be within 0..={MAX_DENY_S} s"),
            );
        }
        if !(0.0..=MAX_DENY_S).contains(&self.gnss.deny_until_s) {
            return bad(
                "gnss.deny_until_s",
                format!("must be within 0..={MAX_DENY_S} s"),
            );
        }
        if self.gnss.deny_until_s != 0.0 && self.gnss.deny_until_s <= self.gnss.deny_after_s {
            return bad(
                "gnss.deny_until_s",
                "must be 0 (never) or after gnss.deny_after_s".into(),
            );
        }
        if !["trace", "debug", "info", "warn", "error"].contains(&self.log.level.as_str()) {
            return bad(
                "log.level",
                format!(
                    "`{}` is not one of trace|debug|info|warn|error",
                    self.log.level
                ),
            );
        }
        Ok(())
    }

    /// The engine's plain settings from this configuration.
    pub fn engine_config(&self) -> crate::engine::EngineConfig {
        use crate::engine::{dr::ErrorModel, gnss::GnssConfig, nav, rates::RatePlan};
        use crate::engine::{switching::SwitchConfig, DenySchedule, EngineConfig, RecoveryPolicy};
        // validate() bounds every ms value; saturate anyway (an unvalidated Config never wraps)
        let ms = |v: u64| v.saturating_mul(1000);
        let g = &self.gnss;
        EngineConfig {
            rates: RatePlan {
                imu_hz: self.rates.imu_hz,
                attitude_hz: self.rates.attitude_hz,
                local_position_hz: self.rates.local_position_hz,
                gps_hz: self.rates.gps_hz,
                estimator_status_hz: self.rates.estimator_status_hz,
                sys_status_hz: self.rates.sys_status_hz,
                ack_timeout_us: ms(self.rates.ack_timeout_ms),
                retries: self.rates.retries,
                ..RatePlan::default()
            },
            gnss: GnssConfig {
                min_satellites: g.min_satellites,
                max_h_acc_m: g.max_h_acc_m,
                max_hdop: g.max_hdop,
                timeout_us: ms(g.timeout_ms),
                confirm_us: ms(g.confirm_ms),
                ekf_confirm_us: ms(g.ekf_confirm_ms),
                recover_hold_us: ms(g.recover_hold_ms),
                use_estimator_flags: g.use_estimator_flags,
                jump_gate_m: g.jump_gate_m,
            },
            nav: nav::NavConfig {
                estimator: match self.vision.estimator {
                    EstimatorName::Filter => nav::Estimator::Filter,
                    EstimatorName::Chain => nav::Estimator::Chain,
                },
                filter: crate::engine::dr_filter::FilterConfig {
                    max_speed_mps: 2.0 * self.trajectory.max_speed_mps,
                    ..Default::default()
                },
                drag: crate::engine::drag::DragConfig {
                    enabled: self.vision.drag,
                    ..Default::default()
                },
                z_source: match self.vision.z_source {
                    ZSourceName::Ekf => nav::ZSource::Ekf,
                    ZSourceName::Model => nav::ZSource::Model,
                },
                error: ErrorModel {
                    anchor_sigma_m: self.vision.anchor_sigma_m,
                    window_sigma_m: self.vision.window_sigma_m,
                    extrapolation_mps: self.vision.extrapolation_sigma_mps,
                    ..ErrorModel::default()
                },
                max_imu_gap_us: ms(self.vision.max_imu_gap_ms),
                blend_mps: self.switching.blend_mps,
                blend_max_m: self.switching.blend_max_m,
                bias_window_us: (self.vision.velocity_bias_window_s * 1e6) as u64,
                calib: crate::engine::calib::CalibConfig {
                    mode: match self.calibration.mode {
                        CalibrationModeName::Bias => crate::engine::calib::CalibMode::Bias,
                        CalibrationModeName::Online => crate::engine::calib::CalibMode::Online,
                    },
                    window_us: (self.calibration.window_s * 1e6) as u64,
                    min_us: (self.calibration.min_s * 1e6) as u64,
                    scale_sigma: self.calibration.scale_sigma,
                    rotation_sigma_rad: self.calibration.rotation_sigma_deg.to_radians(),
                    bias_sigma_mps: self.calibration.bias_sigma_mps,
                    ..Default::default()
                },
                ..nav::NavConfig::default()
            },
            untrusted_sigma_m: self.vision.untrusted_sigma_m,
            untrusted_windows: self.vision.untrusted_windows,
            stop_when_untrusted: self.vision.on_untrusted == UntrustedName::Stop,
            switching: SwitchConfig {
                enabled: self.switching.enabled,
                ack_timeout_us: ms(self.switching.ack_timeout_ms),
                confirm_timeout_us: ms(self.switching.confirm_timeout_ms),
                retries: self.switching.retries,
                budget_us: ms(self.switching.budget_ms),
                ..SwitchConfig::default()
            },
            vision_period_us: (1e6 / self.vision.rate_hz).round() as u64,
            recovery: match self.switching.recovery {
                RecoveryName::Blend => RecoveryPolicy::Blend,
                RecoveryName::Immediate => RecoveryPolicy::Immediate,
                RecoveryName::Hold => RecoveryPolicy::Hold,
            },
            deny: (g.deny_after_s > 0.0).then(|| DenySchedule {
                from_us: (g.deny_after_s * 1e6) as u64,
                until_us: (g.deny_until_s > 0.0).then_some((g.deny_until_s * 1e6) as u64),
            }),
            flight: crate::engine::flight::FlightConfig {
                enabled: self.trajectory.enabled,
                params: self.trajectory.params(),
                heading_from_vehicle: self.trajectory.heading_from_vehicle,
                envelope: self.trajectory.envelope(),
                setpoint_period_us: (1e6 / self.trajectory.setpoint_rate_hz).round() as u64,
                abort: if self.trajectory.abort == "stop" {
                    crate::engine::flight::AbortAction::Stop
                } else {
                    crate::engine::flight::AbortAction::Hold
                },
                max_sigma_m: self.trajectory.max_sigma_m,
                margin_m: self.trajectory.margin_m,
                allow_in_dead_reckoning: self.trajectory.allow_in_dead_reckoning,
                ..crate::engine::flight::FlightConfig::default()
            },
            commands: self.mavlink.command_policy(),
            plausibility: crate::engine::plausibility::PlausibilityConfig {
                // the dead-reckoned speed may exceed the planned limit by half before it is absurd
                max_speed_mps: 1.5 * self.trajectory.max_speed_mps,
                ..Default::default()
            },
            ..EngineConfig::default()
        }
    }

    /// The merged configuration as TOML (what `check-config` prints).
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).unwrap_or_else(|e| format!("# cannot render: {e}\n"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shipped_default_toml_equals_built_in_defaults() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/default.toml");
        let cfg = Config::from_file(&path).unwrap();
        assert_eq!(cfg, Config::default());
    }

    #[test]
    fn unknown_key_names_file_and_key() {
        let e = Config::from_toml(
            "[link]\nadress = \"udpin:0.0.0.0:1\"\n",
            Path::new("x.toml"),
        )
        .unwrap_err()
        .to_string();
        assert!(e.starts_with("x.toml:"), "{e}");
        assert!(e.contains("adress"), "{e}");
    }

    #[test]
    fn bad_values_name_the_key() {
        let cases = [
            ("[rates]\nimu_hz = 0\n", "rates.imu_hz"),
            ("[link]\naddress = \"serial:/dev/ttyS0\"\n", "link.address"),
            ("[log]\nlevel = \"loud\"\n", "log.level"),
            (
                "[mavlink]\nvehicle_system_id = 0\n",
                "mavlink.vehicle_system_id",
            ),
            ("[link]\nreconnect_min_ms = 5000\n", "link.reconnect_min_ms"),
        ];
        for (text, key) in cases {
            let e = Config::from_toml(text, Path::new("f.toml"))
                .unwrap_err()
                .to_string();
            assert!(e.contains(key) && e.starts_with("f.toml"), "{text:?} → {e}");
        }
        let e = Config::from_toml("[mavlink]\ncomponent_id = 300\n", Path::new("f.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("component_id"), "{e}");
    }

    #[test]
    fn out_of_range_values_name_the_key_and_never_wrap() {
        let cases = [
            // 18446744073709552 ms × 1000 wrapped to 384 µs
            (
                "[gnss]\nrecover_hold_ms = 18446744073709552\n",
                "gnss.recover_hold_ms",
            ),
            ("[gnss]\nconfirm_ms = 86400001\n", "gnss.confirm_ms"),
            ("[vision]\nmax_imu_gap_ms = 0\n", "vision.max_imu_gap_ms"),
            // one period at 200 Hz is 5 ms; at 20 Hz, 50 ms
            (
                "[rates]\nimu_hz = 20\n[vision]\nmax_imu_gap_ms = 30\n",
                "vision.max_imu_gap_ms",
            ),
            (
                "[vision]\nmax_imu_gap_ms = 60000\n",
                "vision.max_imu_gap_ms",
            ),
            ("[trajectory]\nmargin_m = -1000\n", "trajectory.margin_m"),
            ("[trajectory]\nmargin_m = 1e9\n", "trajectory.margin_m"),
            ("[trajectory]\nmargin_m = nan\n", "trajectory.margin_m"),
            (
                "[trajectory]\nheading_deg = inf\n",
                "trajectory.heading_deg",
            ),
            (
                "[trajectory]\nmax_rel_alt_m = nan\n",
                "trajectory.max_rel_alt_m",
            ),
            ("[mavlink]\ncomponent_id = 1\n", "mavlink.component_id"),
            ("[mavlink]\nsystem_id = 0\n", "mavlink.system_id"),
            (
                "[link]\nsilence_timeout_ms = 18446744073709551615\n",
                "link.silence_timeout_ms",
            ),
            (
                "[link]\nreconnect_max_ms = 18446744073709551615\n",
                "link.reconnect_max_ms",
            ),
            ("[switching]\nbudget_ms = 0\n", "switching.budget_ms"),
            ("[gnss]\ndeny_after_s = 1e300\n", "gnss.deny_after_s"),
        ];
        for (text, key) in cases {
            let e = Config::from_toml(text, Path::new("f.toml"))
                .expect_err(text)
                .to_string();
            assert!(e.contains(key) && e.starts_with("f.toml"), "{text:?} → {e}");
        }
        // the autopilot's component id is fine for a daemon on another system id
        let cfg = Config::from_toml(
            "[mavlink]\nsystem_id = 2\ncomponent_id = 1\n",
            Path::new("f.toml"),
        )
        .unwrap();
        assert_eq!(cfg.mavlink.component_id, 1);
        // the largest accepted duration converts without wrapping
        let cfg = Config::from_toml(
            &format!("[gnss]\nrecover_hold_ms = {MAX_DURATION_MS}\n"),
            Path::new("f.toml"),
        )
        .unwrap();
        assert_eq!(
            cfg.engine_config().gnss.recover_hold_us,
            MAX_DURATION_MS * 1000
        );
    }

    #[test]
    fn partial_file_keeps_other_defaults() {
        let cfg = Config::from_toml("[rates]\nimu_hz = 100\n", Path::new("f.toml")).unwrap();
        assert_eq!(cfg.rates.imu_hz, 100.0);
        assert_eq!(cfg.link, LinkConfig::default());
    }

    #[test]
    fn engine_config_carries_units_over() {
        let cfg = Config::from_toml(
            "[vision]\nrate_hz = 25\n[gnss]\ntimeout_ms = 1500\ndeny_after_s = 60\n",
            Path::new("f.toml"),
        )
        .unwrap();
        let e = cfg.engine_config();
        assert_eq!(e.vision_period_us, 40_000);
        assert_eq!(e.gnss.timeout_us, 1_500_000);
        assert_eq!(e.deny.unwrap().from_us, 60_000_000);
        assert_eq!(e.deny.unwrap().until_us, None);
        let e = Config::default().engine_config();
        assert_eq!(e.deny, None);
        assert_eq!(e.vision_period_us, 33_333);
    }

    #[test]
    fn vision_rate_limits_follow_ardupilot() {
        for (rate, ok) in [(3.0, false), (4.0, true), (50.0, true), (60.0, false)] {
            let r = Config::from_toml(&format!("[vision]\nrate_hz = {rate}\n"), Path::new("f"));
            assert_eq!(r.is_ok(), ok, "{rate}");
        }
    }

    #[test]
    fn printed_config_parses_back() {
        let cfg = Config::default();
        let again = Config::from_toml(&cfg.to_toml(), Path::new("printed")).unwrap();
        assert_eq!(again, cfg);
    }
}
