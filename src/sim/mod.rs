//! The simulated flight controller behind `quadposnet sim` and `quadposnet demo`: a pure, seeded, deterministic core (vehicle or dataset replay + IMU + autopilot model) and a thin async MAVLink server.
//!
//! ```text
//!  truth source ──TruthState──► autopilot model ──MavMessage──► server (UDP/TCP, framing)
//!  (point-mass vehicle + IMU     (streams, ACKs, modes,  ◄──────  daemon's COMMAND_LONG,
//!   model, or dataset replay)     EKF-like estimate)              VPE, setpoints
//! ```
//!
//! [`Sim`] owns the time: [`Sim::advance`] moves it forward in fixed physics steps (400 Hz by
//! default) to a `t_us` the caller chooses (wall clock × speed-up in [`server`], a virtual clock
//! in lock-step tests and the fast demo) and [`Sim::handle`] takes one received message. No
//! clocks, sockets or global randomness inside: the same seed and inputs give the same bytes.

pub mod autopilot;
pub mod dataset;
pub mod imu;
pub mod lockstep;
pub mod rng;
pub mod server;
pub mod vehicle;

use autopilot::{ApEvent, Autopilot, AutopilotConfig, VpeStats};
use dataset::Dataset;
use imu::{ImuModel, ImuNoise, ImuReading};
use mavlink::dialects::ardupilotmega::MavMessage;
use rng::SimRng;
use vehicle::{PointMassVehicle, VehicleGains, VehicleLimits};

/// The true state of the simulated (or replayed) vehicle.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TruthState {
    /// Simulation time, µs since boot.
    pub t_us: u64,
    /// Position, m NED about home.
    pub pos_ned_m: [f64; 3],
    /// Velocity, m/s NED.
    pub vel_ned_mps: [f64; 3],
    /// Roll, pitch, yaw (ZYX, yaw from north), rad.
    pub rpy_rad: [f64; 3],
    /// Body rates, rad/s FRD.
    pub rate_frd_rps: [f64; 3],
    /// Specific force, m/s² FRD (what an ideal accelerometer reads).
    pub specific_force_frd_mps2: [f64; 3],
}

/// Where the truth comes from.
#[derive(Debug, Clone)]
pub enum Scenario {
    /// A simulated point-mass quadrotor that follows the autopilot's targets.
    Vehicle {
        /// Start position, m NED (z < 0 is airborne).
        start_pos_ned_m: [f64; 3],
        /// Start heading, rad.
        start_yaw_rad: f64,
        /// Airframe limits.
        limits: VehicleLimits,
        /// Controller gains.
        gains: VehicleGains,
    },
    /// A recorded flight replayed as it was (setpoints are taken but cannot move it).
    Dataset(Box<Dataset>),
}

/// Everything the core needs.
#[derive(Debug, Clone)]
pub struct SimConfig {
    /// The autopilot model's settings.
    pub autopilot: AutopilotConfig,
    /// Seed of every random draw.
    pub seed: u64,
    /// Physics and IMU sample rate, Hz.
    pub physics_rate_hz: f64,
    /// IMU noise of the simulated vehicle (dataset replays add none: the data is real).
    pub imu_noise: ImuNoise,
    /// IMU low-pass cutoff, Hz (ArduPilot INS_GYRO_FILTER/INS_ACCEL_FILTER default 20; 0 = off).
    pub imu_lpf_hz: f64,
    /// Apply the low-pass to dataset IMU too (off by default: the recorded IMU is what the
    /// models were trained on).
    pub filter_dataset_imu: bool,
    /// Period of the recorded [`SeriesRow`]s, µs (0 = none).
    pub record_period_us: u64,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            autopilot: AutopilotConfig::default(),
            seed: 1,
            physics_rate_hz: 400.0,
            imu_noise: ImuNoise::default(),
            imu_lpf_hz: 20.0,
            filter_dataset_imu: false,
            record_period_us: 100_000,
        }
    }
}

