//! `[gnss]`, `[model]`, `[vision]`, `[calibration]`, `[switching]`: how the loss is judged, the model, dead reckoning and its output, and the way back to GNSS.

use super::*;

/// Which velocity correction dead reckoning applies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CalibrationModeName {
    /// The median residual velocity before the loss (`[vision] velocity_bias_window_s`).
    Bias,
    /// Bias, scale and rotation fitted online (`crate::engine::calib`).
    Online,
}

/// `[calibration]`: what separates the network's velocity from the EKF's, fitted while GNSS is
/// good, frozen at the loss and applied while dead reckoning.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CalibrationConfig {
    /// "bias" (the constant velocity bias only) or "online" (bias, scale and rotation).
    pub mode: CalibrationModeName,
    /// Online: forgetting window, s of windows before the newest.
    pub window_s: f64,
    /// Online: fewest seconds of windows before the fit is applied (identity until then).
    pub min_s: f64,
    /// Online: prior σ of the scale about 1 (regularisation toward identity).
    pub scale_sigma: f64,
    /// Online: prior σ of the rotation about 0, degrees.
    pub rotation_sigma_deg: f64,
    /// Online: prior σ of each bias component about 0, m/s.
    pub bias_sigma_mps: f64,
}

impl Default for CalibrationConfig {
    fn default() -> Self {
        Self {
            mode: CalibrationModeName::Bias,
            window_s: 120.0,
            min_s: 5.0,
            scale_sigma: 0.01,
            rotation_sigma_deg: 1.0,
            bias_sigma_mps: 5.0,
        }
    }
}

/// `[gnss]`: when GNSS counts as lost.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GnssSection {
    /// Fewer satellites than this is bad.
    pub min_satellites: u8,
    /// GPS_RAW_INT `h_acc` above this is bad, m.
    pub max_h_acc_m: f64,
    /// HDOP above this is bad (only when `h_acc` is not sent; eph is HDOP, not metres).
    pub max_hdop: f64,
    /// No GPS_RAW_INT for this long ⇒ lost, ms.
    pub timeout_ms: u64,
    /// Bad reports for this long ⇒ lost, ms.
    pub confirm_ms: u64,
    /// EKF glitch / lost-position flags for this long ⇒ lost, ms.
    pub ekf_confirm_ms: u64,
    /// Good for this long before GNSS is trusted again, ms.
    pub recover_hold_ms: u64,
    /// A fix this far (or 3 σ of our estimate, if more) from where the inertial estimate
    /// puts it is a jump (a glitch, a spoofer), m; 0 = no check.
    pub jump_gate_m: f64,
    /// Also use EKF_STATUS_REPORT / ESTIMATOR_STATUS (GPS glitch, lost absolute position).
    pub use_estimator_flags: bool,
    /// Field trials: deny GNSS to the daemon this many seconds after start (0 = never).
    pub deny_after_s: f64,
    /// ... and lift the denial this many seconds after start (0 = never).
    pub deny_until_s: f64,
}

impl Default for GnssSection {
    fn default() -> Self {
        Self {
            min_satellites: 6,
            max_h_acc_m: 5.0,
            max_hdop: 3.0,
            timeout_ms: 1000,
            confirm_ms: 300,
            ekf_confirm_ms: 2000,
            recover_hold_ms: 3000,
            jump_gate_m: 5.0,
            use_estimator_flags: true,
            deny_after_s: 0.0,
            deny_until_s: 0.0,
        }
    }
}

/// `[model]`: which network to run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ModelConfig {
    /// ONNX file; its metadata sidecar (`.toml` beside it) is read too. Empty = no model
    /// (the daemon then tracks and reports but cannot dead-reckon).
    pub path: PathBuf,
    /// More models of the same contract (other seeds): with them, every window runs through
    /// all, the mean is used and the spread widens the window's σ.
    pub ensemble: Vec<PathBuf>,
}

impl Default for ModelConfig {
    fn default() -> Self {
        Self {
            path: PathBuf::new(),
            ensemble: Vec::new(),
        }
    }
}

/// Where the VPE z comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ZSourceName {
    /// The EKF's own LOCAL_POSITION_NED z (baro).
    Ekf,
    /// The network's Δz.
    Model,
}

