//! The pure, synchronous core: no async runtime, network, file system or wall clock; every input
//! carries its time.
//!
//! [`Engine::step`] is the single entry point, identical in live mode and replay: it takes the
//! receive time `t_us` (µs, from the I/O shell's clock or the tlog record) and one [`Input`],
//! and appends what must be sent to `out`. Given the same sequence of `(t_us, input)` it
//! produces the same outputs, bit for bit. The engine never logs: it reports typed
//! [`event::Event`]s in [`Output::Event`] and the shell logs them at their level.
//!
//! Ground-station commands the engine answers (COMMAND_LONG to our system/component):
//! - `31010` (MAV_CMD_USER_1) param1 = 1: deny GNSS to the daemon (field trial: dead reckoning
//!   starts as if GNSS were lost); param1 = 0: lift the denial (recovery then needs good GNSS).
//! - `31011` (MAV_CMD_USER_2) param1 = 1: fly the configured periodic trajectory (only when
//!   `[trajectory] enabled`, armed and in GUIDED/OFFBOARD); param1 = 0: stop it.
//! - `31012` (MAV_CMD_USER_3): approve switching back to GNSS when `recovery = "hold"`;
//!   param1 = 0 switches at once, param1 = 1 blends first.

pub mod authority;
pub mod calib;
mod commands;
pub mod dr;
pub mod dr_filter;
pub mod drag;
pub mod event;
pub mod flight;
mod flying;
pub mod geo;
pub mod gnss;
pub mod interp;
pub mod model_fit;
pub mod nav;
pub mod ood;
pub mod params;
pub mod plausibility;
pub mod px4;
pub mod rates;
mod recovery;
pub mod regressor;
pub mod switching;
mod telemetry;
pub mod time;
pub mod trajectory;
pub mod types;
pub mod vehicle;
pub mod window;

use event::{Event, UntrustReason};
use flight::{FlightConfig, FlightContext, FlightOutput, FlightRunner, StopReason};
use gnss::{GnssConfig, GnssMonitor, GnssState, GnssTransition};
use nav::{NavConfig, NavMode, Navigator};
use plausibility::{Implausible, Plausibility};
use rates::{RateEvent, RatePlan, RateRequester};
use regressor::Regressor;
use std::collections::VecDeque;
use switching::{SourceSet, SourceSwitcher, SwitchConfig, SwitchEvent, SwitchState};
use types::{
    AutopilotKind, CommandIn, DaemonState, EkfStatus, Input, LinkEvent, Output, Severity, Timesync,
};
use vehicle::{VehicleEvent, VehicleTracker};

/// MAV_CMD_USER_1: deny / restore GNSS (param1 1 / 0).
pub const CMD_DENY_GNSS: u16 = 31010;
/// MAV_CMD_USER_2: start (param1 1) / stop (param1 0) the periodic trajectory.
pub const CMD_TRAJECTORY: u16 = 31011;
/// MAV_CMD_USER_3: approve the switch back to GNSS (param1 0 = now, 1 = blend).
pub const CMD_APPROVE_SWITCH_BACK: u16 = 31012;

/// What to do when GNSS comes back after dead reckoning.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RecoveryPolicy {
    /// Slide the VPE to the GNSS position at a bounded speed, then switch back.
    Blend,
    /// Switch back at once (the vehicle flies the whole offset).
    Immediate,
    /// Stay on dead reckoning until the operator approves (command 31012).
    Hold,
}

/// A scheduled GNSS denial, relative to the first input (µs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DenySchedule {
    /// Deny from this long after the first input.
    pub from_us: u64,
    /// Lift the denial this long after the first input (never, if None).
    pub until_us: Option<u64>,
}

