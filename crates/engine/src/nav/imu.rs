//! The IMU path of the navigator: each sample into the filter and the windower, rotor drag samples, and each complete window through the model into the chain and the filter.

use super::*;

impl Navigator {
    /// An IMU sample: resample, and run the model when a window completes.
    pub fn on_imu(
        &mut self,
        t_us: u64,
        s: &ImuSample,
    ) -> Option<Result<Prediction, RegressorError>> {
        self.imu_clock.observe(t_us, s.sensor_t_us);
        self.last_imu_sensor_us = Some(s.sensor_t_us);
        let win = self.windower.as_mut()?.push(s);
        self.propagate_filter(s);
        Some(self.run_window(&win?))
    }

    /// Propagate the filter with one sample of the IMU stream the windows use.
    pub(super) fn propagate_filter(&mut self, s: &ImuSample) {
        if self.windower.as_ref().and_then(|w| w.source()) != Some(s.source) {
            return;
        }
        let (Some(te), Some((_, att))) = (
            self.imu_clock.to_engine(s.sensor_t_us),
            self.attitudes.back(),
        ) else {
            return;
        };
        let acc = horizontal_accel_ne(s.acc_frd_mps2, att.roll_rad, att.pitch_rad, att.yaw_rad);
        self.filter.set_time_scale(1.0 / self.sensor_clock_rate());
        self.filter.propagate(te, acc);
        self.drag_sample(s.sensor_t_us, te, s.acc_frd_mps2, att.yaw_rad);
    }

    /// Average the body force and the yaw into blocks; fit drag while tracking, measure with
    /// it while dead reckoning.
    pub(super) fn drag_sample(&mut self, sensor_us: u64, te: u64, f_frd: [f64; 3], yaw_rad: f64) {
        if !self.cfg.drag.enabled || !f_frd.iter().all(|v| v.is_finite()) || !yaw_rad.is_finite() {
            return;
        }
        let b = self.drag_block.get_or_insert(DragBlock {
            start_sensor_us: sensor_us,
            start_engine_us: te,
            sum_frd: [0.0; 3],
            sum_cs: [0.0; 2],
            n: 0,
        });
        if sensor_us < b.start_sensor_us
            || sensor_us.saturating_sub(b.start_sensor_us) > 4 * self.cfg.drag.block_us
        {
            // the clock went back or a gap: start over
            *b = DragBlock {
                start_sensor_us: sensor_us,
                start_engine_us: te,
                sum_frd: [0.0; 3],
                sum_cs: [0.0; 2],
                n: 0,
            };
        }
        for (sum, f) in b.sum_frd.iter_mut().zip(f_frd) {
            *sum += f;
        }
        let (sin, cos) = yaw_rad.sin_cos();
        b.sum_cs[0] += cos;
        b.sum_cs[1] += sin;
        b.n += 1;
        if sensor_us.saturating_sub(b.start_sensor_us) < self.cfg.drag.block_us {
            return;
        }
        let block = *b;
        self.drag_block = None;
        let mean = block.sum_frd.map(|v| v / block.n.max(1) as f64);
        let yaw_cs = block.sum_cs;
        match self.mode {
            NavMode::Tracking => {
                // on the ground the legs, not drag, hold the vehicle against the wind: such
                // blocks say "no wind" and pulled μ and the wind far off (a corpus flight in
                // 4 m/s wind: μ 0.19 /s and 5.8 m/s from the whole log, 0.32 /s and 4.4 m/s
                // from its airborne part)
                if !self.airborne() {
                    return;
                }
                let mid_us = block.start_sensor_us + (sensor_us - block.start_sensor_us) / 2;
                match mid_us.checked_sub(self.cfg.drag.velocity_delay_us) {
                    Some(at_us) if self.lpn_on_imu_clock => {
                        self.drag_pending.push_back((at_us, mean, yaw_cs));
                        self.fit_pending_drag_blocks();
                    }
                    _ => match self.last_lpn {
                        // the IMU's timestamps are not the EKF's clock: the latest report
                        Some((rx, p)) if te.saturating_sub(rx) < 300_000 => {
                            let v = [p.vel_ned_mps[0], p.vel_ned_mps[1]];
                            self.drag.observe(mean, yaw_cs, v);
                        }
                        _ => self.stats.drag_blocks_unmatched += 1,
                    },
                }
            }
            NavMode::DeadReckoning | NavMode::Blending => {
                if self.cfg.estimator != Estimator::Filter {
                    return;
                }
                if !self.airborne() {
                    // landed (an EKF failsafe LAND during the outage) or disarmed: the vehicle
                    // stands still, and the drag would read the wind as its velocity (a
                    // corpus flight landed 13 s before its outage ended and drifted 20 m so)
                    if self
                        .filter
                        .ground_update(block.start_engine_us, te)
                        .is_some()
                    {
                        self.stats.ground_updates += 1;
                    }
                    return;
                }
                if let Some((v, sigma)) = self.drag.velocity(mean, yaw_cs) {
                    match self.filter.drag_update(block.start_engine_us, te, v, sigma) {
                        Some((_, true)) => self.stats.drag_accepted += 1,
                        Some((_, false)) => self.stats.drag_rejected += 1,
                        None => {}
                    }
                }
            }
        }
    }

