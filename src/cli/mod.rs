//! Command-line interface: clap subcommands and the flags that override the configuration,
//! converted to the clap-free [`Request`] of [`crate::app`] (nothing below imports this module).

pub mod model;
pub mod outages;
pub mod replay;

use crate::app::{Error, Request};
use crate::config::{Config, ConfigError, LogFormat};
use clap::{Args, Parser, Subcommand};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// quadposnet: neural dead reckoning for quadrotors when GNSS is gone.
#[derive(Debug, Parser)]
#[command(name = "quadposnet", version = env!("QUADPOSNET_LONG_VERSION"), about, long_about = None)]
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
    /// Connect to the flight controller and run the daemon (until ctrl-c / SIGTERM).
    Run(Overrides),
    /// Print the merged configuration (file + flags) as TOML and exit.
    CheckConfig(Overrides),
    /// Replay a tlog through the engine and print a summary (frames, rates, gaps, GNSS fix).
    Replay(replay::ReplayArgs),
    /// Plan the periodic trajectory; with --dry-run write it as CSV + SVG and send nothing.
    Fly(FlyArgs),
    /// Simulated flight controller (ArduCopter-like or PX4-like) on UDP/TCP, simulating a
    /// vehicle or replaying a dataset; see `quadposnet sim --help`.
    Sim(crate::app::sim::SimArgs),
    /// The whole system with no hardware: bundled real flight, simulated autopilot, the daemon
    /// with a committed model, GNSS dropped mid-flight, scored against truth.
    Demo(crate::app::demo::DemoArgs),
    /// Model tools.
    #[command(subcommand)]
    Model(ModelCommand),
    /// Evaluate committed models on the test trajectories: the paper's table and plots.
    Eval(model::EvalCli),
    /// Outage evaluation (issue 12): real and simulated GNSS outages of the given flights (or a
    /// corpus split) scored against truth, with the baselines; median / p90 / worst per set.
    EvaluateOutages(outages::OutageCli),
    /// Train one model (built with `--features train`).
    #[cfg(feature = "train")]
    Train(crate::train::cli::TrainCli),
    /// Train one model: not in this build (build with `--features train`).
    #[cfg(not(feature = "train"))]
    #[command(disable_help_flag = true)]
    Train {
        /// Whatever was given (not parsed: this build cannot train).
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<String>,
    },
}

/// `model` subcommands.
#[derive(Debug, Subcommand)]
pub enum ModelCommand {
    /// Validate an ONNX model (ours or e.g. a PyTorch export) against the contract in
    /// models/README.md.
    Check(model::ModelCheckCli),
}

/// `fly` arguments: exactly one of `--dry-run` and `--live`.
#[derive(Debug, Clone, Args)]
#[group(id = "fly_how", required = true, multiple = false, args = ["dry_run", "live"])]
pub struct FlyArgs {
    /// Only plan and write the path (CSV + SVG); send nothing.
    #[arg(long)]
    pub dry_run: bool,
    /// Run the daemon and fly the trajectory once the vehicle is armed and in GUIDED/OFFBOARD
    /// (the same as `run --fly`; needs `[trajectory] enabled = true`).
    #[arg(long)]
    pub live: bool,
    /// A preset's shape, size, speed and legs instead of `[trajectory]`'s: d4, d5,
    /// outdoor-horizontal, outdoor-vertical (heading and envelope stay as configured).
    #[arg(long)]
    pub preset: Option<String>,
    /// Output directory for trajectory.csv and trajectory.svg (--dry-run).
    #[arg(long, default_value = "out/fly")]
    pub out: PathBuf,
    /// Configuration overrides.
    #[command(flatten)]
    pub overrides: Overrides,
}

/// Flags that override the configuration file.
#[derive(Debug, Clone, Default, Args)]
pub struct Overrides {
    /// Flight-controller link: serial:PATH:BAUD | /dev/PATH | udpin:HOST:PORT | udpout:HOST:PORT |
    /// tcpout:HOST:PORT | tcpin:HOST:PORT.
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
    /// ONNX model to run (its .toml metadata sidecar beside it).
    #[arg(long, value_name = "FILE")]
    pub model: Option<PathBuf>,
    /// Field trial: deny GNSS to the daemon this long after start (e.g. 60s, 1m30s, 90).
    #[arg(long, value_name = "DURATION", value_parser = parse_duration_s)]
    pub deny_gnss_after: Option<f64>,
    /// ... and lift the denial this long after start.
    #[arg(long, value_name = "DURATION", value_parser = parse_duration_s)]
    pub deny_gnss_until: Option<f64>,
    /// Fly the configured trajectory as soon as the vehicle is armed and in GUIDED/OFFBOARD
    /// (needs `[trajectory] enabled = true`).
    #[arg(long)]
    pub fly: bool,
}

/// Parse a duration into seconds: a bare number is seconds (`90`, `1.5`), anything else is
/// humantime's (`90s`, `1m30s`, `1m 30s`, `250ms`, `2h`).
pub fn parse_duration_s(s: &str) -> Result<f64, String> {
    let t = s.trim();
    if let Ok(v) = t.parse::<f64>() {
        return if v.is_finite() && v >= 0.0 {
            Ok(v)
        } else {
            Err(format!("`{s}`: a duration must be >= 0"))
        };
    }
    humantime::parse_duration(t)
        .map(|d| d.as_secs_f64())
        .map_err(|e| format!("`{s}` is not a duration (e.g. 60s, 1m30s, 250ms): {e}"))
}

