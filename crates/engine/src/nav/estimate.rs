//! The navigator's answer: the position at a time (filter or window chain, bridged and extrapolated), its horizontal σ, and the VISION_POSITION_ESTIMATE built from them.

use super::*;

impl Navigator {
    /// A window starting after our last estimate (a gap): extrapolate up to its start so the
    /// recursion has a base, and count the missing time.
    pub(super) fn bridge_to(&mut self, t0: u64) {
        let Some((tl, pl)) = self.est_track.last() else {
            return;
        };
        if t0 > tl + 50_000 {
            // bridge at the last velocity (a hover stays a hover); σ grows by the gap
            let dt = (t0 - tl).min(BRIDGE_MAX_US) as f64 * 1e-6;
            let v = self.last_velocity_ned_mps;
            self.est_track.push(
                t0,
                [pl[0] + v[0] * dt, pl[1] + v[1] * dt, pl[2] + v[2] * dt],
            );
            self.stats.dr_missing_s += (t0 - tl) as f64 * 1e-6;
        }
    }

    /// Per-axis 1σ of one window's mean velocity, m/s: the live residual (debiased when a
    /// bias is applied) once known, else the configured window σ.
    pub(super) fn window_velocity_sigma_mps(&self, span_s: f64) -> f64 {
        let per_axis_m = if self.residuals.len() >= 10 {
            self.debiased_residual_rms_m()
                .or(self.residuals.rms())
                .map(|r| r / std::f64::consts::SQRT_2)
                .unwrap_or(self.cfg.error.window_sigma_m)
        } else {
            self.cfg.error.window_sigma_m
        };
        (per_axis_m.max(0.05) / span_s.max(0.05)).max(0.1)
    }

    /// Our horizontal+vertical estimate at engine time `t_us` (extrapolated past the last
    /// window end by the last velocity, up to the limit).
    pub fn estimate_at(&self, t_us: u64) -> Option<[f64; 3]> {
        let chain = self.chain_estimate_at(t_us)?;
        if self.mode != NavMode::Tracking && self.filtering() {
            let ne = self.filter.position_ne_m(t_us)?;
            return Some([ne[0], ne[1], chain[2]]);
        }
        Some(chain)
    }

    pub(super) fn chain_estimate_at(&self, t_us: u64) -> Option<[f64; 3]> {
        let (tl, pl) = self.est_track.last()?;
        if t_us <= tl {
            return self.est_track.at(t_us);
        }
        let dt = (t_us - tl).min(self.cfg.max_extrapolation_us) as f64 * 1e-6;
        let v = self.last_velocity_ned_mps;
        Some([pl[0] + v[0] * dt, pl[1] + v[1] * dt, pl[2] + v[2] * dt])
    }

    /// Horizontal 1σ of what we would send at `t_us`, m.
    pub fn sigma_h_m(&self, t_us: u64) -> f64 {
        if self.mode == NavMode::Blending {
            // GNSS is trusted again and the VPE is the GNSS-derived position plus the part of
            // the offset not yet removed (`vision_estimate`): its error is that part (known)
            // and the fix's own, not the dead reckoning's, which kept growing and stopped a
            // trajectory mid-blend as if the estimate had failed
            return self.cfg.error.anchor_sigma_m.hypot(self.blend_offset_m());
        }
        self.own_sigma_h_m(t_us)
    }

