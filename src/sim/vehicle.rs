//! A seeded, deterministic point-mass quadrotor that follows position/velocity/acceleration targets within limits; attitude comes from the commanded acceleration and a yaw.
//!
//! The controller flies on the autopilot's *estimate* (truth + `est_offset_ned_m`), as a real
//! copter does: when the EKF position steps, the airframe flies by minus the step to hold the
//! same local target (measured in SITL, `ardupilot-externalnav.md` §3). Acceleration reaches
//! the airframe through a first-order lag (`accel_tau_s`), which bounds jerk and body rates.
//! Body attitude: the body z axis is opposite the specific force (thrust only, no rotor drag),
//! the nose turned to the commanded yaw. Time is an input: [`PointMassVehicle::step`] takes `dt_s`.

use super::TruthState;
use nalgebra::{Matrix3, Rotation3, Vector3};

/// Standard gravity, m/s² (ArduPilot GRAVITY_MSS).
pub const GRAVITY_MPS2: f64 = crate::engine::geo::STANDARD_GRAVITY_MPS2;

/// Limits of the airframe and its position controller.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleLimits {
    /// Largest horizontal speed, m/s.
    pub max_speed_h_mps: f64,
    /// Largest vertical speed, m/s.
    pub max_speed_v_mps: f64,
    /// Largest horizontal acceleration, m/s².
    pub max_acc_h_mps2: f64,
    /// Largest vertical acceleration, m/s².
    pub max_acc_v_mps2: f64,
    /// Largest tilt, rad.
    pub max_tilt_rad: f64,
    /// Largest yaw rate, rad/s.
    pub max_yaw_rate_rps: f64,
}

impl Default for VehicleLimits {
    fn default() -> Self {
        Self {
            max_speed_h_mps: 10.0,
            max_speed_v_mps: 3.0,
            max_acc_h_mps2: 5.0,
            max_acc_v_mps2: 3.0,
            max_tilt_rad: 35f64.to_radians(),
            max_yaw_rate_rps: 90f64.to_radians(),
        }
    }
}

/// Controller gains and the airframe's acceleration lag.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleGains {
    /// Position error → velocity, 1/s.
    pub pos_p_per_s: f64,
    /// Velocity error → acceleration, 1/s.
    pub vel_p_per_s: f64,
    /// First-order lag from commanded to achieved acceleration, s.
    pub accel_tau_s: f64,
}

impl Default for VehicleGains {
    fn default() -> Self {
        Self {
            pos_p_per_s: 1.0,
            vel_p_per_s: 3.0,
            accel_tau_s: 0.15,
        }
    }
}

/// What the vehicle should do; each part is optional (None = not commanded).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Target {
    /// Position, m NED, in the autopilot's estimate frame.
    pub pos_ned_m: Option<[f64; 3]>,
    /// Velocity feed-forward (or velocity command without a position), m/s NED.
    pub vel_ned_mps: Option<[f64; 3]>,
    /// Acceleration feed-forward, m/s² NED.
    pub acc_ned_mps2: Option<[f64; 3]>,
    /// Heading, rad from north; None keeps the current one.
    pub yaw_rad: Option<f64>,
}

/// The simulated airframe.
#[derive(Debug, Clone)]
pub struct PointMassVehicle {
    limits: VehicleLimits,
    gains: VehicleGains,
    t_us: u64,
    pos_ned_m: Vector3<f64>,
    vel_ned_mps: Vector3<f64>,
    acc_ned_mps2: Vector3<f64>,
    yaw_rad: f64,
    att: Rotation3<f64>,
    rate_frd_rps: Vector3<f64>,
    on_ground: bool,
}

fn clamp_norm(v: Vector3<f64>, max: f64) -> Vector3<f64> {
    let n = v.norm();
    if n > max && n > 0.0 {
        v * (max / n)
    } else {
        v
    }
}

fn clamp_h_v(v: Vector3<f64>, max_h: f64, max_v: f64) -> Vector3<f64> {
    let h = clamp_norm(Vector3::new(v.x, v.y, 0.0), max_h);
    Vector3::new(h.x, h.y, v.z.clamp(-max_v, max_v))
}

fn wrap_pi(a: f64) -> f64 {
    let mut x = (a + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI);
    if x < 0.0 {
        x += 2.0 * std::f64::consts::PI;
    }
    x - std::f64::consts::PI
}

/// Body-to-NED rotation whose body z axis opposes `specific_force_ned` and whose nose points
/// along `yaw_rad` (projected).
pub fn attitude_from_specific_force(specific_force_ned: [f64; 3], yaw_rad: f64) -> Rotation3<f64> {
    let f = Vector3::from(specific_force_ned);
    let z_b = if f.norm() > 1e-6 {
        -f.normalize()
    } else {
        Vector3::z()
    };
    let x_c = Vector3::new(yaw_rad.cos(), yaw_rad.sin(), 0.0);
    let y_b = z_b.cross(&x_c);
    let y_b = if y_b.norm() > 1e-9 {
        y_b.normalize()
    } else {
        Vector3::y()
    };
    let x_b = y_b.cross(&z_b);
    Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x_b, y_b, z_b]))
}

