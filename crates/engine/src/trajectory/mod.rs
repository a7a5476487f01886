//! Periodic trajectories (the paper's vertical and horizontal sinusoids) and their safety envelope.
//!
//! The vehicle advances along a fixed heading with along-track coordinate `x(t)` and either
//! climbs/descends (`vertical`: altitude `A·sin(2π·x/P)`) or swings sideways (`horizontal`:
//! lateral offset `A·sin(2π·x/P)`), `P` being the distance between two peaks. Legs go back and
//! forth over the same stretch, so every leg retraces the same sinusoid. The nose either keeps
//! the fixed heading (`turn_s` = 0: return legs fly backwards, as in the ANSFL recordings) or
//! follows the track (`turn_s` > 0: at each leg's end the vehicle holds for `turn_s` while it
//! yaws round, so every leg is flown nose first, as in the shared SITL flights). Each leg's speed
//! follows a raised-cosine ramp up and down, so velocity, acceleration and jerk are
//! continuous and bounded. [`Trajectory::plan`] checks the whole path against the
//! [`Envelope`] before anything flies; a plan that would leave it is refused.
//! Everything here is a pure function of time and parameters.

use crate::types::Setpoint;
use std::f64::consts::PI;

/// Which periodic motion.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Shape {
    /// Up and down while advancing.
    Vertical,
    /// Side to side while advancing.
    Horizontal,
}

/// Parameters of a periodic trajectory.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrajectoryParams {
    /// Vertical or horizontal sinusoid.
    pub shape: Shape,
    /// Amplitude A, m.
    pub amplitude_m: f64,
    /// Distance between two peaks P, m.
    pub peak_to_peak_m: f64,
    /// Cruise speed along track, m/s.
    pub speed_mps: f64,
    /// Track (and nose) heading from north, rad.
    pub heading_rad: f64,
    /// Length of one leg, m.
    pub leg_m: f64,
    /// Number of legs (back and forth), at least 1.
    pub legs: u32,
    /// 0: the nose keeps `heading_rad` on every leg (return legs fly backwards). Otherwise the
    /// nose follows the track: each leg's end is held this long, s, while the vehicle turns.
    pub turn_s: f64,
}

impl TrajectoryParams {
    /// The paper's indoor D4 sinusoid: amplitude 0.65 m, peak-to-peak 0.9 m, over 3.6 m.
    pub fn preset_d4() -> Self {
        Self {
            shape: Shape::Vertical,
            amplitude_m: 0.65,
            peak_to_peak_m: 0.9,
            speed_mps: 0.2,
            heading_rad: 0.0,
            leg_m: 3.6,
            legs: 2,
            turn_s: 0.0,
        }
    }
    /// The paper's indoor D5 sinusoid: amplitude 0.1 m, peak-to-peak 0.7 m, over 3.6 m.
    pub fn preset_d5() -> Self {
        Self {
            amplitude_m: 0.1,
            peak_to_peak_m: 0.7,
            ..Self::preset_d4()
        }
    }
    /// An outdoor horizontal sinusoid like the ANSFL set (±2 m, 3.7 m/s class).
    pub fn preset_outdoor_horizontal() -> Self {
        Self {
            shape: Shape::Horizontal,
            amplitude_m: 2.0,
            peak_to_peak_m: 12.0,
            speed_mps: 2.0,
            heading_rad: 0.0,
            leg_m: 48.0,
            legs: 2,
            turn_s: 0.0,
        }
    }
    /// An outdoor vertical sinusoid like the ANSFL set (±1 m).
    pub fn preset_outdoor_vertical() -> Self {
        Self {
            shape: Shape::Vertical,
            amplitude_m: 1.0,
            peak_to_peak_m: 8.0,
            ..Self::preset_outdoor_horizontal()
        }
    }
    /// A preset by name: d4, d5, outdoor-horizontal, outdoor-vertical.
    pub fn preset(name: &str) -> Option<Self> {
        Some(match name {
            "d4" => Self::preset_d4(),
            "d5" => Self::preset_d5(),
            "outdoor-horizontal" => Self::preset_outdoor_horizontal(),
            "outdoor-vertical" => Self::preset_outdoor_vertical(),
            _ => return None,
        })
    }
}

