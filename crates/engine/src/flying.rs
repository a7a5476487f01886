//! The trajectory runner wired into the engine: its context from the engine's state, its outputs turned into setpoints, texts and events.

use super::*;

impl Engine {
    pub(super) fn flight_context(&self, t_us: u64) -> FlightContext {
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

    pub(super) fn step_flight(&mut self, t_us: u64, input: &Input, out: &mut Vec<Output>) {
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

    pub(super) fn flight_outputs(&mut self, fo: Vec<FlightOutput>, out: &mut Vec<Output>) {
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
}