/// Dead-reckoning estimator names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum EstimatorName {
    /// IMU-propagated filter, the network's velocities as measurements.
    Filter,
    /// Window Δp integrated on one chain.
    Chain,
}

/// What the daemon does when its dead reckoning can no longer be trusted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum UntrustedName {
    /// Stop the VPE: the autopilot's own failsafe acts as it would without the daemon.
    Stop,
    /// Keep sending (with the widened covariance).
    Continue,
}

/// `[vision]`: the VPE stream and the dead-reckoning error model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VisionConfig {
    /// VISION_POSITION_ESTIMATE rate, Hz (ArduPilot: at least 4, no use above 50).
    pub rate_hz: f64,
    /// z source: "ekf" (safe with EK3_SRCn_POSZ = baro) or "model".
    pub z_source: ZSourceName,
    /// Anchor error (1σ), m.
    pub anchor_sigma_m: f64,
    /// Error of one window's Δp (1σ per axis), m, until the live residual is known.
    pub window_sigma_m: f64,
    /// Velocity error assumed while extrapolating or bridging gaps, m/s.
    pub extrapolation_sigma_mps: f64,
    /// 1σ of the velocity bias the correction leaves (per axis, m/s): σ grows by it times the
    /// dead-reckoning time. Chosen on the corpus validation flights (models/README.md).
    pub velocity_bias_sigma_mps: f64,
    /// ... or by this times the rotor-drag fit's drift σ (how far its velocity wandered over
    /// 5 s while GNSS was good: gusts), when that is larger; 0 = off.
    pub drift_sigma_scale: f64,
    /// IMU gap that restarts the window buffer, ms.
    pub max_imu_gap_ms: u64,
    /// Seconds of model-vs-EKF residuals before the loss averaged into the velocity bias
    /// (mostly the wind) added while dead reckoning; 0 turns the correction off.
    pub velocity_bias_window_s: f64,
    /// Dead-reckoning estimator: "filter" or "chain".
    pub estimator: EstimatorName,
    /// Rotor drag, fitted online while GNSS is good, as a second velocity sensor (filter only).
    pub drag: bool,
    /// Prior of the drag fit's momentum-drag coefficient μ, 1/s (1σ 0.15): the airframe's
    /// `EK3_DRAG_MCOEF` when known.
    pub drag_prior_mu: f64,
    /// Prior of its bluff-body coefficient β = ½ρ·Cd·A/m, 1/m (1σ 0.03): ½·1.225 /
    /// `EK3_DRAG_BCOEF_X` when known.
    pub drag_prior_beta: f64,
    /// The drag fit takes the EKF velocity this long before each force block's middle, ms of
    /// autopilot time (the force the IMU reports lags the velocity the EKF reports).
    pub drag_velocity_delay_ms: u64,
    /// The network's velocity measurements enter the filter with their σ times this (≥ 1).
    pub network_sigma_scale: f64,
    /// ... and times this while the rotor-drag fit is in use.
    pub network_sigma_scale_drag: f64,
    /// Dead reckoning counts as untrusted above this horizontal σ, m.
    pub untrusted_sigma_m: f64,
    /// ... or after this many consecutive windows disagreeing with the IMU.
    pub untrusted_windows: u32,
    /// Then: "stop" the VPE (the autopilot's failsafe acts) or "continue".
    pub on_untrusted: UntrustedName,
    /// Judge each window against the model's training inputs (the sidecar's normalisation);
    /// while dead reckoning, unlike windows widen σ and the first is said.
    pub input_check: bool,
    /// A window whose channel mean is this many training σ from the training mean is unlike.
    pub input_mean_sigmas: f64,
    /// ... or whose channel spread is this many times the training σ.
    pub input_spread_ratio: f64,
    /// Velocity error assumed for an unlike window while dead reckoning, m/s (σ grows by it
    /// times the window step).
    pub input_unlike_sigma_mps: f64,
}

