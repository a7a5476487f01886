//! Rotor drag as a velocity sensor: fitted online while GNSS is good, used while dead reckoning.
//!
//! A multirotor's thrust acts along its body z axis, so the accelerometer's body x and y
//! specific force is the aerodynamic drag alone. Per body axis, with `a` the air-relative
//! velocity along it, `f = −(μ·√(|f_z|/g) + β·|a|)·a`: momentum drag (μ, the rotors bending
//! the inflow, linear in `a` and growing with the rotors' mass flow, √thrust by momentum theory;
//! `|f_z|` is the thrust's specific force) plus bluff-body drag (β = ½ρ·Cd·A/m, quadratic) — the
//! model ArduPilot's EKF3 uses with `EK3_DRAG_MCOEF` / `EK3_DRAG_BCOEF_*` set by hand, and its
//! SITL flies (with the √thrust). The air velocity
//! is the ground velocity less the wind, rotated into the body by yaw. While GNSS is good the
//! engine feeds blocks of averaged body force with the block's yaw and the EKF's velocity, and a
//! regularised Gauss-Newton fit over the recent blocks (exponential forgetting) learns μ, β and
//! the wind for this airframe and this flight. While dead reckoning the fit is frozen and every
//! block gives a velocity by inverting the model, with its uncertainty from the fit's residual
//! and covariance — a measurement that does not depend on the network's training range, so a
//! vehicle speeding up in closed loop is seen at once.
//!
//! Why this model: on the 38 training and validation flights of the SITL corpus, drag-only
//! dead reckoning from this fit ended 30 s outages at a median / p90 of 0.73 / 2.46 m against
//! 1.02 / 4.88 m for the linear `−μ·(v − w)` it replaced and 0.81 / 2.85 m without the √thrust
//! (60 s: 1.44 / 4.22, 1.76 / 6.21, 1.51 / 4.64 m); quadratic in the airspeed's magnitude instead
//! of per axis did worse at p90 than linear (`scripts/drag_models.py`; models/README.md).
//!
//! Pure: plain numbers in, plain numbers out.

use std::collections::VecDeque;

use nalgebra::{Matrix2x4, Matrix4, Vector4};

/// Fit settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DragConfig {
    /// Use drag at all.
    pub enabled: bool,
    /// Forgetting factor per block (0.995 at 5 blocks/s ≈ a 40 s memory).
    pub forgetting: f64,
    /// Blocks kept for the fit (their weight has fallen to forgetting^memory_blocks).
    pub memory_blocks: usize,
    /// Prior momentum-drag coefficient μ, 1/s (regularises a fit from hovering only).
    pub prior_mu: f64,
    /// 1σ of the prior on μ, 1/s.
    pub prior_mu_sigma: f64,
    /// Prior bluff-body coefficient β, 1/m (½ρ·Cd·A/m: about 0.03 for a 1–2 kg quadrotor).
    pub prior_beta: f64,
    /// 1σ of the prior on β, 1/m.
    pub prior_beta_sigma: f64,
    /// 1σ of the prior on each wind component (about 0), m/s.
    pub prior_wind_sigma_mps: f64,
    /// Blocks needed before the fit is used.
    pub min_blocks: u32,
    /// Smallest drag slope at 1 m/s, μ + 2β, 1/s, for the fit to be used: below it the force
    /// says too little about the velocity (a vehicle, or a simulator, without drag). The fit
    /// holds μ at or above half of it.
    pub min_mu: f64,
    /// Block length, µs of sensor time.
    pub block_us: u64,
    /// A block's force is fitted against the EKF's velocity this long before the block's
    /// middle, µs of autopilot time (interpolated between its LOCAL_POSITION_NED reports on the
    /// autopilot's clock): the force the IMU reports lags the velocity the EKF reports.
    pub velocity_delay_us: u64,
}

