//! The navigator: keeps the VPE in the EKF's frame while GNSS is good and dead-reckons with the
//! network when it is not.
//!
//! Modes: `Tracking` (VPE = the EKF's LOCAL_POSITION_NED, so it already lives in the EKF frame
//! when the source switches), `DeadReckoning` (anchored at the last good LOCAL_POSITION_NED,
//! integrated window by window: each window's mean velocity over the time since the last
//! estimate), and `Blending` (GNSS is back: the
//! VPE slides from our estimate to the GNSS-derived position at a bounded speed before the
//! source switches back, so the vehicle does not jump by the accumulated offset).
//! The model runs on every window in every mode; while GNSS is good its Δp is compared with the
//! EKF's, which gives a live residual (a health figure of the model).
//!
//! Estimator (`NavConfig::estimator`): `Filter` (default) runs [`DrFilter`] — the IMU with the
//! autopilot's attitude propagates position and velocity, the EKF corrects it while GNSS is
//! good, the network's window velocities while dead reckoning — so the estimate is smooth and
//! follows what the accelerometer says between windows; `Chain` is the earlier one-chain
//! integration of window Δp, kept to measure the two side by side.
//!
//! Velocity bias (wind): the median of that residual as a NED velocity over the last
//! `bias_window_us` before the anchor is what the model misses consistently — for a network
//! that reads rotor drag from the accelerometer it is mostly the wind (the drag sees the air,
//! the EKF the ground), for any model also a calibration bias. It is frozen at the anchor and
//! added to every dead-reckoned window (horizontal only), and sent as `QPN_BIAS` telemetry.
//! With `NavConfig::calib` in `Online` mode a scale and rotation are fitted with the bias
//! ([`crate::engine::calib`]), frozen at the anchor the same way, and applied instead.

use crate::engine::calib::{CalibConfig, CalibMode, Calibration, OnlineCalib};
use crate::engine::dr::{ClockMap, ErrorModel, Residuals, Track};
use crate::engine::dr_filter::{horizontal_accel_ne, DrFilter, FilterConfig};
use crate::engine::drag::{level_force_ne, DragConfig, DragFit};
use crate::engine::regressor::{OutputFrame, Prediction, Regressor, RegressorError};
use crate::engine::types::{
    Attitude, GnssFix, ImuSample, ImuSource, LocalPosition, VisionEstimate,
};
use crate::engine::window::{TimedWindow, Windower};
use std::collections::VecDeque;

/// Where the VPE comes from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum NavMode {
    /// Echoing the EKF's own position (GNSS good).
    Tracking,
    /// Integrating the network since the anchor.
    DeadReckoning,
    /// Sliding from our estimate to the GNSS position.
    Blending,
}

/// Where the VPE's z comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ZSource {
    /// The EKF's own LOCAL_POSITION_NED z (baro): what ArduPilot expects with EK3_SRCn_POSZ=1.
    Ekf,
    /// The network's integrated Δz.
    Model,
}

/// How dead reckoning turns windows into a position.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Estimator {
    /// IMU-propagated filter with the network's velocities as measurements ([`DrFilter`]).
    Filter,
    /// Each window's mean velocity integrated on one chain.
    Chain,
}

/// Navigator settings.
#[derive(Debug, Clone, PartialEq)]
pub struct NavConfig {
    /// Dead-reckoning estimator.
    pub estimator: Estimator,
    /// Its tuning.
    pub filter: FilterConfig,
    /// Rotor drag as a second velocity measurement for the filter.
    pub drag: DragConfig,
    /// VPE z source.
    pub z_source: ZSource,
    /// Error-growth model (window σ is replaced by the live residual once known).
    pub error: ErrorModel,
    /// Longest extrapolation past the last estimate before holding still, µs.
    pub max_extrapolation_us: u64,
    /// IMU gap that restarts the window buffer, µs.
    pub max_imu_gap_us: u64,
    /// Speed at which the blend removes the offset, m/s.
    pub blend_mps: f64,
    /// The blend is done when the remaining offset is below this, m.
    pub blend_done_m: f64,
    /// An offset at GNSS return larger than this is not blended but switched at once (with a
    /// reset): a slow blend of a large offset feeds the EKF a wrong position for minutes, m.
    pub blend_max_m: f64,
    /// A blend lasts at most this long (faster than `blend_mps` for larger offsets), s.
    pub blend_max_s: f64,
    /// Span of residuals before the anchor averaged into the velocity bias, µs (0 = off).
    pub bias_window_us: u64,
    /// Fewest seconds of residuals (window spans) needed before a bias is applied, µs.
    pub bias_min_us: u64,
    /// A bias smaller than this (horizontal magnitude) is not applied, m/s: it is within the
    /// noise of the residual, and in closed loop a slowly drifting VPE makes the vehicle
    /// follow the drift (the simulated hover did).
    pub bias_min_mps: f64,
    /// Velocity calibration: the constant bias above, or the online fit.
    pub calib: CalibConfig,
}