/// Engine settings (plain values; the config layer fills them).
#[derive(Debug, Clone, PartialEq)]
pub struct EngineConfig {
    /// Our HEARTBEAT period, µs (1 Hz by default).
    pub heartbeat_period_us: u64,
    /// The vehicle is considered lost after this long without its heartbeat, µs.
    pub vehicle_timeout_us: u64,
    /// Streams to request from the autopilot.
    pub rates: RatePlan,
    /// GNSS-loss thresholds.
    pub gnss: GnssConfig,
    /// Navigator settings.
    pub nav: NavConfig,
    /// Source-set switching (ArduPilot).
    pub switching: SwitchConfig,
    /// VISION_POSITION_ESTIMATE period, µs (30 Hz by default).
    pub vision_period_us: u64,
    /// NAMED_VALUE_FLOAT telemetry period, µs.
    pub telemetry_period_us: u64,
    /// Shortest interval between two STATUSTEXTs, µs.
    pub statustext_interval_us: u64,
    /// What to do when GNSS returns.
    pub recovery: RecoveryPolicy,
    /// A scheduled denial (field trials, replay scoring).
    pub deny: Option<DenySchedule>,
    /// The periodic-trajectory generator.
    pub flight: FlightConfig,
    /// Fly as soon as the vehicle is armed and in GUIDED/OFFBOARD (CLI `--fly`).
    pub fly_when_ready: bool,
    /// Dead reckoning is untrusted above this horizontal σ, m.
    pub untrusted_sigma_m: f64,
    /// ... or after this many consecutive windows disagreeing with the IMU.
    pub untrusted_windows: u32,
    /// Stop the VPE when untrusted (the autopilot's failsafe then acts as without us).
    pub stop_when_untrusted: bool,
    /// Who may command the daemon.
    pub commands: authority::CommandPolicy,
    /// IMU clipping and speed limits of a plausible dead reckoning.
    pub plausibility: plausibility::PlausibilityConfig,
}

impl Default for EngineConfig {
    fn default() -> Self {
        Self {
            heartbeat_period_us: 1_000_000,
            vehicle_timeout_us: 3_000_000,
            rates: RatePlan::default(),
            gnss: GnssConfig::default(),
            nav: NavConfig::default(),
            switching: SwitchConfig::default(),
            vision_period_us: 33_333,
            telemetry_period_us: 1_000_000,
            statustext_interval_us: 1_000_000,
            recovery: RecoveryPolicy::Blend,
            deny: None,
            flight: FlightConfig::default(),
            fly_when_ready: false,
            untrusted_sigma_m: 15.0,
            untrusted_windows: 6,
            stop_when_untrusted: true,
            commands: authority::CommandPolicy::default(),
            plausibility: plausibility::PlausibilityConfig::default(),
        }
    }
}

/// A fixed-cadence deadline on engine time, aligned to multiples of the period so that the
/// schedule does not depend on when the engine started (live mode may see Ticks before the
/// first frame; replay starts at the first record) — only on the steps themselves.
#[derive(Debug, Clone, Copy, Default)]
struct Cadence {
    next_us: Option<u64>,
}

impl Cadence {
    fn due(&mut self, t_us: u64, period_us: u64) -> bool {
        let period = period_us.max(1);
        match self.next_us {
            Some(n) if t_us < n => false,
            _ => {
                // the next multiple of the period after now: never a burst after a stall
                self.next_us = Some((t_us / period + 1) * period);
                true
            }
        }
    }
}

/// A snapshot of the engine for logs, replay summaries and the watch channel.
#[derive(Debug, Clone, PartialEq)]
pub struct EngineStatus {
    /// Our announced state.
    pub state: DaemonState,
    /// GNSS monitor state.
    pub gnss: GnssState,
    /// Navigator mode.
    pub nav: NavMode,
    /// Seconds since dead reckoning started (0 when tracking).
    pub dr_time_s: f64,
    /// Horizontal 1σ of the estimate, m.
    pub sigma_h_m: f64,
    /// Model residual against the EKF while GNSS was good, m RMS per window.
    pub residual_rms_m: Option<f64>,
    /// Windows run through the model.
    pub windows: u64,
    /// Windows dropped because the model failed.
    pub failed_windows: u64,
}

