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
mod tests;