/// Aeronautical ZYX Euler angles (roll, pitch, yaw) of a body-to-NED rotation, rad.
pub fn euler_rpy(r: &Rotation3<f64>) -> [f64; 3] {
    let (roll, pitch, yaw) = r.euler_angles();
    [roll, pitch, yaw]
}

impl PointMassVehicle {
    /// A vehicle at `pos_ned_m` (at rest), heading `yaw_rad`; `on_ground` when z ≥ 0 (home level).
    pub fn new(
        limits: VehicleLimits,
        gains: VehicleGains,
        pos_ned_m: [f64; 3],
        yaw_rad: f64,
    ) -> Self {
        let att = attitude_from_specific_force([0.0, 0.0, -GRAVITY_MPS2], yaw_rad);
        Self {
            limits,
            gains,
            t_us: 0,
            pos_ned_m: Vector3::from(pos_ned_m),
            vel_ned_mps: Vector3::zeros(),
            acc_ned_mps2: Vector3::zeros(),
            yaw_rad,
            att,
            rate_frd_rps: Vector3::zeros(),
            on_ground: pos_ned_m[2] >= 0.0,
        }
    }

    /// True while resting on the ground (z at home level, not climbing).
    pub fn on_ground(&self) -> bool {
        self.on_ground
    }

    /// The current truth.
    pub fn truth(&self) -> TruthState {
        let g = Vector3::new(0.0, 0.0, GRAVITY_MPS2);
        let f_ned = self.acc_ned_mps2 - g;
        let f_frd = self.att.inverse() * f_ned;
        TruthState {
            t_us: self.t_us,
            pos_ned_m: self.pos_ned_m.into(),
            vel_ned_mps: self.vel_ned_mps.into(),
            rpy_rad: euler_rpy(&self.att),
            rate_frd_rps: self.rate_frd_rps.into(),
            specific_force_frd_mps2: f_frd.into(),
        }
    }

    /// Advance by `dt_s` towards `target`. `est_offset_ned_m` is (estimate − truth): the
    /// controller sees truth + offset. `motors_on` false keeps a grounded vehicle still (and
    /// lets an airborne one fall; callers land first).
    pub fn step(
        &mut self,
        dt_s: f64,
        target: &Target,
        est_offset_ned_m: [f64; 3],
        motors_on: bool,
    ) {
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return;
        }
        self.t_us += (dt_s * 1e6).round() as u64;
        let l = self.limits;
        let est_pos = self.pos_ned_m + Vector3::from(est_offset_ned_m);

        let mut acc_cmd = if !motors_on && self.on_ground {
            Vector3::zeros()
        } else if !motors_on {
            Vector3::new(0.0, 0.0, GRAVITY_MPS2) // free fall: nothing left to command
        } else {
            let vel_ff = target.vel_ned_mps.map(Vector3::from).unwrap_or_default();
            let mut vel_des = vel_ff;
            if let Some(p) = target.pos_ned_m {
                vel_des += (Vector3::from(p) - est_pos) * self.gains.pos_p_per_s;
            } else if target.vel_ned_mps.is_none() && target.acc_ned_mps2.is_none() {
                vel_des = Vector3::zeros(); // nothing commanded: brake
            }
            let vel_des = clamp_h_v(vel_des, l.max_speed_h_mps, l.max_speed_v_mps);
            let acc_ff = target.acc_ned_mps2.map(Vector3::from).unwrap_or_default();
            let a = acc_ff + (vel_des - self.vel_ned_mps) * self.gains.vel_p_per_s;
            clamp_h_v(a, l.max_acc_h_mps2, l.max_acc_v_mps2)
        };
        if motors_on {
            // the tilt limit bounds horizontal acceleration for the available vertical thrust
            let lift = (GRAVITY_MPS2 - acc_cmd.z).max(0.5);
            let max_h = lift * l.max_tilt_rad.tan();
            let h = clamp_norm(Vector3::new(acc_cmd.x, acc_cmd.y, 0.0), max_h);
            acc_cmd = Vector3::new(h.x, h.y, acc_cmd.z);
        }
        let alpha = (dt_s / self.gains.accel_tau_s.max(dt_s)).min(1.0);
        self.acc_ned_mps2 += (acc_cmd - self.acc_ned_mps2) * alpha;
        if !motors_on {
            self.acc_ned_mps2 = acc_cmd;
        }

