//! The simulated EKF: its position from truth, GPS or the VPE it fuses, its status flags, the failsafe timeline, and reboots.

use super::*;

impl Autopilot {
    pub(super) fn est_pos(&self, truth: &TruthState) -> [f64; 3] {
        let mut p = [0.0; 3];
        for (k, pk) in p.iter_mut().enumerate() {
            *pk = truth.pos_ned_m[k] + self.ekf.offset_ned_m[k];
        }
        p
    }

    pub(super) fn flags(&self, t_us: u64) -> u16 {
        if self.ekf.last_fused_us.is_none() {
            return EKF_FLAGS_CONST_POS;
        }
        let u = (self.unaided_s(t_us) * 1e6) as u64;
        if u >= STOP_AIDING_AFTER_US {
            EKF_FLAGS_CONST_POS
        } else if u >= POS_LOST_AFTER_US {
            EKF_FLAGS_LOST
        } else {
            EKF_FLAGS_AIDING
        }
    }

    pub(super) fn has_position(&self, t_us: u64) -> bool {
        self.flags(t_us) & 0x10 != 0
    }

    pub(super) fn update_ekf(&mut self, t_us: u64, dt_s: f64, truth: &TruthState) {
        let gps_ok = self.gps_ok(t_us);
        let was_unaided_s = self.unaided_s(t_us);
        let was_stopped = self.ekf.stopped_aiding;
        // GPS/EKF noise: white noise through two first-order lags (τ 1 s each), so the
        // estimate wanders smoothly like a real EKF instead of jittering the controller
        let a = (dt_s / 1.0).min(1.0);
        let gain = if a > 0.0 {
            (4.0 / a).sqrt().min(100.0)
        } else {
            0.0
        };
        for k in 0..3 {
            let n = self.rng.normal() * self.cfg.ekf_noise_m * gain;
            self.ekf.gps_noise_stage_m[k] += (n - self.ekf.gps_noise_stage_m[k]) * a;
            self.ekf.gps_noise_ned_m[k] +=
                (self.ekf.gps_noise_stage_m[k] - self.ekf.gps_noise_ned_m[k]) * a;
        }
        let vpe = self.ekf.vpe_pending.take();
        let mut fused = false;
        let mut hard = false;
        let mut target = self.ekf.offset_ned_m;
        let mut tau_s = 0.03;
        // PX4 EKF2 (EKF2_EV_CTRL set) fuses external vision beside GPS, no source switch:
        // modelled as GPS while there is a fix (the VPE counted as fused beside it), the VPE
        // otherwise; EV taking over after a gap resets the position to the VPE (PX4 SITL:
        // EKF2 resets to EV when it drops GNSS, about 7 s after the fix went; here at once)
        let px4_ev_start = self.cfg.flavor == Flavor::Px4
            && self
                .ekf
                .px4_ev_last_us
                .is_none_or(|l| t_us.saturating_sub(l) > VISODOM_TIMEOUT_US);
        if self.cfg.flavor == Flavor::Px4 && self.cfg.visodom && gps_ok && vpe.is_some() {
            self.ekf.px4_ev_with_gnss += 1;
        }
        let set = match self.cfg.flavor {
            Flavor::Px4 if !gps_ok && self.cfg.visodom => 2,
            Flavor::Px4 => 1,
            Flavor::ArduPilot => self.ekf.source_set,
        };
        match set {
            2 if self.cfg.extnav_buffers => {
                if let Some((_, p, rc)) = vpe {
                    fused = true;
                    let new_off = [
                        p[0] - truth.pos_ned_m[0],
                        p[1] - truth.pos_ned_m[1],
                        p[2] - truth.pos_ned_m[2],
                    ];
                    let reset = self.ekf.last_reset_counter.is_some_and(|l| l != rc);
                    self.ekf.last_reset_counter = Some(rc);
                    let jump = hyp(new_off, self.ekf.offset_ned_m);
                    if self.cfg.flavor == Flavor::Px4 {
                        // EKF2 resets to EV at a start and at a reset_counter change
                        hard = px4_ev_start || reset;
                        self.ekf.px4_ev_last_us = Some(t_us);
                    } else if reset || self.ekf.const_pos.is_some() {
                        hard = true;
                        self.ekf.reject_until_us = None;
                    } else if let Some(until) = self.ekf.reject_until_us {
                        if t_us >= until {
                            hard = true;
                            self.ekf.reject_until_us = None;
                        } else {
                            fused = false; // still rejecting
                        }
                    } else if jump > 5.0 && self.ekf.last_fused_us.is_some() {
                        self.ekf.reject_until_us = Some(t_us + 6_000_000);
                        fused = false;
                    } else if jump > 0.5 {
                        tau_s = 0.5; // taken in over about 1.5 s
                    }
                    target = new_off;
                }
            }
            2 => {}
            _ => {
                if gps_ok {
                    fused = true;
                    target = self.ekf.gps_noise_ned_m;
                }
            }
        }
        // VPE z is ignored with EK3_SRCn_POSZ = baro, except when the EKF comes back from
        // "stopped aiding" through ExtNav: then it resets its height to the VPE z (measured)
        if fused && set == 2 && !was_stopped {
            target[2] = self.ekf.gps_noise_ned_m[2];
        }
        if fused {
            if was_unaided_s * 1e6 >= POS_LOST_AFTER_US as f64 && self.ekf.last_fused_us.is_some() {
                self.ekf.failsafe_clear_at_us = Some(t_us + FAILSAFE_CLEAR_AFTER_US);
            }
            if was_stopped && set == 2 {
                let p = [
                    truth.pos_ned_m[0] + target[0],
                    truth.pos_ned_m[1] + target[1],
                    truth.pos_ned_m[2] + target[2],
                ];
                self.text(
                    t_us,
                    MavSeverity::MAV_SEVERITY_INFO,
                    "EKF3 IMU0 is using external nav data",
                );
                self.text(
                    t_us,
                    MavSeverity::MAV_SEVERITY_INFO,
                    format!(
                        "EKF3 IMU0 initial pos NED = {:.1},{:.1},{:.1} (m)",
                        p[0], p[1], p[2]
                    ),
                );
            }
            self.ekf.stopped_aiding = false;
            self.ekf.lost_reported = false;
            self.ekf.const_pos = None;
            // each fusion pulls towards its measurement over the time since the last one
            let since_s = self
                .ekf
                .last_fused_us
                .map(|l| t_us.saturating_sub(l) as f64 * 1e-6)
                .unwrap_or(dt_s)
                .max(dt_s);
            let w = if hard {
                1.0
            } else {
                (since_s / tau_s).min(1.0)
            };
            for (o, t) in self.ekf.offset_ned_m.iter_mut().zip(target) {
                *o += (t - *o) * w;
            }
            self.ekf.last_fused_us = Some(t_us);
            self.ekf.unaided_base_ned_m = self.ekf.offset_ned_m;
            self.ekf.pos_horiz_variance = (0.002 + 0.045 * self.rng.uniform()) as f32;
            self.ekf.velocity_variance = (0.005 + 0.04 * self.rng.uniform()) as f32;
        } else if let Some(last) = self.ekf.last_fused_us {
            let u_us = t_us.saturating_sub(last);
            let u_s = u_us as f64 * 1e-6;
            let d = self.drift_ned_m(u_s);
            if u_us >= STOP_AIDING_AFTER_US {
                if self.ekf.const_pos.is_none() {
                    self.ekf.const_pos = Some(self.est_pos(truth));
                }
                if !self.ekf.stopped_aiding {
                    self.ekf.stopped_aiding = true;
                    self.text(
                        t_us,
                        MavSeverity::MAV_SEVERITY_INFO,
                        "EKF3 IMU0 stopped aiding",
                    );
                    self.text(
                        t_us,
                        MavSeverity::MAV_SEVERITY_INFO,
                        "EKF3 IMU1 stopped aiding",
                    );
                }
                let c = self.ekf.const_pos.unwrap_or(truth.pos_ned_m);
                self.ekf.offset_ned_m[0] = c[0] - truth.pos_ned_m[0];
                self.ekf.offset_ned_m[1] = c[1] - truth.pos_ned_m[1];
            } else {
                self.ekf.offset_ned_m[0] = self.ekf.unaided_base_ned_m[0] + d[0];
                self.ekf.offset_ned_m[1] = self.ekf.unaided_base_ned_m[1] + d[1];
            }
            if u_us >= POS_LOST_AFTER_US && !self.ekf.lost_reported {
                self.ekf.lost_reported = true;
            }
            if u_us >= FAILSAFE_AFTER_US && !self.ekf.failsafe {
                self.ekf.failsafe = true;
                self.ekf.failsafe_clear_at_us = None;
                self.text(t_us, MavSeverity::MAV_SEVERITY_CRITICAL, "EKF variance");
                if self.armed && self.mode != mode::LAND {
                    self.set_mode(t_us, mode::LAND, "EKF failsafe");
                    self.text(
                        t_us,
                        MavSeverity::MAV_SEVERITY_CRITICAL,
                        "EKF Failsafe: changed to LAND Mode",
                    );
                }
            }
        }
        if let Some(at) = self.ekf.failsafe_clear_at_us {
            if t_us >= at && self.ekf.failsafe {
                self.ekf.failsafe = false;
                self.ekf.failsafe_clear_at_us = None;
                self.text(
                    t_us,
                    MavSeverity::MAV_SEVERITY_CRITICAL,
                    "EKF Failsafe Cleared",
                );
            }
        }
    }

