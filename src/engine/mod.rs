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
pub mod dr;
pub mod dr_filter;
pub mod drag;
pub mod event;
pub mod flight;
pub mod gnss;
pub mod nav;
pub mod params;
pub mod plausibility;
pub mod px4;
pub mod rates;
pub mod regressor;
pub mod switching;
pub mod time;
pub mod trajectory;
pub mod types;
pub mod vehicle;
pub mod window;

use event::{CommandRefusal, Event, UntrustReason};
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
}

/// After the switch back to GPS the EKF's flags and the GNSS jump check wait this long, µs: the
/// EKF's "GPS glitch" then is about the step our switch made, and its frame is still moving.
const EKF_SETTLE_US: u64 = 10_000_000;

/// A failed switch is tried again this long after (while it still makes sense), µs.
const RESELECT_RETRY_US: u64 = 5_000_000;

impl Engine {
    /// A new engine; without a regressor it tracks and reports but cannot dead-reckon.
    pub fn new(cfg: EngineConfig, regressor: Option<Box<dyn Regressor>>) -> Self {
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
        }
    }

    fn say(&mut self, severity: Severity, text: String) {
        if self.texts.len() >= 8 {
            self.texts.pop_front(); // keep the newest when flooded
        }
        self.texts.push_back((severity, text));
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
            Input::LocalPosition(p) => self.nav.on_local_position(t_us, p),
            Input::Attitude(a) => self.nav.on_attitude(t_us, a),
            Input::Imu(s) => {
                self.plausibility.on_imu(t_us, s);
                if let Some(Err(e)) = self.nav.on_imu(t_us, s) {
                    out.push(Output::Event(Event::WindowDropped {
                        error: e.to_string(),
                    }));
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
        // glitch" every few seconds, and dead reckoning there fed the loop (measured)
        let armed = self.vehicle.heartbeat().is_none_or(|h| h.armed());
        let settled = self
            .back_on_gps_us
            .is_none_or(|t0| t_us.saturating_sub(t0) >= EKF_SETTLE_US);
        let ekf_on_gnss = self.nav.mode() == NavMode::Tracking
            && matches!(
                self.switcher.state(),
                SwitchState::Idle | SwitchState::Confirmed(SourceSet::Gps)
            )
            && armed
            && settled;
        self.gnss.set_ekf_on_gnss(ekf_on_gnss);
        if let Input::Gnss(f) = input {
            // judged only on fixes the receiver itself calls good, in flight: while tracking
            // (a jump is a loss), and after a loss that was a jump (it ends when the fixes agree
            // again, or when our own estimate is no longer trusted). After a real outage the
            // returning fix is believed, however far dead reckoning drifted.
            let check = armed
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

    fn step_denial(&mut self, t_us: u64, first_us: u64) -> Vec<GnssTransition> {
        let mut tr = Vec::new();
        if self.first_t_us.is_none() {
            return tr;
        }
        if let Some(d) = self.cfg.deny {
            let rel = t_us - first_us;
            if !self.deny_started && rel >= d.from_us {
                self.deny_started = true;
                tr.extend(self.gnss.set_denied(t_us, true));
            }
            if let Some(u) = d.until_us {
                if self.deny_started && !self.deny_lifted && rel >= u {
                    self.deny_lifted = true;
                    tr.extend(self.gnss.set_denied(t_us, false));
                }
            }
        }
        tr
    }

    fn on_command(
        &mut self,
        t_us: u64,
        c: &CommandIn,
        out: &mut Vec<Output>,
    ) -> Vec<GnssTransition> {
        let mut tr = Vec::new();
        if let Err(reason) = self.cfg.commands.check(c) {
            out.push(Output::Event(Event::CommandRefused {
                command: c.command,
                from_system: c.from_system,
                from_component: c.from_component,
                reason,
            }));
            let why = match reason {
                CommandRefusal::UnknownSender => "unknown sender",
                CommandRefusal::Unsigned => "unsigned",
            };
            self.say(
                Severity::Warning,
                format!(
                    "QPN: cmd {} from {}/{} refused: {why}",
                    c.command, c.from_system, c.from_component
                ),
            );
            out.push(Output::Ack {
                to_system: c.from_system,
                to_component: c.from_component,
                command: c.command,
                result: 2, // MAV_RESULT_DENIED
            });
            return tr;
        }
        let result = match c.command {
            CMD_DENY_GNSS => {
                tr.extend(self.deny_gnss(t_us, c.params[0] >= 0.5));
                0
            }
            CMD_APPROVE_SWITCH_BACK if self.awaiting_approval => {
                self.awaiting_approval = false;
                self.begin_switch_back(t_us, c.params[0] < 0.5, out);
                0
            }
            CMD_APPROVE_SWITCH_BACK => 1, // temporarily rejected: nothing to approve
            CMD_TRAJECTORY => {
                let ctx = self.flight_context(t_us);
                let mut fo = Vec::new();
                if c.params[0] >= 0.5 {
                    self.flight.command_start(&ctx, &mut fo);
                } else {
                    self.flight.command_stop(&ctx, &mut fo);
                }
                let refused = fo.iter().any(|o| matches!(o, FlightOutput::Refused(_)));
                self.flight_outputs(fo, out);
                if refused {
                    4 // failed: the reason went out as STATUSTEXT
                } else {
                    0
                }
            }
            _ => 3, // unsupported
        };
        out.push(Output::Ack {
            to_system: c.from_system,
            to_component: c.from_component,
            command: c.command,
            result,
        });
        tr
    }

    /// Deny GNSS to the daemon (or lift the denial) on the ground station's word.
    fn deny_gnss(&mut self, t_us: u64, deny: bool) -> Option<GnssTransition> {
        self.say(
            Severity::Notice,
            if deny {
                "QPN: GNSS denied by GCS"
            } else {
                "QPN: GNSS denial lifted"
            }
            .into(),
        );
        self.gnss.set_denied(t_us, deny)
    }

    fn on_gnss_transition(&mut self, t_us: u64, tr: GnssTransition, out: &mut Vec<Output>) {
        out.push(Output::Event(Event::from(&tr)));
        match tr.to {
            GnssState::Lost => {
                let why = tr.reason.map(|r| format!("{r:?}")).unwrap_or_default();
                match self.nav.mode() {
                    NavMode::Tracking => {
                        let last_good = self.gnss.last_good_fix().copied();
                        if self.nav.start_dead_reckoning(t_us, last_good) {
                            self.dr_started_us = Some(t_us);
                            self.state = DaemonState::Active;
                            self.say(Severity::Warning, format!("QPN: GNSS lost ({why}), DR on"));
                            if self.vehicle.autopilot() == Some(AutopilotKind::ArduPilot) {
                                self.request_source(t_us, SourceSet::ExtNav, out);
                            }
                        } else {
                            self.state = DaemonState::Critical;
                            let what = if self.nav.has_model() {
                                "no EKF pos"
                            } else {
                                "no model"
                            };
                            self.say(Severity::Critical, format!("QPN: GNSS lost, {what}: no DR"));
                        }
                    }
                    NavMode::Blending => {
                        self.nav.resume_dead_reckoning();
                        self.awaiting_approval = false;
                        self.say(Severity::Warning, format!("QPN: GNSS lost again ({why})"));
                    }
                    NavMode::DeadReckoning => {}
                }
            }
            GnssState::Recovering => {
                self.say(Severity::Notice, "QPN: GNSS back, checking".into());
            }
            GnssState::Healthy if self.nav.mode() == NavMode::DeadReckoning => {
                match self.cfg.recovery {
                    RecoveryPolicy::Hold => {
                        self.awaiting_approval = true;
                        let ofs = self
                            .gnss
                            .last_good_fix()
                            .and_then(|f| self.nav.gnss_offset(t_us, &f.1))
                            .map(|o| o[0].hypot(o[1]));
                        self.say(
                            Severity::Warning,
                            format!("QPN: GNSS ok, ofs {}, hold: cmd 31012", fmt_m(ofs)),
                        );
                    }
                    // nothing sound to blend from once untrusted: switch at once
                    RecoveryPolicy::Blend => self.begin_switch_back(t_us, self.untrusted, out),
                    RecoveryPolicy::Immediate => self.begin_switch_back(t_us, true, out),
                }
            }
            GnssState::Healthy => {
                if self.state == DaemonState::Critical && self.nav.mode() == NavMode::Tracking {
                    self.state = DaemonState::Standby;
                }
                if tr.from == GnssState::Waiting
                    && self.vehicle.autopilot() == Some(AutopilotKind::ArduPilot)
                {
                    // After a daemon restart (e.g. mid-trial) the EKF may still be on set 2,
                    // fed by nothing sound: with GNSS good, make sure it is on GPS.
                    self.request_source(t_us, SourceSet::Gps, out);
                }
                if tr.from != GnssState::Waiting && tr.from != GnssState::Degraded {
                    self.say(Severity::Info, "QPN: GNSS healthy".into());
                }
            }
            _ => {}
        }
    }

    fn begin_switch_back(&mut self, t_us: u64, immediate: bool, out: &mut Vec<Output>) {
        let Some(fix) = self.gnss.last_good_fix().map(|f| f.1) else {
            return;
        };
        let ofs = self.nav.start_recovery(t_us, &fix, immediate);
        self.say(
            Severity::Warning,
            format!(
                "QPN: GNSS back, ofs {} {}",
                fmt_m(ofs),
                if immediate || self.nav.mode() == NavMode::Tracking {
                    "switch"
                } else {
                    "blend"
                }
            ),
        );
        if self.nav.mode() == NavMode::Tracking {
            self.end_dead_reckoning(t_us, out);
        }
    }

    fn step_blend(&mut self, t_us: u64, dt_s: f64, out: &mut Vec<Output>) {
        if self.nav.mode() != NavMode::Blending {
            return;
        }
        let live = self
            .gnss
            .last_good_fix()
            .and_then(|f| self.nav.gnss_offset(t_us, &f.1));
        if self.nav.advance_blend(dt_s, live) {
            self.nav.finish_recovery();
            self.end_dead_reckoning(t_us, out);
        }
    }

    /// Do no harm: once dead reckoning cannot be trusted (σ over the limit, or the network
    /// disagreeing with the IMU window after window), say so and — by default — stop the VPE,
    /// so the autopilot's own failsafe acts as it would without the daemon.
    fn check_trust(&mut self, t_us: u64, out: &mut Vec<Output>) {
        if self.nav.mode() == NavMode::Tracking {
            self.untrusted = false;
            self.sigma_over_since_us = None;
            return;
        }
        if self.untrusted {
            return;
        }
        let sigma = self.nav.sigma_h_m(t_us);
        let run = self.nav.stats().disagreement_run;
        // σ must stay over the limit for a second: one window's widening is no verdict
        let since = if sigma > self.cfg.untrusted_sigma_m {
            *self.sigma_over_since_us.get_or_insert(t_us)
        } else {
            self.sigma_over_since_us = None;
            u64::MAX
        };
        let speed = self
            .nav
            .filter()
            .velocity_ne_mps()
            .map(|v| v[0].hypot(v[1]));
        self.plausibility.on_speed(t_us, speed);
        let implausible = self.plausibility.verdict(t_us);
        let (reason, why) = if t_us.saturating_sub(since) >= 1_000_000 && since != u64::MAX {
            (UntrustReason::SigmaOverLimit, format!("sigma {sigma:.0}m"))
        } else if run >= self.cfg.untrusted_windows {
            (UntrustReason::ModelVsImu, "model vs IMU".to_string())
        } else if let Some(Implausible::ImuClipping { share }) = implausible {
            (
                UntrustReason::ImuClipping,
                format!("IMU clipping {:.0}%", share * 100.0),
            )
        } else if let Some(Implausible::Speed { speed_mps }) = implausible {
            (
                UntrustReason::ImplausibleSpeed,
                format!("speed {speed_mps:.0}m/s"),
            )
        } else {
            return;
        };
        self.untrusted = true;
        self.state = DaemonState::Critical;
        out.push(Output::Event(Event::DeadReckoningUntrusted {
            reason,
            sigma_h_m: sigma,
            disagreeing_windows: run,
        }));
        let action = if self.cfg.stop_when_untrusted {
            "VPE stopped"
        } else {
            "VPE kept"
        };
        self.say(
            Severity::Critical,
            format!("QPN: DR untrusted ({why}), {action}"),
        );
    }

    /// True while dead reckoning is judged untrusted (VPE withheld by default).
    pub fn untrusted(&self) -> bool {
        self.untrusted
    }

    fn end_dead_reckoning(&mut self, t_us: u64, out: &mut Vec<Output>) {
        self.dr_started_us = None;
        self.reselect = None;
        self.extnav_failure_said = false;
        self.back_on_gps_us = Some(t_us);
        self.state = DaemonState::Standby;
        if self.vehicle.autopilot() == Some(AutopilotKind::ArduPilot) {
            self.request_source(t_us, SourceSet::Gps, out);
        }
    }

    fn request_source(&mut self, t_us: u64, set: SourceSet, out: &mut Vec<Output>) {
        if let Some((cmd, ev)) = self.switcher.request(t_us, set) {
            out.push(Output::Command(cmd));
            out.push(Output::Event(ev.into()));
        }
    }

    /// On ArduPilot, put the EKF on the source set it should be on when that is due: ExtNav
    /// while dead reckoning (after a reboot, once the new EKF runs; after a failed switch),
    /// GPS while tracking (after a failed switch back), every few seconds until confirmed.
    fn step_reselect(&mut self, t_us: u64, out: &mut Vec<Output>) {
        let Some((at, set)) = self.reselect else {
            return;
        };
        let wanted = match set {
            SourceSet::ExtNav => self.nav.mode() != NavMode::Tracking,
            SourceSet::Gps => self.nav.mode() == NavMode::Tracking,
        };
        if !wanted || self.vehicle.autopilot() != Some(AutopilotKind::ArduPilot) {
            self.reselect = None;
            return;
        }
        let idle = matches!(
            self.switcher.state(),
            SwitchState::Idle | SwitchState::Failed(_) | SwitchState::Confirmed(_)
        ) && self.switcher.state() != SwitchState::Confirmed(set);
        if t_us >= at && self.ekf_alive && idle {
            self.reselect = None;
            self.request_source(t_us, set, out);
        }
    }

    fn on_switch_event(&mut self, t_us: u64, ev: SwitchEvent, out: &mut Vec<Output>) {
        out.push(Output::Event(ev.into()));
        match ev {
            SwitchEvent::Confirmed(SourceSet::ExtNav) => {
                self.extnav_failure_said = false;
                self.say(Severity::Info, "QPN: EKF on ExtNav (set 2)".into())
            }
            SwitchEvent::Confirmed(SourceSet::Gps) => {
                self.gps_failure_said = false;
                self.say(Severity::Info, "QPN: EKF on GPS (set 1)".into())
            }
            SwitchEvent::Refused(s, r) => self.say(
                Severity::Critical,
                format!("QPN: set {} refused ({r})", s as u8),
            ),
            SwitchEvent::Failed(SourceSet::ExtNav) => {
                if self.nav.mode() != NavMode::Tracking {
                    self.reselect = Some((t_us + RESELECT_RETRY_US, SourceSet::ExtNav));
                }
                if !self.extnav_failure_said {
                    self.extnav_failure_said = true;
                    self.say(
                        Severity::Critical,
                        "QPN: EKF not on set 2: check VISO/EK3_SRC2".into(),
                    );
                }
            }
            SwitchEvent::Failed(SourceSet::Gps) => {
                if self.nav.mode() == NavMode::Tracking {
                    self.reselect = Some((t_us + RESELECT_RETRY_US, SourceSet::Gps));
                }
                if !self.gps_failure_said {
                    self.gps_failure_said = true;
                    self.say(
                        Severity::Critical,
                        "QPN: EKF not on set 1 (GPS) yet: retrying".into(),
                    );
                }
            }
            SwitchEvent::Sent(..) => {}
        }
    }

    fn flight_context(&self, t_us: u64) -> FlightContext {
        let dr_ok = self.nav.mode() != NavMode::Tracking;
        FlightContext {
            t_us,
            heartbeat: if self.vehicle.connected() {
                self.vehicle.heartbeat().copied()
            } else {
                None
            },
            autopilot: self.vehicle.autopilot(),
            position: self.nav.ekf_position(),
            yaw_rad: self.nav.yaw_rad(),
            estimate_ok: self.gnss.usable() || dr_ok,
            dead_reckoning: dr_ok,
            sigma_h_m: self.nav.sigma_h_m(t_us),
            time_scale: 1.0 / self.nav.sensor_clock_rate(),
        }
    }

    fn step_flight(&mut self, t_us: u64, input: &Input, out: &mut Vec<Output>) {
        if *self.flight.state() == flight::FlightState::Idle {
            // an idle runner neither aborts nor steps: skip building its context (σ and the
            // residual RMS) on every input
            return;
        }
        let ctx = self.flight_context(t_us);
        let mut fo = Vec::new();
        match input {
            Input::RcOverride => self.flight.abort(&ctx, StopReason::RcOverride, &mut fo),
            Input::Link(LinkEvent::Down) => self.flight.abort(&ctx, StopReason::LinkLost, &mut fo),
            _ => {}
        }
        self.flight.step(&ctx, &mut fo);
        self.flight_outputs(fo, out);
    }

    fn flight_outputs(&mut self, fo: Vec<FlightOutput>, out: &mut Vec<Output>) {
        for o in fo {
            match o {
                FlightOutput::Setpoint(s) => out.push(Output::Setpoint(s)),
                FlightOutput::Started(d) => {
                    out.push(Output::Event(Event::TrajectoryStarted { duration_s: d }));
                    self.say(
                        Severity::Notice,
                        if d > 0.0 {
                            format!("QPN: trajectory start, {d:.0}s")
                        } else {
                            "QPN: trajectory primed, set OFFBOARD".into()
                        },
                    );
                }
                FlightOutput::Refused(r) => {
                    out.push(Output::Event(Event::TrajectoryRefused {
                        reason: r.to_string(),
                    }));
                    self.say(Severity::Warning, format!("QPN: traj refused: {r}"));
                }
                FlightOutput::Stopped(r) => {
                    out.push(Output::Event(Event::TrajectoryStopped { reason: r }));
                    let sev = if r == StopReason::Finished {
                        Severity::Notice
                    } else {
                        Severity::Warning
                    };
                    self.say(sev, format!("QPN: traj stop: {r:?}"));
                }
            }
        }
    }

    fn push_telemetry(&mut self, t_us: u64, out: &mut Vec<Output>) {
        let st = self.status();
        out.push(Output::NamedValue {
            name: "QPN_DRT".into(),
            value: st.dr_time_s as f32,
        });
        out.push(Output::NamedValue {
            name: "QPN_SIG".into(),
            value: st.sigma_h_m as f32,
        });
        if let Some(r) = st.residual_rms_m {
            out.push(Output::NamedValue {
                name: "QPN_RES".into(),
                value: r as f32,
            });
        }
        let [bn, be] = self.nav.velocity_bias_mps();
        if self.nav.has_model() {
            out.push(Output::NamedValue {
                name: "QPN_BIAS".into(),
                value: bn.hypot(be) as f32,
            });
        }
        if self.nav.mode() == NavMode::Blending {
            out.push(Output::NamedValue {
                name: "QPN_OFS".into(),
                value: self.nav.blend_offset_m() as f32,
            });
        }
        let _ = t_us;
    }

    /// A snapshot for logs and summaries.
    pub fn status(&self) -> EngineStatus {
        let stats = self.nav.stats();
        EngineStatus {
            state: self.state,
            gnss: self.gnss.state(),
            nav: self.nav.mode(),
            dr_time_s: self
                .dr_started_us
                .map(|s| self.last_t_us.saturating_sub(s) as f64 * 1e-6)
                .unwrap_or(0.0),
            sigma_h_m: self.nav.sigma_h_m(self.last_t_us),
            residual_rms_m: self.nav.residual_rms_m(),
            windows: stats.windows,
            failed_windows: stats.failed_windows,
        }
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

fn fmt_m(v: Option<f64>) -> String {
    v.map(|m| format!("{m:.1}m")).unwrap_or_else(|| "?".into())
}
