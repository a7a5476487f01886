//! Flies the periodic trajectory: start conditions, the setpoint stream, and fast aborts.
//!
//! It starts only when enabled in config **and** commanded (CLI `--fly` or MAVLink command
//! 31011 from the ground station) **and** the vehicle is armed **and** in GUIDED (ArduCopter
//! custom mode 4) / OFFBOARD (PX4). On PX4 the stream must exist before OFFBOARD is entered,
//! so a start command while not in OFFBOARD primes the stream with hold setpoints for up to
//! `prime_timeout_us` and begins when the pilot selects OFFBOARD. It stops, on the same engine
//! step that shows the cause, on: a mode change, disarm, RC override, vehicle heartbeat or link
//! loss, the position estimate failing (stale EKF position, or GNSS lost without dead
//! reckoning, or σ over the limit), or the vehicle about to leave the envelope (EKF position,
//! or position half a second ahead at its velocity, within `margin_m` of the box). The stop
//! sends one hold setpoint at the current position (or nothing, `abort = stop`, so the
//! autopilot's own setpoint timeout holds) and stops streaming.

use crate::trajectory::{Envelope, Trajectory, TrajectoryParams};
use crate::types::{AutopilotKind, Setpoint, VehicleHeartbeat};

/// ArduCopter GUIDED custom mode.
pub const ARDUCOPTER_GUIDED: u32 = 4;
/// PX4 main mode OFFBOARD (custom_mode bits 16..24).
pub const PX4_MAIN_MODE_OFFBOARD: u32 = 6;

/// What to do on an abort.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AbortAction {
    /// Send a hold setpoint at the current position, then stop streaming.
    Hold,
    /// Just stop streaming (the autopilot's own timeout holds).
    Stop,
}

/// Flight settings (from `[trajectory]`).
#[derive(Debug, Clone, PartialEq)]
pub struct FlightConfig {
    /// The generator may fly at all.
    pub enabled: bool,
    /// What to fly.
    pub params: TrajectoryParams,
    /// Keep heading from the vehicle's yaw at start instead of `params.heading_rad`.
    pub heading_from_vehicle: bool,
    /// The envelope.
    pub envelope: Envelope,
    /// Setpoint stream rate, Hz (10–50).
    pub setpoint_period_us: u64,
    /// On abort.
    pub abort: AbortAction,
    /// Abort when the estimate's horizontal σ exceeds this, m.
    pub max_sigma_m: f64,
    /// Abort when the EKF position is older than this, µs.
    pub max_position_age_us: u64,
    /// Abort when within this distance of the envelope's edge, m.
    pub margin_m: f64,
    /// PX4: wait this long for OFFBOARD after a start command, µs.
    pub prime_timeout_us: u64,
    /// May start while the estimate is dead reckoning (GNSS lost or denied). Off by default:
    /// a trial starts on GNSS and then loses it.
    pub allow_in_dead_reckoning: bool,
}

impl Default for FlightConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            params: TrajectoryParams::preset_outdoor_horizontal(),
            heading_from_vehicle: true,
            envelope: Envelope::default(),
            setpoint_period_us: 50_000,
            abort: AbortAction::Hold,
            max_sigma_m: 10.0,
            max_position_age_us: 500_000,
            margin_m: 1.0,
            prime_timeout_us: 10_000_000,
            allow_in_dead_reckoning: false,
        }
    }
}

/// Why the generator would not start.
#[derive(Debug, Clone, PartialEq)]
pub enum Refusal {
    /// `[trajectory] enabled = false`.
    Disabled,
    /// Not armed.
    NotArmed,
    /// Not in GUIDED (ArduPilot) / OFFBOARD (PX4).
    WrongMode(u32),
    /// No vehicle heartbeat.
    NoVehicle,
    /// No sound position estimate.
    NoPosition,
    /// A position, but GNSS is not (yet) trusted and the daemon is not dead reckoning, or σ
    /// is over the limit.
    EstimateNotReady,
    /// The estimate is dead reckoning and `[trajectory] allow_in_dead_reckoning` is off.
    DeadReckoning,
    /// Already flying.
    Busy,
    /// The plan leaves the envelope.
    Envelope(String),
}