/// The safety envelope, relative to the start position.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Envelope {
    /// Half-size of the box north and east of the start, m.
    pub half_box_m: f64,
    /// Lowest altitude relative to the start (negative = below), m.
    pub min_rel_alt_m: f64,
    /// Highest altitude relative to the start, m.
    pub max_rel_alt_m: f64,
    /// Speed limit, m/s.
    pub max_speed_mps: f64,
    /// Acceleration limit, m/s².
    pub max_accel_mps2: f64,
    /// Jerk limit, m/s³.
    pub max_jerk_mps3: f64,
}

impl Default for Envelope {
    fn default() -> Self {
        Self {
            half_box_m: 60.0,
            min_rel_alt_m: -3.0,
            max_rel_alt_m: 5.0,
            max_speed_mps: 5.0,
            max_accel_mps2: 3.0,
            max_jerk_mps3: 10.0,
        }
    }
}

/// Why a plan was refused or a setpoint is outside.
#[derive(Debug, Clone, PartialEq)]
pub enum EnvelopeViolation {
    /// A parameter is out of range (name, value).
    BadParameter(&'static str, f64),
    /// Horizontal position outside the box at time `t_s`.
    OutsideBox {
        /// Time into the trajectory, s.
        t_s: f64,
    },
    /// Altitude outside the band.
    OutsideAltitude {
        /// Time into the trajectory, s.
        t_s: f64,
    },
    /// Speed over the limit.
    TooFast {
        /// Time, s.
        t_s: f64,
        /// Speed, m/s.
        speed_mps: f64,
    },
    /// Acceleration over the limit.
    TooMuchAccel {
        /// Time, s.
        t_s: f64,
        /// Acceleration, m/s².
        accel_mps2: f64,
    },
    /// Jerk over the limit.
    TooMuchJerk {
        /// Time, s.
        t_s: f64,
        /// Jerk, m/s³.
        jerk_mps3: f64,
    },
}

impl std::fmt::Display for EnvelopeViolation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::BadParameter(n, v) => write!(f, "bad {n} {v}"),
            Self::OutsideBox { t_s } => write!(f, "leaves box at {t_s:.1}s"),
            Self::OutsideAltitude { t_s } => write!(f, "leaves alt band at {t_s:.1}s"),
            Self::TooFast { t_s, speed_mps } => write!(f, "{speed_mps:.1}m/s at {t_s:.1}s"),
            Self::TooMuchAccel { t_s, accel_mps2 } => {
                write!(f, "accel {accel_mps2:.1} at {t_s:.1}s")
            }
            Self::TooMuchJerk { t_s, jerk_mps3 } => write!(f, "jerk {jerk_mps3:.1} at {t_s:.1}s"),
        }
    }
}

/// One kinematic sample of the path (NED, absolute).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathPoint {
    /// Position, m.
    pub pos_ned_m: [f64; 3],
    /// Velocity, m/s.
    pub vel_ned_mps: [f64; 3],
    /// Acceleration, m/s².
    pub acc_ned_mps2: [f64; 3],
    /// Jerk, m/s³.
    pub jerk_ned_mps3: [f64; 3],
}

/// A planned trajectory, checked against its envelope.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    params: TrajectoryParams,
    envelope: Envelope,
    origin_ned_m: [f64; 3],
    ramp_s: f64,
    leg_s: f64,
}

/// POSITION_TARGET_TYPEMASK with only yaw rate ignored: position + velocity + acceleration +
/// yaw (measured in SITL: with yaw ignored ArduCopter turns the nose along the velocity).
pub const TYPE_MASK_POS_VEL_ACC_YAW: u16 = 2048;