impl Default for DragConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            forgetting: 0.995,
            memory_blocks: 600,
            prior_mu: 0.25,
            prior_mu_sigma: 0.15,
            prior_beta: 0.03,
            prior_beta_sigma: 0.03,
            prior_wind_sigma_mps: 4.0,
            min_blocks: 50,
            min_mu: 0.05,
            block_us: 200_000,
            velocity_delay_us: 50_000,
        }
    }
}

/// One fitted block: mean body x/y specific force, the momentum-drag scale √(|f_z|/g), the
/// yaw's (cos, sin), the EKF's velocity.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Block {
    f_xy: [f64; 2],
    k_thrust: f64,
    yaw_cs: [f64; 2],
    v_ne: [f64; 2],
}

/// Standard gravity, m/s².
const G_MPS2: f64 = 9.80665;

/// The momentum-drag scale √(|f_z|/g) of a block's mean body z force (1 in a hover), held to
/// 0.3..2 (a free fall or a hard pull-up says little about the rotors' inflow); None when not
/// finite.
fn thrust_scale(f_z: f64) -> Option<f64> {
    f_z.is_finite()
        .then(|| (f_z.abs() / G_MPS2).sqrt().clamp(0.3, 2.0))
}

/// Per-axis drag `−(μ + β|a|)·a` and its derivative in `a` (its magnitude always ≥ μ > 0);
/// `mu` here already carries the block's thrust scale.
fn axis_force(mu: f64, beta: f64, a: f64) -> (f64, f64) {
    (-(mu + beta * a.abs()) * a, -(mu + 2.0 * beta * a.abs()))
}

/// The air velocity along one body axis that gives force `f`: `|f| = μ|a| + β a²` solved for
/// |a| (the root that is continuous at β = 0), of the sign opposite to `f`.
fn axis_air_speed(mu: f64, beta: f64, f: f64) -> f64 {
    let m = f.abs();
    let s = 2.0 * m / (mu + (mu * mu + 4.0 * beta * m).sqrt());
    -f.signum() * s
}

/// Unit (cos, sin) of a yaw or of a block's mean of them; None when they cancel or are not
/// finite.
fn unit(cs: [f64; 2]) -> Option<[f64; 2]> {
    let n = cs[0].hypot(cs[1]);
    (n.is_finite() && n > 1e-6).then(|| [cs[0] / n, cs[1] / n])
}

/// North/east → body x/y by yaw.
fn to_body(cs: [f64; 2], ne: [f64; 2]) -> [f64; 2] {
    [
        cs[0] * ne[0] + cs[1] * ne[1],
        -cs[1] * ne[0] + cs[0] * ne[1],
    ]
}

/// Body x/y → north/east by yaw.
fn to_ne(cs: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    [cs[0] * b[0] - cs[1] * b[1], cs[1] * b[0] + cs[0] * b[1]]
}

/// The online fit of per-axis momentum + bluff-body drag and the wind: Gauss-Newton over the
/// last blocks with exponential forgetting, regularised by a prior, a few steps each block.
///
/// Why not a recursive (RLS) update: the recursive form with forgetting needs its covariance
/// bounded by hand, and clamping its diagonal without the off-diagonal terms made it settle far
/// from the least-squares answer (measured on a corpus flight in 4 m/s wind: μ 0.11 /s and a
/// 6.5 m/s wind where least squares over the same minute gives 0.31 /s and 4.4 m/s, the truth
/// being 4 m/s). The model is not linear in the wind, and 4 parameters over a few hundred
/// blocks cost little to solve again each block.
#[derive(Debug, Clone, PartialEq)]
pub struct DragFit {
    cfg: DragConfig,
    /// [μ, β, w_n, w_e].
    theta: Vector4<f64>,
    /// Posterior covariance of θ (data at the residual variance, plus the prior).
    cov: Matrix4<f64>,
    /// The blocks of the memory, oldest first.
    blocks_kept: VecDeque<Block>,
    blocks: u32,
    /// Weighted mean squared residual of the force over the memory, (m/s²)².
    res_var: f64,
}

