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

/// The online fit of `g = −μ·v + u` (per north/east axis, shared μ).
#[derive(Debug, Clone, PartialEq)]
pub struct DragFit {
    cfg: DragConfig,
    /// [μ, u_n, u_e].
    theta: [f64; 3],
    p: [[f64; 3]; 3],
    blocks: u32,
    /// Exponentially weighted mean squared residual of g, (m/s²)².
    res_var: f64,
}

impl DragFit {
    /// A fit at the prior.
    pub fn new(cfg: DragConfig) -> Self {
        let s2 = cfg.prior_mu_sigma.powi(2);
        Self {
            cfg,
            theta: [cfg.prior_mu, 0.0, 0.0],
            p: [[s2, 0.0, 0.0], [0.0, 4.0, 0.0], [0.0, 0.0, 4.0]],
            blocks: 0,
            res_var: 0.25,
        }
    }

    /// Forget everything (another airframe or frame: an autopilot reboot).
    pub fn reset(&mut self) {
        *self = Self::new(self.cfg);
    }

    /// One block while GNSS is good: mean level-frame horizontal specific force `g_ne` and the
    /// EKF's ground velocity `v_ne` over it.
    pub fn observe(&mut self, g_ne: [f64; 2], v_ne: [f64; 2]) {
        if !self.cfg.enabled || !g_ne.iter().chain(v_ne.iter()).all(|x| x.is_finite()) {
            return;
        }
        let lambda = self.cfg.forgetting;
        for (k, &y) in g_ne.iter().enumerate() {
            let h = if k == 0 {
                [-v_ne[0], 1.0, 0.0]
            } else {
                [-v_ne[1], 0.0, 1.0]
            };
            let pred: f64 = (0..3).map(|i| h[i] * self.theta[i]).sum();
            let e = y - pred;
            let ph: [f64; 3] = [0, 1, 2].map(|i| (0..3).map(|j| self.p[i][j] * h[j]).sum());
            let s = self.res_var.max(1e-4) + (0..3).map(|i| h[i] * ph[i]).sum::<f64>();
            let gain = ph.map(|v| v / s);
            for (i, g) in gain.iter().enumerate() {
                self.theta[i] += g * e;
            }
            let mut np = self.p;
            for (i, row) in np.iter_mut().enumerate() {
                for (j, v) in row.iter_mut().enumerate() {
                    *v = (self.p[i][j] - gain[i] * ph[j]) / lambda.sqrt();
                }
            }
            // bounded growth under forgetting; keep μ's variance within its prior
            for (i, row) in np.iter_mut().enumerate() {
                row[i] = row[i].clamp(
                    1e-8,
                    if i == 0 {
                        self.cfg.prior_mu_sigma.powi(2)
                    } else {
                        4.0
                    },
                );
            }
            self.p = np;
            self.res_var = 0.98 * self.res_var + 0.02 * e * e;
        }
        self.blocks = self.blocks.saturating_add(1);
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
            + self.p[0][0] * (air_speed / mu).powi(2)
            + (self.p[1][1] + self.p[2][2]) / (2.0 * mu * mu))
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
