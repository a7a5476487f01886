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
//! ([`crate::calib`]), frozen at the anchor the same way, and applied instead.

mod bias;
mod blend;
mod estimate;
mod imu;

use crate::calib::{CalibConfig, CalibMode, Calibration, OnlineCalib};
use crate::dr::{ClockMap, ErrorModel, Residuals, Track};
use crate::dr_filter::{horizontal_accel_ne, DrFilter, FilterConfig};
use crate::drag::{DragConfig, DragFit};
use crate::ood::{InputStats, OodConfig, OutOfRange};
use crate::regressor::{OutputFrame, Prediction, Regressor, RegressorError};
use crate::types::{Attitude, GnssFix, ImuSample, ImuSource, LocalPosition, VisionEstimate};
use crate::window::{TimedWindow, Windower};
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
    /// The network's velocity measurements enter the filter with their σ times this (≥ 1):
    /// their errors are correlated over many windows (a regime the network misreads stays
    /// misread), which the filter's white-noise measurement model does not know; rotor drag's
    /// block errors are closer to white.
    pub network_sigma_scale: f64,
    /// The same while the rotor-drag fit is ready (it, not the network, carries the estimate).
    pub network_sigma_scale_drag: f64,
    /// The velocity bias σ grows by is at least this times the drag fit's drift σ at the
    /// anchor ([`DragFit::drift_sigma_mps`] over [`DRIFT_SEGMENT_US`] segments): in turbulent
    /// wind the fixed `error.velocity_bias_mps` alone left σ optimistic (closed loop: 13–60 % of the
    /// errors within 1σ) (0 = off).
    pub drift_sigma_scale: f64,
    /// Windows unlike the model's training inputs ([`crate::ood`]).
    pub ood: OodConfig,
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
            ood: OodConfig::default(),
            network_sigma_scale: 2.0,
            network_sigma_scale_drag: 10.0,
            drift_sigma_scale: 0.6,
        }
    }
}

/// Segment of the drag fit's drift σ, µs of sensor time (5 s: chosen on the corpus training
/// flights with the scale 0.7; 3 s did alike, 8 s worse in 6 m/s wind).
pub const DRIFT_SEGMENT_US: u64 = 5_000_000;

/// Height above the ground it stood on (EKF z) under which the vehicle counts as landed, m.
pub const AIRBORNE_HEIGHT_M: f64 = 1.0;
/// Height above that ground over which a landed vehicle counts as flying again, m.
pub const TAKEOFF_HEIGHT_M: f64 = 2.5;
/// ... held for this long (autopilot time, µs) when the vehicle landed since it was armed: after
/// touchdown ArduCopter SITL's EKF height jumped above it for single samples to a second at its
/// lane switches, with the vehicle on the ground. (Not on the first take-off after arming: the
/// fit wants those blocks, and the EKF has not switched lanes on the ground yet.)
pub const TAKEOFF_HOLD_US: u64 = 3_000_000;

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
    /// Sensor (autopilot) seconds the integrated windows advanced the current run by.
    pub dr_sensor_s: f64,
    /// Anchors / re-anchors so far (= reset_counter bumps).
    pub anchors: u64,
    /// Consecutive windows whose velocity disagreed with the IMU-propagated filter beyond its
    /// gate (dead reckoning; 0 with the chain estimator).
    pub disagreement_run: u32,
    /// Rotor-drag velocities the filter took / rejected (dead reckoning).
    pub drag_accepted: u64,
    /// See `drag_accepted`.
    pub drag_rejected: u64,
    /// Drag blocks not fitted while tracking: no EKF velocity bracketed the block's time.
    pub drag_blocks_unmatched: u64,
    /// Zero-velocity updates while dead reckoning on the ground (landed or disarmed).
    pub ground_updates: u64,
    /// Windows outside the model's training inputs ([`crate::ood`]), in all.
    pub ood_windows: u64,
    /// Position error such windows added to the current dead-reckoning run (each adds its
    /// assumed velocity error times its step, linearly: their errors need not cancel), m.
    pub dr_unlike_sigma_m: f64,
    /// The drag fit's drift σ when this run was anchored (None: the fit was not in use), m/s.
    pub dr_drift_sigma_mps: Option<f64>,
}