impl Default for VisionConfig {
    fn default() -> Self {
        Self {
            rate_hz: 30.0,
            z_source: ZSourceName::Ekf,
            anchor_sigma_m: 0.2,
            window_sigma_m: 0.5,
            extrapolation_sigma_mps: 1.0,
            velocity_bias_sigma_mps: 0.02,
            drift_sigma_scale: 0.6,
            max_imu_gap_ms: 100,
            velocity_bias_window_s: 20.0,
            estimator: EstimatorName::Filter,
            drag: true,
            drag_prior_mu: 0.25,
            drag_prior_beta: 0.03,
            drag_velocity_delay_ms: 50,
            network_sigma_scale: 2.0,
            network_sigma_scale_drag: 10.0,
            untrusted_sigma_m: 15.0,
            untrusted_windows: 6,
            on_untrusted: UntrustedName::Stop,
            input_check: true,
            input_mean_sigmas: 4.0,
            input_spread_ratio: 3.0,
            input_unlike_sigma_mps: 0.2,
        }
    }
}

/// What to do when GNSS returns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RecoveryName {
    /// Slide to the GNSS position at `blend_mps`, then switch back.
    Blend,
    /// Switch back at once.
    Immediate,
    /// Wait for the operator (MAVLink command 31012).
    Hold,
}

/// `[switching]`: ArduPilot EKF source sets.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SwitchingConfig {
    /// Send MAV_CMD_SET_EKF_SOURCE_SET (42007): set 2 on loss, set 1 after recovery.
    pub enabled: bool,
    /// Wait this long for COMMAND_ACK, ms.
    pub ack_timeout_ms: u64,
    /// Confirm the switch from telemetry within this long after the ACK, ms.
    pub confirm_timeout_ms: u64,
    /// Re-sends before giving up.
    pub retries: u8,
    /// Confirmed within this long of the first send, or failed (CRITICAL), ms.
    pub budget_ms: u64,
    /// When GNSS returns: "blend", "immediate" or "hold".
    pub recovery: RecoveryName,
    /// Blend speed, m/s.
    pub blend_mps: f64,
    /// Offsets larger than this at GNSS return are switched at once, not blended, m.
    pub blend_max_m: f64,
}

impl Default for SwitchingConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            ack_timeout_ms: 400,
            confirm_timeout_ms: 900,
            retries: 3,
            budget_ms: 1900,
            recovery: RecoveryName::Blend,
            blend_mps: 0.5,
            blend_max_m: 5.0,
        }
    }
}

impl GnssSection {
    /// Range checks of `[gnss]`.
    pub fn validate(&self) -> Checked {
        let GnssSection {
            min_satellites: _,
            max_h_acc_m,
            max_hdop,
            timeout_ms,
            confirm_ms,
            ekf_confirm_ms,
            recover_hold_ms,
            jump_gate_m: _,
            use_estimator_flags: _,
            deny_after_s,
            deny_until_s,
        } = *self;
        check_ms("gnss.timeout_ms", timeout_ms, 200)?;
        check_ms("gnss.confirm_ms", confirm_ms, 0)?;
        check_ms("gnss.ekf_confirm_ms", ekf_confirm_ms, 0)?;
        check_ms("gnss.recover_hold_ms", recover_hold_ms, 0)?;
        check_positive("gnss.max_h_acc_m", max_h_acc_m)?;
        check_positive("gnss.max_hdop", max_hdop)?;
        for (key, v) in [
            ("gnss.deny_after_s", deny_after_s),
            ("gnss.deny_until_s", deny_until_s),
        ] {
            if !(v.is_finite() && (0.0..=MAX_DENY_S).contains(&v)) {
                return bad(key, format!("must be within 0..={MAX_DENY_S} s"));
            }
        }
        if deny_until_s != 0.0 && deny_until_s <= deny_after_s {
            return bad(
                "gnss.deny_until_s",
                "must be 0 (never) or after gnss.deny_after_s",
            );
        }
        Ok(())
    }

    /// The loss thresholds.
    pub fn gnss_config(&self) -> crate::engine::gnss::GnssConfig {
        let GnssSection {
            min_satellites,
            max_h_acc_m,
            max_hdop,
            timeout_ms,
            confirm_ms,
            ekf_confirm_ms,
            recover_hold_ms,
            jump_gate_m,
            use_estimator_flags,
            deny_after_s: _,
            deny_until_s: _,
        } = *self;
        crate::engine::gnss::GnssConfig {
            min_satellites,
            max_h_acc_m,
            max_hdop,
            timeout_us: ms_to_us(timeout_ms),
            confirm_us: ms_to_us(confirm_ms),
            ekf_confirm_us: ms_to_us(ekf_confirm_ms),
            recover_hold_us: ms_to_us(recover_hold_ms),
            use_estimator_flags,
            jump_gate_m,
        }
    }