impl std::fmt::Display for Refusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Refusal::Disabled => write!(f, "disabled in config"),
            Refusal::NotArmed => write!(f, "not armed"),
            Refusal::WrongMode(m) => write!(f, "mode {m} not GUIDED"),
            Refusal::NoVehicle => write!(f, "no vehicle"),
            Refusal::NoPosition => write!(f, "no position"),
            Refusal::EstimateNotReady => write!(f, "GNSS not healthy yet"),
            Refusal::DeadReckoning => write!(f, "dead reckoning (allow_in_dead_reckoning off)"),
            Refusal::Busy => write!(f, "already flying"),
            Refusal::Envelope(e) => write!(f, "plan {e}"),
        }
    }
}

/// Why a flight stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum StopReason {
    /// The trajectory is complete.
    Finished,
    /// The operator stopped it.
    Operator,
    /// Flight mode changed.
    ModeChanged,
    /// Disarmed.
    Disarmed,
    /// RC override seen.
    RcOverride,
    /// Vehicle heartbeat lost.
    VehicleLost,
    /// Link down.
    LinkLost,
    /// The position estimate failed.
    EstimateFailed,
    /// About to leave the envelope.
    Envelope,
    /// PX4 never entered OFFBOARD.
    NoOffboard,
}

/// The facts the runner needs each step, gathered by the engine.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlightContext {
    /// Engine time, µs.
    pub t_us: u64,
    /// The vehicle's last heartbeat, when connected.
    pub heartbeat: Option<VehicleHeartbeat>,
    /// Autopilot family.
    pub autopilot: Option<AutopilotKind>,
    /// EKF position and velocity and their engine time.
    pub position: Option<(u64, [f64; 3], [f64; 3])>,
    /// The vehicle's yaw, rad.
    pub yaw_rad: Option<f64>,
    /// The navigation solution is usable (GNSS good, or dead reckoning).
    pub estimate_ok: bool,
    /// The navigation solution is dead reckoning (or blending back), not GNSS.
    pub dead_reckoning: bool,
    /// Horizontal σ of the navigation solution, m.
    pub sigma_h_m: f64,
    /// The autopilot's seconds per engine second (1 on a vehicle; N for a SITL at speed-up
    /// N): the plan is a physical path, so it advances on the vehicle's clock.
    pub time_scale: f64,
}

/// Where the runner stands.
#[derive(Debug, Clone, PartialEq)]
pub enum FlightState {
    /// Not flying.
    Idle,
    /// Commanded from the CLI; waiting for armed + GUIDED.
    Commanded,
    /// PX4: streaming hold setpoints, waiting for OFFBOARD.
    Priming {
        /// Since, µs.
        since_us: u64,
        /// Hold position, m NED.
        hold_ned_m: [f64; 3],
        /// Yaw, rad.
        yaw_rad: f64,
    },
    /// Flying.
    Running {
        /// Start time, µs.
        start_us: u64,
        /// The mode it started in.
        mode: u32,
        /// The plan.
        trajectory: Box<Trajectory>,
    },
}

/// What the runner asks the engine to do.
#[derive(Debug, Clone, PartialEq)]
pub enum FlightOutput {
    /// Send this setpoint.
    Setpoint(Setpoint),
    /// Started (duration, s).
    Started(f64),
    /// Refused.
    Refused(Refusal),
    /// Stopped.
    Stopped(StopReason),
}

/// The runner.
#[derive(Debug, Clone)]
pub struct FlightRunner {
    cfg: FlightConfig,
    state: FlightState,
    next_setpoint_us: u64,
}

fn in_flight_mode(hb: &VehicleHeartbeat, ap: Option<AutopilotKind>) -> bool {
    match ap {
        Some(AutopilotKind::Px4) => (hb.custom_mode >> 16) & 0xFF == PX4_MAIN_MODE_OFFBOARD,
        _ => hb.custom_mode == ARDUCOPTER_GUIDED,
    }
}

