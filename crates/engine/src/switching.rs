//! ArduPilot EKF source-set switching (MAV_CMD_SET_EKF_SOURCE_SET, 42007), confirmed from telemetry.
//!
//! ArduCopter ACKs 42007 with ACCEPTED even when it cannot use ExtNav, so an ACK is only the
//! first half: the switch counts as done when EKF_STATUS_REPORT's `pos_horiz_variance` keeps
//! changing (something is being fused) and LOCAL_POSITION_NED is close to what we send (the
//! EKF lives in our frame). Unconfirmed requests are re-sent inside one time budget
//! (`budget_us`, 1.9 s by default), so a switch that cannot work (ExtNav buffers missing:
//! ACKed, never fused) is declared failed about 6 s before ArduCopter's EKF failsafe lands the
//! vehicle (it acts about 8 s after the fix is lost).

use crate::types::{CommandOut, Input};

/// MAV_CMD_SET_EKF_SOURCE_SET.
pub const CMD_SET_EKF_SOURCE_SET: u16 = 42007;

/// EKF source sets as configured in EK3_SRCn_*.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum SourceSet {
    /// Set 1: GPS.
    Gps = 1,
    /// Set 2: ExtNav (our VISION_POSITION_ESTIMATE).
    ExtNav = 2,
}

/// Timing and tolerance of the switch.
#[derive(Debug, Clone, PartialEq)]
pub struct SwitchConfig {
    /// Send 42007 at all (ArduPilot only).
    pub enabled: bool,
    /// Wait this long for the ACK, µs.
    pub ack_timeout_us: u64,
    /// After the ACK, confirm from telemetry within this long, µs.
    pub confirm_timeout_us: u64,
    /// Re-sends before giving up.
    pub retries: u8,
    /// From the first send, confirmed by then or failed, µs.
    pub budget_us: u64,
    /// LOCAL_POSITION_NED within this horizontal distance of our estimate counts, m.
    pub confirm_tolerance_m: f64,
}

impl Default for SwitchConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            ack_timeout_us: 400_000,
            confirm_timeout_us: 900_000,
            retries: 3,
            budget_us: 1_900_000,
            confirm_tolerance_m: 2.0,
        }
    }
}

/// Where the switch stands.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SwitchState {
    /// Nothing requested; the autopilot is on `active` as far as we know.
    Idle,
    /// Waiting for the ACK.
    AwaitingAck {
        /// Target set.
        target: SourceSet,
        /// When sent, µs.
        sent_us: u64,
        /// When the first request of this switch was sent, µs.
        first_us: u64,
        /// Sends so far.
        attempts: u8,
    },
    /// ACKed; watching telemetry.
    Confirming {
        /// Target set.
        target: SourceSet,
        /// When ACKed, µs.
        acked_us: u64,
        /// When the first request of this switch was sent, µs.
        first_us: u64,
        /// Sends so far.
        attempts: u8,
        /// Distinct `pos_horiz_variance` changes seen since the ACK.
        variance_changes: u32,
        /// Last `pos_horiz_variance` seen.
        last_variance: Option<f64>,
        /// LOCAL_POSITION_NED was seen close to our estimate.
        position_agrees: bool,
    },
    /// Confirmed.
    Confirmed(SourceSet),
    /// Gave up.
    Failed(SourceSet),
}

/// What the switcher reports.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SwitchEvent {
    /// A request was sent (set, attempt number from 1).
    Sent(SourceSet, u8),
    /// The autopilot refused (MAV_RESULT).
    Refused(SourceSet, u8),
    /// Telemetry confirms the set is in use.
    Confirmed(SourceSet),
    /// No confirmation after all retries.
    Failed(SourceSet),
}

/// The switch state machine.
#[derive(Debug, Clone)]
pub struct SourceSwitcher {
    cfg: SwitchConfig,
    state: SwitchState,
}

impl SourceSwitcher {
    /// An idle switcher.
    pub fn new(cfg: SwitchConfig) -> Self {
        Self {
            cfg,
            state: SwitchState::Idle,
        }
    }

    /// Forget what the autopilot was switched to (it rebooted: its EKF starts on set 1).
    pub fn reset(&mut self) {
        self.state = SwitchState::Idle;
    }

    /// Current state.
    pub fn state(&self) -> SwitchState {
        self.state
    }

    /// The set we are moving to or are on, if any request was made.
    pub fn target(&self) -> Option<SourceSet> {
        match self.state {
            SwitchState::Idle => None,
            SwitchState::AwaitingAck { target, .. } | SwitchState::Confirming { target, .. } => {
                Some(target)
            }
            SwitchState::Confirmed(s) | SwitchState::Failed(s) => Some(s),
        }
    }

