//! The dead-reckoning filter: IMU-propagated horizontal position and velocity, corrected by the
//! network's window velocities, so the estimate stays kinematically consistent in closed loop.
//!
//! Why: integrating each window's Δp on one chain makes the estimate a sum of 0.5 s steps that
//! ignore what the IMU says in between. When the network is wrong — at a turnaround it has not
//! seen, or with the vehicle tilted far outside its training range — the estimate runs on while
//! the accelerometer plainly says the vehicle is stopping, the autopilot follows the estimate,
//! and the error drives the vehicle (measured in SITL: 159 m off after 40 s). Here, as in TLIO,
//! the IMU propagates the state and the network is a measurement with its uncertainty:
//!
//! - state per horizontal axis (north, east are independent): position p, velocity v, and the
//!   bias b of the IMU-derived acceleration (accelerometer bias and attitude error, seen in the
//!   NED frame); acceleration = (R_nb · f_frd) horizontal part − b, with the autopilot's attitude;
//! - while GNSS is good the EKF's LOCAL_POSITION_NED velocity and position are the measurements
//!   (this learns b and keeps p in the EKF frame, so the switch to dead reckoning does not step);
//! - while dead reckoning each window's mean velocity Δp/span is a velocity measurement at the
//!   window's middle, moved to now with the filter's own velocity change since then;
//! - every network measurement is gated: one whose normalised innovation squared (NIS) is over
//!   the gate is rejected (the IMU carries on), and consecutive rejections are counted
//!   ([`DrFilter::disagreement_run`]): a network that keeps contradicting the IMU is a sign
//!   the estimate cannot be trusted, which the engine acts on.
//!
//! Pure: no clocks; times are the caller's engine µs.

/// Filter tuning.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FilterConfig {
    /// White acceleration noise of the IMU-derived acceleration, m/s² per √Hz (velocity random
    /// walk, m/s per √s).
    pub accel_noise: f64,
    /// Random walk of the acceleration bias, m/s² per √s.
    pub bias_walk: f64,
    /// Largest |bias| learnt, m/s² (an attitude error of 3° gives 0.5 m/s²).
    pub max_bias_mps2: f64,
    /// EKF velocity error while GNSS is good (1σ), m/s.
    pub ekf_vel_sigma_mps: f64,
    /// EKF position error while GNSS is good (1σ), m.
    pub ekf_pos_sigma_m: f64,
    /// Speed the estimate may never exceed, m/s (the state is clamped there).
    pub max_speed_mps: f64,
    /// A window whose NIS exceeds this is rejected as disagreeing with the IMU (16 = 4σ).
    pub nis_gate: f64,
    /// Longest IMU step integrated with its acceleration, µs; longer gaps are bridged at
    /// constant velocity with a wider uncertainty.
    pub max_step_us: u64,
}

impl Default for FilterConfig {
    fn default() -> Self {
        Self {
            accel_noise: 0.35,
            bias_walk: 0.01,
            max_bias_mps2: 1.0,
            ekf_vel_sigma_mps: 0.15,
            ekf_pos_sigma_m: 0.2,
            max_speed_mps: 10.0,
            nis_gate: 16.0,
            max_step_us: 50_000,
        }
    }
}

/// One axis: state [p, v, b] and its covariance.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Axis {
    x: [f64; 3],
    p: [[f64; 3]; 3],
}

impl Axis {
    fn new(pos: f64, vel: f64, pos_var: f64, vel_var: f64, bias: f64, bias_var: f64) -> Self {
        Self {
            x: [pos, vel, bias],
            p: [
                [pos_var, 0.0, 0.0],
                [0.0, vel_var, 0.0],
                [0.0, 0.0, bias_var],
            ],
        }
    }