impl DragFit {
    /// A fit at the prior.
    pub fn new(cfg: DragConfig) -> Self {
        let mut f = Self {
            cfg,
            theta: Self::prior_mean(&cfg),
            cov: Matrix4::zeros(),
            blocks_kept: VecDeque::new(),
            blocks: 0,
            res_var: 0.25,
        };
        f.cov = f
            .prior_information()
            .try_inverse()
            .unwrap_or_else(Matrix4::zeros);
        f
    }

    /// Forget everything (another airframe or frame: an autopilot reboot).
    pub fn reset(&mut self) {
        *self = Self::new(self.cfg);
    }

    fn prior_mean(cfg: &DragConfig) -> Vector4<f64> {
        Vector4::new(
            cfg.prior_mu.max(0.5 * cfg.min_mu),
            cfg.prior_beta.max(0.0),
            0.0,
            0.0,
        )
    }

    /// The prior as information (inverse variances).
    fn prior_information(&self) -> Matrix4<f64> {
        let c = &self.cfg;
        Matrix4::from_diagonal(&Vector4::new(
            c.prior_mu_sigma.max(1e-3).powi(-2),
            c.prior_beta_sigma.max(1e-4).powi(-2),
            c.prior_wind_sigma_mps.max(1e-2).powi(-2),
            c.prior_wind_sigma_mps.max(1e-2).powi(-2),
        ))
    }

    /// One block while GNSS is good: mean body specific force `f_frd` (FRD, m/s²), the mean
    /// (cos, sin) of the yaw over it and the EKF's ground velocity `v_ne`.
    pub fn observe(&mut self, f_frd: [f64; 3], yaw_cs: [f64; 2], v_ne: [f64; 2]) {
        if !self.cfg.enabled || !f_frd.iter().chain(v_ne.iter()).all(|x| x.is_finite()) {
            return;
        }
        let (Some(yaw_cs), Some(k_thrust)) = (unit(yaw_cs), thrust_scale(f_frd[2])) else {
            return;
        };
        self.blocks_kept.push_back(Block {
            f_xy: [f_frd[0], f_frd[1]],
            k_thrust,
            yaw_cs,
            v_ne,
        });
        while self.blocks_kept.len() > self.cfg.memory_blocks.max(8) {
            self.blocks_kept.pop_front();
        }
        self.blocks = self.blocks.saturating_add(1);
        // from the prior the first time, then warm: the fit moves little per block
        let steps = if self.blocks == 1 { 8 } else { 3 };
        for _ in 0..steps {
            self.gauss_newton_step();
        }
    }

    /// One regularised Gauss-Newton step at the current residual variance, projected onto
    /// μ ≥ min_mu and β ≥ 0; then the residual variance and the covariance at the new θ.
    fn gauss_newton_step(&mut self) {
        let r_var = self.res_var.max(1e-4);
        let prior = self.prior_information();
        let mut a = Matrix4::<f64>::zeros();
        let mut b = Vector4::<f64>::zeros();
        self.accumulate(&self.theta, |w, j, r| {
            a += j * j.transpose() * (w / r_var);
            b += j * (r * w / r_var);
        });
        a += prior;
        b += prior * (Self::prior_mean(&self.cfg) - self.theta);
        let Some(step) = a.lu().solve(&b) else {
            return;
        };
        let mut theta = self.theta + step;
        theta[0] = theta[0].max(0.5 * self.cfg.min_mu);
        theta[1] = theta[1].max(0.0);
        if !theta.iter().all(|v| v.is_finite()) {
            return;
        }
        self.theta = theta;
        let (mut rss, mut n) = (0.0, 0.0);
        let mut a = prior;
        self.accumulate(&self.theta, |w, j, r| {
            rss += w * r * r;
            n += w;
            a += j * j.transpose() * (w / r_var);
        });
        if n > 6.0 && rss.is_finite() {
            self.res_var = (rss / (n - 4.0)).max(1e-4);
        }
        if let Some(cov) = a.try_inverse() {
            self.cov = cov;
        }
    }

