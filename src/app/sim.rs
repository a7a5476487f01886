//! `quadposnet sim`: run the simulated flight controller (simulated vehicle or a dataset replay) on UDP/TCP so the daemon, a GCS or tests can talk to it like to ArduPilot SITL.

use crate::sim::autopilot::{mode, AutopilotConfig, Flavor, Interval};
use crate::sim::dataset::{Dataset, DatasetError};
use crate::sim::server::{self, Endpoint, ServerConfig, ServerCounters, ServerError, SimProgress};
use crate::sim::vehicle::{VehicleGains, VehicleLimits};
use crate::sim::{Scenario, Sim, SimConfig, SimReport};
use clap::Args;
use std::fmt::Write as _;
use std::path::PathBuf;
use std::time::Duration;
use tokio::sync::watch;
use tokio_util::sync::CancellationToken;

/// Why `quadposnet sim` could not run.
#[derive(Debug, thiserror::Error)]
pub enum SimRunError {
    /// The dataset could not be loaded.
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    /// A socket could not be opened.
    #[error(transparent)]
    Server(#[from] ServerError),
    /// A flag is invalid.
    #[error("{0}")]
    Invalid(String),
    /// The runtime or an output file failed.
    #[error("{0}")]
    Io(String),
}

/// Parse `START..END` (seconds; END may be empty for "until the end").
pub fn parse_interval(s: &str) -> Result<Interval, String> {
    let (a, b) = s
        .split_once("..")
        .ok_or_else(|| format!("`{s}`: expected START..END in seconds, e.g. 20..40 or 20.."))?;
    let start_s: f64 = a
        .trim()
        .parse()
        .map_err(|_| format!("`{s}`: `{a}` is not a number of seconds"))?;
    let end_s = if b.trim().is_empty() {
        f64::INFINITY
    } else {
        b.trim()
            .parse()
            .map_err(|_| format!("`{s}`: `{b}` is not a number of seconds"))?
    };
    if !(start_s >= 0.0 && end_s > start_s) {
        return Err(format!("`{s}`: need 0 <= START < END"));
    }
    Ok(Interval { start_s, end_s })
}

/// Parse an ArduCopter mode name or number.
pub fn parse_mode(s: &str) -> Result<u32, String> {
    let m = match s.to_ascii_lowercase().as_str() {
        "stabilize" => mode::STABILIZE,
        "alt_hold" | "althold" => mode::ALT_HOLD,
        "auto" => mode::AUTO,
        "guided" | "offboard" => mode::GUIDED,
        "loiter" => mode::LOITER,
        "rtl" => mode::RTL,
        "land" => mode::LAND,
        "poshold" | "posctl" => mode::POSHOLD,
        "guided_nogps" => mode::GUIDED_NOGPS,
        other => other
            .parse()
            .map_err(|_| format!("`{s}`: unknown mode (guided, loiter, land, ... or a number)"))?,
    };
    if !mode::known(m) {
        return Err(format!("`{s}`: mode {m} is not simulated"));
    }
    Ok(m)
}

/// Parse `T:MODE` (a scripted mode change at T seconds).
pub fn parse_mode_at(s: &str) -> Result<(f64, u32), String> {
    let (t, m) = s
        .split_once(':')
        .ok_or_else(|| format!("`{s}`: expected SECONDS:MODE, e.g. 30:loiter"))?;
    let t: f64 = t
        .trim()
        .parse()
        .map_err(|_| format!("`{s}`: `{t}` is not a number of seconds"))?;
    Ok((t, parse_mode(m)?))
}

/// `quadposnet sim` arguments.
#[derive(Debug, Clone, Args)]
pub struct SimArgs {
    /// Send to a listener (the daemon's `udpin`), e.g. 127.0.0.1:14550. Repeatable.
    #[arg(long, value_name = "HOST:PORT")]
    pub udp_out: Vec<std::net::SocketAddr>,
    /// Listen for UDP (the daemon's `udpout`), answering the last sender. Repeatable.
    #[arg(long, value_name = "HOST:PORT")]
    pub udp_in: Vec<std::net::SocketAddr>,
    /// TCP server like SITL's 5760 (the daemon's `tcpout`). Repeatable.
    #[arg(long, value_name = "HOST:PORT")]
    pub tcp_in: Vec<std::net::SocketAddr>,
    /// Replay an ANSFL trajectory folder (GT.csv + IMU_k.csv) instead of simulating a vehicle.
    #[arg(long, value_name = "DIR", conflicts_with = "demo_data")]
    pub dataset: Option<PathBuf>,
    /// Which IMU of the dataset (1..4).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u8).range(1..=4))]
    pub imu: u8,
    /// Replay the bundled demo trajectory (ANSFL Horizontal/path_4).
    #[arg(long)]
    pub demo_data: bool,
    /// Scripted GNSS outage START..END in seconds (END empty = forever). Repeatable.
    #[arg(long, value_name = "START..END", value_parser = parse_interval)]
    pub gps_outage: Vec<Interval>,
    /// Scripted link silence START..END (nothing sent or taken). Repeatable.
    #[arg(long, value_name = "START..END", value_parser = parse_interval)]
    pub silence: Vec<Interval>,
    /// Scripted mode change SECONDS:MODE (pilot or GCS). Repeatable.
    #[arg(long, value_name = "T:MODE", value_parser = parse_mode_at)]
    pub mode_at: Vec<(f64, u32)>,
    /// Scripted RC stick deflection START..END (RC_CHANNELS ch1 = 1700). Repeatable.
    #[arg(long, value_name = "START..END", value_parser = parse_interval)]
    pub rc_override: Vec<Interval>,
    /// Scripted autopilot reboot at SECONDS (silent 1.5 s, boot time restarts, streams reset,
    /// EKF back on source set 1). Repeatable.
    #[arg(long, value_name = "SECONDS")]
    pub reboot_at: Vec<f64>,
    /// Imitate PX4 (HIGHRES_IMU, ESTIMATOR_STATUS, no 42007) instead of ArduCopter 4.5.5.
    #[arg(long)]
    pub px4: bool,
    /// EK3_SRC2_POSXY was not 6 at boot: source set 2 is ACKed but never fuses VPE.
    #[arg(long)]
    pub no_extnav_buffers: bool,
    /// VISO_TYPE = 0: no VisOdom (VPE ignored, no pre-arm check).
    #[arg(long)]
    pub no_visodom: bool,
    /// Start disarmed.
    #[arg(long)]
    pub disarmed: bool,
    /// Start on the ground (simulated vehicle only); default: hovering at --alt.
    #[arg(long)]
    pub on_ground: bool,
    /// Start altitude, m (simulated vehicle).
    #[arg(long, default_value_t = 10.0)]
    pub alt: f64,
    /// Start heading, degrees (simulated vehicle).
    #[arg(long, default_value_t = 0.0)]
    pub yaw_deg: f64,
    /// Start mode (guided, loiter, land, ... or an ArduCopter number).
    #[arg(long, default_value = "guided", value_parser = parse_mode)]
    pub mode: u32,
    /// Simulated seconds per wall-clock second. Keep 1 with the live daemon (it stamps
    /// messages with its own clock).
    #[arg(long, default_value_t = 1.0)]
    pub speedup: f64,
    /// Stop after this many simulated seconds (default: forever, or the dataset's end).
    #[arg(long)]
    pub duration: Option<f64>,
    /// After a dataset replay ends, keep serving (holding the last sample).
    #[arg(long)]
    pub hold_at_end: bool,
    /// Random seed (noise, drift direction).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Our MAVLink system id.
    #[arg(long, default_value_t = 1)]
    pub sysid: u8,
    /// IMU low-pass cutoff, Hz (ArduPilot default 20; 0 = off).
    #[arg(long, default_value_t = 20.0)]
    pub lpf_hz: f64,
    /// Also low-pass the dataset IMU.
    #[arg(long)]
    pub filter_dataset_imu: bool,
    /// Write the recorded 10 Hz series (truth, EKF, VPE, ...) to this CSV at the end.
    #[arg(long, value_name = "FILE")]
    pub series_csv: Option<PathBuf>,
}

impl SimArgs {
    /// The endpoints asked for (default: `udpout:127.0.0.1:14550`, the daemon's default link).
    pub fn endpoints(&self) -> Vec<Endpoint> {
        let mut v: Vec<Endpoint> = self.udp_out.iter().map(|&a| Endpoint::UdpOut(a)).collect();
        v.extend(self.udp_in.iter().map(|&a| Endpoint::UdpIn(a)));
        v.extend(self.tcp_in.iter().map(|&a| Endpoint::TcpIn(a)));
        if v.is_empty() {
            v.push(Endpoint::UdpOut(([127, 0, 0, 1], 14550).into()));
        }
        v
    }