    /// x ← F x + G a, P ← F P Fᵀ + Q with F = [[1, dt, −dt²/2], [0, 1, −dt], [0, 0, 1]].
    fn predict(&mut self, a: f64, dt: f64, q_a: f64, q_b: f64) {
        let [p, v, b] = self.x;
        let acc = a - b;
        self.x = [p + v * dt + 0.5 * acc * dt * dt, v + acc * dt, b];
        let f = [[1.0, dt, -0.5 * dt * dt], [0.0, 1.0, -dt], [0.0, 0.0, 1.0]];
        let p0 = self.p;
        let fp: [[f64; 3]; 3] = std::array::from_fn(|i| {
            std::array::from_fn(|j| (0..3).map(|k| f[i][k] * p0[k][j]).sum())
        });
        let mut np: [[f64; 3]; 3] = std::array::from_fn(|i| {
            std::array::from_fn(|j| (0..3).map(|k| fp[i][k] * f[j][k]).sum())
        });
        // white acceleration noise (continuous, density q_a²) and bias random walk
        let qa = q_a * q_a;
        np[0][0] += qa * dt.powi(3) / 3.0;
        np[0][1] += qa * dt * dt / 2.0;
        np[1][0] += qa * dt * dt / 2.0;
        np[1][1] += qa * dt;
        np[2][2] += q_b * q_b * dt;
        self.p = np;
        self.condition();
    }

    /// Keep P a covariance: symmetric, diagonal positive, every correlation within ±0.999.
    /// Rounding in the update (and any outside edit of P) can otherwise leave it indefinite,
    /// and an indefinite P grows without bound (a PX4 SITL replay reached σ 4e66 m).
    fn condition(&mut self) {
        for i in 0..3 {
            self.p[i][i] = self.p[i][i].max(1e-9);
        }
        for i in 0..3 {
            for j in 0..i {
                let lim = 0.999 * (self.p[i][i] * self.p[j][j]).sqrt();
                let m = (0.5 * (self.p[i][j] + self.p[j][i])).clamp(-lim, lim);
                self.p[i][j] = m;
                self.p[j][i] = m;
            }
        }
    }

    /// Scalar measurement of state `k` (0 = position, 1 = velocity) with variance `r`;
    /// returns the normalised innovation squared (before the update). With `learn_bias`
    /// false the bias is left alone (the network must not teach the IMU its own errors).
    fn update(&mut self, k: usize, z: f64, r: f64, learn_bias: bool) -> f64 {
        let y = z - self.x[k];
        let s = self.p[k][k] + r;
        if !(s.is_finite() && s > 0.0 && y.is_finite()) {
            return 0.0;
        }
        let bias_gain = if learn_bias { self.p[2][k] / s } else { 0.0 };
        let gain = [self.p[0][k] / s, self.p[1][k] / s, bias_gain];
        for (i, g) in gain.iter().enumerate() {
            self.x[i] += g * y;
        }
        // Joseph-free form for the states updated; P = (I − K H) P
        let row = self.p[k];
        for (i, g) in gain.iter().enumerate() {
            for (j, rj) in row.iter().enumerate() {
                self.p[i][j] -= g * rj;
            }
        }
        if !learn_bias {
            // the bias was not updated: its covariance with the rest is unchanged in truth,
            // but keeping it would let later updates move it; cut the correlation
            self.p[2][0] = 0.0;
            self.p[0][2] = 0.0;
            self.p[2][1] = 0.0;
            self.p[1][2] = 0.0;
        }
        self.condition();
        y * y / s
    }
}

/// The horizontal dead-reckoning filter (north, east).
#[derive(Debug, Clone)]
pub struct DrFilter {
    cfg: FilterConfig,
    axes: Option<[Axis; 2]>,
    t_us: u64,
    /// (engine µs, velocity north/east) at IMU rate, for moving a window's velocity to now.
    vel_history: std::collections::VecDeque<(u64, [f64; 2])>,
    /// Recent network NIS values (dead reckoning only).
    nis: std::collections::VecDeque<f64>,
    /// Consecutive network measurements over the gate.
    over_gate_run: u32,
    /// Physical (autopilot) seconds per engine second: 1 on a vehicle, N for a SITL run at
    /// speed-up N, whose sensor clock runs N times faster than the host's.
    time_scale: f64,
    /// Since when the EKF's position has disagreed with ours by more than a jump (its reset
    /// onto a glitching GNSS, say); a disagreement that lasts is taken over.
    ekf_jump_since_us: Option<u64>,
    /// Take the EKF's next position as it is (after our own switch back to GNSS).
    follow_next_ekf: bool,
}

