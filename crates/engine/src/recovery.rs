//! GNSS loss and return: dead reckoning's lifecycle, the EKF source switch and its retries, the blend back, and when dead reckoning stops being trusted.

use super::telemetry::fmt_m;
use super::*;

impl Engine {
    pub(super) fn on_gnss_transition(
        &mut self,
        t_us: u64,
        tr: GnssTransition,
        out: &mut Vec<Output>,
    ) {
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

    pub(super) fn begin_switch_back(&mut self, t_us: u64, immediate: bool, out: &mut Vec<Output>) {
        let Some(fix) = self.gnss.last_good_fix().map(|f| f.1) else {
            return;
        };
        let offset_ne_m = self.nav.gnss_offset(t_us, &fix);
        let ofs = self.nav.start_recovery(t_us, &fix, immediate);
        if let (NavMode::Tracking, Some(o)) = (self.nav.mode(), offset_ne_m) {
            // switched at once: the EKF steps by the whole offset within about 0.1 s of the
            // command, and the plan steps with it (as it moves with a blend)
            self.flight.shift_plan_ne([-o[0], -o[1]]);
        }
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

    pub(super) fn step_blend(&mut self, t_us: u64, dt_s: f64, out: &mut Vec<Output>) {
        if self.nav.mode() != NavMode::Blending {
            return;
        }
        let live = self
            .gnss
            .last_good_fix()
            .and_then(|f| self.nav.gnss_offset(t_us, &f.1));
        // the VPE is the GNSS position plus the offset left (its known error), and the
        // autopilot flies the plan on it: the plan moves as that offset does
        let left0 = self.nav.blend_left_ne_m();
        let done = self.nav.advance_blend(dt_s, live);
        // a finished blend has nothing left (`advance_blend` zeroes it)
        let left1 = self.nav.blend_left_ne_m();
        self.flight
            .shift_plan_ne([left1[0] - left0[0], left1[1] - left0[1]]);
        if done {
            self.nav.finish_recovery();
            self.end_dead_reckoning(t_us, out);
        }
    }

    /// Do no harm: once dead reckoning cannot be trusted (σ over the limit, or the network
    /// disagreeing with the IMU window after window), say so and — by default — stop the VPE,
    /// so the autopilot's own failsafe acts as it would without the daemon.
    pub(super) fn check_trust(&mut self, t_us: u64, out: &mut Vec<Output>) {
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

    pub(super) fn end_dead_reckoning(&mut self, t_us: u64, out: &mut Vec<Output>) {
        self.dr_started_us = None;
        self.reselect = None;
        self.extnav_failure_said = false;
        self.back_on_gps_us = Some(t_us);
        self.state = DaemonState::Standby;
        if self.vehicle.autopilot() == Some(AutopilotKind::ArduPilot) {
            self.request_source(t_us, SourceSet::Gps, out);
        }
    }

    pub(super) fn request_source(&mut self, t_us: u64, set: SourceSet, out: &mut Vec<Output>) {
        if let Some((cmd, ev)) = self.switcher.request(t_us, set) {
            out.push(Output::Command(cmd));
            out.push(Output::Event(ev.into()));
        }
    }

    /// On ArduPilot, put the EKF on the source set it should be on when that is due: ExtNav
    /// while dead reckoning (after a reboot, once the new EKF runs; after a failed switch),
    /// GPS while tracking (after a failed switch back), every few seconds until confirmed.
    pub(super) fn step_reselect(&mut self, t_us: u64, out: &mut Vec<Output>) {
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

    pub(super) fn on_switch_event(&mut self, t_us: u64, ev: SwitchEvent, out: &mut Vec<Output>) {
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
}