    /// Calls `each(weight, ∂f/∂θ, residual)` for both body axes of every kept block at `theta`.
    fn accumulate(&self, theta: &Vector4<f64>, mut each: impl FnMut(f64, Vector4<f64>, f64)) {
        let (mu, beta) = (theta[0], theta[1]);
        let mut w = 1.0;
        for blk in self.blocks_kept.iter().rev() {
            let [c, s] = blk.yaw_cs;
            let air = to_body(blk.yaw_cs, [blk.v_ne[0] - theta[2], blk.v_ne[1] - theta[3]]);
            // ∂a/∂(w_n, w_e) per body axis
            let da_dw = [[-c, -s], [s, -c]];
            for k in 0..2 {
                let (f, df_da) = axis_force(mu * blk.k_thrust, beta, air[k]);
                let j = Vector4::new(
                    -air[k] * blk.k_thrust,
                    -air[k].abs() * air[k],
                    df_da * da_dw[k][0],
                    df_da * da_dw[k][1],
                );
                each(w, j, blk.f_xy[k] - f);
            }
            w *= self.cfg.forgetting;
        }
    }

    /// True once enough blocks were fitted, the force reads the velocity (slope ≥ `min_mu`) and
    /// the flight has taught the fit μ (its 1σ at most half of it): a hover leaves μ at its
    /// prior, and a fit that never saw the vehicle move would read any motion without a force
    /// (an airframe or a simulator without drag) as standing in the wind.
    pub fn ready(&self) -> bool {
        self.cfg.enabled
            && self.blocks >= self.cfg.min_blocks
            && self.theta[0] + 2.0 * self.theta[1] >= self.cfg.min_mu
            && self.cov[(0, 0)].max(0.0).sqrt() <= 0.5 * self.theta[0]
    }

    /// Fitted momentum-drag coefficient μ at hover thrust, 1/s.
    pub fn mu(&self) -> f64 {
        self.theta[0]
    }

    /// Fitted bluff-body coefficient β, 1/m.
    pub fn beta(&self) -> f64 {
        self.theta[1]
    }

    /// Fitted wind (north, east), m/s.
    pub fn wind_ne_mps(&self) -> [f64; 2] {
        [self.theta[2], self.theta[3]]
    }

    /// RMS residual of the fit, m/s².
    pub fn residual_rms(&self) -> f64 {
        self.res_var.sqrt()
    }

    /// How far the velocity this fit reads wanders from the truth once it is frozen, per axis,
    /// m/s: the RMS difference between the means of adjacent `segment_blocks`-block segments of
    /// the velocity residual (drag-read − EKF) over the fit's memory. A gust changes the wind
    /// the fit holds, and a model error changes with the motion; both show in this residual
    /// while GNSS is good, and both carry on into an outage as a slowly changing velocity bias.
    /// None before the fit is used, or with fewer than 3 segments in the memory.
    ///
    /// Why a 1 s–10 s statistic, not the residual's spread: most of that spread is block noise,
    /// which averages out over an outage; the segments' differences keep the slow part. On the
    /// SITL corpus's training flights, 0.7 × this over 5 s segments as the velocity bias
    /// covered 75 % / 93 % of drag-only dead-reckoning errors at 40 s within 1σ / 2σ, alike in
    /// calm air and in 2, 4 and 6 m/s of turbulent wind; the engine, which also takes the network,
    /// uses 0.6, chosen on the validation flights (`models/README.md`, "A σ that grows with the
    /// wind" and "The EKF velocity a drag block is fitted against").
    pub fn drift_sigma_mps(&self, segment_blocks: usize) -> Option<f64> {
        let n = segment_blocks.max(1);
        if !self.ready() || self.blocks_kept.len() < 3 * n {
            return None;
        }
        let mut means: Vec<[f64; 2]> = Vec::with_capacity(self.blocks_kept.len() / n);
        let mut sum = [0.0; 2];
        let mut count = 0usize;
        for blk in &self.blocks_kept {
            let (v, _) = self.read_velocity(blk.f_xy, blk.k_thrust, blk.yaw_cs);
            sum[0] += v[0] - blk.v_ne[0];
            sum[1] += v[1] - blk.v_ne[1];
            count += 1;
            if count == n {
                means.push(sum.map(|v| v / n as f64));
                sum = [0.0; 2];
                count = 0;
            }
        }
        let d2: f64 = means
            .windows(2)
            .map(|w| (w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2))
            .sum::<f64>()
            / (2 * (means.len() - 1)) as f64;
        let s = d2.sqrt();
        s.is_finite().then_some(s)
    }