/// An EKF position this far from ours is a jump (a reset), not a measurement, m.
const EKF_JUMP_M: f64 = 5.0;
/// A jump that lasts this long is the EKF's new frame, taken over, µs.
const EKF_JUMP_ACCEPT_US: u64 = 3_000_000;

/// 1σ of the zero velocity of a vehicle standing on the ground, m/s (it rocks on its legs).
pub const GROUND_SIGMA_MPS: f64 = 0.05;

/// How much velocity history is kept, µs: more than one window, and enough to re-anchor
/// at the last good GNSS report when a loss is only confirmed seconds later (a glitch).
const HISTORY_US: u64 = 10_000_000;

impl DrFilter {
    /// A filter that starts on the first EKF position it is given.
    pub fn new(cfg: FilterConfig) -> Self {
        Self {
            cfg,
            axes: None,
            t_us: 0,
            vel_history: std::collections::VecDeque::with_capacity(700),
            nis: std::collections::VecDeque::with_capacity(16),
            over_gate_run: 0,
            time_scale: 1.0,
            ekf_jump_since_us: None,
            follow_next_ekf: false,
        }
    }

    /// The EKF is about to move to another frame on purpose (we switched it back to GNSS):
    /// take its next position as it is.
    pub fn follow_next_ekf(&mut self) {
        self.follow_next_ekf = true;
    }

    /// True while the EKF's position has jumped away from ours and not been taken over yet.
    pub fn ekf_jumped(&self) -> bool {
        self.ekf_jump_since_us.is_some()
    }

    /// Physical seconds per engine second (the inverse of the IMU clock's measured rate).
    pub fn set_time_scale(&mut self, phys_per_engine: f64) {
        if phys_per_engine.is_finite() && phys_per_engine > 0.0 {
            self.time_scale = phys_per_engine;
        }
    }

    /// True once initialised from an EKF position.
    pub fn ready(&self) -> bool {
        self.axes.is_some()
    }

    /// Forget everything (an autopilot reboot: a new EKF frame).
    pub fn reset(&mut self) {
        self.axes = None;
        self.vel_history.clear();
        self.nis.clear();
        self.over_gate_run = 0;
    }

    /// Propagate to `t_us` with the horizontal IMU-derived acceleration (north, east), m/s².
    pub fn propagate(&mut self, t_us: u64, acc_ne_mps2: [f64; 2]) {
        let Some(axes) = self.axes.as_mut() else {
            return;
        };
        if t_us <= self.t_us {
            return;
        }
        let dt_us = t_us - self.t_us;
        self.t_us = t_us;
        if !acc_ne_mps2.iter().all(|a| a.is_finite()) {
            return;
        }
        if dt_us > self.cfg.max_step_us {
            // an IMU gap: bridge it at constant velocity (up to 5 s), uncertainty growing as
            // if the acceleration were unknown; the network's run of disagreement is stale
            self.over_gate_run = 0;
            let dt = dt_us.min(5_000_000) as f64 * 1e-6 * self.time_scale;
            for ax in axes.iter_mut() {
                let b = ax.x[2];
                ax.predict(b, dt, self.cfg.accel_noise * 3.0, self.cfg.bias_walk);
            }
        } else {
            let dt = dt_us as f64 * 1e-6 * self.time_scale;
            for (k, ax) in axes.iter_mut().enumerate() {
                ax.predict(acc_ne_mps2[k], dt, self.cfg.accel_noise, self.cfg.bias_walk);
                ax.x[2] = ax.x[2].clamp(-self.cfg.max_bias_mps2, self.cfg.max_bias_mps2);
            }
        }
        self.clamp_speed();
        let v = self.velocity_ne_mps().unwrap_or([0.0; 2]);
        self.vel_history.push_back((t_us, v));
        while self
            .vel_history
            .front()
            .is_some_and(|f| f.0.saturating_add(HISTORY_US) < t_us)
        {
            self.vel_history.pop_front();
        }
    }