    /// The simulator these flags describe.
    pub fn build(&self) -> Result<Sim, SimRunError> {
        if !(self.speedup.is_finite() && self.speedup > 0.0) {
            return Err(SimRunError::Invalid("--speedup must be > 0".into()));
        }
        let scenario = if let Some(dir) = &self.dataset {
            Scenario::Dataset(Box::new(Dataset::load_ansfl_dir(dir, self.imu)?))
        } else if self.demo_data {
            Scenario::Dataset(Box::new(Dataset::demo()?))
        } else {
            Scenario::Vehicle {
                start_pos_ned_m: [0.0, 0.0, if self.on_ground { 0.0 } else { -self.alt.abs() }],
                start_yaw_rad: self.yaw_deg.to_radians(),
                limits: VehicleLimits::default(),
                gains: VehicleGains::default(),
            }
        };
        let mut mode_script = self.mode_at.clone();
        mode_script.sort_by(|a, b| a.0.total_cmp(&b.0));
        let cfg = SimConfig {
            autopilot: AutopilotConfig {
                flavor: if self.px4 {
                    Flavor::Px4
                } else {
                    Flavor::ArduPilot
                },
                system_id: self.sysid,
                extnav_buffers: !self.no_extnav_buffers,
                visodom: !self.no_visodom,
                gps_outages: self.gps_outage.clone(),
                mode_script,
                rc_override: self.rc_override.clone(),
                reboots_s: {
                    let mut r = self.reboot_at.clone();
                    r.sort_by(f64::total_cmp);
                    r
                },
                armed: !self.disarmed,
                mode: self.mode,
                ..Default::default()
            },
            seed: self.seed,
            imu_lpf_hz: self.lpf_hz,
            filter_dataset_imu: self.filter_dataset_imu,
            ..Default::default()
        };
        Ok(Sim::new(cfg, scenario))
    }