fn hold(pos: [f64; 3], yaw_rad: f64) -> Setpoint {
    Setpoint {
        // position + yaw only: ignore velocity (8|16|32), accel (64|128|256), yaw rate (2048)
        type_mask: 8 | 16 | 32 | 64 | 128 | 256 | 2048,
        pos_ned_m: pos.map(|v| v as f32),
        vel_ned_mps: [0.0; 3],
        acc_ned_mps2: [0.0; 3],
        yaw_rad: yaw_rad as f32,
        yaw_rate_rps: 0.0,
    }
}

impl FlightRunner {
    /// An idle runner.
    pub fn new(cfg: FlightConfig) -> Self {
        Self {
            cfg,
            state: FlightState::Idle,
            next_setpoint_us: 0,
        }
    }

    /// What it flies and within which limits.
    pub fn config(&self) -> &FlightConfig {
        &self.cfg
    }

    /// Change what it flies next (a ground station's PARAM_SET; the caller checks it is idle).
    pub fn set_config(&mut self, cfg: FlightConfig) {
        self.cfg = cfg;
    }

    /// Current state.
    pub fn state(&self) -> &FlightState {
        &self.state
    }

    /// True while setpoints are streamed.
    pub fn streaming(&self) -> bool {
        matches!(
            self.state,
            FlightState::Running { .. } | FlightState::Priming { .. }
        )
    }

    /// The VPE's known error changed by `d_ne_m` (north, east), m, while the autopilot flies
    /// on it (the blend back to GNSS removes it): the plan, or the hold point, moves with it,
    /// so the vehicle keeps its place and pattern instead of flying the correction at the
    /// blend's speed on top of the plan's.
    pub fn shift_plan_ne(&mut self, d_ne_m: [f64; 2]) {
        if !d_ne_m.iter().all(|v| v.is_finite()) {
            return;
        }
        match &mut self.state {
            FlightState::Running { trajectory, .. } => trajectory.shift_ne(d_ne_m),
            FlightState::Priming { hold_ned_m, .. } => {
                hold_ned_m[0] += d_ne_m[0];
                hold_ned_m[1] += d_ne_m[1];
            }
            FlightState::Idle | FlightState::Commanded => {}
        }
    }

    /// The CLI's `--fly`: start as soon as the conditions hold.
    pub fn command_from_cli(&mut self) {
        if self.cfg.enabled && self.state == FlightState::Idle {
            self.state = FlightState::Commanded;
        }
    }

    /// A start command (ground station): start now or refuse.
    pub fn command_start(&mut self, ctx: &FlightContext, out: &mut Vec<FlightOutput>) {
        match self.try_start(ctx, true) {
            Ok(o) => out.push(o),
            Err(r) => out.push(FlightOutput::Refused(r)),
        }
    }

    /// A stop command.
    pub fn command_stop(&mut self, ctx: &FlightContext, out: &mut Vec<FlightOutput>) {
        if self.state == FlightState::Commanded {
            self.state = FlightState::Idle;
        }
        if self.streaming() {
            self.stop(ctx, StopReason::Operator, out);
        }
    }

    fn try_start(
        &mut self,
        ctx: &FlightContext,
        allow_prime: bool,
    ) -> Result<FlightOutput, Refusal> {
        if !self.cfg.enabled {
            return Err(Refusal::Disabled);
        }
        if matches!(self.state, FlightState::Running { .. }) {
            return Err(Refusal::Busy);
        }
        let hb = ctx.heartbeat.as_ref().ok_or(Refusal::NoVehicle)?;
        if !hb.armed() {
            return Err(Refusal::NotArmed);
        }
        let (pos_t, pos, _) = ctx.position.ok_or(Refusal::NoPosition)?;
        if ctx.t_us.saturating_sub(pos_t) > self.cfg.max_position_age_us {
            return Err(Refusal::NoPosition);
        }
        if !ctx.estimate_ok || ctx.sigma_h_m > self.cfg.max_sigma_m {
            return Err(Refusal::EstimateNotReady);
        }
        if ctx.dead_reckoning && !self.cfg.allow_in_dead_reckoning {
            return Err(Refusal::DeadReckoning);
        }
        let yaw = if self.cfg.heading_from_vehicle {
            ctx.yaw_rad.unwrap_or(self.cfg.params.heading_rad)
        } else {
            self.cfg.params.heading_rad
        };
        if !in_flight_mode(hb, ctx.autopilot) {
            if allow_prime && ctx.autopilot == Some(AutopilotKind::Px4) {
                self.state = FlightState::Priming {
                    since_us: ctx.t_us,
                    hold_ned_m: pos,
                    yaw_rad: yaw,
                };
                self.next_setpoint_us = ctx.t_us;
                return Ok(FlightOutput::Started(0.0));
            }
            return Err(Refusal::WrongMode(hb.custom_mode));
        }
        let params = TrajectoryParams {
            heading_rad: yaw,
            ..self.cfg.params
        };
        let traj = Trajectory::plan(params, self.cfg.envelope, pos)
            .map_err(|e| Refusal::Envelope(e.to_string()))?;
        let dur = traj.duration_s();
        self.state = FlightState::Running {
            start_us: ctx.t_us,
            mode: hb.custom_mode,
            trajectory: Box::new(traj),
        };
        self.next_setpoint_us = ctx.t_us;
        Ok(FlightOutput::Started(dur))
    }