    fn clamp_speed(&mut self) {
        let Some(axes) = self.axes.as_mut() else {
            return;
        };
        let s = axes[0].x[1].hypot(axes[1].x[1]);
        if s > self.cfg.max_speed_mps {
            let k = self.cfg.max_speed_mps / s;
            axes[0].x[1] *= k;
            axes[1].x[1] *= k;
        }
    }

    /// The EKF's position and velocity while GNSS is good (also initialises the filter).
    pub fn ekf_update(&mut self, t_us: u64, pos_ne_m: [f64; 2], vel_ne_mps: [f64; 2]) {
        if !(pos_ne_m
            .iter()
            .chain(vel_ne_mps.iter())
            .all(|v| v.is_finite()))
        {
            return;
        }
        let (rp, rv) = (
            self.cfg.ekf_pos_sigma_m.powi(2),
            self.cfg.ekf_vel_sigma_mps.powi(2),
        );
        match self.axes.as_mut() {
            None => {
                self.axes =
                    Some([0, 1].map(|k| {
                        Axis::new(pos_ne_m[k], vel_ne_mps[k], rp, rv, 0.0, 0.3f64.powi(2))
                    }));
                self.t_us = t_us;
            }
            Some(axes) => {
                let d = (pos_ne_m[0] - axes[0].x[0]).hypot(pos_ne_m[1] - axes[1].x[0]);
                let follow = std::mem::take(&mut self.follow_next_ekf);
                if d > EKF_JUMP_M && !follow {
                    // a jump: the EKF reset its position (e.g. onto a GNSS glitch). Keep our
                    // frame for now, and take the EKF's over only if it lasts.
                    let since = *self.ekf_jump_since_us.get_or_insert(t_us);
                    if t_us.saturating_sub(since) < EKF_JUMP_ACCEPT_US {
                        for (k, ax) in axes.iter_mut().enumerate() {
                            ax.update(1, vel_ne_mps[k], rv, true);
                        }
                        return;
                    }
                }
                self.ekf_jump_since_us = None;
                if d > EKF_JUMP_M {
                    for (k, ax) in axes.iter_mut().enumerate() {
                        ax.x[0] = pos_ne_m[k];
                        // a new position: no correlation with the old velocity and bias (a
                        // smaller variance with the old cross terms is no covariance at all)
                        ax.p[0] = [rp, 0.0, 0.0];
                        ax.p[1][0] = 0.0;
                        ax.p[2][0] = 0.0;
                    }
                }
                for (k, ax) in axes.iter_mut().enumerate() {
                    ax.update(0, pos_ne_m[k], rp, true);
                    ax.update(1, vel_ne_mps[k], rv, true);
                }
            }
        }
    }

    /// Move the position to `pos_ne_m` (a re-anchor or a reset of the EKF frame), keeping the
    /// velocity and bias; `pos_sigma_m` is the new position uncertainty.
    pub fn reposition(&mut self, pos_ne_m: [f64; 2], pos_sigma_m: f64) {
        if let Some(axes) = self.axes.as_mut() {
            for (k, ax) in axes.iter_mut().enumerate() {
                ax.x[0] = pos_ne_m[k];
                ax.p[0] = [pos_sigma_m.powi(2), 0.0, 0.0];
                ax.p[1][0] = 0.0;
                ax.p[2][0] = 0.0;
            }
        }
    }