    /// Reboot now: silent for a while, then boot time from 0, default streams, EKF on set 1.
    pub(super) fn reboot(&mut self, t_us: u64) {
        self.rebooting_until_us = t_us + REBOOT_SILENCE_US;
        self.boot_base_us = self.rebooting_until_us;
        self.streams.clear();
        for &(id, hz) in &self.cfg.default_rates {
            if hz > 0.0 {
                self.streams.insert(
                    id,
                    Stream {
                        interval_us: (1e6 / hz).round() as u64,
                        next_us: self.rebooting_until_us,
                    },
                );
            }
        }
        self.ekf.source_set = 1;
        self.ekf.last_vpe_us = None;
        self.ekf.last_reset_counter = None;
        self.events.push(ApEvent::Text {
            t_s: Self::t_s(t_us),
            text: "(rebooting)".into(),
        });
    }

    /// Seconds the EKF has been without a usable position source (0 while fusing).
    pub fn unaided_s(&self, t_us: u64) -> f64 {
        match self.ekf.last_fused_us {
            Some(l) => t_us.saturating_sub(l) as f64 * 1e-6,
            None => Self::t_s(t_us),
        }
    }

    /// The unaided drift (horizontal, m NED) `dt_s` after fusion stopped.
    pub fn drift_ned_m(&self, dt_s: f64) -> [f64; 3] {
        let d = self.cfg.unaided_drift_m_per_s3 * dt_s.max(0.0).powi(3);
        [d * self.ekf.drift_dir[0], d * self.ekf.drift_dir[1], 0.0]
    }
}