    /// The server settings these flags describe.
    pub fn server_config(&self) -> ServerConfig {
        ServerConfig {
            endpoints: self.endpoints(),
            speedup: self.speedup,
            silence: self.silence.clone(),
            duration_s: self.duration,
            hold_at_end: self.hold_at_end,
            ..Default::default()
        }
    }
}

/// What `run_sim` returns.
#[derive(Debug, Clone)]
pub struct SimSummary {
    /// The simulator's report.
    pub report: SimReport,
    /// Shell counters.
    pub counters: ServerCounters,
}

/// One line for humans about where the run is.
pub fn progress_line(p: &SimProgress) -> String {
    let mut s = match p.duration_s {
        Some(d) => format!("t {:5.1}/{:.0} s", p.t_s, d),
        None => format!("t {:6.1} s", p.t_s),
    };
    let _ = write!(
        s,
        "  GNSS {}  EKF set {}  {}  VPE {}",
        if p.gps_ok { "ok  " } else { "LOST" },
        p.source_set,
        mode::name(p.mode),
        p.vpe_count
    );
    if let Some(e) = p.last_vpe_err_h_m {
        let _ = write!(s, " (last {e:.2} m from truth)");
    }
    s
}

/// One line of the series CSV: positions in m NED to the millimetre.
#[derive(serde::Serialize)]
struct SeriesCsvRow {
    #[serde(serialize_with = "crate::report::csv::dp2")]
    t_s: f64,
    #[serde(serialize_with = "crate::report::csv::dp3")]
    truth_n_m: f64,
    #[serde(serialize_with = "crate::report::csv::dp3")]
    truth_e_m: f64,
    #[serde(serialize_with = "crate::report::csv::dp3")]
    truth_d_m: f64,
    #[serde(serialize_with = "crate::report::csv::dp3")]
    ekf_n_m: f64,
    #[serde(serialize_with = "crate::report::csv::dp3")]
    ekf_e_m: f64,
    #[serde(serialize_with = "crate::report::csv::dp3")]
    ekf_d_m: f64,
    #[serde(serialize_with = "crate::report::csv::opt_dp3")]
    vpe_n_m: Option<f64>,
    #[serde(serialize_with = "crate::report::csv::opt_dp3")]
    vpe_e_m: Option<f64>,
    #[serde(serialize_with = "crate::report::csv::opt_dp3")]
    vpe_d_m: Option<f64>,
    #[serde(serialize_with = "crate::report::csv::opt_dp3")]
    unaided_n_m: Option<f64>,
    #[serde(serialize_with = "crate::report::csv::opt_dp3")]
    unaided_e_m: Option<f64>,
    source_set: u8,
    gps_ok: u8,
    ekf_flags: String,
    mode: u32,
}

/// The header of [`series_csv`].
pub const SERIES_CSV_HEADER: &[&str] = &[
    "t_s",
    "truth_n_m",
    "truth_e_m",
    "truth_d_m",
    "ekf_n_m",
    "ekf_e_m",
    "ekf_d_m",
    "vpe_n_m",
    "vpe_e_m",
    "vpe_d_m",
    "unaided_n_m",
    "unaided_e_m",
    "source_set",
    "gps_ok",
    "ekf_flags",
    "mode",
];

/// The series as CSV (t, truth, EKF, VPE, no-aiding EKF, source set, GNSS, flags, mode).
pub fn series_csv(r: &SimReport) -> std::io::Result<String> {
    let rows = r.series.iter().map(|row| {
        let o = |v: Option<[f64; 3]>, k: usize| v.map(|p| p[k]);
        SeriesCsvRow {
            t_s: row.t_s,
            truth_n_m: row.truth_ned_m[0],
            truth_e_m: row.truth_ned_m[1],
            truth_d_m: row.truth_ned_m[2],
            ekf_n_m: row.ekf_ned_m[0],
            ekf_e_m: row.ekf_ned_m[1],
            ekf_d_m: row.ekf_ned_m[2],
            vpe_n_m: o(row.vpe_ned_m, 0),
            vpe_e_m: o(row.vpe_ned_m, 1),
            vpe_d_m: o(row.vpe_ned_m, 2),
            unaided_n_m: o(row.unaided_ned_m, 0),
            unaided_e_m: o(row.unaided_ned_m, 1),
            source_set: row.source_set,
            gps_ok: row.gps_ok as u8,
            ekf_flags: format!("0x{:04x}", row.ekf_flags),
            mode: row.mode,
        }
    });
    crate::report::csv::to_string(SERIES_CSV_HEADER, rows)
}

/// Run the simulator until `cancel`, `--duration` or the dataset's end (async; for tests and
/// the demo). `bound` receives the bound local addresses once the sockets are open.
pub async fn run_sim_async(
    args: &SimArgs,
    cancel: CancellationToken,
    bound: Option<tokio::sync::oneshot::Sender<Vec<std::net::SocketAddr>>>,
    progress: Option<watch::Sender<SimProgress>>,
) -> Result<SimSummary, SimRunError> {
    let sim = args.build()?;
    let cfg = args.server_config();
    let (addrs, sockets) = server::bind(&cfg).await?;
    if let Some(b) = bound {
        let _ = b.send(addrs);
    }
    let (report, counters) = server::serve(sim, cfg, sockets, cancel, progress).await;
    Ok(SimSummary { report, counters })
}

/// `quadposnet sim`: run until Ctrl-C, `--duration` or the dataset's end, printing progress.
pub fn run_sim(args: &SimArgs) -> Result<SimSummary, SimRunError> {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .map_err(|e| SimRunError::Io(format!("tokio runtime: {e}")))?;
    rt.block_on(async {
        let cancel = CancellationToken::new();
        let c = cancel.clone();
        tokio::spawn(async move {
            let _ = tokio::signal::ctrl_c().await;
            c.cancel();
        });
        let (ptx, mut prx) = watch::channel(SimProgress::default());
        let (btx, brx) = tokio::sync::oneshot::channel();
        let endpoints = args.endpoints();
        let printer = tokio::spawn(async move {
            if let Ok(addrs) = brx.await {
                for (e, a) in endpoints.iter().zip(addrs) {
                    eprintln!("sim: {e} (local {a})");
                }
            }
            let mut last = -10.0;
            while prx.changed().await.is_ok() {
                let p = *prx.borrow();
                if p.t_s - last >= 5.0 {
                    last = p.t_s;
                    eprintln!("sim: {}", progress_line(&p));
                }
            }
        });
        let r = run_sim_async(args, cancel, Some(btx), Some(ptx)).await;
        let _ = tokio::time::timeout(Duration::from_millis(200), printer).await;
        let s = r?;
        if let Some(path) = &args.series_csv {
            series_csv(&s.report)
                .and_then(|text| std::fs::write(path, text))
                .map_err(|e| SimRunError::Io(format!("{}: {e}", path.display())))?;
        }
        let v = &s.report.vpe;
        eprintln!(
            "sim: done after {:.1} s simulated: {} VPE received (RMS {} m, max {:.2} m from truth), {} frames sent, {} received, {} dropped",
            s.report.sim_time_s,
            v.count,
            v.rms_err_h_m().map(|x| format!("{x:.2}")).unwrap_or_else(|| "-".into()),
            v.max_err_h_m,
            s.counters.frames_sent,
            s.counters.frames_received,
            s.counters.frames_dropped
        );
        Ok(s)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn intervals_and_modes_parse() {
        assert_eq!(
            parse_interval("20..40").unwrap(),
            Interval {
                start_s: 20.0,
                end_s: 40.0
            }
        );
        assert!(parse_interval("20..").unwrap().end_s.is_infinite());
        assert!(parse_interval("40..20").is_err());
        assert!(parse_interval("x..2").is_err());
        assert_eq!(parse_mode("GUIDED"), Ok(4));
        assert_eq!(parse_mode("9"), Ok(9));
        assert!(parse_mode("acro").is_err());
        assert_eq!(parse_mode_at("30:loiter"), Ok((30.0, 5)));
    }
}