    /// Re-anchor: the position at engine time `t_anchor_us` was `pos_ne_m` (the EKF's at the
    /// last good GNSS report); move to it plus the filter's own velocity integrated since.
    /// For a loss confirmed late (a GNSS glitch the EKF followed meanwhile) this drops what
    /// the EKF took in after the anchor.
    pub fn rewind_to(&mut self, t_anchor_us: u64, pos_ne_m: [f64; 2], pos_sigma_m: f64) {
        if !pos_ne_m.iter().all(|v| v.is_finite()) || self.axes.is_none() {
            return;
        }
        let mut d = [0.0; 2];
        let mut prev: Option<(u64, [f64; 2])> = None;
        for &(t, v) in self.vel_history.iter().filter(|(t, _)| *t >= t_anchor_us) {
            if let Some((tp, vp)) = prev {
                let dt = t.saturating_sub(tp) as f64 * 1e-6 * self.time_scale;
                d[0] += 0.5 * (v[0] + vp[0]) * dt;
                d[1] += 0.5 * (v[1] + vp[1]) * dt;
            }
            prev = Some((t, v));
        }
        self.reposition([pos_ne_m[0] + d[0], pos_ne_m[1] + d[1]], pos_sigma_m);
    }

    /// Forget the network's recent disagreement (after a gap its windows are not comparable).
    pub fn clear_disagreement(&mut self) {
        self.over_gate_run = 0;
    }

    /// The velocity the filter had at `t_us` (from its history; the current one if later).
    fn velocity_at(&self, t_us: u64) -> Option<[f64; 2]> {
        let i = self.vel_history.partition_point(|&(t, _)| t <= t_us);
        if i == 0 {
            return self.vel_history.front().map(|v| v.1);
        }
        self.vel_history.get(i - 1).map(|v| v.1)
    }

    /// A velocity measurement (north, east; physical m/s) averaged over engine times
    /// `[t0_us, t1_us]`, per-axis `sigma_mps`: moved to now with the filter's own velocity
    /// change since the middle of that span, gated at `nis_gate`. Returns (NIS, accepted).
    fn velocity_update(
        &mut self,
        t0_us: u64,
        t1_us: u64,
        vel_ne_mps: [f64; 2],
        sigma_mps: f64,
    ) -> Option<(f64, bool)> {
        if !(vel_ne_mps.iter().all(|v| v.is_finite()) && sigma_mps.is_finite() && sigma_mps > 0.0) {
            return None;
        }
        let now = self.velocity_ne_mps()?;
        let mid = self.velocity_at(t0_us / 2 + t1_us / 2).unwrap_or(now);
        let r = sigma_mps.powi(2);
        let gate = self.cfg.nis_gate;
        let axes = self.axes.as_mut()?;
        let z = [0, 1].map(|k| vel_ne_mps[k] + (now[k] - mid[k]));
        let nis = (0..2)
            .map(|k| (z[k] - axes[k].x[1]).powi(2) / (axes[k].p[1][1] + r))
            .fold(0.0, f64::max);
        let accepted = nis <= gate;
        if accepted {
            for (k, ax) in axes.iter_mut().enumerate() {
                ax.update(1, z[k], r, false);
            }
            self.clamp_speed();
        }
        Some((nis, accepted))
    }

    /// A network window: mean velocity (north, east; physical m/s, i.e. Δp over the window's
    /// span in sensor time) over engine times `[t0_us, t1_us]` with per-axis `sigma_mps`.
    /// Rejected (and counted) when it contradicts the IMU beyond the gate. Returns its NIS.
    pub fn window_update(
        &mut self,
        t0_us: u64,
        t1_us: u64,
        vel_ne_mps: [f64; 2],
        sigma_mps: f64,
    ) -> Option<f64> {
        let (nis, accepted) = self.velocity_update(t0_us, t1_us, vel_ne_mps, sigma_mps)?;
        if accepted {
            self.over_gate_run = 0;
        } else {
            self.over_gate_run += 1;
        }
        self.nis.push_back(nis);
        if self.nis.len() > 12 {
            self.nis.pop_front();
        }
        Some(nis)
    }