impl Default for NavConfig {
    fn default() -> Self {
        Self {
            estimator: Estimator::Filter,
            filter: FilterConfig::default(),
            drag: DragConfig::default(),
            z_source: ZSource::Ekf,
            error: ErrorModel::default(),
            max_extrapolation_us: 1_000_000,
            max_imu_gap_us: 100_000,
            blend_mps: 0.5,
            blend_done_m: 0.3,
            blend_max_m: 5.0,
            blend_max_s: 4.0,
            bias_window_us: 20_000_000,
            bias_min_us: 5_000_000,
            bias_min_mps: 0.1,
            calib: CalibConfig::default(),
        }
    }
}

/// Counters and figures for telemetry.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct NavStats {
    /// Windows run through the model.
    pub windows: u64,
    /// Windows the model failed on (dropped, covariance widened).
    pub failed_windows: u64,
    /// Windows integrated in the current dead-reckoning run.
    pub dr_windows: u64,
    /// Seconds of missing estimate in the current run (gaps, failures).
    pub dr_missing_s: f64,
    /// Anchors / re-anchors so far (= reset_counter bumps).
    pub anchors: u64,
    /// Consecutive windows whose velocity disagreed with the IMU-propagated filter beyond its
    /// gate (dead reckoning; 0 with the chain estimator).
    pub disagreement_run: u32,
    /// Rotor-drag velocities the filter took / rejected (dead reckoning).
    pub drag_accepted: u64,
    /// See `drag_accepted`.
    pub drag_rejected: u64,
}

/// IMU samples being averaged into one drag block.
#[derive(Debug, Clone, Copy, PartialEq)]
struct DragBlock {
    start_sensor_us: u64,
    start_engine_us: u64,
    sum_ne: [f64; 2],
    n: u32,
}

/// The navigator.
pub struct Navigator {
    cfg: NavConfig,
    regressor: Option<Box<dyn Regressor>>,
    windower: Option<Windower>,
    imu_clock: ClockMap,
    lpn_clock: ClockMap,
    att_clock: ClockMap,
    /// EKF positions (engine time).
    ekf_track: Track,
    /// Our estimates: EKF history up to the anchor, window ends after it.
    est_track: Track,
    last_lpn: Option<(u64, LocalPosition)>,
    attitudes: VecDeque<(u64, Attitude)>,
    mode: NavMode,
    anchor: Option<Anchor>,
    last_velocity_ned_mps: [f64; 3],
    last_est_us: Option<u64>,
    residuals: Residuals,
    /// Velocity residuals EKF − model while tracking: (window end, span µs, north/east m/s).
    bias_samples: VecDeque<(u64, u64, [f64; 2])>,
    /// The velocity bias applied while dead reckoning (frozen at the anchor), m/s N/E.
    bias_ned_mps: [f64; 2],
    /// Windows waiting for the EKF track to pass their end (t0, t1, Δp NED).
    pending_residuals: VecDeque<(u64, u64, [f64; 3])>,
    reset_counter: u8,
    blend_offset_m: [f64; 2],
    blend_start_m: [f64; 2],
    /// Share of the live offset still in the VPE while blending (1 → 0).
    blend_k: f64,
    /// The live offset (our estimate − GNSS) at the last blend step, m.
    blend_live_m: [f64; 2],
    stats: NavStats,
    last_error: Option<RegressorError>,
    filter: DrFilter,
    drag: DragFit,
    drag_block: Option<DragBlock>,
    gnss_check: Option<GnssCheck>,
    calib: OnlineCalib,
    /// The model's own (uncalibrated) velocity and engine-time span of the last window.
    last_model_velocity_mps: [f64; 2],
    last_span_s: f64,
}