/// One row of the recorded time series (for scoring and plots).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SeriesRow {
    /// Time, s.
    pub t_s: f64,
    /// Truth, m NED.
    pub truth_ned_m: [f64; 3],
    /// The autopilot's estimate (LOCAL_POSITION_NED), m NED.
    pub ekf_ned_m: [f64; 3],
    /// The last VPE received, m NED.
    pub vpe_ned_m: Option<[f64; 3]>,
    /// What the EKF would say with no aiding since the GNSS loss (drift model), m NED.
    pub unaided_ned_m: Option<[f64; 3]>,
    /// Active source set.
    pub source_set: u8,
    /// GNSS has a fix.
    pub gps_ok: bool,
    /// EKF_STATUS_REPORT flags.
    pub ekf_flags: u16,
    /// Custom mode.
    pub mode: u32,
}

/// What a run did.
#[derive(Debug, Clone, PartialEq)]
pub struct SimReport {
    /// Simulated time, s.
    pub sim_time_s: f64,
    /// The VPE stream scored against truth.
    pub vpe: VpeStats,
    /// Source set at the end.
    pub source_set: u8,
    /// Mode at the end.
    pub mode: u32,
    /// Armed at the end.
    pub armed: bool,
    /// Everything that happened.
    pub events: Vec<ApEvent>,
    /// The recorded series.
    pub series: Vec<SeriesRow>,
    /// Setpoints taken in GUIDED.
    pub setpoints: u64,
}

enum Source {
    Vehicle(Box<PointMassVehicle>),
    Dataset(Box<Dataset>),
}

/// Where the no-aiding comparison started (first GNSS loss of an outage).
#[derive(Debug, Clone, Copy)]
struct Shadow {
    start_us: u64,
    base_offset_ned_m: [f64; 3],
}

/// The simulator core.
pub struct Sim {
    cfg: SimConfig,
    ap: Autopilot,
    source: Source,
    imu: ImuModel,
    t_us: u64,
    dt_us: u64,
    truth: TruthState,
    series: Vec<SeriesRow>,
    next_record_us: u64,
    events: Vec<ApEvent>,
    shadow: Option<Shadow>,
    gps_was_ok: bool,
}

impl std::fmt::Debug for Sim {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Sim")
            .field("t_us", &self.t_us)
            .field("mode", &self.ap.mode())
            .field("source_set", &self.ap.source_set())
            .finish_non_exhaustive()
    }
}

impl Sim {
    /// A simulator at t = 0.
    pub fn new(cfg: SimConfig, scenario: Scenario) -> Self {
        let mut rng = SimRng::new(cfg.seed);
        let ap = Autopilot::new(cfg.autopilot.clone(), rng.fork());
        let rate = cfg.physics_rate_hz.clamp(50.0, 4000.0);
        let (source, imu) = match scenario {
            Scenario::Vehicle {
                start_pos_ned_m,
                start_yaw_rad,
                limits,
                gains,
            } => (
                Source::Vehicle(Box::new(PointMassVehicle::new(
                    limits,
                    gains,
                    start_pos_ned_m,
                    start_yaw_rad,
                ))),
                ImuModel::new(cfg.imu_noise, rate, cfg.imu_lpf_hz, rng.fork()),
            ),
            Scenario::Dataset(d) => {
                let lpf = if cfg.filter_dataset_imu {
                    cfg.imu_lpf_hz
                } else {
                    0.0
                };
                (
                    Source::Dataset(d),
                    ImuModel::new(ImuNoise::none(), rate, lpf, rng.fork()),
                )
            }
        };
        let mut sim = Self {
            dt_us: (1e6 / rate).round() as u64,
            cfg,
            ap,
            source,
            imu,
            t_us: 0,
            truth: TruthState::default(),
            series: Vec::new(),
            next_record_us: 0,
            events: Vec::new(),
            shadow: None,
            gps_was_ok: true,
        };
        sim.truth = sim.truth_now();
        sim
    }

    fn truth_now(&self) -> TruthState {
        match &self.source {
            Source::Vehicle(v) => {
                let mut t = v.truth();
                t.t_us = self.t_us;
                t
            }
            Source::Dataset(d) => d.truth_at(self.t_us as f64 * 1e-6),
        }
    }

    /// Simulation time, µs.
    pub fn t_us(&self) -> u64 {
        self.t_us
    }

    /// Length of a dataset replay, s (None for the simulated vehicle: it runs forever).
    pub fn duration_s(&self) -> Option<f64> {
        match &self.source {
            Source::Dataset(d) => Some(d.duration_s()),
            Source::Vehicle(_) => None,
        }
    }