    /// Fit the drag blocks waiting for their EKF velocity: each block's force goes with the
    /// EKF's horizontal velocity at its middle less [`DragConfig::velocity_delay_us`],
    /// interpolated between LOCAL_POSITION_NED reports by the autopilot's own timestamps (the
    /// IMU's and the EKF's are the same boot clock on ArduPilot and PX4; when they are not, the
    /// latest report is taken), so neither the link's latency nor a sped-up log shifts one
    /// against the other. A block waits until a report later than its time has come (up to 1 s
    /// of autopilot time); one that no two reports at most 300 ms apart bracket is dropped and
    /// counted (`drag_blocks_unmatched`).
    ///
    /// Why the delay: on the 30 SITL corpus training flights the fit's force residual was
    /// smallest with the velocity 50 ms before the block's middle (RMS 0.0388 m/s², against
    /// 0.0432 at the middle, 0.0400 at 100 ms before, 0.0505 at 50 ms after); the latest
    /// report at the block's end, the engine's pairing before, is about 80 ms after its middle
    /// in a live flight (models/README.md, "The EKF velocity a drag block is fitted against").
    ///
    /// [`DragConfig::velocity_delay_us`]: crate::drag::DragConfig::velocity_delay_us
    pub(super) fn fit_pending_drag_blocks(&mut self) {
        const MAX_GAP_US: u64 = 300_000;
        const MAX_WAIT_US: u64 = 1_000_000;
        while let Some(&(at_us, mean, yaw_cs)) = self.drag_pending.front() {
            let newest_us = self.drag_pending.back().map_or(at_us, |b| b.0);
            let arrived = self.ekf_vel_track.last().is_some_and(|(t, _)| t >= at_us);
            if !arrived && newest_us.saturating_sub(at_us) <= MAX_WAIT_US {
                break;
            }
            self.drag_pending.pop_front();
            match self.ekf_vel_track.within(at_us, MAX_GAP_US) {
                Some(v) if arrived => self.drag.observe(mean, yaw_cs, [v[0], v[1]]),
                _ => self.stats.drag_blocks_unmatched += 1,
            }
        }
    }