/// The core state machine owner.
#[derive(Debug)]
pub struct Engine {
    cfg: EngineConfig,
    clock: time::MonotonicClock,
    first_t_us: Option<u64>,
    vehicle: VehicleTracker,
    rates: RateRequester,
    gnss: GnssMonitor,
    nav: Navigator,
    switcher: SourceSwitcher,
    flight: FlightRunner,
    heartbeat: Cadence,
    vision: Cadence,
    telemetry: Cadence,
    texts: VecDeque<(Severity, String)>,
    last_text_us: Option<u64>,
    state: DaemonState,
    dr_started_us: Option<u64>,
    deny_started: bool,
    deny_lifted: bool,
    awaiting_approval: bool,
    /// Dead reckoning was judged untrusted in this run (latched until back on GNSS).
    untrusted: bool,
    /// IMU clipping and speed watcher.
    plausibility: Plausibility,
    /// Since when σ has been over the untrusted limit (it must stay there).
    sigma_over_since_us: Option<u64>,
    last_vpe_pos: Option<[f64; 3]>,
    last_t_us: u64,
    /// The autopilot's EKF reports attitude (false from a reboot until it does).
    ekf_alive: bool,
    /// (Re)select this source set at this time once the EKF is alive: ExtNav while dead
    /// reckoning after an autopilot reboot (its EKF starts on set 1) or a failed switch; GPS
    /// while tracking after a failed switch back (a rebooted EKF without an origin takes GPS
    /// only once it has set one from it, ≈ 10 s after the fix returns).
    reselect: Option<(u64, SourceSet)>,
    /// The failed switch to ExtNav was said in this dead-reckoning run (retries stay quiet).
    extnav_failure_said: bool,
    /// The same for the switch back to GPS.
    gps_failure_said: bool,
    /// When the switch back to GPS was asked for (the EKF settles in the GNSS frame after it).
    back_on_gps_us: Option<u64>,
    /// The model against the IMU stream (None without a model or its provenance).
    model_fit: Option<model_fit::ModelFit>,
}

/// After the switch back to GPS the EKF's flags and the GNSS jump check wait this long, µs: the
/// EKF's "GPS glitch" then is about the step our switch made, and its frame is still moving.
const EKF_SETTLE_US: u64 = 10_000_000;

/// A failed switch is tried again this long after (while it still makes sense), µs.
const RESELECT_RETRY_US: u64 = 5_000_000;

impl Engine {
    /// A new engine; without a regressor it tracks and reports but cannot dead-reckon.
    pub fn new(cfg: EngineConfig, regressor: Option<Box<dyn Regressor>>) -> Self {
        let model_fit = regressor
            .as_ref()
            .and_then(|r| r.trained_on())
            .map(model_fit::ModelFit::new);
        let mut flight = FlightRunner::new(cfg.flight.clone());
        let plausibility = cfg.plausibility;
        if cfg.fly_when_ready {
            flight.command_from_cli();
        }
        Self {
            flight,
            vehicle: VehicleTracker::new(cfg.vehicle_timeout_us),
            rates: RateRequester::new(cfg.rates.clone()),
            gnss: GnssMonitor::new(cfg.gnss.clone()),
            nav: Navigator::new(cfg.nav.clone(), regressor),
            switcher: SourceSwitcher::new(cfg.switching.clone()),
            cfg,
            clock: time::MonotonicClock::default(),
            first_t_us: None,
            heartbeat: Cadence::default(),
            vision: Cadence::default(),
            telemetry: Cadence::default(),
            texts: VecDeque::new(),
            last_text_us: None,
            state: DaemonState::Uninit,
            dr_started_us: None,
            deny_started: false,
            deny_lifted: false,
            awaiting_approval: false,
            untrusted: false,
            plausibility: Plausibility::new(plausibility),
            sigma_over_since_us: None,
            last_vpe_pos: None,
            last_t_us: 0,
            ekf_alive: true,
            reselect: None,
            extnav_failure_said: false,
            gps_failure_said: false,
            back_on_gps_us: None,
            model_fit,
        }
    }