    fn stop(&mut self, ctx: &FlightContext, reason: StopReason, out: &mut Vec<FlightOutput>) {
        if self.cfg.abort == AbortAction::Hold && reason != StopReason::LinkLost {
            if let Some((_, pos, _)) = ctx.position {
                out.push(FlightOutput::Setpoint(hold(
                    pos,
                    ctx.yaw_rad.unwrap_or(0.0),
                )));
            }
        }
        self.state = FlightState::Idle;
        out.push(FlightOutput::Stopped(reason));
    }

    /// An event that stops a flight at once (the engine calls this on the step it happens).
    pub fn abort(&mut self, ctx: &FlightContext, reason: StopReason, out: &mut Vec<FlightOutput>) {
        if self.streaming() {
            self.stop(ctx, reason, out);
        } else if self.state == FlightState::Commanded && reason == StopReason::Operator {
            self.state = FlightState::Idle;
        }
    }

    /// Advance: start a CLI-commanded flight when possible, check aborts, stream setpoints.
    pub fn step(&mut self, ctx: &FlightContext, out: &mut Vec<FlightOutput>) {
        if self.state == FlightState::Commanded {
            if let Ok(o) = self.try_start(ctx, false) {
                out.push(o);
            }
            return;
        }
        let t = ctx.t_us;
        match &self.state {
            FlightState::Idle | FlightState::Commanded => {}
            FlightState::Priming {
                since_us,
                hold_ned_m,
                yaw_rad,
            } => {
                let (since_us, hold_ned_m, yaw_rad) = (*since_us, *hold_ned_m, *yaw_rad);
                if let Some(hb) = ctx.heartbeat.as_ref() {
                    if !hb.armed() {
                        return self.stop(ctx, StopReason::Disarmed, out);
                    }
                    if in_flight_mode(hb, ctx.autopilot) {
                        self.state = FlightState::Idle;
                        match self.try_start(ctx, false) {
                            Ok(o) => out.push(o),
                            Err(r) => {
                                out.push(FlightOutput::Refused(r));
                                return;
                            }
                        }
                        return self.stream(ctx, out);
                    }
                } else {
                    return self.stop(ctx, StopReason::VehicleLost, out);
                }
                if t.saturating_sub(since_us) > self.cfg.prime_timeout_us {
                    return self.stop(ctx, StopReason::NoOffboard, out);
                }
                if t >= self.next_setpoint_us {
                    self.next_setpoint_us = t + self.cfg.setpoint_period_us;
                    out.push(FlightOutput::Setpoint(hold(hold_ned_m, yaw_rad)));
                }
            }
            FlightState::Running {
                mode, trajectory, ..
            } => {
                let Some(hb) = ctx.heartbeat.as_ref() else {
                    return self.stop(ctx, StopReason::VehicleLost, out);
                };
                if hb.custom_mode != *mode {
                    return self.stop(ctx, StopReason::ModeChanged, out);
                }
                if !hb.armed() {
                    return self.stop(ctx, StopReason::Disarmed, out);
                }
                let fresh = ctx
                    .position
                    .is_some_and(|(pt, _, _)| t.saturating_sub(pt) <= self.cfg.max_position_age_us);
                if !ctx.estimate_ok || !fresh || ctx.sigma_h_m > self.cfg.max_sigma_m {
                    return self.stop(ctx, StopReason::EstimateFailed, out);
                }
                if let Some((_, p, v)) = ctx.position {
                    let ahead = [0, 1, 2].map(|i| p[i] + 0.5 * v[i]);
                    let m = self.cfg.margin_m;
                    if !trajectory.inside(p, m.min(trajectory.envelope().half_box_m / 4.0))
                        || !trajectory.inside(ahead, 0.0)
                    {
                        return self.stop(ctx, StopReason::Envelope, out);
                    }
                }
                self.stream(ctx, out);
            }
        }
    }