    pub(super) fn run_window(&mut self, win: &TimedWindow) -> Result<Prediction, RegressorError> {
        self.judge_inputs(win);
        let reg = self
            .regressor
            .as_mut()
            .ok_or_else(|| RegressorError::Backend("no model".into()))?;
        self.stats.windows += 1;
        let res = reg.predict(&win.window).and_then(|p| {
            if p.dp_m.iter().all(|v| v.is_finite()) {
                Ok(p)
            } else {
                Err(RegressorError::NonFinite)
            }
        });
        let frame = reg.output_frame();
        let spec = reg.spec();
        let t0 = self.imu_clock.to_engine(win.start_sensor_us).unwrap_or(0);
        let t1 = self.imu_clock.to_engine(win.end_sensor_us).unwrap_or(0);
        let p = match res {
            Ok(p) => p,
            Err(e) => {
                self.stats.failed_windows += 1;
                if self.mode != NavMode::Tracking {
                    self.stats.dr_missing_s += spec.stride as f64 / spec.rate_hz;
                }
                self.last_error = Some(e.clone());
                return Err(e);
            }
        };
        let dp_ned = match frame {
            OutputFrame::Ned => p.dp_m,
            OutputFrame::Heading => {
                let yaw = self.yaw_at(t0).unwrap_or(0.0);
                let (s, c) = yaw.sin_cos();
                [
                    c * p.dp_m[0] - s * p.dp_m[1],
                    s * p.dp_m[0] + c * p.dp_m[1],
                    p.dp_m[2],
                ]
            }
        };
        let span_s = (t1.saturating_sub(t0)) as f64 * 1e-6;
        // the residual compares the model's own Δp; dead reckoning adds the bias to it (or
        // applies the online calibration)
        let dp_raw = dp_ned;
        let dp_ned = match self.calibration() {
            Some(c) if span_s > 0.0 => {
                let v = c.apply([dp_raw[0] / span_s, dp_raw[1] / span_s]);
                [v[0] * span_s, v[1] * span_s, dp_raw[2]]
            }
            _ => {
                let bias = self.velocity_bias_mps();
                [
                    dp_raw[0] + bias[0] * span_s,
                    dp_raw[1] + bias[1] * span_s,
                    dp_raw[2],
                ]
            }
        };
        let m_mps = if span_s > 0.0 {
            [dp_raw[0] / span_s, dp_raw[1] / span_s]
        } else {
            [0.0; 2]
        };
        if span_s > 0.0 {
            self.last_model_velocity_mps = m_mps;
            self.last_span_s = span_s;
            self.last_velocity_ned_mps = dp_ned.map(|v| v / span_s);
        }
        match self.mode {
            NavMode::Tracking => {
                self.pending_residuals.push_back((t0, t1, dp_raw));
                if self.pending_residuals.len() > 8 {
                    self.pending_residuals.pop_front();
                }
            }
            NavMode::DeadReckoning | NavMode::Blending => {
                // One chain: each window's mean velocity Δp/span advances the estimate over the
                // time since the previous estimate. Overlapping windows then cover every
                // instant len/stride times with weight stride/len — the integral of velocity,
                // without the jumps two interleaved `P(t − L) + Δp` chains would show every
                // stride (ArduPilot takes such jumps in with overshoot).
                let anchor_t = self.anchor.map(|a| a.t_us).unwrap_or(0);
                // physical span: the sensor clock's (a sped-up SITL runs it faster than ours)
                let span_phys_s =
                    win.end_sensor_us.saturating_sub(win.start_sensor_us) as f64 * 1e-6;
                if t1 > anchor_t && span_phys_s > 0.0 && self.cfg.estimator == Estimator::Filter {
                    let sigma = match self.calibrated_window_sigma_m(m_mps, span_s) {
                        Some(m) => (m.max(0.05) / span_phys_s.max(0.05)).max(0.1),
                        None => self.window_velocity_sigma_mps(span_phys_s),
                    };
                    // a model's own σ (an ensemble's spread) adds to it, per horizontal axis
                    let sigma = match p.sigma_m {
                        Some(s) if s[0].is_finite() && s[1].is_finite() => sigma.hypot(
                            s[0].hypot(s[1]) / std::f64::consts::SQRT_2 / span_phys_s.max(0.05),
                        ),
                        _ => sigma,
                    };
                    // while the drag fit reads the velocity it carries the estimate; without it
                    // the network must hold a real IMU's drift (the demo's Xsens DOT: 4.2 m at
                    // scale 2, 19.4 m at 10)
                    let scale = if self.drag.ready() {
                        self.cfg.network_sigma_scale_drag
                    } else {
                        self.cfg.network_sigma_scale
                    };
                    let sigma = sigma * scale.max(1.0);
                    let v = [dp_ned[0] / span_phys_s, dp_ned[1] / span_phys_s];
                    if self.filter.window_update(t0, t1, v, sigma).is_some() {
                        self.stats.disagreement_run = self.filter.disagreement_run();
                    }
                }
                if t1 > anchor_t && span_s > 0.0 {
                    self.bridge_to(t0);
                    if let Some((tl, pl)) = self.est_track.last() {
                        let dt_s = t1.saturating_sub(tl.max(anchor_t)) as f64 * 1e-6;
                        let k = (dt_s / span_s).min(1.0);
                        let pos = [0, 1, 2].map(|i| pl[i] + dp_ned[i] * k);
                        if self.est_track.push(t1, pos) {
                            self.last_est_us = Some(t1);
                            self.stats.dr_windows += 1;
                            self.stats.dr_sensor_s += spec.stride as f64 / spec.rate_hz;
                        }
                    }
                }
            }
        }
        Ok(p)
    }

    /// Is this window like the model's training inputs? Counts it, and while dead reckoning
    /// widens σ by each unlike one and keeps the run's first for the engine to say.
    fn judge_inputs(&mut self, win: &TimedWindow) {
        let Some(stats) = self.input_stats else {
            return;
        };
        let verdict = crate::ood::check(&stats, &self.cfg.ood, &win.window);
        if verdict.is_some() {
            self.stats.ood_windows += 1;
        }
        if self.mode == NavMode::Tracking {
            return;
        }
        if let Some(o) = verdict {
            let step_s = self
                .regressor
                .as_ref()
                .map(|r| r.spec())
                .map_or(0.0, |s| s.stride as f64 / s.rate_hz);
            self.stats.dr_unlike_sigma_m += self.cfg.ood.velocity_sigma_mps * step_s;
            if !self.ood_reported {
                self.ood_reported = true;
                self.ood_report = Some(o);
            }
        }
    }
}