    /// A rotor-drag velocity (see [`crate::drag`]) over `[t0_us, t1_us]`; gated like
    /// the network's but not counted against it. Returns (NIS, accepted).
    pub fn drag_update(
        &mut self,
        t0_us: u64,
        t1_us: u64,
        vel_ne_mps: [f64; 2],
        sigma_mps: f64,
    ) -> Option<(f64, bool)> {
        self.velocity_update(t0_us, t1_us, vel_ne_mps, sigma_mps)
    }

    /// The vehicle stands on the ground over engine times `[t0_us, t1_us]`: velocity zero
    /// (1σ [`GROUND_SIGMA_MPS`]), taken without the gate — standing is not a sensor's opinion.
    pub fn ground_update(&mut self, t0_us: u64, t1_us: u64) -> Option<()> {
        let now = self.velocity_ne_mps()?;
        let mid = self.velocity_at(t0_us / 2 + t1_us / 2).unwrap_or(now);
        let r = GROUND_SIGMA_MPS.powi(2);
        let axes = self.axes.as_mut()?;
        for (k, ax) in axes.iter_mut().enumerate() {
            ax.update(1, now[k] - mid[k], r, false);
        }
        Some(())
    }

    /// Consecutive network windows that disagreed with the IMU beyond the gate.
    pub fn disagreement_run(&self) -> u32 {
        self.over_gate_run
    }

    /// Mean NIS of the recent network windows (≈ 1 when the stated σ is right).
    pub fn mean_nis(&self) -> Option<f64> {
        (!self.nis.is_empty()).then(|| self.nis.iter().sum::<f64>() / self.nis.len() as f64)
    }

    /// Forget the network statistics (a new dead-reckoning run).
    pub fn clear_window_stats(&mut self) {
        self.nis.clear();
        self.over_gate_run = 0;
    }

    /// Position (north, east) at `t_us`, extrapolated from the filter time by its velocity.
    pub fn position_ne_m(&self, t_us: u64) -> Option<[f64; 2]> {
        let axes = self.axes.as_ref()?;
        let dt = t_us.saturating_sub(self.t_us).min(1_000_000) as f64 * 1e-6 * self.time_scale;
        Some([0, 1].map(|k| axes[k].x[0] + axes[k].x[1] * dt))
    }

    /// Velocity (north, east), m/s.
    pub fn velocity_ne_mps(&self) -> Option<[f64; 2]> {
        let axes = self.axes.as_ref()?;
        Some([axes[0].x[1], axes[1].x[1]])
    }

    /// Learnt acceleration bias (north, east), m/s².
    pub fn bias_ne_mps2(&self) -> Option<[f64; 2]> {
        let axes = self.axes.as_ref()?;
        Some([axes[0].x[2], axes[1].x[2]])
    }

    /// Per-axis position 1σ (the larger axis), m.
    pub fn position_sigma_m(&self) -> Option<f64> {
        let axes = self.axes.as_ref()?;
        Some(axes[0].p[0][0].max(axes[1].p[0][0]).max(0.0).sqrt())
    }

    /// Engine time the filter has been propagated to, µs.
    pub fn t_us(&self) -> u64 {
        self.t_us
    }
}

/// Horizontal (north, east) acceleration from a body-FRD specific force and the attitude:
/// the first two rows of R_nb · f (gravity has no horizontal part).
pub fn horizontal_accel_ne(acc_frd_mps2: [f64; 3], roll: f64, pitch: f64, yaw: f64) -> [f64; 2] {
    let (sr, cr) = roll.sin_cos();
    let (sp, cp) = pitch.sin_cos();
    let (sy, cy) = yaw.sin_cos();
    let [fx, fy, fz] = acc_frd_mps2;
    // R_nb = Rz(yaw) · Ry(pitch) · Rx(roll), rows 0 and 1
    let n = cy * cp * fx + (cy * sp * sr - sy * cr) * fy + (cy * sp * cr + sy * sr) * fz;
    let e = sy * cp * fx + (sy * sp * sr + cy * cr) * fy + (sy * sp * cr - cy * sr) * fz;
    [n, e]
}

#[cfg(test)]
mod tests;