    /// Advance to receive time `t_us` with one input; append outputs to `out`.
    pub fn step(&mut self, t_us: u64, input: &Input, out: &mut Vec<Output>) {
        let t_us = self.clock.advance(t_us);
        let dt_s = t_us.saturating_sub(self.last_t_us) as f64 * 1e-6;
        self.last_t_us = t_us;
        // schedules relative to "start" count from the first real input, not from Ticks or
        // link events (which only live mode has)
        if !matches!(input, Input::Tick | Input::Link(_)) && self.first_t_us.is_none() {
            self.first_t_us = Some(t_us);
        }
        let first = self.first_t_us.unwrap_or(t_us);

        self.step_vehicle(t_us, input, out);
        let mut transitions = self.step_denial(t_us, first);

        match input {
            Input::LocalPosition(p) => {
                self.nav
                    .set_armed(self.vehicle.heartbeat().map(|h| h.armed()));
                self.nav.on_local_position(t_us, p)
            }
            // also on each heartbeat: without a position (ArduCopter's EKF stops sending
            // LOCAL_POSITION_NED during a failsafe LAND without GNSS) the disarm after touchdown
            // is the only sign that the vehicle stands
            Input::Heartbeat(_) => self
                .nav
                .set_armed(self.vehicle.heartbeat().map(|h| h.armed())),
            Input::Attitude(a) => self.nav.on_attitude(t_us, a),
            Input::Imu(s) => {
                self.plausibility.on_imu(t_us, s);
                if let Some(m) = self.model_fit.as_mut().and_then(|f| f.on_imu(s)) {
                    self.say(Severity::Warning, m.short());
                    out.push(Output::Event(Event::ModelMisfit { misfit: m }));
                }
                if let Some(Err(e)) = self.nav.on_imu(t_us, s) {
                    out.push(Output::Event(Event::WindowDropped {
                        error: e.to_string(),
                    }));
                }
                if let Some(o) = self.nav.take_ood_report() {
                    self.say(
                        Severity::Warning,
                        format!("QPN: IMU off training: {}", o.short()),
                    );
                    out.push(Output::Event(Event::InputsOutOfRange { excess: o }));
                }
            }
            Input::Timesync(ts) if ts.tc1_ns == 0 => {
                out.push(Output::Timesync(Timesync {
                    tc1_ns: t_us as i64 * 1000,
                    ts1_ns: ts.ts1_ns,
                }));
            }
            Input::Command(c) => transitions.extend(self.on_command(t_us, c, out)),
            Input::Param(p) => transitions.extend(self.on_param(t_us, p, out)),
            _ => {}
        }
        // the EKF's flags are about GNSS only while it navigates on GNSS, has settled there
        // after a switch back (until then its glitch flag is about our switch), and flies: on
        // the ground after landing ArduCopter SITL switched lanes, reset yaw and flagged "GPS
        // glitch" every few seconds, and dead reckoning there fed the loop (measured; still
        // armed on the ground after LAND, so "armed" alone was not enough: `Navigator::airborne`
        // also knows the ground the vehicle stood on while disarmed, with a hysteresis)
        let flying = self.vehicle.heartbeat().is_none_or(|h| h.armed()) && self.nav.airborne();
        let settled = self
            .back_on_gps_us
            .is_none_or(|t0| t_us.saturating_sub(t0) >= EKF_SETTLE_US);
        let ekf_on_gnss = self.nav.mode() == NavMode::Tracking
            && matches!(
                self.switcher.state(),
                SwitchState::Idle | SwitchState::Confirmed(SourceSet::Gps)
            )
            && flying
            && settled;
        self.gnss.set_ekf_on_gnss(ekf_on_gnss);
        if let Input::Gnss(f) = input {
            // judged only on fixes the receiver itself calls good, in flight: while tracking
            // (a jump is a loss), and after a loss that was a jump (it ends when the fixes agree
            // again, or when our own estimate is no longer trusted). After a real outage the
            // returning fix is believed, however far dead reckoning drifted.
            let check = flying
                && settled
                && (self.nav.mode() == NavMode::Tracking
                    || (self.gnss.last_reason() == Some(gnss::LossReason::Jump)
                        && !self.untrusted));
            let jumped = check
                && self.gnss.judge(f).is_none()
                && self.nav.gnss_jumped(t_us, f, self.cfg.gnss.jump_gate_m);
            self.gnss.set_jumped(jumped);
        }
        transitions.extend(self.gnss.step(t_us, input));
        for tr in transitions {
            self.on_gnss_transition(t_us, tr, out);
        }
        self.step_blend(t_us, dt_s, out);

        let (mut cmds, mut sw_events) = (Vec::new(), Vec::new());
        self.switcher
            .step(t_us, input, self.last_vpe_pos, &mut cmds, &mut sw_events);
        out.extend(cmds.into_iter().map(Output::Command));
        for ev in sw_events {
            self.on_switch_event(t_us, ev, out);
        }
        if let Input::EkfStatus(s) = input {
            if s.flags & EkfStatus::ATTITUDE != 0 {
                self.ekf_alive = true;
            }
        }
        self.step_reselect(t_us, out);

        self.step_flight(t_us, input, out);

        self.check_trust(t_us, out);
        if self.vision.due(t_us, self.cfg.vision_period_us)
            && !(self.untrusted && self.cfg.stop_when_untrusted)
            && px4::vision_wanted(self.vehicle.autopilot(), self.nav.mode())
        {
            // never a non-finite estimate on the wire, whatever the inputs were
            let finite = |v: &types::VisionEstimate| {
                (v.pos_ned_m.iter().chain(&v.rpy_rad).chain(&v.covariance)).all(|x| x.is_finite())
            };
            if let Some(v) = self.nav.vision_estimate(t_us).filter(finite) {
                self.last_vpe_pos = Some(v.pos_ned_m.map(|x| x as f64));
                out.push(Output::Vision(v));
            }
        }
        if self.telemetry.due(t_us, self.cfg.telemetry_period_us) && self.vehicle.connected() {
            self.push_telemetry(t_us, out);
        }
        if self.heartbeat.due(t_us, self.cfg.heartbeat_period_us) {
            out.push(Output::Heartbeat(self.state));
        }
        let text_due = self
            .last_text_us
            .is_none_or(|l| t_us.saturating_sub(l) >= self.cfg.statustext_interval_us);
        if text_due {
            if let Some((severity, text)) = self.texts.pop_front() {
                self.last_text_us = Some(t_us);
                out.push(Output::StatusText { severity, text });
            }
        }
    }