    /// The model inverted at the current θ: ground velocity (north, east) and the body air
    /// velocity from a block's body x/y force, momentum-drag scale and unit yaw (cos, sin).
    fn read_velocity(
        &self,
        f_xy: [f64; 2],
        k_thrust: f64,
        yaw_cs: [f64; 2],
    ) -> ([f64; 2], [f64; 2]) {
        let (mu, beta) = (self.theta[0] * k_thrust, self.theta[1]);
        let air = f_xy.map(|f| axis_air_speed(mu, beta, f));
        let air_ne = to_ne(yaw_cs, air);
        ([self.theta[2] + air_ne[0], self.theta[3] + air_ne[1]], air)
    }

    /// Ground velocity (north, east) from one block's mean body force (FRD) and yaw (cos, sin),
    /// and its per-axis 1σ, m/s.
    pub fn velocity(&self, f_frd: [f64; 3], yaw_cs: [f64; 2]) -> Option<([f64; 2], f64)> {
        if !self.ready() || !f_frd.iter().all(|x| x.is_finite()) {
            return None;
        }
        let yaw_cs = unit(yaw_cs)?;
        let k_thrust = thrust_scale(f_frd[2])?;
        let f_xy = [f_frd[0], f_frd[1]];
        let (v, air) = self.read_velocity(f_xy, k_thrust, yaw_cs);
        let (mu, beta) = (self.theta[0] * k_thrust, self.theta[1]);
        // ∂v/∂θ: the airspeed moves with μ and β at a fixed force, the wind adds
        let mut j = Matrix2x4::<f64>::zeros();
        let mut noise_var = 0.0;
        let mut da = [[0.0; 2]; 2];
        for k in 0..2 {
            let slope = -axis_force(mu, beta, air[k]).1;
            noise_var += self.res_var / (slope * slope) / 2.0;
            da[0][k] = -air[k] * k_thrust / slope;
            da[1][k] = -air[k].abs() * air[k] / slope;
        }
        for p in 0..2 {
            let d = to_ne(yaw_cs, da[p]);
            j[(0, p)] = d[0];
            j[(1, p)] = d[1];
        }
        j[(0, 2)] = 1.0;
        j[(1, 3)] = 1.0;
        let theta_var = (j * self.cov * j.transpose()).trace() / 2.0;
        let sigma = (noise_var + theta_var.max(0.0)).sqrt();
        (v.iter().all(|x| x.is_finite()) && sigma.is_finite()).then_some((v, sigma))
    }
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

    /// The body force of the model's physics at a ground velocity, wind and yaw, in a hover's
    /// thrust.
    fn force(mu: f64, beta: f64, wind: [f64; 2], v: [f64; 2], yaw: f64) -> [f64; 3] {
        force_at(mu, beta, wind, v, yaw, G_MPS2)
    }

