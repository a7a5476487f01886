//! Rotor drag as a velocity sensor: fitted online while GNSS is good, used while dead reckoning.
//!
//! A multirotor's thrust acts along its body z axis, so the accelerometer's body x and y
//! specific force is the aerodynamic drag alone — roughly proportional to the velocity through
//! the air. Rotated by yaw into a level north/east frame, `g = −μ·(v − w)`, with `v` the
//! ground velocity and `w` the wind: linear in `(μ, u = μ·w)`. While GNSS is good the engine
//! feeds blocks of averaged specific force with the EKF's velocity, and a recursive least-squares
//! fit with forgetting learns μ and the wind for this airframe and this flight (ArduPilot's
//! EKF3 needs `EK3_DRAG_BCOEF_*` / `EK3_DRAG_MCOEF` tuned by hand for the same physics). While
//! dead reckoning the fit is frozen and every block gives a velocity `v = w − g/μ` with its
//! uncertainty from the fit's residual — a measurement that does not depend on the network's
//! training range, so a vehicle speeding up in closed loop is seen at once.
//!
//! Pure: plain numbers in, plain numbers out.

use nalgebra::{Matrix3, Vector3};

/// Fit settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DragConfig {
    /// Use drag at all.
    pub enabled: bool,
    /// Forgetting factor per block (0.995 at 5 blocks/s ≈ a 40 s memory).
    pub forgetting: f64,
    /// Prior drag coefficient μ, 1/s, and its 1σ (regularises a fit from hovering only).
    pub prior_mu: f64,
    /// 1σ of the prior on μ, 1/s.
    pub prior_mu_sigma: f64,
    /// Blocks needed before the fit is used.
    pub min_blocks: u32,
    /// Smallest usable μ, 1/s (below it the force says too little about the velocity).
    pub min_mu: f64,
    /// Block length, µs of sensor time.
    pub block_us: u64,
}

impl Default for DragConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            forgetting: 0.995,
            prior_mu: 0.3,
            prior_mu_sigma: 0.3,
            min_blocks: 50,
            min_mu: 0.05,
            block_us: 200_000,
        }
    }
}

/// The online fit of `g = −μ·v + u` (per north/east axis, shared μ): least squares with
/// exponential forgetting, regularised by a prior, solved directly each block.
///
/// Why not a recursive (RLS) update: the recursive form with forgetting needs its covariance
/// bounded by hand, and clamping its diagonal without the off-diagonal terms made it settle far
/// from the least-squares answer (measured on a corpus flight in 4 m/s wind: μ 0.11 /s and a
/// 6.5 m/s wind where least squares over the same minute gives 0.31 /s and 4.4 m/s, the truth
/// being 4 m/s; its velocities were then off by 5–10 m/s). The normal equations are 3×3: solving
/// them every block costs less than the recursive update's bookkeeping.
#[derive(Debug, Clone, PartialEq)]
pub struct DragFit {
    cfg: DragConfig,
    /// [μ, u_n, u_e].
    theta: [f64; 3],
    /// Posterior covariance of θ (data at the residual variance, plus the prior).
    cov: Matrix3<f64>,
    /// Forgotten sums of the normal equations: Σ h hᵀ, Σ h y, Σ y², Σ 1 (axis samples).
    hh: Matrix3<f64>,
    hy: Vector3<f64>,
    yy: f64,
    n: f64,
    blocks: u32,
    /// Mean squared residual of g over the memory, (m/s²)².
    res_var: f64,
}

impl DragFit {
    /// A fit at the prior.
    pub fn new(cfg: DragConfig) -> Self {
        let mut f = Self {
            cfg,
            theta: [cfg.prior_mu, 0.0, 0.0],
            cov: Matrix3::zeros(),
            hh: Matrix3::zeros(),
            hy: Vector3::zeros(),
            yy: 0.0,
            n: 0.0,
            blocks: 0,
            res_var: 0.25,
        };
        f.cov = f
            .prior_information()
            .try_inverse()
            .unwrap_or_else(Matrix3::zeros);
        f
    }

    /// Forget everything (another airframe or frame: an autopilot reboot).
    pub fn reset(&mut self) {
        *self = Self::new(self.cfg);
    }

    /// The prior as information: μ about `prior_mu` with `prior_mu_sigma`, each u = μ·w about 0
    /// with 2 m/s² (a wind of several m/s).
    fn prior_information(&self) -> Matrix3<f64> {
        Matrix3::from_diagonal(&Vector3::new(
            1.0 / self.cfg.prior_mu_sigma.max(1e-3).powi(2),
            0.25,
            0.25,
        ))
    }