    /// Horizontal 1σ of our own estimate at `t_us` (`own_position_ne`: the dead-reckoned one
    /// while blending too), m.
    pub(super) fn own_sigma_h_m(&self, t_us: u64) -> f64 {
        let mut em = self.cfg.error;
        if let Some(d) = self.stats.dr_drift_sigma_mps {
            // the wind the frozen drag fit holds wanders as it did while GNSS was good
            em.velocity_bias_mps = em.velocity_bias_mps.max(self.cfg.drift_sigma_scale * d);
        }
        if self.residuals.len() >= 10 {
            let r = self.debiased_residual_rms_m().or(self.residuals.rms());
            if let Some(r) = r {
                // per-axis σ from the 2-D residual magnitude
                em.window_sigma_m = (r / std::f64::consts::SQRT_2).max(0.05);
            }
            let (m, span_s) = (self.last_model_velocity_mps, self.last_span_s);
            if let Some(s) = self.calibrated_window_sigma_m(m, span_s) {
                em.window_sigma_m = s.max(0.05);
            }
        }
        match self.mode {
            NavMode::Tracking => em.anchor_sigma_m,
            NavMode::DeadReckoning | NavMode::Blending => {
                let extra_s = self.stats.dr_missing_s
                    + self
                        .last_est_us
                        .map(|t| t_us.saturating_sub(t) as f64 * 1e-6)
                        .unwrap_or(0.0);
                let chain = em.horizontal_sigma_m(self.stats.dr_windows, extra_s);
                let dr_s = self.stats.dr_sensor_s + extra_s;
                // windows unlike the training inputs add their own error
                let unlike = self.stats.dr_unlike_sigma_m;
                if !self.filtering() {
                    return em.with_bias_growth(chain, dr_s).hypot(unlike);
                }
                // the filter's own σ: it fuses rotor drag as well as the network, so the chain's
                // error model (the network's window residual as a random walk) overstated it
                // 3-9x once drag was fitted right (models/README.md, "Rotor drag fitted in
                // flight"); the correlated part is the bias growth. A network that keeps
                // disagreeing with the IMU widens it at once
                let filt = self.filter.position_sigma_m().unwrap_or(chain);
                let run = self.stats.disagreement_run.min(10) as f64;
                em.with_bias_growth(filt, dr_s).hypot(unlike) * (1.0 + 0.5 * run)
            }
        }
    }

    /// The VPE to send at `t_us`, or None when there is nothing sound to send (no EKF
    /// position yet, or no attitude).
    pub fn vision_estimate(&self, t_us: u64) -> Option<VisionEstimate> {
        let (_, att) = self.attitudes.back()?;
        let (lpn_rx_us, lpn) = self.last_lpn?;
        let pos = match self.mode {
            NavMode::Tracking => {
                // ArduPilot stops LOCAL_POSITION_NED while its EKF has no position: never
                // echo a stale one
                if t_us.saturating_sub(lpn_rx_us) > STALE_EKF_US {
                    return None;
                }
                let dt = t_us.saturating_sub(lpn_rx_us).min(200_000) as f64 * 1e-6;
                [0, 1, 2].map(|k| lpn.pos_ned_m[k] + lpn.vel_ned_mps[k] * dt)
            }
            NavMode::DeadReckoning => {
                let mut p = self.estimate_at(t_us)?;
                if self.cfg.z_source == ZSource::Ekf {
                    p[2] = lpn.pos_ned_m[2];
                }
                p
            }
            NavMode::Blending => {
                // our estimate minus the part of the offset already removed: it ends on the
                // GNSS-derived position when nothing remains
                let mut p = self.estimate_at(t_us)?;
                let removed = self.blend_removed_m();
                p[0] -= removed[0];
                p[1] -= removed[1];
                if self.cfg.z_source == ZSource::Ekf {
                    p[2] = lpn.pos_ned_m[2];
                }
                p
            }
        };
        let sigma_h = self.sigma_h_m(t_us);
        let sigma_v = match (self.mode, self.cfg.z_source) {
            (NavMode::Tracking, _) | (_, ZSource::Ekf) => self.cfg.error.vertical_sigma_m,
            _ => sigma_h,
        };
        Some(VisionEstimate {
            usec: t_us,
            pos_ned_m: pos.map(|v| v as f32),
            rpy_rad: [
                att.roll_rad as f32,
                att.pitch_rad as f32,
                att.yaw_rad as f32,
            ],
            covariance: ErrorModel::covariance(sigma_h, sigma_v, 0.1),
            reset_counter: self.reset_counter,
        })
    }
}