    fn stream(&mut self, ctx: &FlightContext, out: &mut Vec<FlightOutput>) {
        let FlightState::Running {
            start_us,
            trajectory,
            ..
        } = &self.state
        else {
            return;
        };
        let t = ctx.t_us;
        let rel_s = t.saturating_sub(*start_us) as f64 * 1e-6 * ctx.time_scale;
        if rel_s > trajectory.duration_s() {
            let end = trajectory.at(trajectory.duration_s()).pos_ned_m;
            let yaw = trajectory.yaw_at(trajectory.duration_s());
            self.state = FlightState::Idle;
            out.push(FlightOutput::Setpoint(hold(end, yaw)));
            out.push(FlightOutput::Stopped(StopReason::Finished));
            return;
        }
        if t >= self.next_setpoint_us {
            self.next_setpoint_us = t + self.cfg.setpoint_period_us;
            out.push(FlightOutput::Setpoint(trajectory.setpoint_at(rel_s)));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hb(mode: u32, armed: bool) -> VehicleHeartbeat {
        VehicleHeartbeat {
            mav_type: 2,
            autopilot: AutopilotKind::ArduPilot,
            base_mode: if armed { 129 } else { 1 },
            custom_mode: mode,
            system_status: 4,
        }
    }

    fn ctx(t_us: u64, hb: Option<&VehicleHeartbeat>, pos: [f64; 3]) -> FlightContext {
        FlightContext {
            t_us,
            heartbeat: hb.copied(),
            autopilot: Some(AutopilotKind::ArduPilot),
            position: Some((t_us, pos, [0.0; 3])),
            yaw_rad: Some(0.3),
            estimate_ok: true,
            dead_reckoning: false,
            sigma_h_m: 0.5,
            time_scale: 1.0,
        }
    }

    fn enabled() -> FlightRunner {
        FlightRunner::new(FlightConfig {
            enabled: true,
            ..FlightConfig::default()
        })
    }

    #[test]
    fn a_shifted_plan_streams_shifted_setpoints_and_judges_the_envelope_there() {
        let g = hb(4, true);
        let run = |shift: Option<[f64; 2]>| {
            let mut r = enabled();
            let mut out = Vec::new();
            r.command_start(&ctx(0, Some(&g), [0.0, 0.0, -10.0]), &mut out);
            if let Some(d) = shift {
                r.shift_plan_ne(d);
                r.shift_plan_ne([f64::NAN, 1.0]); // ignored
            }
            out.clear();
            // the vehicle is where the shifted plan starts: still inside its envelope
            let at = shift.unwrap_or([0.0; 2]);
            for k in 0..50u64 {
                r.step(&ctx(k * 10_000, Some(&g), [at[0], at[1], -10.0]), &mut out);
            }
            let sps: Vec<[f64; 3]> = out
                .iter()
                .filter_map(|o| match o {
                    FlightOutput::Setpoint(s) => Some(s.pos_ned_m.map(f64::from)),
                    _ => None,
                })
                .collect();
            assert!(
                !out.iter().any(|o| matches!(o, FlightOutput::Stopped(_))),
                "{out:?}"
            );
            sps
        };
        let (plain, shifted) = (run(None), run(Some([3.0, -4.0])));
        assert_eq!(plain.len(), shifted.len());
        assert!(plain.len() > 5);
        for (a, b) in plain.iter().zip(&shifted) {
            assert!((b[0] - a[0] - 3.0).abs() < 1e-4 && (b[1] - a[1] + 4.0).abs() < 1e-4);
            assert!((b[2] - a[2]).abs() < 1e-6, "{a:?} {b:?}");
        }
    }

    #[test]
    fn refusals() {
        let mut r = FlightRunner::new(FlightConfig::default());
        let g = hb(4, true);
        let mut out = Vec::new();
        r.command_start(&ctx(0, Some(&g), [0.0; 3]), &mut out);
        assert_eq!(out, vec![FlightOutput::Refused(Refusal::Disabled)]);
        let mut r = enabled();
        for (h, want) in [
            (hb(4, false), Refusal::NotArmed),
            (hb(5, true), Refusal::WrongMode(5)),
        ] {
            out.clear();
            r.command_start(&ctx(0, Some(&h), [0.0; 3]), &mut out);
            assert_eq!(out, vec![FlightOutput::Refused(want)]);
        }
        out.clear();
        let mut c = ctx(0, Some(&g), [0.0; 3]);
        c.estimate_ok = false;
        r.command_start(&c, &mut out);
        assert_eq!(out, vec![FlightOutput::Refused(Refusal::EstimateNotReady)]);
    }

    #[test]
    fn no_start_while_dead_reckoning_unless_configured() {
        let g = hb(4, true);
        let mut c = ctx(0, Some(&g), [0.0, 0.0, -10.0]);
        c.dead_reckoning = true;
        let mut out = Vec::new();
        enabled().command_start(&c, &mut out);
        assert_eq!(out, vec![FlightOutput::Refused(Refusal::DeadReckoning)]);
        let mut allowed = FlightRunner::new(FlightConfig {
            enabled: true,
            allow_in_dead_reckoning: true,
            ..FlightConfig::default()
        });
        out.clear();
        allowed.command_start(&c, &mut out);
        assert!(matches!(out[0], FlightOutput::Started(_)), "{out:?}");
    }

    #[test]
    fn streams_at_rate_with_mask_2048_and_stops_on_mode_change_at_once() {
        let mut r = enabled();
        let g = hb(4, true);
        let mut out = Vec::new();
        r.command_start(&ctx(0, Some(&g), [0.0, 0.0, -10.0]), &mut out);
        assert!(matches!(out[0], FlightOutput::Started(d) if d > 10.0));
        out.clear();
        for k in 0..100u64 {
            r.step(&ctx(k * 10_000, Some(&g), [0.0, 0.0, -10.0]), &mut out);
        }
        let sps: Vec<&Setpoint> = out
            .iter()
            .filter_map(|o| match o {
                FlightOutput::Setpoint(s) => Some(s),
                _ => None,
            })
            .collect();
        assert_eq!(sps.len(), 20, "20 Hz over 1 s");
        assert!(sps
            .iter()
            .all(|s| s.type_mask == 2048 && (s.yaw_rad - 0.3).abs() < 1e-6));
        out.clear();
        let loiter = hb(5, true);
        r.step(&ctx(1_000_000, Some(&loiter), [1.0, 0.0, -10.0]), &mut out);
        assert_eq!(
            out.last(),
            Some(&FlightOutput::Stopped(StopReason::ModeChanged))
        );
        assert!(matches!(out[0], FlightOutput::Setpoint(s) if s.pos_ned_m == [1.0, 0.0, -10.0]));
        out.clear();
        r.step(&ctx(1_100_000, Some(&loiter), [1.0, 0.0, -10.0]), &mut out);
        assert!(out.is_empty(), "nothing after an abort");
    }

    #[test]
    fn every_abort_cause_stops_on_the_same_step() {
        let g = hb(4, true);
        type Tweak = Box<dyn Fn(&mut FlightContext)>;
        let cases: Vec<(StopReason, Tweak)> = vec![
            (StopReason::Disarmed, Box::new(|_c| {})),
            (StopReason::VehicleLost, Box::new(|c| c.heartbeat = None)),
            (
                StopReason::EstimateFailed,
                Box::new(|c| c.estimate_ok = false),
            ),
            (StopReason::EstimateFailed, Box::new(|c| c.sigma_h_m = 50.0)),
            (
                StopReason::EstimateFailed,
                Box::new(|c| c.position = Some((0, [0.0; 3], [0.0; 3]))),
            ),
            (
                StopReason::Envelope,
                Box::new(|c| c.position = Some((c.t_us, [59.5, 0.0, -10.0], [0.0; 3]))),
            ),
            (
                StopReason::Envelope,
                Box::new(|c| c.position = Some((c.t_us, [50.0, 0.0, -10.0], [25.0, 0.0, 0.0]))),
            ),
        ];
        for (want, tweak) in cases {
            let mut r = enabled();
            let mut out = Vec::new();
            r.command_start(&ctx(0, Some(&g), [0.0, 0.0, -10.0]), &mut out);
            r.step(&ctx(10_000, Some(&g), [0.0, 0.0, -10.0]), &mut out);
            out.clear();
            let disarmed = hb(4, false);
            let h = if want == StopReason::Disarmed {
                &disarmed
            } else {
                &g
            };
            let mut c = ctx(20_000_000, Some(h), [0.0, 0.0, -10.0]);
            tweak(&mut c);
            r.step(&c, &mut out);
            assert_eq!(out.last(), Some(&FlightOutput::Stopped(want)), "{want:?}");
            assert!(!r.streaming());
        }
    }

    #[test]
    fn cli_command_waits_for_guided_then_starts() {
        let mut r = enabled();
        r.command_from_cli();
        let mut out = Vec::new();
        r.step(&ctx(0, Some(&hb(5, true)), [0.0, 0.0, -10.0]), &mut out);
        assert!(out.is_empty());
        r.step(
            &ctx(100_000, Some(&hb(4, true)), [0.0, 0.0, -10.0]),
            &mut out,
        );
        assert!(matches!(out[0], FlightOutput::Started(_)));
    }

    #[test]
    fn px4_primes_the_stream_before_offboard() {
        let mut r = enabled();
        let pos_ctl = VehicleHeartbeat {
            autopilot: AutopilotKind::Px4,
            custom_mode: 3 << 16,
            ..hb(0, true)
        };
        let offboard = VehicleHeartbeat {
            custom_mode: 6 << 16,
            ..pos_ctl
        };
        let px = |t, h| FlightContext {
            autopilot: Some(AutopilotKind::Px4),
            ..ctx(t, Some(h), [0.0, 0.0, -5.0])
        };
        let mut out = Vec::new();
        r.command_start(&px(0, &pos_ctl), &mut out);
        for k in 0..10u64 {
            r.step(&px(k * 100_000, &pos_ctl), &mut out);
        }
        let holds = out
            .iter()
            .filter(|o| matches!(o, FlightOutput::Setpoint(_)))
            .count();
        assert!(holds >= 9, "stream above 2 Hz before OFFBOARD: {holds}");
        out.clear();
        r.step(&px(1_000_000, &offboard), &mut out);
        assert!(
            out.iter()
                .any(|o| matches!(o, FlightOutput::Started(d) if *d > 0.0)),
            "{out:?}"
        );
    }

    #[test]
    fn finishes_with_a_hold() {
        let mut r = FlightRunner::new(FlightConfig {
            enabled: true,
            params: TrajectoryParams::preset_d5(),
            ..FlightConfig::default()
        });
        let g = hb(4, true);
        let mut out = Vec::new();
        r.command_start(&ctx(0, Some(&g), [0.0, 0.0, -2.0]), &mut out);
        let FlightOutput::Started(d) = out[0] else {
            panic!()
        };
        out.clear();
        let end_us = ((d + 0.2) * 1e6) as u64;
        let mut t = 0;
        while t <= end_us {
            r.step(&ctx(t, Some(&g), [0.0, 0.0, -2.0]), &mut out);
            t += 20_000;
        }
        assert_eq!(
            out.last(),
            Some(&FlightOutput::Stopped(StopReason::Finished))
        );
    }
}