/// GNSS fixes against the daemon's own estimate: while both are good the offset between the
/// GNSS-derived position and ours (the EKF frame) is steady; a glitch or a spoofer moves it.
#[derive(Debug, Clone, Copy)]
struct GnssCheck {
    /// Fixes are turned into north/east metres about this one.
    ref_fix: GnssFix,
    /// GNSS-derived position minus ours, averaged over consistent fixes while tracking, m.
    offset_ne_m: [f64; 2],
    /// Consistent fixes averaged so far.
    samples: u32,
}

/// Fixes averaged before the GNSS jump check judges (one second of 5 Hz GPS).
const GNSS_CHECK_MIN_SAMPLES: u32 = 5;
/// Weight of one consistent fix in the averaged offset (a 2 s time constant at 5 Hz).
const GNSS_CHECK_ALPHA: f64 = 0.1;

/// The point dead reckoning started from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Anchor {
    /// Engine time, µs.
    pub t_us: u64,
    /// EKF position there, m NED.
    pub pos_ned_m: [f64; 3],
    /// The last good GNSS fix before it, when known.
    pub fix: Option<GnssFix>,
}

impl std::fmt::Debug for Navigator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Navigator")
            .field("mode", &self.mode)
            .field("anchor", &self.anchor)
            .field("stats", &self.stats)
            .finish_non_exhaustive()
    }
}

/// An EKF position older than this is not echoed while tracking, µs.
const STALE_EKF_US: u64 = 1_000_000;

/// Longest IMU gap bridged by extrapolation, µs; longer gaps hold the last position.
const BRIDGE_MAX_US: u64 = 5_000_000;

/// WGS-84 equatorial radius, m (for small NED offsets between fixes).
const EARTH_RADIUS_M: f64 = 6_378_137.0;

/// Median of a non-empty slice (mean of the middle two for an even count); reorders it.
fn median(v: &mut [f64]) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    let m = v.len() / 2;
    if v.len() % 2 == 1 {
        v[m]
    } else {
        0.5 * (v[m - 1] + v[m])
    }
}

/// North/east metres from fix `a` to fix `b` (flat-earth, fine over kilometres).
pub fn ne_offset_m(a: &GnssFix, b: &GnssFix) -> [f64; 2] {
    let dlat = (b.lat_deg - a.lat_deg).to_radians();
    let dlon = (b.lon_deg - a.lon_deg).to_radians();
    [
        dlat * EARTH_RADIUS_M,
        dlon * EARTH_RADIUS_M * a.lat_deg.to_radians().cos(),
    ]
}

impl Navigator {
    /// A navigator; without a regressor it can track but not dead-reckon.
    pub fn new(cfg: NavConfig, regressor: Option<Box<dyn Regressor>>) -> Self {
        let windower = regressor
            .as_ref()
            .map(|r| Windower::new(r.spec(), cfg.max_imu_gap_us));
        let filter_cfg = cfg.filter;
        let drag_cfg = cfg.drag;
        let calib_cfg = cfg.calib;
        Self {
            cfg,
            regressor,
            windower,
            imu_clock: ClockMap::default(),
            lpn_clock: ClockMap::default(),
            att_clock: ClockMap::default(),
            ekf_track: Track::new(2000),
            est_track: Track::new(2000),
            last_lpn: None,
            attitudes: VecDeque::with_capacity(256),
            mode: NavMode::Tracking,
            anchor: None,
            last_velocity_ned_mps: [0.0; 3],
            last_est_us: None,
            residuals: Residuals::new(40),
            bias_samples: VecDeque::new(),
            bias_ned_mps: [0.0; 2],
            pending_residuals: VecDeque::new(),
            reset_counter: 0,
            blend_offset_m: [0.0; 2],
            blend_start_m: [0.0; 2],
            blend_k: 0.0,
            blend_live_m: [0.0; 2],
            stats: NavStats::default(),
            last_error: None,
            filter: DrFilter::new(filter_cfg),
            drag: DragFit::new(drag_cfg),
            drag_block: None,
            gnss_check: None,
            calib: OnlineCalib::new(calib_cfg),
            last_model_velocity_mps: [0.0; 2],
            last_span_s: 0.0,
        }
    }

    /// Our own horizontal position at `t_us` (north, east), m: the filter (or the EKF) while
    /// tracking, the dead-reckoned estimate otherwise.
    fn own_position_ne(&self, t_us: u64) -> Option<[f64; 2]> {
        if self.mode == NavMode::Tracking {
            self.filter
                .position_ne_m(t_us)
                .or_else(|| self.ekf_track.last().map(|(_, p)| [p[0], p[1]]))
        } else {
            self.estimate_at(t_us).map(|p| [p[0], p[1]])
        }
    }