    /// The scheduled denial (field trials), if any.
    pub fn deny_schedule(&self) -> Option<crate::engine::DenySchedule> {
        (self.deny_after_s > 0.0).then(|| crate::engine::DenySchedule {
            from_us: (self.deny_after_s * 1e6) as u64,
            until_us: (self.deny_until_s > 0.0).then_some((self.deny_until_s * 1e6) as u64),
        })
    }
}

impl VisionConfig {
    /// Range checks of `[vision]`; a gap shorter than one IMU period (`imu_hz`) would restart
    /// the windows on every sample.
    pub fn validate(&self, imu_hz: f64) -> Checked {
        let VisionConfig {
            rate_hz,
            z_source: _,
            anchor_sigma_m,
            window_sigma_m,
            extrapolation_sigma_mps,
            velocity_bias_sigma_mps,
            drift_sigma_scale,
            max_imu_gap_ms,
            velocity_bias_window_s,
            estimator: _,
            drag: _,
            drag_prior_mu,
            drag_prior_beta,
            drag_velocity_delay_ms,
            network_sigma_scale,
            network_sigma_scale_drag,
            untrusted_sigma_m,
            untrusted_windows,
            on_untrusted: _,
            input_check: _,
            input_mean_sigmas,
            input_spread_ratio,
            input_unlike_sigma_mps,
        } = *self;
        for (key, ns) in [
            ("vision.network_sigma_scale", network_sigma_scale),
            ("vision.network_sigma_scale_drag", network_sigma_scale_drag),
        ] {
            if !(ns.is_finite() && (1.0..=1000.0).contains(&ns)) {
                return bad(key, format!("{ns} must be between 1 and 1000"));
            }
        }
        if !(drag_prior_mu.is_finite() && (0.05..=5.0).contains(&drag_prior_mu)) {
            return bad(
                "vision.drag_prior_mu",
                format!("{drag_prior_mu} must be between 0.05 and 5 1/s"),
            );
        }
        if !(drag_prior_beta.is_finite() && (0.0..=1.0).contains(&drag_prior_beta)) {
            return bad(
                "vision.drag_prior_beta",
                format!("{drag_prior_beta} must be between 0 and 1 1/m"),
            );
        }
        if drag_velocity_delay_ms > 500 {
            return bad(
                "vision.drag_velocity_delay_ms",
                format!("{drag_velocity_delay_ms} must be between 0 and 500 ms"),
            );
        }
        let us = input_unlike_sigma_mps;
        if !(us.is_finite() && (0.0..=10.0).contains(&us)) {
            return bad(
                "vision.input_unlike_sigma_mps",
                format!("{us} must be between 0 and 10 m/s"),
            );
        }
        for (key, v) in [
            ("vision.input_mean_sigmas", input_mean_sigmas),
            ("vision.input_spread_ratio", input_spread_ratio),
        ] {
            if !(v.is_finite() && (1.0..=100.0).contains(&v)) {
                return bad(key, format!("{v} must be between 1 and 100"));
            }
        }
        let imu_period_ms = (1000.0 / imu_hz).ceil() as u64;
        check_ms(
            "vision.max_imu_gap_ms",
            max_imu_gap_ms,
            imu_period_ms.max(5),
        )?;
        if max_imu_gap_ms > MAX_IMU_GAP_MS {
            return bad(
                "vision.max_imu_gap_ms",
                format!(
                    "{max_imu_gap_ms} ms is above {MAX_IMU_GAP_MS} ms (windows are not \
                     interpolated across longer gaps)"
                ),
            );
        }
        if !(rate_hz.is_finite() && (4.0..=50.0).contains(&rate_hz)) {
            return bad(
                "vision.rate_hz",
                format!(
                    "{rate_hz} is outside 4..=50 Hz (ArduPilot needs >= 4 Hz and drops samples \
                     < 20 ms apart)"
                ),
            );
        }
        check_positive("vision.anchor_sigma_m", anchor_sigma_m)?;
        check_positive("vision.window_sigma_m", window_sigma_m)?;
        check_positive("vision.extrapolation_sigma_mps", extrapolation_sigma_mps)?;
        let vb = velocity_bias_sigma_mps;
        if !(vb.is_finite() && (0.0..=5.0).contains(&vb)) {
            return bad(
                "vision.velocity_bias_sigma_mps",
                format!("{vb} must be between 0 (off) and 5 m/s"),
            );
        }
        if !(drift_sigma_scale.is_finite() && (0.0..=10.0).contains(&drift_sigma_scale)) {
            return bad(
                "vision.drift_sigma_scale",
                format!("{drift_sigma_scale} must be between 0 (off) and 10"),
            );
        }
        let bw = velocity_bias_window_s;
        if !(bw.is_finite() && (0.0..=600.0).contains(&bw)) {
            return bad(
                "vision.velocity_bias_window_s",
                format!("{bw} must be between 0 (off) and 600 s"),
            );
        }
        if !(untrusted_sigma_m.is_finite() && untrusted_sigma_m >= 1.0) {
            return bad(
                "vision.untrusted_sigma_m",
                format!("{untrusted_sigma_m} must be at least 1 m"),
            );
        }
        if untrusted_windows == 0 {
            return bad("vision.untrusted_windows", "must be at least 1");
        }
        Ok(())
    }
}