    fn send(
        &mut self,
        t_us: u64,
        first_us: u64,
        target: SourceSet,
        attempts: u8,
    ) -> (CommandOut, SwitchEvent) {
        self.state = SwitchState::AwaitingAck {
            target,
            sent_us: t_us,
            first_us,
            attempts,
        };
        (
            CommandOut {
                command: CMD_SET_EKF_SOURCE_SET,
                params: [target as u8 as f32, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                confirmation: attempts - 1,
            },
            SwitchEvent::Sent(target, attempts),
        )
    }

    /// Ask for `target` now (no-op when disabled or already confirmed on it).
    pub fn request(&mut self, t_us: u64, target: SourceSet) -> Option<(CommandOut, SwitchEvent)> {
        if !self.cfg.enabled || self.state == SwitchState::Confirmed(target) {
            return None;
        }
        if self.target() == Some(target) && !matches!(self.state, SwitchState::Failed(_)) {
            return None; // already in progress
        }
        Some(self.send(t_us, t_us, target, 1))
    }

    /// Feed an input. `our_pos_ned_m` is the estimate we last sent (for the position check).
    pub fn step(
        &mut self,
        t_us: u64,
        input: &Input,
        our_pos_ned_m: Option<[f64; 3]>,
        cmds: &mut Vec<CommandOut>,
        events: &mut Vec<SwitchEvent>,
    ) {
        let tol = self.cfg.confirm_tolerance_m;
        match (&mut self.state, input) {
            (
                SwitchState::AwaitingAck {
                    target,
                    attempts,
                    first_us,
                    ..
                },
                Input::CommandAck(a),
            ) if a.command == CMD_SET_EKF_SOURCE_SET => {
                let (target, attempts, first_us) = (*target, *attempts, *first_us);
                if a.result == 0 {
                    self.state = SwitchState::Confirming {
                        target,
                        acked_us: t_us,
                        first_us,
                        attempts,
                        variance_changes: 0,
                        last_variance: None,
                        position_agrees: target == SourceSet::Gps,
                    };
                } else if a.result != 5 {
                    events.push(SwitchEvent::Refused(target, a.result));
                    self.state = SwitchState::Failed(target);
                }
            }
            (
                SwitchState::Confirming {
                    variance_changes,
                    last_variance,
                    ..
                },
                Input::EkfStatus(e),
            ) => {
                if let Some(prev) = *last_variance {
                    if prev != e.pos_horiz_variance {
                        *variance_changes += 1;
                    }
                }
                *last_variance = Some(e.pos_horiz_variance);
            }
            (
                SwitchState::Confirming {
                    position_agrees, ..
                },
                Input::LocalPosition(p),
            ) => {
                if let Some(ours) = our_pos_ned_m {
                    let d = ((p.pos_ned_m[0] - ours[0]).powi(2)
                        + (p.pos_ned_m[1] - ours[1]).powi(2))
                    .sqrt();
                    if d <= tol {
                        *position_agrees = true;
                    }
                }
            }
            _ => {}
        }
        // timeouts and confirmation, all inside the budget from the first send
        match self.state {
            SwitchState::AwaitingAck {
                target,
                sent_us,
                first_us,
                attempts,
            } => {
                if t_us.saturating_sub(first_us) >= self.cfg.budget_us {
                    self.fail(target, events);
                } else if t_us.saturating_sub(sent_us) >= self.cfg.ack_timeout_us {
                    self.retry(t_us, first_us, target, attempts, cmds, events);
                }
            }
            SwitchState::Confirming {
                target,
                acked_us,
                first_us,
                attempts,
                variance_changes,
                position_agrees,
                ..
            } => {
                if variance_changes >= 2 && position_agrees {
                    self.state = SwitchState::Confirmed(target);
                    events.push(SwitchEvent::Confirmed(target));
                } else if t_us.saturating_sub(first_us) >= self.cfg.budget_us {
                    self.fail(target, events);
                } else if t_us.saturating_sub(acked_us) >= self.cfg.confirm_timeout_us {
                    self.retry(t_us, first_us, target, attempts, cmds, events);
                }
            }
            _ => {}
        }
    }

    fn fail(&mut self, target: SourceSet, events: &mut Vec<SwitchEvent>) {
        self.state = SwitchState::Failed(target);
        events.push(SwitchEvent::Failed(target));
    }

    fn retry(
        &mut self,
        t_us: u64,
        first_us: u64,
        target: SourceSet,
        attempts: u8,
        cmds: &mut Vec<CommandOut>,
        events: &mut Vec<SwitchEvent>,
    ) {
        if attempts > self.cfg.retries {
            self.fail(target, events);
        } else {
            let (c, e) = self.send(t_us, first_us, target, attempts + 1);
            cmds.push(c);
            events.push(e);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::types::{CommandAck, EkfStatus, LocalPosition};

    fn ack(result: u8) -> Input {
        Input::CommandAck(CommandAck {
            command: CMD_SET_EKF_SOURCE_SET,
            result,
        })
    }
    fn ekf(var: f64) -> Input {
        Input::EkfStatus(EkfStatus {
            flags: 0x033f,
            velocity_variance: 0.1,
            pos_horiz_variance: var,
            pos_vert_variance: 0.1,
        })
    }
    fn lpn(x: f64) -> Input {
        Input::LocalPosition(LocalPosition {
            boot_t_us: 0,
            pos_ned_m: [x, 0.0, -10.0],
            vel_ned_mps: [0.0; 3],
        })
    }

    fn drive(
        s: &mut SourceSwitcher,
        rows: &[(u64, Input)],
        ours: [f64; 3],
    ) -> (Vec<CommandOut>, Vec<SwitchEvent>) {
        let (mut c, mut e) = (Vec::new(), Vec::new());
        for (t, i) in rows {
            s.step(*t, i, Some(ours), &mut c, &mut e);
        }
        (c, e)
    }

    #[test]
    fn ack_alone_does_not_confirm_telemetry_does() {
        let mut s = SourceSwitcher::new(SwitchConfig::default());
        let (cmd, _) = s.request(0, SourceSet::ExtNav).unwrap();
        assert_eq!(
            (cmd.command, cmd.params[0], cmd.confirmation),
            (42007, 2.0, 0)
        );
        let (_, ev) = drive(
            &mut s,
            &[(6_000, ack(0)), (50_000, ekf(0.01))],
            [5.0, 0.0, -10.0],
        );
        assert!(ev.is_empty());
        assert!(matches!(s.state(), SwitchState::Confirming { .. }));
        let (_, ev) = drive(
            &mut s,
            &[
                (100_000, ekf(0.02)),
                (150_000, lpn(5.3)),
                (200_000, ekf(0.015)),
            ],
            [5.0, 0.0, -10.0],
        );
        assert_eq!(ev, vec![SwitchEvent::Confirmed(SourceSet::ExtNav)]);
        assert_eq!(s.state(), SwitchState::Confirmed(SourceSet::ExtNav));
        assert!(s.request(300_000, SourceSet::ExtNav).is_none());
    }

    #[test]
    fn frozen_variance_means_retry_then_failure_inside_the_budget() {
        // ExtNav buffers missing: every request is ACKed in 6 ms, nothing is ever fused
        let mut s = SourceSwitcher::new(SwitchConfig::default());
        s.request(0, SourceSet::ExtNav).unwrap();
        let (mut cmds, mut ev) = (Vec::new(), Vec::new());
        let mut failed_at = None;
        for k in 1..=60u64 {
            let t = k * 50_000;
            s.step(t, &ekf(0.5), Some([0.0; 3]), &mut cmds, &mut ev); // never changes
            if matches!(s.state(), SwitchState::AwaitingAck { .. }) {
                s.step(t + 6_000, &ack(0), Some([0.0; 3]), &mut cmds, &mut ev);
            }
            if failed_at.is_none() && ev.contains(&SwitchEvent::Failed(SourceSet::ExtNav)) {
                failed_at = Some(t);
            }
        }
        assert!(!cmds.is_empty(), "re-sent inside the budget");
        let t_fail = failed_at.expect("declared failed");
        assert!(
            (1_900_000..=2_000_000).contains(&t_fail),
            "failed at {t_fail} µs, want within 2 s of the first send"
        );
        // a later request starts over
        assert!(s.request(20_000_000, SourceSet::ExtNav).is_some());
    }

    #[test]
    fn no_ack_at_all_fails_within_the_budget() {
        let mut s = SourceSwitcher::new(SwitchConfig::default());
        s.request(0, SourceSet::ExtNav).unwrap();
        let (mut cmds, mut ev) = (Vec::new(), Vec::new());
        for k in 1..=40u64 {
            s.step(k * 50_000, &ekf(0.01 * k as f64), None, &mut cmds, &mut ev);
        }
        assert_eq!(cmds.len(), 3, "three re-sends 400 ms apart, then failed");
        assert_eq!(ev.last(), Some(&SwitchEvent::Failed(SourceSet::ExtNav)));
    }

    #[test]
    fn denied_is_reported() {
        let mut s = SourceSwitcher::new(SwitchConfig::default());
        s.request(0, SourceSet::ExtNav).unwrap();
        let (_, ev) = drive(&mut s, &[(5_000, ack(2))], [0.0; 3]);
        assert_eq!(ev, vec![SwitchEvent::Refused(SourceSet::ExtNav, 2)]);
    }

    #[test]
    fn disabled_sends_nothing() {
        let mut s = SourceSwitcher::new(SwitchConfig {
            enabled: false,
            ..SwitchConfig::default()
        });
        assert!(s.request(0, SourceSet::ExtNav).is_none());
    }
}