        self.vel_ned_mps += self.acc_ned_mps2 * dt_s;
        self.pos_ned_m += self.vel_ned_mps * dt_s;
        if self.pos_ned_m.z >= 0.0 && self.vel_ned_mps.z >= 0.0 {
            // touching the ground (home level): stop
            self.pos_ned_m.z = 0.0;
            self.vel_ned_mps = Vector3::zeros();
            self.acc_ned_mps2 = Vector3::zeros();
            self.on_ground = true;
        } else if self.pos_ned_m.z < -0.05 {
            self.on_ground = false;
        }

        if let Some(y) = target.yaw_rad.filter(|y| y.is_finite()) {
            let err = wrap_pi(y - self.yaw_rad);
            let max = l.max_yaw_rate_rps * dt_s;
            self.yaw_rad = wrap_pi(self.yaw_rad + err.clamp(-max, max));
        }
        let f_ned = self.acc_ned_mps2 - Vector3::new(0.0, 0.0, GRAVITY_MPS2);
        let f_ned = if self.on_ground {
            Vector3::new(0.0, 0.0, -GRAVITY_MPS2)
        } else {
            f_ned
        };
        let new_att = attitude_from_specific_force(f_ned.into(), self.yaw_rad);
        let d = self.att.inverse() * new_att;
        self.rate_frd_rps = d.scaled_axis() / dt_s;
        self.att = new_att;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hover(at: [f64; 3], yaw: f64) -> PointMassVehicle {
        PointMassVehicle::new(VehicleLimits::default(), VehicleGains::default(), at, yaw)
    }

    #[test]
    fn level_hover_feels_minus_g_on_body_z() {
        let v = hover([0.0, 0.0, -10.0], 0.3);
        let t = v.truth();
        assert!((t.specific_force_frd_mps2[2] + GRAVITY_MPS2).abs() < 1e-9);
        assert!(t.specific_force_frd_mps2[0].abs() < 1e-9);
        assert!((t.rpy_rad[2] - 0.3).abs() < 1e-9);
        assert!(t.rpy_rad[0].abs() < 1e-9 && t.rpy_rad[1].abs() < 1e-9);
    }

    #[test]
    fn accelerating_north_pitches_nose_down() {
        let r = attitude_from_specific_force([2.0, 0.0, -GRAVITY_MPS2], 0.0);
        let [roll, pitch, yaw] = euler_rpy(&r);
        assert!(pitch < -0.15, "{pitch}");
        assert!(roll.abs() < 1e-9 && yaw.abs() < 1e-9);
        // accelerating east with nose north rolls right (positive roll)
        let r = attitude_from_specific_force([0.0, 2.0, -GRAVITY_MPS2], 0.0);
        assert!(euler_rpy(&r)[0] > 0.15);
    }

    #[test]
    fn reaches_a_position_target_within_limits_and_holds_it() {
        let mut v = hover([0.0, 0.0, -10.0], 0.0);
        let target = Target {
            pos_ned_m: Some([20.0, -5.0, -12.0]),
            yaw_rad: Some(0.5),
            ..Default::default()
        };
        let mut max_speed: f64 = 0.0;
        for _ in 0..(30 * 400) {
            v.step(1.0 / 400.0, &target, [0.0; 3], true);
            let t = v.truth();
            max_speed = max_speed.max(t.vel_ned_mps[0].hypot(t.vel_ned_mps[1]));
        }
        let t = v.truth();
        assert!((t.pos_ned_m[0] - 20.0).abs() < 0.05, "{:?}", t.pos_ned_m);
        assert!((t.pos_ned_m[1] + 5.0).abs() < 0.05);
        assert!((t.pos_ned_m[2] + 12.0).abs() < 0.05);
        assert!((t.rpy_rad[2] - 0.5).abs() < 1e-6);
        assert!(max_speed <= 10.0 + 1e-9);
    }

    #[test]
    fn an_estimate_step_makes_the_airframe_fly_minus_the_step() {
        let mut v = hover([0.0, 0.0, -10.0], 0.0);
        let target = Target {
            pos_ned_m: Some([0.0, 0.0, -10.0]),
            ..Default::default()
        };
        for _ in 0..(20 * 400) {
            v.step(1.0 / 400.0, &target, [3.0, 0.0, 0.0], true);
        }
        assert!((v.truth().pos_ned_m[0] + 3.0).abs() < 0.05);
    }

    #[test]
    fn grounded_without_motors_stays_put() {
        let mut v = hover([0.0, 0.0, 0.0], 0.0);
        assert!(v.on_ground());
        for _ in 0..100 {
            v.step(0.0025, &Target::default(), [0.0; 3], false);
        }
        let t = v.truth();
        assert_eq!(t.pos_ned_m, [0.0, 0.0, 0.0]);
        assert!((t.specific_force_frd_mps2[2] + GRAVITY_MPS2).abs() < 1e-9);
    }
}
