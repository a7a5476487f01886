//! `[trajectory]`: the periodic trajectory the daemon can fly and its envelope.

use super::*;

/// `[trajectory]`: the periodic trajectory the daemon can fly, and its envelope.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrajectoryConfig {
    /// Allow flying at all (it still needs a command, armed, and GUIDED/OFFBOARD).
    pub enabled: bool,
    /// "vertical" or "horizontal".
    pub shape: String,
    /// Amplitude A, m.
    pub amplitude_m: f64,
    /// Distance between two peaks P, m.
    pub peak_to_peak_m: f64,
    /// Cruise speed, m/s.
    pub speed_mps: f64,
    /// Heading from north, degrees; ignored when `heading_from_vehicle`.
    pub heading_deg: f64,
    /// Keep the vehicle's heading at start.
    pub heading_from_vehicle: bool,
    /// Length of one leg, m.
    pub leg_m: f64,
    /// Number of legs (back and forth).
    pub legs: u32,
    /// "fixed" (the nose keeps the heading; return legs fly backwards, like the ANSFL
    /// recordings) or "track" (nose first on every leg, turning at each leg's end, like the
    /// shared SITL flights the SITL models were trained on).
    pub nose: String,
    /// With nose = "track": hold at each leg's end this long while turning, s.
    pub turn_s: f64,
    /// Setpoint rate, Hz (10–50).
    pub setpoint_rate_hz: f64,
    /// Half-size of the box around the start, m.
    pub box_half_size_m: f64,
    /// Lowest altitude relative to the start, m (negative = below).
    pub min_rel_alt_m: f64,
    /// Highest altitude relative to the start, m.
    pub max_rel_alt_m: f64,
    /// Speed limit, m/s.
    pub max_speed_mps: f64,
    /// Acceleration limit, m/s².
    pub max_accel_mps2: f64,
    /// Jerk limit, m/s³.
    pub max_jerk_mps3: f64,
    /// Abort when the estimate's horizontal σ exceeds this, m.
    pub max_sigma_m: f64,
    /// Abort this close to the envelope's edge, m.
    pub margin_m: f64,
    /// On abort: "hold" (one hold setpoint, then silence) or "stop" (silence only).
    pub abort: String,
    /// May start while the daemon is dead reckoning (GNSS lost or denied). Off: a trial starts
    /// on GNSS and then loses it; a start command during dead reckoning is refused.
    pub allow_in_dead_reckoning: bool,
}

impl Default for TrajectoryConfig {
    fn default() -> Self {
        let p = crate::engine::trajectory::TrajectoryParams::preset_outdoor_horizontal();
        let e = crate::engine::trajectory::Envelope::default();
        Self {
            enabled: false,
            shape: "horizontal".into(),
            amplitude_m: p.amplitude_m,
            peak_to_peak_m: p.peak_to_peak_m,
            speed_mps: p.speed_mps,
            heading_deg: 0.0,
            heading_from_vehicle: true,
            leg_m: p.leg_m,
            legs: p.legs,
            nose: "fixed".into(),
            turn_s: 5.0,
            setpoint_rate_hz: 20.0,
            box_half_size_m: e.half_box_m,
            min_rel_alt_m: e.min_rel_alt_m,
            max_rel_alt_m: e.max_rel_alt_m,
            max_speed_mps: e.max_speed_mps,
            max_accel_mps2: e.max_accel_mps2,
            max_jerk_mps3: e.max_jerk_mps3,
            max_sigma_m: 10.0,
            margin_m: 1.0,
            abort: "hold".into(),
            allow_in_dead_reckoning: false,
        }
    }
}

impl TrajectoryConfig {
    /// Take the shape, size, speed and legs of a named preset (d4, d5, outdoor-horizontal,
    /// outdoor-vertical); heading, envelope and the rest stay as configured. None: no such
    /// preset.
    pub fn apply_preset(&mut self, name: &str) -> Option<()> {
        use crate::engine::trajectory::{Shape, TrajectoryParams};
        let p = TrajectoryParams::preset(name)?;
        self.shape = match p.shape {
            Shape::Vertical => "vertical",
            Shape::Horizontal => "horizontal",
        }
        .into();
        self.amplitude_m = p.amplitude_m;
        self.peak_to_peak_m = p.peak_to_peak_m;
        self.speed_mps = p.speed_mps;
        self.leg_m = p.leg_m;
        self.legs = p.legs;
        if p.turn_s > 0.0 {
            self.nose = "track".into();
            self.turn_s = p.turn_s;
        } else {
            self.nose = "fixed".into();
        }
        Some(())
    }

    /// The generator's parameters.
    pub fn params(&self) -> crate::engine::trajectory::TrajectoryParams {
        use crate::engine::trajectory::{Shape, TrajectoryParams};
        TrajectoryParams {
            shape: if self.shape == "vertical" {
                Shape::Vertical
            } else {
                Shape::Horizontal
            },
            amplitude_m: self.amplitude_m,
            peak_to_peak_m: self.peak_to_peak_m,
            speed_mps: self.speed_mps,
            heading_rad: self.heading_deg.to_radians(),
            leg_m: self.leg_m,
            legs: self.legs,
            turn_s: if self.nose == "track" {
                self.turn_s
            } else {
                0.0
            },
        }
    }
    /// The envelope.
    pub fn envelope(&self) -> crate::engine::trajectory::Envelope {
        crate::engine::trajectory::Envelope {
            half_box_m: self.box_half_size_m,
            min_rel_alt_m: self.min_rel_alt_m,
            max_rel_alt_m: self.max_rel_alt_m,
            max_speed_mps: self.max_speed_mps,
            max_accel_mps2: self.max_accel_mps2,
            max_jerk_mps3: self.max_jerk_mps3,
        }
    }
}

