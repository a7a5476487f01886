//! Ground-station commands (31010–31012) and the scheduled GNSS denial.

use super::*;

impl Engine {
    pub(super) fn step_denial(&mut self, t_us: u64, first_us: u64) -> Vec<GnssTransition> {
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

    pub(super) fn on_command(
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
            let why = reason.short();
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
    pub(super) fn deny_gnss(&mut self, t_us: u64, deny: bool) -> Option<GnssTransition> {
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
}