    /// ... and at thrust specific force `t` (body z reads −t).
    fn force_at(mu: f64, beta: f64, wind: [f64; 2], v: [f64; 2], yaw: f64, t: f64) -> [f64; 3] {
        let cs = [yaw.cos(), yaw.sin()];
        let air = to_body(cs, [v[0] - wind[0], v[1] - wind[1]]);
        let k = (t / G_MPS2).sqrt();
        let [fx, fy] = air.map(|a| axis_force(mu * k, beta, a).0);
        [fx, fy, -t]
    }

    /// Weighted sum of squared force residuals over the memory at θ.
    fn cost(f: &DragFit, theta: &Vector4<f64>) -> f64 {
        let mut c = 0.0;
        f.accumulate(theta, |w, _, r| c += w * r * r);
        c
    }

    #[test]
    fn the_air_speed_inverts_the_force_on_each_axis() {
        for (mu, beta) in [(0.2, 0.04), (0.3, 0.0), (0.05, 0.1)] {
            for a in [-9.0, -2.5, -0.1, 0.0, 0.3, 4.0, 12.0] {
                let (f, slope) = axis_force(mu, beta, a);
                assert!(slope < 0.0);
                let back = axis_air_speed(mu, beta, f);
                assert!(
                    (back - a).abs() < 1e-9,
                    "μ {mu} β {beta}: {a} → {f} → {back}"
                );
            }
        }
    }

    #[test]
    fn learns_drag_and_wind_from_a_turning_flight_then_reads_velocity() {
        // SITL's copter: μ 0.21 /s, β 0.038 /m; wind 3 m/s blowing east; the vehicle flies a
        // sinusoid while turning, so each body axis sees the wind from every side
        let (mu, beta, w) = (0.21, 0.038, [0.0, 3.0]);
        let mut f = DragFit::new(DragConfig::default());
        let mut x = 1u64;
        for k in 0..600 {
            let t = k as f64 * 0.2;
            let v = [2.0 * (t * 0.3).sin(), 1.0 * (t * 0.7).cos()];
            let yaw = 0.05 * t;
            let mut g = force(mu, beta, w, v, yaw);
            g[0] += 0.05 * lcg(&mut x);
            g[1] += 0.05 * lcg(&mut x);
            f.observe(g, [yaw.cos(), yaw.sin()], v);
        }
        assert!(f.ready());
        assert!((f.mu() - mu).abs() < 0.03, "μ {}", f.mu());
        assert!((f.beta() - beta).abs() < 0.01, "β {}", f.beta());
        let wind = f.wind_ne_mps();
        assert!(
            (wind[1] - 3.0).abs() < 0.2 && wind[0].abs() < 0.2,
            "{wind:?}"
        );
        // a speed never flown while fitting, 6 m/s north, heading east
        let yaw = std::f64::consts::FRAC_PI_2;
        let g = force(mu, beta, w, [6.0, 0.0], yaw);
        let (v, s) = f.velocity(g, [yaw.cos(), yaw.sin()]).unwrap();
        assert!((v[0] - 6.0).abs() < 0.3 && v[1].abs() < 0.3, "{v:?}");
        assert!(s > 0.0 && s < 1.0, "σ {s}");
    }