/// Sampling step of the pre-flight check, s.
const CHECK_DT_S: f64 = 0.01;

fn norm(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

impl Trajectory {
    /// Plan `params` from `origin_ned_m`, or refuse with the first violation found.
    pub fn plan(
        params: TrajectoryParams,
        envelope: Envelope,
        origin_ned_m: [f64; 3],
    ) -> Result<Trajectory, EnvelopeViolation> {
        let p = params;
        let checks = [
            (
                "amplitude_m",
                p.amplitude_m,
                p.amplitude_m >= 0.0 && p.amplitude_m <= 20.0,
            ),
            ("peak_to_peak_m", p.peak_to_peak_m, p.peak_to_peak_m >= 0.2),
            (
                "speed_mps",
                p.speed_mps,
                p.speed_mps > 0.0 && p.speed_mps <= 20.0,
            ),
            ("leg_m", p.leg_m, p.leg_m > 0.0 && p.leg_m <= 10_000.0),
            ("heading_rad", p.heading_rad, p.heading_rad.is_finite()),
            ("legs", p.legs as f64, (1..=1000).contains(&p.legs)),
            ("turn_s", p.turn_s, (0.0..=60.0).contains(&p.turn_s)),
        ];
        for (name, v, ok) in checks {
            if !ok || !v.is_finite() {
                return Err(EnvelopeViolation::BadParameter(name, v));
            }
        }
        if !origin_ned_m.iter().all(|v| v.is_finite()) {
            return Err(EnvelopeViolation::BadParameter("origin", f64::NAN));
        }
        // ramp: peak accel π·v/(2·T), peak jerk π²·v/(2·T²) of the along-track motion
        // the sinusoid multiplies along-track acceleration and jerk by up to √(1 + (A·k)²)
        let v = p.speed_mps;
        let gain = (1.0 + (p.amplitude_m * 2.0 * PI / p.peak_to_peak_m).powi(2)).sqrt();
        let a_lim = envelope.max_accel_mps2.max(1e-3) * 0.5 / gain;
        let j_lim = envelope.max_jerk_mps3.max(1e-3) * 0.5 / gain;
        let ramp_s = (PI * v / (2.0 * a_lim))
            .max((PI * PI * v / (2.0 * j_lim)).sqrt())
            .max(0.5);
        // a leg = ramp up, cruise, ramp down; ramps cover v·T/2 each
        let ramp_dist = v * ramp_s / 2.0;
        let (ramp_s, leg_s) = if 2.0 * ramp_dist >= p.leg_m {
            // too short to reach cruise: stretch ramps so the leg is exactly two ramps
            let t = p.leg_m / v;
            (t, 2.0 * t)
        } else {
            (ramp_s, 2.0 * ramp_s + (p.leg_m - 2.0 * ramp_dist) / v)
        };
        let traj = Trajectory {
            params,
            envelope,
            origin_ned_m,
            ramp_s,
            leg_s,
        };
        traj.check()?;
        Ok(traj)
    }

    /// Total duration, s.
    pub fn duration_s(&self) -> f64 {
        self.leg_s * self.params.legs as f64 + self.params.turn_s * (self.params.legs - 1) as f64
    }

    /// The leg flown (or just finished, during a turn) at `t` s, the time into it, and whether
    /// the vehicle is holding at its end for the turn.
    fn leg_at(&self, t: f64) -> (u32, f64, bool) {
        let period = self.leg_s + self.params.turn_s;
        let leg = ((t / period).floor() as u32).min(self.params.legs - 1);
        let tau = t - leg as f64 * period;
        if tau > self.leg_s {
            (leg, self.leg_s, true)
        } else {
            (leg, tau, false)
        }
    }

    /// Nose heading at `t` s: fixed, or along the leg flown (the next leg's while turning).
    pub fn yaw_at(&self, t_s: f64) -> f64 {
        let h = self.params.heading_rad;
        if self.params.turn_s <= 0.0 {
            return h;
        }
        let t = t_s.clamp(0.0, self.duration_s());
        let (leg, _, turning) = self.leg_at(t);
        let leg = if turning { leg + 1 } else { leg };
        if leg.is_multiple_of(2) {
            h
        } else {
            (h + PI).rem_euclid(2.0 * PI)
        }
    }
    /// Parameters.
    pub fn params(&self) -> &TrajectoryParams {
        &self.params
    }
    /// Envelope.
    pub fn envelope(&self) -> &Envelope {
        &self.envelope
    }
    /// Start position, m NED.
    pub fn origin_ned_m(&self) -> [f64; 3] {
        self.origin_ned_m
    }

    /// Move the whole plan (and its envelope) horizontally by `d_ne_m` (north, east), m: the
    /// frame the vehicle flies in moved under it. A non-finite shift is ignored.
    pub fn shift_ne(&mut self, d_ne_m: [f64; 2]) {
        if d_ne_m.iter().all(|v| v.is_finite()) {
            self.origin_ned_m[0] += d_ne_m[0];
            self.origin_ned_m[1] += d_ne_m[1];
        }
    }

    /// Along-track coordinate and its derivatives (x, ẋ, ẍ, x⃛) within a leg at `tau` s.
    fn leg_profile(&self, tau: f64) -> [f64; 4] {
        let v = if self.leg_s == 2.0 * self.ramp_s {
            // two ramps, peak speed leg/T
            self.params.leg_m / self.ramp_s
        } else {
            self.params.speed_mps
        };
        let t_r = self.ramp_s;
        let w = PI / t_r;
        let d_r = v * t_r / 2.0;
        let cruise_s = self.leg_s - 2.0 * t_r;
        if tau <= t_r {
            // v(τ) = v/2·(1 − cos ωτ)
            let x = v / 2.0 * (tau - (w * tau).sin() / w);
            let xd = v / 2.0 * (1.0 - (w * tau).cos());
            let xdd = v / 2.0 * w * (w * tau).sin();
            let xddd = v / 2.0 * w * w * (w * tau).cos();
            [x, xd, xdd, xddd]
        } else if tau <= t_r + cruise_s {
            [d_r + v * (tau - t_r), v, 0.0, 0.0]
        } else {
            let u = (tau - t_r - cruise_s).min(t_r);
            let x0 = d_r + v * cruise_s;
            // v(u) = v/2·(1 + cos ωu)
            let x = x0 + v / 2.0 * (u + (w * u).sin() / w);
            let xd = v / 2.0 * (1.0 + (w * u).cos());
            let xdd = -v / 2.0 * w * (w * u).sin();
            let xddd = -v / 2.0 * w * w * (w * u).cos();
            [x, xd, xdd, xddd]
        }
    }

    /// The path at `t_s` seconds after start (clamped to the end).
    pub fn at(&self, t_s: f64) -> PathPoint {
        let t = t_s.clamp(0.0, self.duration_s());
        let (leg, tau, turning) = self.leg_at(t);
        let [s, sd, sdd, sddd] = if turning {
            [self.leg_profile(tau)[0], 0.0, 0.0, 0.0]
        } else {
            self.leg_profile(tau)
        };
        // even legs go out, odd legs come back over the same stretch
        let (x, xd, xdd, xddd) = if leg.is_multiple_of(2) {
            (s, sd, sdd, sddd)
        } else {
            (self.params.leg_m - s, -sd, -sdd, -sddd)
        };
        let p = &self.params;
        let k = 2.0 * PI / p.peak_to_peak_m;
        let a = p.amplitude_m;
        // offset q(x) = A sin(kx) and its time derivatives by the chain rule
        let (sn, cs) = (k * x).sin_cos();
        let q = a * sn;
        let qd = a * k * cs * xd;
        let qdd = a * k * (cs * xdd - k * sn * xd * xd);
        let qddd = a * k * (cs * xddd - 3.0 * k * sn * xd * xdd - k * k * cs * xd * xd * xd);
        let (hs, hc) = p.heading_rad.sin_cos();
        let track = [hc, hs, 0.0];
        let off = match p.shape {
            Shape::Horizontal => [-hs, hc, 0.0], // to the right of the track
            Shape::Vertical => [0.0, 0.0, -1.0], // up
        };
        let comb = |along: f64, offset: f64| [0, 1, 2].map(|i| track[i] * along + off[i] * offset);
        let pos = comb(x, q);
        PathPoint {
            pos_ned_m: [0, 1, 2].map(|i| self.origin_ned_m[i] + pos[i]),
            vel_ned_mps: comb(xd, qd),
            acc_ned_mps2: comb(xdd, qdd),
            jerk_ned_mps3: comb(xddd, qddd),
        }
    }

    /// The setpoint to send at `t_s` (position, velocity, acceleration, yaw).
    pub fn setpoint_at(&self, t_s: f64) -> Setpoint {
        let pp = self.at(t_s);
        Setpoint {
            type_mask: TYPE_MASK_POS_VEL_ACC_YAW,
            pos_ned_m: pp.pos_ned_m.map(|v| v as f32),
            vel_ned_mps: pp.vel_ned_mps.map(|v| v as f32),
            acc_ned_mps2: pp.acc_ned_mps2.map(|v| v as f32),
            yaw_rad: self.yaw_at(t_s) as f32,
            yaw_rate_rps: 0.0,
        }
    }

    /// True when a NED position is inside the envelope's box and altitude band, with `margin_m`.
    pub fn inside(&self, pos_ned_m: [f64; 3], margin_m: f64) -> bool {
        let e = &self.envelope;
        let d = [0, 1, 2].map(|i| pos_ned_m[i] - self.origin_ned_m[i]);
        let alt = -d[2];
        d[0].abs() <= e.half_box_m - margin_m
            && d[1].abs() <= e.half_box_m - margin_m
            && alt >= e.min_rel_alt_m + margin_m
            && alt <= e.max_rel_alt_m - margin_m
    }

    /// Check one path point against the envelope.
    pub fn check_point(&self, t_s: f64, pp: &PathPoint) -> Result<(), EnvelopeViolation> {
        let e = &self.envelope;
        let d = [0, 1, 2].map(|i| pp.pos_ned_m[i] - self.origin_ned_m[i]);
        if d[0].abs() > e.half_box_m || d[1].abs() > e.half_box_m {
            return Err(EnvelopeViolation::OutsideBox { t_s });
        }
        if -d[2] < e.min_rel_alt_m || -d[2] > e.max_rel_alt_m {
            return Err(EnvelopeViolation::OutsideAltitude { t_s });
        }
        let (sp, ac, je) = (
            norm(pp.vel_ned_mps),
            norm(pp.acc_ned_mps2),
            norm(pp.jerk_ned_mps3),
        );
        if sp > e.max_speed_mps {
            return Err(EnvelopeViolation::TooFast { t_s, speed_mps: sp });
        }
        if ac > e.max_accel_mps2 {
            return Err(EnvelopeViolation::TooMuchAccel {
                t_s,
                accel_mps2: ac,
            });
        }
        if je > e.max_jerk_mps3 {
            return Err(EnvelopeViolation::TooMuchJerk { t_s, jerk_mps3: je });
        }
        Ok(())
    }

    fn check(&self) -> Result<(), EnvelopeViolation> {
        let n = (self.duration_s() / CHECK_DT_S).ceil() as usize;
        for k in 0..=n {
            let t = (k as f64 * CHECK_DT_S).min(self.duration_s());
            self.check_point(t, &self.at(t))?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests;