    fn step_vehicle(&mut self, t_us: u64, input: &Input, out: &mut Vec<Output>) {
        for ev in self.vehicle.step(t_us, input) {
            out.push(Output::Event(ev.into()));
            match ev {
                VehicleEvent::Connected(ap) => {
                    if self.state == DaemonState::Uninit {
                        self.state = DaemonState::Standby;
                    }
                    self.rates.start(ap);
                }
                VehicleEvent::Rebooted => {
                    self.nav.on_reboot();
                    self.switcher.reset();
                    self.ekf_alive = false;
                    self.say(Severity::Warning, "QPN: autopilot rebooted".into());
                    if let Some(ap) = self.vehicle.autopilot() {
                        self.rates.start(ap);
                        // a rebooted EKF starts on set 1: select ExtNav again if we are DR,
                        // as soon as the new EKF runs (a 42007 before that is ACKed and lost)
                        if ap == AutopilotKind::ArduPilot && self.nav.mode() != NavMode::Tracking {
                            self.reselect = Some((t_us, SourceSet::ExtNav));
                        }
                    }
                }
                VehicleEvent::Lost => {}
                _ => {}
            }
        }
        if let Input::Link(LinkEvent::Up) = input {
            if let Some(ap) = self.vehicle.autopilot() {
                self.rates.start(ap);
            }
        }
        let (mut cmds, mut rate_events) = (Vec::new(), Vec::new());
        self.rates.step(t_us, input, &mut cmds, &mut rate_events);
        out.extend(cmds.into_iter().map(Output::Command));
        for ev in rate_events {
            out.push(Output::Event(Event::from(&ev)));
            if let RateEvent::NoImu = ev {
                self.say(Severity::Critical, "QPN: autopilot sends no IMU".into());
            }
        }
    }

    /// True while dead reckoning is judged untrusted (VPE withheld by default).
    pub fn untrusted(&self) -> bool {
        self.untrusted
    }

    /// What the vehicle tracker knows.
    pub fn vehicle(&self) -> &VehicleTracker {
        &self.vehicle
    }

    /// Stream requests and achieved rates.
    pub fn rates(&self) -> &RateRequester {
        &self.rates
    }

    /// The GNSS monitor.
    pub fn gnss(&self) -> &GnssMonitor {
        &self.gnss
    }

    /// The trajectory runner.
    pub fn flight(&self) -> &FlightRunner {
        &self.flight
    }

    /// The navigator.
    pub fn nav(&self) -> &Navigator {
        &self.nav
    }

    /// Our state as announced in HEARTBEAT.
    pub fn state(&self) -> DaemonState {
        self.state
    }
}