    #[test]
    fn the_drift_sigma_is_the_wind_changes_the_fit_cannot_see() {
        // the turning flight above, in a steady wind and in one that swings ±0.5 m/s over 25 s:
        // the drift σ is the wind's own RMS change between adjacent 5 s means (what a frozen
        // fit will be off by), not the block noise
        let (mu, beta) = (0.21, 0.038);
        let wind_at = |t: f64, swing: f64| [0.0, 3.0 + swing * (t * 0.25).sin()];
        for swing in [0.0, 0.5] {
            let mut f = DragFit::new(DragConfig::default());
            assert_eq!(f.drift_sigma_mps(25), None, "not before the fit is ready");
            let mut x = 7u64;
            let mut truth = Vec::new();
            for k in 0..600 {
                let t = k as f64 * 0.2;
                let v = [2.0 * (t * 0.3).sin(), 1.0 * (t * 0.7).cos()];
                let yaw = 0.05 * t;
                let w = wind_at(t, swing);
                let mut g = force(mu, beta, w, v, yaw);
                g[0] += 0.05 * lcg(&mut x);
                g[1] += 0.05 * lcg(&mut x);
                f.observe(g, [yaw.cos(), yaw.sin()], v);
                truth.push(w[1]);
            }
            let means: Vec<f64> = truth
                .chunks(25)
                .map(|c| c.iter().sum::<f64>() / 25.0)
                .collect();
            let d2 = means.windows(2).map(|m| (m[1] - m[0]).powi(2)).sum::<f64>()
                / (means.len() - 1) as f64;
            // per axis: the east change over both axes
            let want = (d2 / 2.0).sqrt();
            let got = f.drift_sigma_mps(25).unwrap();
            if swing == 0.0 {
                assert!(got < 0.02, "steady wind: {got}");
            } else {
                assert!((got - want).abs() < 0.3 * want, "{got} vs {want}");
            }
        }
        let mut f = DragFit::new(DragConfig::default());
        for k in 0..60 {
            let t = k as f64 * 0.2;
            let v = [2.0 * (t * 0.3).sin(), 1.0];
            f.observe(force(mu, beta, [0.0, 3.0], v, 0.0), [1.0, 0.0], v);
        }
        assert_eq!(
            f.drift_sigma_mps(25),
            None,
            "60 blocks are fewer than 3 segments"
        );
    }

    #[test]
    fn the_fit_is_the_least_squares_answer_over_its_memory() {
        // a weak prior: no step along any parameter lowers the weighted squared residual (the
        // recursive linear fit this replaced settled at μ 0.11 where least squares said 0.31)
        let cfg = DragConfig {
            prior_mu_sigma: 100.0,
            prior_beta_sigma: 100.0,
            prior_wind_sigma_mps: 1000.0,
            ..DragConfig::default()
        };
        let mut f = DragFit::new(cfg);
        let (mu, beta, w) = (0.31, 0.02, [3.5, -2.6]);
        let mut x = 7u64;
        for k in 0..400 {
            let t = k as f64 * 0.2;
            let v = [1.5 * (t * 0.4).sin() + 0.5, 2.0 * (t * 0.13).cos()];
            let yaw = (t * 0.05).sin() * 2.0;
            let mut g = force(mu, beta, w, v, yaw);
            g[0] += 0.3 * lcg(&mut x);
            g[1] += 0.3 * lcg(&mut x);
            f.observe(g, [yaw.cos(), yaw.sin()], v);
        }
        let best = cost(&f, &f.theta);
        for k in 0..4 {
            for step in [-1e-3, 1e-3, -1e-2, 1e-2] {
                let mut t = f.theta;
                t[k] += step;
                assert!(
                    cost(&f, &t) >= best - 1e-9,
                    "θ{k} {step:+}: {} < {best}",
                    cost(&f, &t)
                );
            }
        }
        assert!((f.mu() - mu).abs() < 0.05 && (f.wind_ne_mps()[0] - w[0]).abs() < 0.3);
        // the residual is the noise's: uniform ±0.15 m/s² has σ 0.087
        assert!(
            (f.residual_rms() - 0.087).abs() < 0.01,
            "{}",
            f.residual_rms()
        );
    }

    #[test]
    fn a_force_that_never_moves_with_the_velocity_is_not_used() {
        // a simulator (or an airframe) without drag: x/y force 0 while flying about
        let mut f = DragFit::new(DragConfig::default());
        for k in 0..300 {
            let t = k as f64 * 0.2;
            f.observe(
                [0.0, 0.0, -G_MPS2],
                [1.0, 0.0],
                [2.0 * (t * 0.3).sin(), 1.0],
            );
        }
        assert!(!f.ready(), "μ {} β {}", f.mu(), f.beta());
        assert!(f.velocity([0.0, 0.0, -G_MPS2], [1.0, 0.0]).is_none());
    }