    /// One block while GNSS is good: mean level-frame horizontal specific force `g_ne` and the
    /// EKF's ground velocity `v_ne` over it.
    pub fn observe(&mut self, g_ne: [f64; 2], v_ne: [f64; 2]) {
        if !self.cfg.enabled || !g_ne.iter().chain(v_ne.iter()).all(|x| x.is_finite()) {
            return;
        }
        let lambda = self.cfg.forgetting;
        self.hh *= lambda;
        self.hy *= lambda;
        self.yy *= lambda;
        self.n *= lambda;
        for (k, &y) in g_ne.iter().enumerate() {
            let h = if k == 0 {
                Vector3::new(-v_ne[0], 1.0, 0.0)
            } else {
                Vector3::new(-v_ne[1], 0.0, 1.0)
            };
            self.hh += h * h.transpose();
            self.hy += h * y;
            self.yy += y * y;
            self.n += 1.0;
        }
        self.blocks = self.blocks.saturating_add(1);
        self.solve();
    }

    /// θ from the normal equations and the prior, at the current residual variance; then the
    /// residual variance of that θ over the memory.
    fn solve(&mut self) {
        let r = self.res_var.max(1e-4);
        let prior = self.prior_information();
        let theta0 = Vector3::new(self.cfg.prior_mu, 0.0, 0.0);
        let a = self.hh / r + prior;
        let Some(cov) = a.try_inverse() else {
            return;
        };
        let theta = cov * (self.hy / r + prior * theta0);
        if !theta.iter().all(|v| v.is_finite()) {
            return;
        }
        let rss = self.yy - 2.0 * theta.dot(&self.hy) + (theta.transpose() * self.hh * theta)[0];
        if self.n > 6.0 && rss.is_finite() {
            self.res_var = (rss.max(0.0) / (self.n - 3.0)).max(1e-4);
        }
        self.theta = [theta[0], theta[1], theta[2]];
        self.cov = cov;
    }

    /// True once enough blocks were fitted and μ is usable.
    pub fn ready(&self) -> bool {
        self.cfg.enabled && self.blocks >= self.cfg.min_blocks && self.theta[0] >= self.cfg.min_mu
    }

    /// Fitted μ, 1/s.
    pub fn mu(&self) -> f64 {
        self.theta[0]
    }

    /// Fitted wind (north, east), m/s.
    pub fn wind_ne_mps(&self) -> [f64; 2] {
        let mu = self.theta[0].max(self.cfg.min_mu);
        [self.theta[1] / mu, self.theta[2] / mu]
    }

    /// RMS residual of the fit, m/s².
    pub fn residual_rms(&self) -> f64 {
        self.res_var.sqrt()
    }

    /// Ground velocity (north, east) from one block's force, and its per-axis 1σ, m/s.
    pub fn velocity(&self, g_ne: [f64; 2]) -> Option<([f64; 2], f64)> {
        if !self.ready() || !g_ne.iter().all(|x| x.is_finite()) {
            return None;
        }
        let mu = self.theta[0];
        let v = [
            (self.theta[1] - g_ne[0]) / mu,
            (self.theta[2] - g_ne[1]) / mu,
        ];
        // the fit's residual, plus μ's own uncertainty acting on the airspeed
        let air = [v[0] - self.theta[1] / mu, v[1] - self.theta[2] / mu];
        let air_speed = air[0].hypot(air[1]);
        let sigma = (self.res_var / (mu * mu)
            + self.cov[(0, 0)] * (air_speed / mu).powi(2)
            + (self.cov[(1, 1)] + self.cov[(2, 2)]) / (2.0 * mu * mu))
            .sqrt();
        Some((v, sigma))
    }
}