    /// Check one good-quality fix against our own estimate: true when it is more than
    /// `gate_m` (or 3 σ of our estimate, if more) away from where the steady GNSS-to-ours
    /// offset puts it. Consistent fixes update that offset while tracking.
    pub fn gnss_jumped(&mut self, t_us: u64, fix: &GnssFix, gate_m: f64) -> bool {
        if gate_m.is_nan() || gate_m <= 0.0 || !fix.lat_deg.is_finite() || !fix.lon_deg.is_finite()
        {
            return false;
        }
        let Some(own) = self.own_position_ne(t_us) else {
            return false;
        };
        let sigma_m = self.sigma_h_m(t_us);
        let tracking = self.mode == NavMode::Tracking;
        // the first fix defines the reference: its offset is the one it has now
        let c = self.gnss_check.get_or_insert(GnssCheck {
            ref_fix: *fix,
            offset_ne_m: [-own[0], -own[1]],
            samples: 0,
        });
        let g = ne_offset_m(&c.ref_fix, fix);
        let o = [g[0] - own[0], g[1] - own[1]];
        let dev_m = (o[0] - c.offset_ne_m[0]).hypot(o[1] - c.offset_ne_m[1]);
        let jumped = c.samples >= GNSS_CHECK_MIN_SAMPLES && dev_m > gate_m.max(3.0 * sigma_m);
        if !jumped && tracking {
            c.offset_ne_m[0] += GNSS_CHECK_ALPHA * (o[0] - c.offset_ne_m[0]);
            c.offset_ne_m[1] += GNSS_CHECK_ALPHA * (o[1] - c.offset_ne_m[1]);
            c.samples = c.samples.saturating_add(1);
        }
        jumped
    }

    /// The rotor-drag fit (for telemetry and tests).
    pub fn drag(&self) -> &DragFit {
        &self.drag
    }

    /// True when the IMU-propagated filter provides the dead-reckoned position.
    fn filtering(&self) -> bool {
        self.cfg.estimator == Estimator::Filter && self.filter.ready()
    }

    /// The dead-reckoning filter (for telemetry and tests).
    pub fn filter(&self) -> &DrFilter {
        &self.filter
    }

    /// The EKF's latest position: (engine receive time, position, velocity).
    pub fn ekf_position(&self) -> Option<(u64, [f64; 3], [f64; 3])> {
        self.last_lpn.map(|(t, p)| (t, p.pos_ned_m, p.vel_ned_mps))
    }

    /// Engine µs per autopilot µs, as measured on the IMU stream (1 unless sped up).
    pub fn sensor_clock_rate(&self) -> f64 {
        let r = self.imu_clock.rate();
        if r.is_finite() && r > 0.0 {
            r
        } else {
            1.0
        }
    }

    /// The vehicle's latest yaw, rad.
    pub fn yaw_rad(&self) -> Option<f64> {
        self.attitudes.back().map(|a| a.1.yaw_rad)
    }

    /// True when a model is loaded.
    pub fn has_model(&self) -> bool {
        self.regressor.is_some()
    }
    /// Current mode.
    pub fn mode(&self) -> NavMode {
        self.mode
    }
    /// Counters.
    pub fn stats(&self) -> NavStats {
        self.stats
    }
    /// The anchor of the current dead-reckoning run.
    pub fn anchor(&self) -> Option<Anchor> {
        self.anchor
    }
    /// RMS residual of the model against the EKF while GNSS was good, m per window.
    pub fn residual_rms_m(&self) -> Option<f64> {
        self.residuals.rms()
    }
    /// The velocity bias (north, east m/s): frozen while dead reckoning, the running
    /// estimate while tracking ([0, 0] until enough residuals, or when disabled).
    pub fn velocity_bias_mps(&self) -> [f64; 2] {
        if self.cfg.calib.mode == CalibMode::Online {
            return self
                .calibration()
                .map(|c| c.bias_ne_mps)
                .unwrap_or([0.0; 2]);
        }
        match self.mode {
            NavMode::Tracking => self.bias_before(u64::MAX),
            _ => self.bias_ned_mps,
        }
    }

    /// The online calibration in use (`Online` mode): the live fit while tracking, the frozen
    /// one while dead reckoning (identity until enough windows).
    pub fn calibration(&self) -> Option<Calibration> {
        if self.cfg.calib.mode != CalibMode::Online {
            return None;
        }
        let c = match self.mode {
            NavMode::Tracking => self.calib.latest(),
            _ => self.calib.frozen(),
        };
        Some(c.unwrap_or(Calibration::IDENTITY))
    }