    #[test]
    fn momentum_drag_grows_with_the_thrust() {
        // climbing and pulling through turns: thrust 0.8–1.3 g; the fit learns μ at hover and
        // reads the velocity at a thrust it applies √(t/g) to
        let (mu, beta, w) = (0.21, 0.038, [1.0, -2.0]);
        let mut f = DragFit::new(DragConfig::default());
        for k in 0..600 {
            let t_s = k as f64 * 0.2;
            let v = [2.5 * (t_s * 0.3).sin(), 1.5 * (t_s * 0.45).cos()];
            let thrust = G_MPS2 * (1.05 + 0.25 * (t_s * 0.21).sin());
            let yaw = 0.1 * t_s;
            f.observe(
                force_at(mu, beta, w, v, yaw, thrust),
                [yaw.cos(), yaw.sin()],
                v,
            );
        }
        assert!(
            (f.mu() - mu).abs() < 0.01 && (f.beta() - beta).abs() < 0.005,
            "{} {}",
            f.mu(),
            f.beta()
        );
        let g = force_at(mu, beta, w, [5.0, 1.0], 0.0, 1.4 * G_MPS2);
        let (v, _) = f.velocity(g, [1.0, 0.0]).unwrap();
        assert!(
            (v[0] - 5.0).abs() < 0.05 && (v[1] - 1.0).abs() < 0.05,
            "{v:?}"
        );
    }

    #[test]
    fn the_memory_forgets_what_it_no_longer_keeps() {
        let cfg = DragConfig {
            memory_blocks: 100,
            ..DragConfig::default()
        };
        let mut f = DragFit::new(cfg);
        let w_old = [4.0, 0.0];
        let w_new = [0.0, -2.0];
        for k in 0..400 {
            let t = k as f64 * 0.2;
            let v = [2.0 * (t * 0.3).sin(), 1.5 * (t * 0.5).cos()];
            let w = if k < 200 { w_old } else { w_new };
            f.observe(force(0.25, 0.03, w, v, 0.0), [1.0, 0.0], v);
        }
        assert_eq!(f.blocks_kept.len(), 100);
        let wind = f.wind_ne_mps();
        assert!(
            (wind[0] - w_new[0]).abs() < 0.1 && (wind[1] - w_new[1]).abs() < 0.1,
            "{wind:?}"
        );
    }

    #[test]
    fn hover_only_keeps_the_prior_and_stays_unready_until_enough_blocks() {
        let mut f = DragFit::new(DragConfig::default());
        for _ in 0..10 {
            f.observe([0.0, 0.0, -G_MPS2], [1.0, 0.0], [0.0, 0.0]);
        }
        assert!(!f.ready());
        assert!(f.velocity([0.0, 0.0, -G_MPS2], [1.0, 0.0]).is_none());
        for _ in 0..100 {
            f.observe([0.0, 0.0, -G_MPS2], [1.0, 0.0], [0.0, 0.0]);
        }
        assert!((f.mu() - 0.25).abs() < 0.05, "the prior holds: {}", f.mu());
        assert!(!f.ready(), "a hover says nothing of μ");
        assert!(f.beta() >= 0.0 && f.mu() >= 0.025);
        f.observe([f64::NAN, 0.0, -G_MPS2], [1.0, 0.0], [0.0, 0.0]);
        f.observe([0.0, 0.0, f64::NAN], [1.0, 0.0], [0.0, 0.0]);
        f.observe([0.0, 0.0, -G_MPS2], [0.0, 0.0], [0.0, 0.0]);
        f.observe([0.0, 0.0, -G_MPS2], [f64::INFINITY, 0.0], [0.0, 0.0]);
        assert!(f.mu().is_finite() && f.blocks == 110);
        assert!(f.velocity([0.1, 0.0, -G_MPS2], [f64::NAN, 0.0]).is_none());
    }
}