/// Level-frame horizontal specific force: body x/y rotated by yaw only (thrust, along body z,
/// does not enter; at moderate tilt the body x/y axes are close to level).
pub fn level_force_ne(acc_frd_mps2: [f64; 3], yaw_rad: f64) -> [f64; 2] {
    let (s, c) = yaw_rad.sin_cos();
    let [fx, fy, _] = acc_frd_mps2;
    [c * fx - s * fy, s * fx + c * fy]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lcg(x: &mut u64) -> f64 {
        *x = x
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((*x >> 11) as f64 / (1u64 << 53) as f64) - 0.5
    }

    #[test]
    fn learns_drag_and_wind_from_a_periodic_flight_then_reads_velocity() {
        // μ = 0.35 /s, wind 3 m/s from the west (blowing east); the vehicle flies a sinusoid
        let (mu, w) = (0.35, [0.0, 3.0]);
        let mut f = DragFit::new(DragConfig::default());
        let mut x = 1u64;
        for k in 0..600 {
            let t = k as f64 * 0.2;
            let v = [2.0 * (t * 0.3).sin(), 1.0 * (t * 0.7).cos()];
            let g = [
                -mu * (v[0] - w[0]) + 0.05 * lcg(&mut x),
                -mu * (v[1] - w[1]) + 0.05 * lcg(&mut x),
            ];
            f.observe(g, v);
        }
        assert!(f.ready());
        assert!((f.mu() - mu).abs() < 0.02, "μ {}", f.mu());
        let wind = f.wind_ne_mps();
        assert!(
            (wind[1] - 3.0).abs() < 0.2 && wind[0].abs() < 0.2,
            "{wind:?}"
        );
        // a speed never flown while fitting: 6 m/s north
        let (v, s) = f.velocity([-mu * 6.0, mu * 3.0]).unwrap();
        assert!((v[0] - 6.0).abs() < 0.5 && v[1].abs() < 0.3, "{v:?}");
        assert!(s > 0.0 && s < 1.0, "σ {s}");
    }

    #[test]
    fn the_fit_is_the_least_squares_answer_over_its_memory() {
        // no forgetting and a weak prior: θ must be the plain least-squares solution of the
        // blocks (the recursive form this replaced settled at μ 0.11 where this says 0.31)
        let cfg = DragConfig {
            forgetting: 1.0,
            prior_mu_sigma: 100.0,
            ..DragConfig::default()
        };
        let mut f = DragFit::new(cfg);
        let (mu, w) = (0.31, [3.5, -2.6]);
        let mut x = 7u64;
        let (mut hh, mut hy) = (Matrix3::<f64>::zeros(), Vector3::<f64>::zeros());
        for k in 0..400 {
            let t = k as f64 * 0.2;
            let v = [1.5 * (t * 0.4).sin() + 0.5, 2.0 * (t * 0.13).cos()];
            let g = [
                -mu * (v[0] - w[0]) + 0.3 * lcg(&mut x),
                -mu * (v[1] - w[1]) + 0.3 * lcg(&mut x),
            ];
            f.observe(g, v);
            for (h, y) in [
                (Vector3::new(-v[0], 1.0, 0.0), g[0]),
                (Vector3::new(-v[1], 0.0, 1.0), g[1]),
            ] {
                hh += h * h.transpose();
                hy += h * y;
            }
        }
        let ls = hh.try_inverse().unwrap() * hy;
        assert!((f.mu() - ls[0]).abs() < 1e-3, "μ {} vs {}", f.mu(), ls[0]);
        let wind = f.wind_ne_mps();
        for k in 0..2 {
            assert!(
                (wind[k] - ls[k + 1] / ls[0]).abs() < 1e-2,
                "{wind:?} vs {ls:?}"
            );
        }
        assert!((f.mu() - mu).abs() < 0.02 && (wind[0] - w[0]).abs() < 0.2);
        // the residual is the noise's: uniform ±0.15 m/s² has σ 0.087
        assert!(
            (f.residual_rms() - 0.087).abs() < 0.01,
            "{}",
            f.residual_rms()
        );
    }

    #[test]
    fn hover_only_keeps_the_prior_and_stays_unready_until_enough_blocks() {
        let mut f = DragFit::new(DragConfig::default());
        for _ in 0..10 {
            f.observe([0.0, 0.0], [0.0, 0.0]);
        }
        assert!(!f.ready());
        assert!(f.velocity([0.0, 0.0]).is_none());
        for _ in 0..100 {
            f.observe([0.0, 0.0], [0.0, 0.0]);
        }
        assert!((f.mu() - 0.3).abs() < 0.05, "the prior holds: {}", f.mu());
        f.observe([f64::NAN, 0.0], [0.0, 0.0]);
        assert!(f.mu().is_finite());
    }

    #[test]
    fn level_force_rotates_by_yaw() {
        let g = level_force_ne([-1.0, 0.0, -9.8], std::f64::consts::FRAC_PI_2);
        assert!(g[0].abs() < 1e-12 && (g[1] + 1.0).abs() < 1e-12, "{g:?}");
    }
}