    /// Per-axis σ of one window's calibrated Δp, m, from the online fit (None in `Bias` mode
    /// or before it has windows): the residual scatter and, for the model's velocity
    /// `m_mps`, the parameters' own uncertainty, over `span_s` of engine time.
    fn calibrated_window_sigma_m(&self, m_mps: [f64; 2], span_s: f64) -> Option<f64> {
        let c = self.calibration().filter(|c| c.windows > 0)?;
        let s = c.residual_sigma_mps.hypot(c.parameter_sigma_mps(m_mps));
        Some(s * span_s)
    }

    /// Component-wise median of the velocity residuals of windows ending at or before `t_us`
    /// and within `bias_window_us` of the newest of them (a median, so that transients — a
    /// model lagging an acceleration, a gust — do not bias the constant part).
    fn bias_before(&self, t_us: u64) -> [f64; 2] {
        if self.cfg.bias_window_us == 0 {
            return [0.0; 2];
        }
        let Some(newest) = self
            .bias_samples
            .iter()
            .rev()
            .find(|s| s.0 <= t_us)
            .map(|s| s.0)
        else {
            return [0.0; 2];
        };
        let from = newest.saturating_sub(self.cfg.bias_window_us);
        let mut covered_us = 0u64;
        let (mut n, mut e) = (Vec::with_capacity(64), Vec::with_capacity(64));
        for &(t1, span, v) in &self.bias_samples {
            if t1 > from && t1 <= newest {
                covered_us += span;
                n.push(v[0]);
                e.push(v[1]);
            }
        }
        if covered_us < self.cfg.bias_min_us {
            return [0.0; 2];
        }
        let b = [median(&mut n), median(&mut e)];
        if b[0].hypot(b[1]) < self.cfg.bias_min_mps {
            return [0.0; 2];
        }
        b
    }

    /// RMS per-window residual left after removing the bias from the residuals it was
    /// estimated from, m (None when no bias is applied).
    fn debiased_residual_rms_m(&self) -> Option<f64> {
        let b = self.bias_before(u64::MAX);
        if b == [0.0; 2] || self.bias_samples.len() < 10 {
            return None;
        }
        let sum: f64 = self
            .bias_samples
            .iter()
            .map(|&(_, span, v)| {
                let s = span as f64 * 1e-6;
                ((v[0] - b[0]) * s).powi(2) + ((v[1] - b[1]) * s).powi(2)
            })
            .sum();
        Some((sum / self.bias_samples.len() as f64).sqrt())
    }

    /// The last model error, if any.
    pub fn last_error(&self) -> Option<&RegressorError> {
        self.last_error.as_ref()
    }
    /// Window counters of the resampler.
    pub fn window_stats(&self) -> Option<crate::engine::window::WindowStats> {
        self.windower.as_ref().map(|w| w.stats())
    }

    /// The model's window shape (None without a model).
    pub fn window_spec(&self) -> Option<crate::engine::regressor::WindowSpec> {
        self.windower.as_ref().map(|w| w.spec())
    }

    /// The IMU stream the windows are built from (None before the first sample).
    pub fn window_source(&self) -> Option<ImuSource> {
        self.windower.as_ref().and_then(|w| w.source())
    }

    /// An autopilot reboot: sensor clocks restart, buffers are stale.
    pub fn on_reboot(&mut self) {
        self.imu_clock.reset();
        self.lpn_clock.reset();
        self.att_clock.reset();
        if let Some(w) = self.windower.as_mut() {
            w.reset();
        }
        self.ekf_track.clear();
        self.attitudes.clear();
        self.drag_block = None;
        if self.mode == NavMode::Tracking {
            self.last_lpn = None;
            self.filter.reset();
            self.gnss_check = None;
        }
        // dead reckoning goes on in the old frame: the rebooted EKF has no position of its
        // own without GNSS, and takes ours when it is put on ExtNav again (the last EKF
        // height stays in use until the new EKF reports one)
    }