/// IMU samples being averaged into one drag block.
#[derive(Debug, Clone, Copy, PartialEq)]
struct DragBlock {
    start_sensor_us: u64,
    start_engine_us: u64,
    /// Sums of the body specific force (FRD), m/s², and of the yaw's (cos, sin).
    sum_frd: [f64; 3],
    sum_cs: [f64; 2],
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
    /// EKF velocities (autopilot boot µs, NED), for the drag fit's blocks.
    ekf_vel_track: Track,
    /// The latest IMU sample's autopilot time, µs.
    last_imu_sensor_us: Option<u64>,
    /// The EKF's reports are stamped on the IMU's clock (both the autopilot's boot time).
    lpn_on_imu_clock: bool,
    /// Drag blocks waiting for the EKF velocity of their time: (autopilot µs, mean body force,
    /// yaw (cos, sin) sum).
    drag_pending: VecDeque<(u64, [f64; 3], [f64; 2])>,
    /// Our estimates: EKF history up to the anchor, window ends after it.
    est_track: Track,
    last_lpn: Option<(u64, LocalPosition)>,
    /// The autopilot's armed state at the last EKF position (None: no heartbeat yet).
    armed: Option<bool>,
    /// The EKF's z (NED, down) of the ground: the largest z seen while disarmed (None: never
    /// seen disarmed, e.g. started in flight).
    ground_z_m: Option<f64>,
    /// Flying, with hysteresis: set after [`TAKEOFF_HOLD_US`] above [`TAKEOFF_HEIGHT_M`] over the
    /// ground, cleared below [`AIRBORNE_HEIGHT_M`] (only used once the ground is known).
    flying: bool,
    /// Since when (autopilot boot µs) the height has been above [`TAKEOFF_HEIGHT_M`] while not
    /// flying.
    above_takeoff_since_us: Option<u64>,
    /// Landed since it was last armed (a take-off then needs [`TAKEOFF_HOLD_US`]).
    landed_since_armed: bool,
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
    /// The model's training input statistics, when its sidecar gives them.
    input_stats: Option<InputStats>,
    /// The first out-of-range window of this dead-reckoning run, until the engine says it.
    ood_report: Option<OutOfRange>,
    /// Whether this run's first one was already reported.
    ood_reported: bool,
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

/// North/east metres from fix `a` to fix `b` (flat-earth, fine over kilometres).
pub fn ne_offset_m(a: &GnssFix, b: &GnssFix) -> [f64; 2] {
    crate::geo::ne_from_lat_lon(a.lat_deg, a.lon_deg, b.lat_deg, b.lon_deg)
}

impl Navigator {
    /// A navigator; without a regressor it can track but not dead-reckon.
    pub fn new(cfg: NavConfig, regressor: Option<Box<dyn Regressor>>) -> Self {
        let windower = regressor
            .as_ref()
            .map(|r| Windower::new(r.spec(), cfg.max_imu_gap_us));
        let input_stats = regressor.as_ref().and_then(|r| r.input_stats());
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
            ekf_vel_track: Track::new(256),
            drag_pending: VecDeque::with_capacity(16),
            last_imu_sensor_us: None,
            lpn_on_imu_clock: false,
            est_track: Track::new(2000),
            last_lpn: None,
            armed: None,
            ground_z_m: None,
            flying: false,
            above_takeoff_since_us: None,
            landed_since_armed: false,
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
            input_stats,
            ood_report: None,
            ood_reported: false,
        }
    }