    /// True once a dataset replay has played to its end.
    pub fn finished(&self) -> bool {
        self.duration_s()
            .is_some_and(|d| self.t_us as f64 * 1e-6 >= d)
    }

    /// The truth now.
    pub fn truth(&self) -> TruthState {
        self.truth
    }

    /// The autopilot model.
    pub fn autopilot(&self) -> &Autopilot {
        &self.ap
    }

    /// Advance to `t_us` in physics steps, appending every message the autopilot sends.
    pub fn advance(&mut self, t_us: u64, out: &mut Vec<MavMessage>) {
        while self.t_us + self.dt_us <= t_us {
            self.t_us += self.dt_us;
            self.physics_step(out);
        }
    }

    fn physics_step(&mut self, out: &mut Vec<MavMessage>) {
        let t = self.t_us;
        let dt_s = self.dt_us as f64 * 1e-6;
        let reading: ImuReading = match &mut self.source {
            Source::Vehicle(v) => {
                let target = self.ap.vehicle_target(t);
                v.step(dt_s, &target, self.ap.est_offset_ned_m(), self.ap.armed());
                self.ap.set_on_ground(t, v.on_ground());
                let mut tr = v.truth();
                tr.t_us = t;
                self.truth = tr;
                self.imu
                    .sample(t, tr.specific_force_frd_mps2, tr.rate_frd_rps)
            }
            Source::Dataset(d) => {
                let tr = d.truth_at(t as f64 * 1e-6);
                self.truth = tr;
                self.imu
                    .sample(t, tr.specific_force_frd_mps2, tr.rate_frd_rps)
            }
        };
        let truth = self.truth;
        self.ap.tick(t, &truth, &reading, out);
        self.events.extend(self.ap.take_events());

        let gps_ok = self.ap.gps_ok(t);
        if self.gps_was_ok && !gps_ok {
            self.shadow = Some(Shadow {
                start_us: t,
                base_offset_ned_m: self.ap.est_offset_ned_m(),
            });
        } else if gps_ok && !self.gps_was_ok {
            self.shadow = None;
        }
        self.gps_was_ok = gps_ok;

        if self.cfg.record_period_us > 0 && t >= self.next_record_us {
            self.next_record_us = t + self.cfg.record_period_us;
            self.record(t, gps_ok);
        }
    }

    fn record(&mut self, t: u64, gps_ok: bool) {
        let truth = self.truth;
        let unaided = self.shadow.map(|s| {
            let d = self
                .ap
                .drift_ned_m(t.saturating_sub(s.start_us) as f64 * 1e-6);
            let mut p = [0.0; 3];
            for k in 0..3 {
                p[k] = truth.pos_ned_m[k] + s.base_offset_ned_m[k] + d[k];
            }
            p
        });
        self.series.push(SeriesRow {
            t_s: t as f64 * 1e-6,
            truth_ned_m: truth.pos_ned_m,
            ekf_ned_m: self.ap.ekf_pos_ned_m().unwrap_or(truth.pos_ned_m),
            vpe_ned_m: self.ap.vpe_stats().last.map(|v| v.pos_ned_m),
            unaided_ned_m: unaided,
            source_set: self.ap.source_set(),
            gps_ok,
            ekf_flags: self.ap.ekf_flags(),
            mode: self.ap.mode(),
        });
    }

    /// Take one message received from (`from_system`, `from_component`) at the current time.
    pub fn handle(
        &mut self,
        from_system: u8,
        from_component: u8,
        msg: &MavMessage,
        out: &mut Vec<MavMessage>,
    ) {
        self.ap
            .handle(self.t_us, from_system, from_component, msg, out);
        self.events.extend(self.ap.take_events());
    }

    /// Events since the last call (commands, modes, source sets, texts).
    pub fn take_events(&mut self) -> Vec<ApEvent> {
        std::mem::take(&mut self.events)
    }

    /// A summary of the run so far (`events` holds those not yet taken).
    pub fn report(&self) -> SimReport {
        SimReport {
            sim_time_s: self.t_us as f64 * 1e-6,
            vpe: self.ap.vpe_stats().clone(),
            source_set: self.ap.source_set(),
            mode: self.ap.mode(),
            armed: self.ap.armed(),
            events: self.events.clone(),
            series: self.series.clone(),
            setpoints: self.ap.setpoints_received(),
        }
    }
}