    /// The EKF's position.
    pub fn on_local_position(&mut self, t_us: u64, p: &LocalPosition) {
        self.lpn_clock.observe(t_us, p.boot_t_us);
        let te = self.lpn_clock.to_engine(p.boot_t_us).unwrap_or(t_us);
        self.ekf_track.push(te, p.pos_ned_m);
        if self.mode == NavMode::Tracking {
            self.filter.ekf_update(
                te,
                [p.pos_ned_m[0], p.pos_ned_m[1]],
                [p.vel_ned_mps[0], p.vel_ned_mps[1]],
            );
            self.est_track.push(te, p.pos_ned_m);
            while let Some(&(t0, t1, dp)) = self.pending_residuals.front() {
                if t1 > te {
                    break;
                }
                self.pending_residuals.pop_front();
                if let (Some(a), Some(b)) = (self.ekf_track.at(t0), self.ekf_track.at(t1)) {
                    let res = [b[0] - a[0] - dp[0], b[1] - a[1] - dp[1]];
                    self.residuals.push(res[0].hypot(res[1]));
                    let span = t1.saturating_sub(t0);
                    if span > 0 && res.iter().all(|v| v.is_finite()) {
                        let s = span as f64 * 1e-6;
                        self.bias_samples
                            .push_back((t1, span, [res[0] / s, res[1] / s]));
                        self.calib.set_clock_rate(self.sensor_clock_rate());
                        self.calib.observe(
                            t1,
                            span,
                            [dp[0] / s, dp[1] / s],
                            [(b[0] - a[0]) / s, (b[1] - a[1]) / s],
                        );
                        let keep_from = t1.saturating_sub(self.cfg.bias_window_us);
                        while self.bias_samples.front().is_some_and(|f| f.0 <= keep_from) {
                            self.bias_samples.pop_front();
                        }
                    }
                }
            }
        } else {
            self.pending_residuals.clear();
        }
        if self.mode != NavMode::Tracking && self.anchor.is_none() {
            // dead reckoning without an anchor (after a reboot): take the EKF's position
            self.anchor_at(te, p.pos_ned_m, None);
            if !self.filter.ready() {
                self.filter.ekf_update(
                    te,
                    [p.pos_ned_m[0], p.pos_ned_m[1]],
                    [p.vel_ned_mps[0], p.vel_ned_mps[1]],
                );
            }
            self.filter.reposition(
                [p.pos_ned_m[0], p.pos_ned_m[1]],
                self.cfg.error.anchor_sigma_m,
            );
        }
        self.last_lpn = Some((t_us, *p));
    }

    /// An attitude report.
    pub fn on_attitude(&mut self, t_us: u64, a: &Attitude) {
        self.att_clock.observe(t_us, a.boot_t_us);
        let te = self.att_clock.to_engine(a.boot_t_us).unwrap_or(t_us);
        self.attitudes.push_back((te, *a));
        if self.attitudes.len() > 256 {
            self.attitudes.pop_front();
        }
    }

    fn yaw_at(&self, t_us: u64) -> Option<f64> {
        let i = self.attitudes.partition_point(|&(t, _)| t <= t_us);
        let a = if i == 0 {
            self.attitudes.front()
        } else {
            self.attitudes.get(i - 1)
        }?;
        Some(a.1.yaw_rad)
    }

    fn anchor_at(&mut self, t_us: u64, pos: [f64; 3], fix: Option<GnssFix>) {
        // residuals from before the anchor only: after it the EKF itself was coasting
        self.bias_ned_mps = self.bias_before(t_us);
        self.calib.freeze(t_us);
        self.est_track.truncate_after(t_us);
        self.est_track.push(t_us, pos);
        self.anchor = Some(Anchor {
            t_us,
            pos_ned_m: pos,
            fix,
        });
        self.last_est_us = Some(t_us);
        self.stats.dr_windows = 0;
        self.stats.dr_missing_s = 0.0;
        self.stats.disagreement_run = 0;
        self.stats.anchors += 1;
        self.reset_counter = self.reset_counter.wrapping_add(1);
        self.filter.clear_window_stats();
    }

