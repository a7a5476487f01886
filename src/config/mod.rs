//! The one validated configuration: TOML file(s) and CLI flags merged into [`Config`].
//!
//! Search order: `--config FILE`, then `$QUADPOSNET_CONFIG`, then `/etc/quadposnet/config.toml`,
//! then built-in defaults. Every key is documented with its default in `config/default.toml`.
//! Unknown keys and bad values are errors that name the file, the key and the reason.

mod link;
mod nav;
mod service;
mod trajectory;

pub use link::{LinkConfig, MavlinkConfig, RatesConfig};
pub use nav::{
    CalibrationConfig, CalibrationModeName, EstimatorName, GnssSection, ModelConfig, RecoveryName,
    SwitchingConfig, UntrustedName, VisionConfig, ZSourceName,
};
pub use service::{LogConfig, LogFormat, RecordConfig};
pub use trajectory::TrajectoryConfig;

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

/// MAV_COMP_ID_AUTOPILOT1: the autopilot's component id, which ours must differ from.
pub const AUTOPILOT_COMPONENT_ID: u8 = 1;
/// Longest duration any `*_ms` key may hold: one day.
pub const MAX_DURATION_MS: u64 = 86_400_000;
/// Latest `gnss.deny_after_s` / `deny_until_s`: 30 days (s → µs stays far from overflow).
pub const MAX_DENY_S: f64 = 30.0 * 86_400.0;
/// Longest `vision.max_imu_gap_ms`: longer gaps are not bridged by interpolation anyway.
pub const MAX_IMU_GAP_MS: u64 = 10_000;

/// A bad value inside one section: its dotted key and why ([`Config::validate`] adds where
/// it came from).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Invalid {
    /// Dotted key, e.g. `rates.imu_hz`.
    pub key: String,
    /// What is wrong.
    pub reason: String,
}

/// A section's verdict.
pub type Checked = Result<(), Invalid>;

fn bad(key: &str, reason: impl Into<String>) -> Checked {
    Err(Invalid {
        key: key.to_string(),
        reason: reason.into(),
    })
}

/// Every `*_ms` duration becomes µs (× 1000) and an Instant offset: bounded so neither
/// overflows, and with a floor `lo` below which its feature cannot work.
fn check_ms(key: &str, v: u64, lo: u64) -> Checked {
    if (lo..=MAX_DURATION_MS).contains(&v) {
        Ok(())
    } else {
        bad(
            key,
            format!("{v} ms is outside {lo}..={MAX_DURATION_MS} ms"),
        )
    }
}

fn check_positive(key: &str, v: f64) -> Checked {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        bad(key, format!("{v} must be a positive number"))
    }
}

