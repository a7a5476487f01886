//! `[link]`, `[mavlink]`, `[rates]`: where the autopilot is, who we are and whom we obey, and the streams we ask for.

use super::*;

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

/// A link address is valid when the link layer's one grammar ([`crate::io::link::LinkAddress`])
/// parses it: the configuration and the link can never disagree.
pub(super) fn check_link_address(a: &str) -> Result<(), String> {
    crate::io::link::LinkAddress::parse(a)
        .map(|_| ())
        .map_err(|e| e.to_string())
}

impl LinkConfig {
    /// Range checks of `[link]`.
    pub fn validate(&self) -> Checked {
        let LinkConfig {
            address,
            reconnect_min_ms,
            reconnect_max_ms,
            silence_timeout_ms,
        } = self;
        if let Err(e) = check_link_address(address) {
            return bad("link.address", e);
        }
        if *reconnect_min_ms == 0 || reconnect_min_ms > reconnect_max_ms {
            return bad(
                "link.reconnect_min_ms",
                format!("must be > 0 and <= link.reconnect_max_ms ({reconnect_max_ms})"),
            );
        }
        if *silence_timeout_ms < 100 {
            return bad("link.silence_timeout_ms", "must be at least 100");
        }
        check_ms("link.reconnect_min_ms", *reconnect_min_ms, 1)?;
        check_ms("link.reconnect_max_ms", *reconnect_max_ms, 1)?;
        check_ms("link.silence_timeout_ms", *silence_timeout_ms, 100)
    }
}

impl MavlinkConfig {
    /// Range and consistency checks of `[mavlink]`.
    pub fn validate(&self) -> Checked {
        let MavlinkConfig {
            vehicle_system_id,
            vehicle_component_id: _,
            system_id,
            component_id,
            command_senders,
            signing_key_file: _,
            require_signing,
            signing_link_id: _,
        } = self;
        for (key, id) in [
            ("mavlink.vehicle_system_id", vehicle_system_id),
            ("mavlink.system_id", system_id),
            ("mavlink.component_id", component_id),
        ] {
            if *id == 0 {
                return bad(key, "0 is the broadcast id");
            }
        }
        for s in command_senders {
            if let Err(e) = crate::engine::authority::CommandSender::parse(s) {
                return bad("mavlink.command_senders", e);
            }
        }
        if *require_signing && !self.signing() {
            return bad("mavlink.require_signing", "needs mavlink.signing_key_file");
        }
        if system_id == vehicle_system_id && *component_id == AUTOPILOT_COMPONENT_ID {
            // every frame from the autopilot would read as our own echo and be ignored
            return bad(
                "mavlink.component_id",
                format!(
                    "{AUTOPILOT_COMPONENT_ID} is the autopilot's own id on system {system_id}; \
                     use 197 (VISUAL_INERTIAL_ODOMETRY) or 191 (ONBOARD_COMPUTER)"
                ),
            );
        }
        Ok(())
    }
}

impl RatesConfig {
    /// Range checks of `[rates]`.
    pub fn validate(&self) -> Checked {
        let rates = [
            ("rates.imu_hz", self.imu_hz, 10.0, 1000.0),
            ("rates.attitude_hz", self.attitude_hz, 1.0, 400.0),
            (
                "rates.local_position_hz",
                self.local_position_hz,
                1.0,
                400.0,
            ),
            ("rates.gps_hz", self.gps_hz, 0.5, 50.0),
            (
                "rates.estimator_status_hz",
                self.estimator_status_hz,
                0.5,
                50.0,
            ),
            ("rates.sys_status_hz", self.sys_status_hz, 0.1, 50.0),
        ];
        for (key, v, lo, hi) in rates {
            if !(v.is_finite() && v >= lo && v <= hi) {
                return bad(key, format!("{v} is outside {lo}..={hi} Hz"));
            }
        }
        check_ms("rates.ack_timeout_ms", self.ack_timeout_ms, 50)
    }

    /// The streams the engine asks for.
    pub fn rate_plan(&self) -> crate::engine::rates::RatePlan {
        let RatesConfig {
            imu_hz,
            attitude_hz,
            local_position_hz,
            gps_hz,
            estimator_status_hz,
            sys_status_hz,
            ack_timeout_ms,
            retries,
        } = *self;
        crate::engine::rates::RatePlan {
            imu_hz,
            attitude_hz,
            local_position_hz,
            gps_hz,
            estimator_status_hz,
            sys_status_hz,
            ack_timeout_us: ms_to_us(ack_timeout_ms),
            retries,
            ..Default::default()
        }
    }
}