    /// The first window of this dead-reckoning run outside the model's training inputs, once.
    pub fn take_ood_report(&mut self) -> Option<OutOfRange> {
        self.ood_report.take()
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
    /// Blend speed at GNSS return, m/s.
    pub fn blend_mps(&self) -> f64 {
        self.cfg.blend_mps
    }

    /// Change the blend speed (a ground station's PARAM_SET; checked by the caller).
    pub fn set_blend_mps(&mut self, blend_mps: f64) {
        self.cfg.blend_mps = blend_mps;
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
    /// The last model error, if any.
    pub fn last_error(&self) -> Option<&RegressorError> {
        self.last_error.as_ref()
    }
    /// Window counters of the resampler.
    pub fn window_stats(&self) -> Option<crate::window::WindowStats> {
        self.windower.as_ref().map(|w| w.stats())
    }

    /// The model's window shape (None without a model).
    pub fn window_spec(&self) -> Option<crate::regressor::WindowSpec> {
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
        self.ekf_vel_track.clear();
        self.drag_pending.clear();
        self.attitudes.clear();
        self.drag_block = None;
        // the new EKF may have another origin
        self.ground_z_m = None;
        self.flying = false;
        self.above_takeoff_since_us = None;
        self.landed_since_armed = false;
        if self.mode == NavMode::Tracking {
            self.last_lpn = None;
            self.filter.reset();
            self.gnss_check = None;
        }
        // dead reckoning goes on in the old frame: the rebooted EKF has no position of its
        // own without GNSS, and takes ours when it is put on ExtNav again (the last EKF
        // height stays in use until the new EKF reports one)
    }

    /// The autopilot's armed state (from its heartbeat), given before each EKF position.
    pub fn set_armed(&mut self, armed: Option<bool>) {
        self.armed = armed;
    }

    /// Is the vehicle flying (so that rotor drag acts on it)? Not when disarmed; with the ground
    /// it stood on while disarmed known, from climbing [`TAKEOFF_HEIGHT_M`] above it (for
    /// [`TAKEOFF_HOLD_US`] once it has landed) until it comes back within [`AIRBORNE_HEIGHT_M`]
    /// of it (after touchdown
    /// ArduCopter SITL's EKF height swung between −1.1 and +5.9 m for a minute, and jumped 3 m
    /// for a second at its lane switches: one threshold, or no hold, let it "take off").
    /// Unknown ground (never seen disarmed: the daemon started in flight) counts as flying.
    pub fn airborne(&self) -> bool {
        if self.armed == Some(false) {
            return false;
        }
        self.ground_z_m.is_none() || self.flying
    }

    /// The EKF's position.
    pub fn on_local_position(&mut self, t_us: u64, p: &LocalPosition) {
        if self.armed == Some(false) && p.pos_ned_m[2].is_finite() {
            let z = p.pos_ned_m[2];
            self.ground_z_m = Some(self.ground_z_m.map_or(z, |g| g.max(z)));
        }
        self.lpn_clock.observe(t_us, p.boot_t_us);
        let te = self.lpn_clock.to_engine(p.boot_t_us).unwrap_or(t_us);
        if let Some(g) = self.ground_z_m.filter(|_| p.pos_ned_m[2].is_finite()) {
            let height_m = g - p.pos_ned_m[2];
            if self.armed == Some(false) {
                self.landed_since_armed = false;
                self.flying = false;
            } else if height_m < AIRBORNE_HEIGHT_M {
                self.landed_since_armed |= self.flying;
                self.flying = false;
            }
            if self.flying || height_m <= TAKEOFF_HEIGHT_M || self.armed == Some(false) {
                self.above_takeoff_since_us = None;
            } else {
                // in the autopilot's time: a sped-up SITL log runs it faster than ours
                let since = *self.above_takeoff_since_us.get_or_insert(p.boot_t_us);
                let hold_us = if self.landed_since_armed {
                    TAKEOFF_HOLD_US
                } else {
                    0
                };
                if p.boot_t_us.saturating_sub(since) >= hold_us {
                    self.flying = true;
                    self.above_takeoff_since_us = None;
                }
            }
        }
        self.ekf_track.push(te, p.pos_ned_m);
        // the same clock when the report's time is within a second of the latest IMU sample's
        self.lpn_on_imu_clock = self
            .last_imu_sensor_us
            .is_some_and(|s| s.abs_diff(p.boot_t_us) < 1_000_000);
        if p.vel_ned_mps.iter().all(|v| v.is_finite())
            && !self.ekf_vel_track.push(p.boot_t_us, p.vel_ned_mps)
        {
            // the autopilot's clock went back (a reboot): start over
            self.ekf_vel_track.clear();
            self.ekf_vel_track.push(p.boot_t_us, p.vel_ned_mps);
        }
        if self.mode == NavMode::Tracking {
            self.fit_pending_drag_blocks();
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
            self.drag_pending.clear();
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
        self.stats.dr_sensor_s = 0.0;
        self.stats.disagreement_run = 0;
        self.stats.dr_unlike_sigma_m = 0.0;
        let segment_blocks = (DRIFT_SEGMENT_US / self.cfg.drag.block_us.max(1)).max(1) as usize;
        self.stats.dr_drift_sigma_mps = self.drag.drift_sigma_mps(segment_blocks);
        self.ood_reported = false;
        self.ood_report = None;
        self.stats.anchors += 1;
        self.reset_counter = self.reset_counter.wrapping_add(1);
        self.filter.clear_window_stats();
    }

    /// Start dead reckoning, anchored at the EKF's position at the last moment GNSS was
    /// good (`last_good`: engine time and fix of the last good report; the EKF's latest
    /// position when unknown). Returns false (and changes nothing) without a model or an EKF
    /// position, or when not tracking: a run in progress is never re-anchored.
    pub fn start_dead_reckoning(&mut self, t_us: u64, last_good: Option<(u64, GnssFix)>) -> bool {
        if self.regressor.is_none() || self.mode != NavMode::Tracking {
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
}