/// ms → µs, the one conversion of every `*_ms` key (saturating: an unvalidated
/// configuration never wraps).
fn ms_to_us(ms: u64) -> u64 {
    ms.saturating_mul(1000)
}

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

    /// Check ranges and cross-section consistency, section by section; `origin` names the
    /// source in errors.
    pub fn validate(&self, origin: &str) -> Result<(), ConfigError> {
        let Config {
            link,
            mavlink,
            rates,
            record,
            log,
            gnss,
            model: _,
            vision,
            switching,
            trajectory,
            calibration,
        } = self;
        link.validate()
            .and_then(|()| mavlink.validate())
            .and_then(|()| rates.validate())
            .and_then(|()| record.validate())
            .and_then(|()| log.validate())
            .and_then(|()| gnss.validate())
            .and_then(|()| vision.validate(rates.imu_hz))
            .and_then(|()| calibration.validate())
            .and_then(|()| switching.validate())
            .and_then(|()| trajectory.validate())
            .map_err(|Invalid { key, reason }| ConfigError::Invalid {
                origin: origin.to_string(),
                key,
                reason,
            })
    }

    /// The engine's plain settings from this configuration. Every section is named here, and
    /// each section's conversion names every key it does not use, so a new key cannot be
    /// forgotten silently.
    pub fn engine_config(&self) -> crate::engine::EngineConfig {
        use crate::engine::{dr::ErrorModel, nav, EngineConfig};
        let Config {
            // the shell's (io::link, app::live), not the engine's
            link: _,
            mavlink,
            rates,
            record: _,
            log: _,
            gnss,
            model: _,
            vision,
            switching,
            trajectory,
            calibration,
        } = self;
        let VisionConfig {
            rate_hz,
            z_source,
            anchor_sigma_m,
            window_sigma_m,
            extrapolation_sigma_mps,
            velocity_bias_sigma_mps,
            drift_sigma_scale,
            max_imu_gap_ms,
            velocity_bias_window_s,
            estimator,
            drag,
            drag_prior_mu,
            drag_prior_beta,
            drag_velocity_delay_ms,
            network_sigma_scale,
            network_sigma_scale_drag,
            untrusted_sigma_m,
            untrusted_windows,
            on_untrusted,
            input_check,
            input_mean_sigmas,
            input_spread_ratio,
            input_unlike_sigma_mps,
        } = *vision;
        EngineConfig {
            rates: rates.rate_plan(),
            gnss: gnss.gnss_config(),
            nav: nav::NavConfig {
                estimator: match estimator {
                    EstimatorName::Filter => nav::Estimator::Filter,
                    EstimatorName::Chain => nav::Estimator::Chain,
                },
                filter: crate::engine::dr_filter::FilterConfig {
                    max_speed_mps: 2.0 * trajectory.max_speed_mps,
                    ..Default::default()
                },
                drag: crate::engine::drag::DragConfig {
                    enabled: drag,
                    prior_mu: drag_prior_mu,
                    prior_beta: drag_prior_beta,
                    velocity_delay_us: ms_to_us(drag_velocity_delay_ms),
                    ..Default::default()
                },
                z_source: match z_source {
                    ZSourceName::Ekf => nav::ZSource::Ekf,
                    ZSourceName::Model => nav::ZSource::Model,
                },
                error: ErrorModel {
                    anchor_sigma_m,
                    window_sigma_m,
                    extrapolation_mps: extrapolation_sigma_mps,
                    velocity_bias_mps: velocity_bias_sigma_mps,
                    ..ErrorModel::default()
                },
                max_imu_gap_us: ms_to_us(max_imu_gap_ms),
                blend_mps: switching.blend_mps,
                blend_max_m: switching.blend_max_m,
                bias_window_us: (velocity_bias_window_s * 1e6) as u64,
                calib: calibration.calib_config(),
                network_sigma_scale,
                network_sigma_scale_drag,
                drift_sigma_scale,
                ood: crate::engine::ood::OodConfig {
                    enabled: input_check,
                    mean_sigmas: input_mean_sigmas,
                    spread_ratio: input_spread_ratio,
                    velocity_sigma_mps: input_unlike_sigma_mps,
                },
                ..nav::NavConfig::default()
            },
            untrusted_sigma_m,
            untrusted_windows,
            stop_when_untrusted: on_untrusted == UntrustedName::Stop,
            switching: switching.switch_config(),
            vision_period_us: (1e6 / rate_hz).round() as u64,
            recovery: switching.recovery_policy(),
            deny: gnss.deny_schedule(),
            flight: trajectory.flight_config(),
            commands: mavlink.command_policy(),
            plausibility: crate::engine::plausibility::PlausibilityConfig {
                // the dead-reckoned speed may exceed the planned limit by half before it is absurd
                max_speed_mps: 1.5 * trajectory.max_speed_mps,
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
            (
                "[vision]\ndrag_velocity_delay_ms = 501\n",
                "vision.drag_velocity_delay_ms",
            ),
            (
                "[vision]\ndrag_velocity_delay_ms = 18446744073709552\n",
                "vision.drag_velocity_delay_ms",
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
            (
                "[vision]\nnetwork_sigma_scale = 0.5\n",
                "vision.network_sigma_scale",
            ),
            (
                "[vision]\nnetwork_sigma_scale = inf\n",
                "vision.network_sigma_scale",
            ),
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