    /// Start dead reckoning, anchored at the EKF's position at the last moment GNSS was
    /// good (`last_good`: engine time and fix of the last good report; the EKF's latest
    /// position when unknown). Returns false (and stays tracking) without a model or an EKF
    /// position.
    pub fn start_dead_reckoning(&mut self, t_us: u64, last_good: Option<(u64, GnssFix)>) -> bool {
        if self.regressor.is_none() {
            return false;
        }
        let Some((t_last, _)) = self.ekf_track.last() else {
            return false;
        };
        let t_anchor = last_good
            .map(|g| g.0)
            .unwrap_or(t_last)
            .min(t_last)
            .min(t_us);
        let Some(pos) = self.ekf_track.at(t_anchor) else {
            return false;
        };
        self.mode = NavMode::DeadReckoning;
        self.anchor_at(t_anchor, pos, last_good.map(|g| g.1));
        // the filter tracked the EKF up to now; what the EKF took in since the last good report
        // (a glitch it followed) goes: back to the anchor, forward with the filter's velocity
        if !self.filter.ekf_jumped() {
            self.filter
                .rewind_to(t_anchor, [pos[0], pos[1]], self.cfg.error.anchor_sigma_m);
        }
        true
    }

    /// GNSS is good again: start blending toward `fix` (or jump straight back when
    /// `immediate`). Returns the horizontal offset our estimate has from GNSS, m.
    pub fn start_recovery(&mut self, t_us: u64, fix: &GnssFix, immediate: bool) -> Option<f64> {
        if self.mode == NavMode::Tracking {
            return None;
        }
        let offset = self.gnss_offset(t_us, fix);
        match (offset, immediate) {
            (Some(o), false) if o[0].hypot(o[1]) <= self.cfg.blend_max_m => {
                self.blend_offset_m = o;
                self.blend_start_m = o;
                self.blend_live_m = o;
                self.blend_k = 1.0;
                self.mode = NavMode::Blending;
            }
            _ => self.finish_recovery(),
        }
        offset.map(|o| o[0].hypot(o[1]))
    }

    /// Our estimate minus the GNSS-derived position (north, east), m.
    pub fn gnss_offset(&self, t_us: u64, fix: &GnssFix) -> Option<[f64; 2]> {
        let anchor = self.anchor?;
        let anchor_fix = anchor.fix?;
        let ne = ne_offset_m(&anchor_fix, fix);
        let gnss = [anchor.pos_ned_m[0] + ne[0], anchor.pos_ned_m[1] + ne[1]];
        let ours = self.estimate_at(t_us)?;
        Some([ours[0] - gnss[0], ours[1] - gnss[1]])
    }

    /// GNSS went bad again while blending: keep dead reckoning from the same anchor.
    pub fn resume_dead_reckoning(&mut self) {
        if self.mode == NavMode::Blending {
            self.mode = NavMode::DeadReckoning;
            self.blend_offset_m = [0.0; 2];
            self.blend_start_m = [0.0; 2];
        }
    }

    /// Blend finished (or skipped): back to tracking the EKF, with a reset.
    pub fn finish_recovery(&mut self) {
        // the EKF moves to the GNSS frame on purpose now (and the GNSS-to-ours offset with it)
        self.filter.follow_next_ekf();
        self.calib.unfreeze();
        self.gnss_check = None;
        self.mode = NavMode::Tracking;
        self.anchor = None;
        self.blend_offset_m = [0.0; 2];
        self.blend_start_m = [0.0; 2];
        self.reset_counter = self.reset_counter.wrapping_add(1);
        self.stats.anchors += 1;
        if let Some((t, p)) = self.ekf_track.last() {
            self.est_track.push(t, p);
        }
    }

    /// Advance the blend by `dt_s` against the live offset (our estimate − GNSS, from the
    /// latest good fix; the last one when None). The share of the offset left in the VPE falls
    /// at `blend_mps` of the offset at the start (faster if that would take longer than
    /// `blend_max_s`), so the blend ends in time however our estimate drifts. True when done.
    pub fn advance_blend(&mut self, dt_s: f64, live_offset_m: Option<[f64; 2]>) -> bool {
        if let Some(o) = live_offset_m.filter(|o| o.iter().all(|v| v.is_finite())) {
            self.blend_live_m = o;
        }
        let d0 = self.blend_start_m[0].hypot(self.blend_start_m[1]);
        let rate = if d0 > 1e-9 {
            (self.cfg.blend_mps / d0).max(1.0 / self.cfg.blend_max_s.max(0.1))
        } else {
            f64::INFINITY
        };
        self.blend_k = (self.blend_k - rate * dt_s.max(0.0)).max(0.0);
        self.blend_offset_m = self.blend_live_m.map(|v| v * self.blend_k);
        let left = self.blend_offset_m[0].hypot(self.blend_offset_m[1]);
        if self.blend_k <= 0.0 || left <= self.cfg.blend_done_m {
            self.blend_offset_m = [0.0; 2];
            return true;
        }
        false
    }