impl CalibrationConfig {
    /// Range checks of `[calibration]`.
    pub fn validate(&self) -> Checked {
        let c = self;
        if !(c.window_s.is_finite() && (5.0..=600.0).contains(&c.window_s)) {
            return bad(
                "calibration.window_s",
                format!("{} must be between 5 and 600 s", c.window_s),
            );
        }
        if !(c.min_s.is_finite() && c.min_s >= 0.0 && c.min_s <= c.window_s) {
            return bad(
                "calibration.min_s",
                format!("{} must be between 0 and window_s", c.min_s),
            );
        }
        check_positive("calibration.scale_sigma", c.scale_sigma)?;
        check_positive("calibration.rotation_sigma_deg", c.rotation_sigma_deg)?;
        check_positive("calibration.bias_sigma_mps", c.bias_sigma_mps)
    }

    /// The online calibration's settings.
    pub fn calib_config(&self) -> crate::engine::calib::CalibConfig {
        use crate::engine::calib::{CalibConfig, CalibMode};
        let CalibrationConfig {
            mode,
            window_s,
            min_s,
            scale_sigma,
            rotation_sigma_deg,
            bias_sigma_mps,
        } = *self;
        CalibConfig {
            mode: match mode {
                CalibrationModeName::Bias => CalibMode::Bias,
                CalibrationModeName::Online => CalibMode::Online,
            },
            window_us: (window_s * 1e6) as u64,
            min_us: (min_s * 1e6) as u64,
            scale_sigma,
            rotation_sigma_rad: rotation_sigma_deg.to_radians(),
            bias_sigma_mps,
            ..Default::default()
        }
    }
}

impl SwitchingConfig {
    /// Range checks of `[switching]`.
    pub fn validate(&self) -> Checked {
        check_ms("switching.ack_timeout_ms", self.ack_timeout_ms, 1)?;
        check_ms("switching.confirm_timeout_ms", self.confirm_timeout_ms, 1)?;
        check_ms("switching.budget_ms", self.budget_ms, 1)?;
        check_positive("switching.blend_mps", self.blend_mps)?;
        check_positive("switching.blend_max_m", self.blend_max_m)
    }

    /// The source switcher's settings.
    pub fn switch_config(&self) -> crate::engine::switching::SwitchConfig {
        let SwitchingConfig {
            enabled,
            ack_timeout_ms,
            confirm_timeout_ms,
            retries,
            budget_ms,
            recovery: _,
            blend_mps: _,
            blend_max_m: _,
        } = *self;
        crate::engine::switching::SwitchConfig {
            enabled,
            ack_timeout_us: ms_to_us(ack_timeout_ms),
            confirm_timeout_us: ms_to_us(confirm_timeout_ms),
            retries,
            budget_us: ms_to_us(budget_ms),
            ..Default::default()
        }
    }

    /// What to do when GNSS returns.
    pub fn recovery_policy(&self) -> crate::engine::RecoveryPolicy {
        use crate::engine::RecoveryPolicy;
        match self.recovery {
            RecoveryName::Blend => RecoveryPolicy::Blend,
            RecoveryName::Immediate => RecoveryPolicy::Immediate,
            RecoveryName::Hold => RecoveryPolicy::Hold,
        }
    }
}
