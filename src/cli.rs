//! Command-line interface: clap subcommands and the flags that override the configuration.

use crate::config::{Config, ConfigError, LogFormat};
use clap::{Args, Parser, Subcommand};
use std::path::PathBuf;

/// quadposnet: neural dead reckoning for quadrotors when GNSS is gone.
#[derive(Debug, Parser)]
#[command(name = "quadposnet", version, about, long_about = None)]
pub struct Cli {
    /// Configuration file (default: $QUADPOSNET_CONFIG, then /etc/quadposnet/config.toml).
    #[arg(long, global = true, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Log level (trace|debug|info|warn|error); RUST_LOG wins when set.
    #[arg(long, global = true, value_name = "LEVEL")]
    pub log_level: Option<String>,
    /// Log format.
    #[arg(long, global = true, value_enum)]
    pub log_format: Option<LogFormat>,
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// Subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Print the merged configuration (file + flags) as TOML and exit.
    CheckConfig(LinkOverrides),
}

/// Flags that override `[link]`, `[mavlink]`, `[rates]` and `[record]`.
#[derive(Debug, Clone, Default, Args)]
pub struct LinkOverrides {
    /// Flight-controller link: serial:PATH:BAUD | udpin:HOST:PORT | udpout:HOST:PORT | tcpout:HOST:PORT.
    #[arg(long, value_name = "ADDR")]
    pub link: Option<String>,
    /// The vehicle's MAVLink system id.
    #[arg(long, value_name = "ID")]
    pub vehicle_sysid: Option<u8>,
    /// Our MAVLink component id.
    #[arg(long, value_name = "ID")]
    pub component_id: Option<u8>,
    /// IMU stream rate to request, Hz.
    #[arg(long, value_name = "HZ")]
    pub imu_rate_hz: Option<f64>,
    /// Directory for session tlogs.
    #[arg(long, value_name = "DIR")]
    pub record_dir: Option<PathBuf>,
    /// Do not record the session.
    #[arg(long)]
    pub no_record: bool,
}

impl Cli {
    /// Load the configuration file and apply the global flags.
    pub fn load_config(&self) -> Result<Config, ConfigError> {
        let (mut cfg, _) = Config::load(self.config.as_deref())?;
        if let Some(l) = &self.log_level {
            cfg.log.level = l.clone();
        }
        if let Some(f) = self.log_format {
            cfg.log.format = f;
        }
        cfg.validate("command line")?;
        Ok(cfg)
    }
}

impl LinkOverrides {
    /// Apply these flags on top of `cfg` and re-validate.
    pub fn apply(&self, cfg: &mut Config) -> Result<(), ConfigError> {
        if let Some(a) = &self.link {
            cfg.link.address = a.clone();
        }
        if let Some(id) = self.vehicle_sysid {
            cfg.mavlink.vehicle_system_id = id;
            cfg.mavlink.system_id = id;
        }
        if let Some(id) = self.component_id {
            cfg.mavlink.component_id = id;
        }
        if let Some(hz) = self.imu_rate_hz {
            cfg.rates.imu_hz = hz;
        }
        if let Some(d) = &self.record_dir {
            cfg.record.dir = d.clone();
        }
        if self.no_record {
            cfg.record.enabled = false;
        }
        cfg.validate("command line")
    }
}