    /// Remaining blend offset, m.
    pub fn blend_offset_m(&self) -> f64 {
        self.blend_offset_m[0].hypot(self.blend_offset_m[1])
    }

    /// An IMU sample: resample, and run the model when a window completes.
    pub fn on_imu(
        &mut self,
        t_us: u64,
        s: &ImuSample,
    ) -> Option<Result<Prediction, RegressorError>> {
        self.imu_clock.observe(t_us, s.sensor_t_us);
        let win = self.windower.as_mut()?.push(s);
        self.propagate_filter(s);
        Some(self.run_window(&win?))
    }

    /// Propagate the filter with one sample of the IMU stream the windows use.
    fn propagate_filter(&mut self, s: &ImuSample) {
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
        let g = level_force_ne(s.acc_frd_mps2, att.yaw_rad);
        self.drag_sample(s.sensor_t_us, te, g);
    }

    /// Average the level-frame force into blocks; fit drag while tracking, measure with it
    /// while dead reckoning.
    fn drag_sample(&mut self, sensor_us: u64, te: u64, g: [f64; 2]) {
        if !self.cfg.drag.enabled || !g.iter().all(|v| v.is_finite()) {
            return;
        }
        let b = self.drag_block.get_or_insert(DragBlock {
            start_sensor_us: sensor_us,
            start_engine_us: te,
            sum_ne: [0.0; 2],
            n: 0,
        });
        if sensor_us < b.start_sensor_us
            || sensor_us.saturating_sub(b.start_sensor_us) > 4 * self.cfg.drag.block_us
        {
            // the clock went back or a gap: start over
            *b = DragBlock {
                start_sensor_us: sensor_us,
                start_engine_us: te,
                sum_ne: [0.0; 2],
                n: 0,
            };
        }
        b.sum_ne[0] += g[0];
        b.sum_ne[1] += g[1];
        b.n += 1;
        if sensor_us.saturating_sub(b.start_sensor_us) < self.cfg.drag.block_us {
            return;
        }
        let block = *b;
        self.drag_block = None;
        let mean = block.sum_ne.map(|v| v / block.n.max(1) as f64);
        match self.mode {
            NavMode::Tracking => {
                if let Some((rx, p)) = self.last_lpn {
                    if te.saturating_sub(rx) < 300_000 {
                        self.drag
                            .observe(mean, [p.vel_ned_mps[0], p.vel_ned_mps[1]]);
                    }
                }
            }
            NavMode::DeadReckoning | NavMode::Blending => {
                if self.cfg.estimator != Estimator::Filter {
                    return;
                }
                if let Some((v, sigma)) = self.drag.velocity(mean) {
                    match self.filter.drag_update(block.start_engine_us, te, v, sigma) {
                        Some((_, true)) => self.stats.drag_accepted += 1,
                        Some((_, false)) => self.stats.drag_rejected += 1,
                        None => {}
                    }
                }
            }
        }
    }

    fn run_window(&mut self, win: &TimedWindow) -> Result<Prediction, RegressorError> {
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
                        }
                    }
                }
            }
        }
        Ok(p)
    }

    /// A window starting after our last estimate (a gap): extrapolate up to its start so the
    /// recursion has a base, and count the missing time.
    fn bridge_to(&mut self, t0: u64) {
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
    fn window_velocity_sigma_mps(&self, span_s: f64) -> f64 {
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

    fn chain_estimate_at(&self, t_us: u64) -> Option<[f64; 3]> {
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
        let mut em = self.cfg.error;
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
            _ => {
                let extra_s = self.stats.dr_missing_s
                    + self
                        .last_est_us
                        .map(|t| t_us.saturating_sub(t) as f64 * 1e-6)
                        .unwrap_or(0.0);
                let chain = em.horizontal_sigma_m(self.stats.dr_windows, extra_s);
                if !self.filtering() {
                    return chain;
                }
                // the filter's own σ where it is larger (gaps, IMU-only stretches); a network
                // that keeps disagreeing with the IMU widens it at once
                let filt = self.filter.position_sigma_m().unwrap_or(0.0);
                let run = self.stats.disagreement_run.min(10) as f64;
                chain.max(filt) * (1.0 + 0.5 * run)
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

    fn blend_removed_m(&self) -> [f64; 2] {
        // of the live offset, the part no longer in the VPE
        [
            self.blend_live_m[0] - self.blend_offset_m[0],
            self.blend_live_m[1] - self.blend_offset_m[1],
        ]
    }
}