impl TrajectoryConfig {
    /// Range checks of `[trajectory]`, and that an enabled trajectory fits its envelope.
    pub fn validate(&self) -> Checked {
        let tr = self;
        if !["vertical", "horizontal"].contains(&tr.shape.as_str()) {
            return bad(
                "trajectory.shape",
                format!("`{}` is not vertical|horizontal", tr.shape),
            );
        }
        if !["fixed", "track"].contains(&tr.nose.as_str()) {
            return bad(
                "trajectory.nose",
                format!("`{}` is not fixed|track", tr.nose),
            );
        }
        if !(tr.turn_s.is_finite() && (0.5..=60.0).contains(&tr.turn_s)) {
            return bad(
                "trajectory.turn_s",
                format!("{} is outside 0.5..=60 s", tr.turn_s),
            );
        }
        if !["hold", "stop"].contains(&tr.abort.as_str()) {
            return bad(
                "trajectory.abort",
                format!("`{}` is not hold|stop", tr.abort),
            );
        }
        if !(tr.setpoint_rate_hz.is_finite() && (10.0..=50.0).contains(&tr.setpoint_rate_hz)) {
            return bad(
                "trajectory.setpoint_rate_hz",
                format!("{} is outside 10..=50 Hz", tr.setpoint_rate_hz),
            );
        }
        for (key, v) in [
            ("trajectory.amplitude_m", tr.amplitude_m),
            ("trajectory.heading_deg", tr.heading_deg),
            ("trajectory.min_rel_alt_m", tr.min_rel_alt_m),
            ("trajectory.max_rel_alt_m", tr.max_rel_alt_m),
            ("trajectory.margin_m", tr.margin_m),
        ] {
            if !v.is_finite() {
                return bad(key, format!("{v} must be a finite number"));
            }
        }
        if tr.amplitude_m < 0.0 {
            return bad(
                "trajectory.amplitude_m",
                format!("{} must be >= 0", tr.amplitude_m),
            );
        }
        if !(tr.margin_m >= 0.0 && tr.margin_m < tr.box_half_size_m) {
            return bad(
                "trajectory.margin_m",
                format!(
                    "{} m must be >= 0 and below trajectory.box_half_size_m ({} m)",
                    tr.margin_m, tr.box_half_size_m
                ),
            );
        }
        if tr.min_rel_alt_m >= tr.max_rel_alt_m {
            return bad(
                "trajectory.min_rel_alt_m",
                "must be below trajectory.max_rel_alt_m",
            );
        }
        for (key, v) in [
            ("trajectory.box_half_size_m", tr.box_half_size_m),
            ("trajectory.max_speed_mps", tr.max_speed_mps),
            ("trajectory.max_accel_mps2", tr.max_accel_mps2),
            ("trajectory.max_jerk_mps3", tr.max_jerk_mps3),
            ("trajectory.max_sigma_m", tr.max_sigma_m),
            ("trajectory.speed_mps", tr.speed_mps),
            ("trajectory.leg_m", tr.leg_m),
            ("trajectory.peak_to_peak_m", tr.peak_to_peak_m),
        ] {
            check_positive(key, v)?;
        }
        if let Err(e) =
            crate::engine::trajectory::Trajectory::plan(tr.params(), tr.envelope(), [0.0; 3])
        {
            if tr.enabled {
                return bad(
                    "trajectory",
                    format!("the configured trajectory does not fit its envelope: {e}"),
                );
            }
        }
        Ok(())
    }

    /// The trajectory runner's settings.
    pub fn flight_config(&self) -> crate::engine::flight::FlightConfig {
        use crate::engine::flight::{AbortAction, FlightConfig};
        // every key is used: shape .. turn_s by params(), the envelope's by envelope()
        let TrajectoryConfig {
            enabled,
            shape: _,
            amplitude_m: _,
            peak_to_peak_m: _,
            speed_mps: _,
            heading_deg: _,
            heading_from_vehicle,
            leg_m: _,
            legs: _,
            nose: _,
            turn_s: _,
            setpoint_rate_hz,
            box_half_size_m: _,
            min_rel_alt_m: _,
            max_rel_alt_m: _,
            max_speed_mps: _,
            max_accel_mps2: _,
            max_jerk_mps3: _,
            max_sigma_m,
            margin_m,
            abort,
            allow_in_dead_reckoning,
        } = self;
        FlightConfig {
            enabled: *enabled,
            params: self.params(),
            heading_from_vehicle: *heading_from_vehicle,
            envelope: self.envelope(),
            setpoint_period_us: (1e6 / setpoint_rate_hz).round() as u64,
            abort: if abort == "stop" {
                AbortAction::Stop
            } else {
                AbortAction::Hold
            },
            max_sigma_m: *max_sigma_m,
            margin_m: *margin_m,
            allow_in_dead_reckoning: *allow_in_dead_reckoning,
            ..FlightConfig::default()
        }
    }
}