/// Parse nothing more: load the configuration, apply the flags, run the subcommand.
pub fn run(cli: Cli) -> Result<ExitCode, Error> {
    let (mut cfg, source) = cli.load_config()?;
    let request = cli.request(&mut cfg, source.as_deref())?;
    crate::app::main(cfg, request)
}

/// Flying was asked for: the trajectory must be enabled, or the request would do nothing.
fn needs_trajectory(cfg: &Config, what: &str) -> Result<(), Error> {
    if cfg.trajectory.enabled {
        Ok(())
    } else {
        Err(Error::Config(ConfigError::Invalid {
            origin: what.into(),
            key: "trajectory.enabled".into(),
            reason: "is false: set it to true to fly the trajectory".into(),
        }))
    }
}

impl Cli {
    /// The clap-free request, with this command's flags applied to `cfg` (read from `source`,
    /// None: the built-in defaults).
    pub fn request(&self, cfg: &mut Config, source: Option<&Path>) -> Result<Request, Error> {
        Ok(match &self.command {
            Command::Run(o) => {
                o.apply(cfg)?;
                if o.fly {
                    needs_trajectory(cfg, "run --fly")?;
                }
                Request::Run { fly: o.fly }
            }
            Command::CheckConfig(o) => {
                o.apply(cfg)?;
                Request::CheckConfig {
                    source: source.map(Path::to_path_buf),
                }
            }
            Command::Replay(args) => Request::Replay(args.to_request()),
            Command::Fly(args) => {
                args.overrides.apply(cfg)?;
                if let Some(name) = &args.preset {
                    cfg.trajectory
                        .apply_preset(name)
                        .ok_or_else(|| Error::UnknownPreset(name.clone()))?;
                    cfg.validate("--preset")?;
                }
                if args.dry_run {
                    Request::FlyDryRun {
                        preset: None,
                        out: args.out.clone(),
                    }
                } else {
                    // --live: the same as `run --fly`, with the preset applied
                    needs_trajectory(cfg, "fly --live")?;
                    Request::Run { fly: true }
                }
            }
            Command::Sim(args) => Request::Sim(args.clone()),
            Command::Demo(args) => Request::Demo(args.clone()),
            Command::Model(ModelCommand::Check(m)) => Request::ModelCheck {
                file: m.file.clone(),
            },
            Command::Eval(e) => Request::Eval(e.to_args().map_err(Error::Usage)?),
            Command::EvaluateOutages(o) => {
                Request::EvaluateOutages(o.to_request().map_err(Error::Usage)?)
            }
            #[cfg(feature = "train")]
            Command::Train(t) => Request::Train(t.clone()),
            #[cfg(not(feature = "train"))]
            Command::Train { .. } => {
                return Err(Error::Usage(
                    "this binary was built without training: build it with \
                     `cargo build --release --features train` (burn, CPU), then run \
                     `target/release/quadposnet train ...` (docs/train-your-vehicle.md)"
                        .into(),
                ))
            }
        })
    }

    /// Load the configuration file and apply the global flags; also the file it came from.
    pub fn load_config(&self) -> Result<(Config, Option<PathBuf>), ConfigError> {
        let (mut cfg, source) = Config::load(self.config.as_deref())?;
        if let Some(l) = &self.log_level {
            cfg.log.level = l.clone();
        }
        if let Some(f) = self.log_format {
            cfg.log.format = f;
        }
        cfg.validate("command line")?;
        Ok((cfg, source))
    }
}

impl Overrides {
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
        if let Some(m) = &self.model {
            cfg.model.path = m.clone();
        }
        if let Some(s) = self.deny_gnss_after {
            cfg.gnss.deny_after_s = s;
        }
        if let Some(s) = self.deny_gnss_until {
            cfg.gnss.deny_until_s = s;
        }
        cfg.validate("command line")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn durations() {
        assert_eq!(parse_duration_s("60s"), Ok(60.0));
        assert_eq!(parse_duration_s("1m30s"), Ok(90.0));
        assert_eq!(parse_duration_s("1m 30s"), Ok(90.0));
        assert_eq!(parse_duration_s("1.5"), Ok(1.5));
        assert_eq!(parse_duration_s("250ms"), Ok(0.25));
        assert_eq!(parse_duration_s("42"), Ok(42.0));
        assert!(parse_duration_s("soon").is_err());
        assert!(parse_duration_s("-3s").is_err());
    }

    #[test]
    fn flags_override_the_file() {
        let cli = Cli::parse_from([
            "quadposnet",
            "check-config",
            "--link",
            "serial:/dev/ttyAMA0:921600",
            "--deny-gnss-after",
            "60s",
            "--imu-rate-hz",
            "100",
        ]);
        let Command::CheckConfig(o) = &cli.command else {
            panic!("parsed as another subcommand")
        };
        let mut cfg = Config::default();
        o.apply(&mut cfg).unwrap();
        assert_eq!(cfg.link.address, "serial:/dev/ttyAMA0:921600");
        assert_eq!(cfg.gnss.deny_after_s, 60.0);
        assert_eq!(cfg.rates.imu_hz, 100.0);
        assert_eq!(cfg.engine_config().deny.unwrap().from_us, 60_000_000);
    }
}
