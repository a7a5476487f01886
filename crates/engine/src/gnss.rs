//! GNSS-loss detection: a pure state machine over GPS reports, EKF flags, silence and denial.
//!
//! ```text
//!  Waiting ──good──▶ Healthy ──bad──▶ Degraded ──bad for confirm_us──▶ Lost
//!                       ▲                │ good                        │ good
//!                       │                ▼                             ▼
//!                       └── good for recover_hold_us ◀──────────── Recovering ──bad──▶ Lost
//! ```
//! Silence (no GPS_RAW_INT for `timeout_us`) and a manual denial go straight to Lost. While a
//! denial is active no report can recover the state. Time advances on every input, so
//! silence is noticed from IMU samples or Ticks too.

use crate::types::{EkfStatus, EstimatorStatus, GnssFix, Input};

/// Thresholds (from `[gnss]`).
#[derive(Debug, Clone, PartialEq)]
pub struct GnssConfig {
    /// Fewer satellites than this is bad.
    pub min_satellites: u8,
    /// `h_acc` above this is bad, m.
    pub max_h_acc_m: f64,
    /// HDOP above this is bad (used only when `h_acc` is not sent).
    pub max_hdop: f64,
    /// No GPS report for this long ⇒ Lost, µs.
    pub timeout_us: u64,
    /// Bad reports for this long ⇒ Lost, µs (0: the first bad report).
    pub confirm_us: u64,
    /// Good for this long before leaving Recovering, µs.
    pub recover_hold_us: u64,
    /// Honour EKF_STATUS_REPORT / ESTIMATOR_STATUS glitch and position flags.
    pub use_estimator_flags: bool,
    /// Those flags must hold this long before they mean a loss, µs: ArduPilot raises "GPS
    /// glitching" for about a second at an EKF lane switch (measured in SITL, after landing).
    pub ekf_confirm_us: u64,
    /// A fix this far from the daemon's own estimate (or 3 σ of it) is a jump, m; 0 = off.
    pub jump_gate_m: f64,
}

impl Default for GnssConfig {
    fn default() -> Self {
        Self {
            min_satellites: 6,
            max_h_acc_m: 5.0,
            max_hdop: 3.0,
            timeout_us: 1_000_000,
            confirm_us: 300_000,
            recover_hold_us: 3_000_000,
            use_estimator_flags: true,
            ekf_confirm_us: 2_000_000,
            jump_gate_m: 5.0,
        }
    }
}

/// Where GNSS stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize)]
pub enum GnssState {
    /// No GPS report yet.
    Waiting,
    /// Good fix.
    Healthy,
    /// A bad report, not yet confirmed.
    Degraded,
    /// GNSS is not to be used.
    Lost,
    /// Good again, waiting out the hysteresis.
    Recovering,
}

/// Why a report or a moment is bad.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize)]
pub enum LossReason {
    /// Fix type below 3D.
    NoFix,
    /// Too few satellites.
    FewSatellites,
    /// `h_acc` (or HDOP) over the threshold.
    PoorAccuracy,
    /// No GPS report for the timeout.
    Silence,
    /// The EKF flags a GPS glitch.
    EkfGlitch,
    /// The EKF lost its absolute horizontal position.
    EkfNoAbsPosition,
    /// Denied by the operator (ground-station command, CLI or config).
    ManualDenial,
    /// The fix jumped away from where the daemon's inertial estimate says the vehicle is
    /// (a glitch or a spoofer: the receiver itself reports a good fix).
    Jump,
}

/// A state change, with its cause.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct GnssTransition {
    /// Engine time, µs.
    pub t_us: u64,
    /// Previous state.
    pub from: GnssState,
    /// New state.
    pub to: GnssState,
    /// The reason when the new state is Degraded or Lost.
    pub reason: Option<LossReason>,
}

/// The monitor.
#[derive(Debug, Clone)]
pub struct GnssMonitor {
    cfg: GnssConfig,
    state: GnssState,
    last_report_us: Option<u64>,
    bad_since_us: Option<u64>,
    good_since_us: Option<u64>,
    estimator_bad: Option<LossReason>,
    denied: bool,
    last_reason: Option<LossReason>,
    last_good_fix: Option<(u64, GnssFix)>,
    /// The EKF's flags speak about GNSS only while it navigates on GNSS; on our VPE (source
    /// set 2) "no absolute position" is about us, and must not count as a GNSS loss.
    ekf_on_gnss: bool,
    /// The next fix disagrees with the daemon's own estimate (see [`LossReason::Jump`]).
    jumped: bool,
}

impl GnssMonitor {
    /// A monitor in `Waiting`.
    pub fn new(cfg: GnssConfig) -> Self {
        Self {
            cfg,
            state: GnssState::Waiting,
            last_report_us: None,
            bad_since_us: None,
            good_since_us: None,
            estimator_bad: None,
            denied: false,
            last_reason: None,
            last_good_fix: None,
            ekf_on_gnss: true,
            jumped: false,
        }
    }

    /// Say whether the fix about to be fed disagrees with the daemon's own estimate.
    pub fn set_jumped(&mut self, jumped: bool) {
        self.jumped = jumped;
    }

    /// Say whether the autopilot's EKF navigates on GNSS (its flags then count) or not (on
    /// the daemon's VPE, or starved of it: its flags are then ignored here).
    pub fn set_ekf_on_gnss(&mut self, on_gnss: bool) {
        self.ekf_on_gnss = on_gnss;
        if !on_gnss {
            self.estimator_bad = None;
        }
    }

    /// Current state.
    pub fn state(&self) -> GnssState {
        self.state
    }
    /// True when GNSS may be used for navigation (Healthy or Degraded-not-yet-confirmed).
    pub fn usable(&self) -> bool {
        matches!(self.state, GnssState::Healthy | GnssState::Degraded)
    }
    /// The reason of the last Degraded/Lost transition.
    pub fn last_reason(&self) -> Option<LossReason> {
        self.last_reason
    }
    /// True while a manual denial is in force.
    pub fn denied(&self) -> bool {
        self.denied
    }
    /// The last fix judged good, with its engine time.
    pub fn last_good_fix(&self) -> Option<&(u64, GnssFix)> {
        self.last_good_fix.as_ref()
    }

    /// Start or end a manual denial at `t_us`.
    pub fn set_denied(&mut self, t_us: u64, denied: bool) -> Option<GnssTransition> {
        self.denied = denied;
        if denied {
            self.go(t_us, GnssState::Lost, Some(LossReason::ManualDenial))
        } else {
            None // recovery then needs good reports, with hysteresis
        }
    }

    /// Judge one fix.
    pub fn judge(&self, f: &GnssFix) -> Option<LossReason> {
        if !f.fix.is_3d() {
            return Some(LossReason::NoFix);
        }
        if f.satellites.is_some_and(|n| n < self.cfg.min_satellites) {
            return Some(LossReason::FewSatellites);
        }
        match (f.h_acc_m, f.hdop) {
            (Some(h), _) if h > self.cfg.max_h_acc_m => Some(LossReason::PoorAccuracy),
            (None, Some(d)) if d > self.cfg.max_hdop => Some(LossReason::PoorAccuracy),
            _ => None,
        }
    }

    /// How long a bad verdict must hold before it is a loss.
    fn confirm_for(&self, reason: Option<LossReason>) -> u64 {
        match reason {
            Some(LossReason::EkfGlitch | LossReason::EkfNoAbsPosition) => {
                self.cfg.confirm_us.max(self.cfg.ekf_confirm_us)
            }
            _ => self.cfg.confirm_us,
        }
    }

    fn ekf_judge(&self, e: &EkfStatus) -> Option<LossReason> {
        if e.flags & EkfStatus::GPS_GLITCHING != 0 {
            Some(LossReason::EkfGlitch)
        } else if e.flags & EkfStatus::POS_HORIZ_ABS == 0 {
            Some(LossReason::EkfNoAbsPosition)
        } else {
            None
        }
    }

    fn px4_judge(&self, e: &EstimatorStatus) -> Option<LossReason> {
        if e.flags & EstimatorStatus::GPS_GLITCH != 0 {
            Some(LossReason::EkfGlitch)
        } else if e.flags & EstimatorStatus::POS_HORIZ_ABS == 0 {
            Some(LossReason::EkfNoAbsPosition)
        } else {
            None
        }
    }

    fn go(
        &mut self,
        t_us: u64,
        to: GnssState,
        reason: Option<LossReason>,
    ) -> Option<GnssTransition> {
        if self.state == to {
            return None;
        }
        let from = self.state;
        self.state = to;
        if reason.is_some() {
            self.last_reason = reason;
        }
        Some(GnssTransition {
            t_us,
            from,
            to,
            reason,
        })
    }

    /// Feed one input at engine time `t_us`; returns the transitions it caused (at most two:
    /// e.g. a silence timeout noticed, then a report).
    pub fn step(&mut self, t_us: u64, input: &Input) -> Vec<GnssTransition> {
        let mut out = Vec::new();
        // silence first, from the clock alone
        if let Some(last) = self.last_report_us {
            if t_us.saturating_sub(last) > self.cfg.timeout_us
                && !matches!(self.state, GnssState::Lost | GnssState::Waiting)
            {
                out.extend(self.go(t_us, GnssState::Lost, Some(LossReason::Silence)));
                self.good_since_us = None;
            }
        }
        let verdict = match input {
            Input::Gnss(f) => {
                self.last_report_us = Some(t_us);
                let v = self
                    .judge(f)
                    .or(self.estimator_bad)
                    .or(self.jumped.then_some(LossReason::Jump));
                if v.is_none() {
                    self.last_good_fix = Some((t_us, *f));
                }
                Some(v)
            }
            Input::EkfStatus(_) | Input::EstimatorStatus(_) if !self.ekf_on_gnss => None,
            Input::EkfStatus(e) if self.cfg.use_estimator_flags => {
                self.estimator_bad = self.ekf_judge(e);
                // the EKF only ever makes things worse here; goodness comes from GPS reports
                self.estimator_bad.map(Some)
            }
            Input::EstimatorStatus(e) if self.cfg.use_estimator_flags => {
                self.estimator_bad = self.px4_judge(e);
                self.estimator_bad.map(Some)
            }
            _ => None,
        };
        if self.denied {
            if self.state != GnssState::Lost {
                out.extend(self.go(t_us, GnssState::Lost, Some(LossReason::ManualDenial)));
            }
            return out;
        }
        match verdict {
            Some(Some(reason)) => {
                self.good_since_us = None;
                match self.state {
                    GnssState::Healthy | GnssState::Waiting => {
                        self.bad_since_us = Some(t_us);
                        if self.cfg.confirm_us == 0 || self.state == GnssState::Waiting {
                            out.extend(self.go(t_us, GnssState::Lost, Some(reason)));
                        } else {
                            out.extend(self.go(t_us, GnssState::Degraded, Some(reason)));
                        }
                    }
                    GnssState::Degraded => {
                        let since = *self.bad_since_us.get_or_insert(t_us);
                        if t_us.saturating_sub(since) >= self.confirm_for(Some(reason)) {
                            out.extend(self.go(t_us, GnssState::Lost, Some(reason)));
                        }
                    }
                    GnssState::Recovering => {
                        out.extend(self.go(t_us, GnssState::Lost, Some(reason)));
                    }
                    GnssState::Lost => {}
                }
            }
            Some(None) => {
                self.bad_since_us = None;
                match self.state {
                    GnssState::Waiting | GnssState::Degraded => {
                        out.extend(self.go(t_us, GnssState::Healthy, None));
                    }
                    GnssState::Lost => {
                        self.good_since_us = Some(t_us);
                        out.extend(self.go(t_us, GnssState::Recovering, None));
                    }
                    GnssState::Recovering => {
                        let since = *self.good_since_us.get_or_insert(t_us);
                        if t_us.saturating_sub(since) >= self.cfg.recover_hold_us {
                            out.extend(self.go(t_us, GnssState::Healthy, None));
                        }
                    }
                    GnssState::Healthy => {}
                }
            }
            None => {
                // Degraded confirmed by time alone (no new report needed)
                if self.state == GnssState::Degraded {
                    if let Some(since) = self.bad_since_us {
                        if t_us.saturating_sub(since) >= self.confirm_for(self.last_reason) {
                            let r = self.last_reason;
                            out.extend(self.go(t_us, GnssState::Lost, r));
                        }
                    }
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::types::FixType;

    fn fix(kind: FixType, sats: u8, h_acc_m: Option<f64>) -> Input {
        Input::Gnss(GnssFix {
            sensor_t_us: 0,
            fix: kind,
            satellites: Some(sats),
            lat_deg: -35.36,
            lon_deg: 149.16,
            alt_msl_m: 584.0,
            h_acc_m,
            hdop: Some(0.8),
            ground_speed_mps: Some(0.0),
        })
    }
    fn good() -> Input {
        fix(FixType::Fix3d, 10, Some(0.8))
    }
    fn ekf(flags: u16) -> Input {
        Input::EkfStatus(EkfStatus {
            flags,
            velocity_variance: 0.1,
            pos_horiz_variance: 0.1,
            pos_vert_variance: 0.1,
        })
    }

    use GnssState::{Degraded, Healthy, Lost, Recovering, Waiting};

    fn invariants(m: &GnssMonitor, t_us: u64) {
        if m.denied() {
            assert_eq!(m.state(), Lost, "denial must hold Lost");
        }
        if m.state() == Healthy {
            let last = m.last_report_us.expect("healthy without a report");
            assert!(t_us - last <= m.cfg.timeout_us, "healthy while silent");
        }
        assert_eq!(m.usable(), matches!(m.state(), Healthy | Degraded));
    }

    /// (time µs, input, expected state after)
    fn run(rows: &[(u64, Input, GnssState)]) -> GnssMonitor {
        let mut m = GnssMonitor::new(GnssConfig::default());
        for (i, (t, input, want)) in rows.iter().enumerate() {
            m.step(*t, input);
            assert_eq!(m.state(), *want, "row {i}: t={t} {input:?}");
            invariants(&m, *t);
        }
        m
    }

    #[test]
    fn loss_by_fix_type_with_confirmation_then_recovery_with_hysteresis() {
        let m = run(&[
            (0, Input::Tick, Waiting),
            (100_000, good(), Healthy),
            (300_000, fix(FixType::NoFix, 10, None), Degraded),
            (500_000, Input::Tick, Degraded),
            (600_000, Input::Tick, Lost),
            (800_000, good(), Recovering),
            (1_600_000, good(), Recovering),
            (2_400_000, good(), Recovering),
            (3_200_000, good(), Recovering),
            (3_800_000, good(), Healthy),
        ]);
        assert_eq!(m.last_reason(), Some(LossReason::NoFix));
    }

    #[test]
    fn a_single_bad_report_that_clears_is_only_degraded() {
        run(&[
            (0, good(), Healthy),
            (200_000, fix(FixType::Fix3d, 3, Some(0.8)), Degraded),
            (400_000, good(), Healthy),
        ]);
    }

    #[test]
    fn silence_is_loss_even_without_reports() {
        let m = run(&[
            (0, good(), Healthy),
            (1_000_000, Input::Tick, Healthy),
            (1_000_001, Input::Tick, Lost),
        ]);
        assert_eq!(m.last_reason(), Some(LossReason::Silence));
    }

    #[test]
    fn accuracy_uses_h_acc_not_hdop() {
        let mut m = GnssMonitor::new(GnssConfig::default());
        let poor = GnssFix {
            sensor_t_us: 0,
            fix: FixType::Fix3d,
            satellites: Some(12),
            lat_deg: 0.0,
            lon_deg: 0.0,
            alt_msl_m: 0.0,
            h_acc_m: Some(9.0),
            hdop: Some(0.7),
            ground_speed_mps: None,
        };
        assert_eq!(m.judge(&poor), Some(LossReason::PoorAccuracy));
        let hdop_only = GnssFix {
            h_acc_m: None,
            hdop: Some(5.0),
            ..poor
        };
        assert_eq!(m.judge(&hdop_only), Some(LossReason::PoorAccuracy));
        m.step(
            0,
            &Input::Gnss(GnssFix {
                h_acc_m: Some(1.0),
                ..poor
            }),
        );
        assert_eq!(m.state(), Healthy);
    }

    #[test]
    fn ekf_glitch_and_lost_abs_position_count_as_bad() {
        run(&[
            (0, good(), Healthy),
            (100_000, ekf(0x033f | EkfStatus::GPS_GLITCHING), Degraded),
            (200_000, good(), Degraded),
            (400_000, good(), Degraded),
            (2_200_000, good(), Lost),
            (2_300_000, ekf(0x033f), Lost),
            (2_400_000, good(), Recovering),
            (3_300_000, good(), Recovering),
            (4_200_000, good(), Recovering),
            (5_100_000, good(), Recovering),
            (5_500_000, good(), Healthy),
        ]);
        // a glitch flag that clears within a second (an EKF lane switch) is no loss
        run(&[
            (0, good(), Healthy),
            (100_000, ekf(0x033f | EkfStatus::GPS_GLITCHING), Degraded),
            (600_000, good(), Degraded),
            (1_100_000, ekf(0x033f), Degraded),
            (1_200_000, good(), Healthy),
        ]);
        // lost absolute position counts too (after the same confirmation)
        run(&[
            (0, good(), Healthy),
            (100_000, ekf(0x0025), Degraded),
            (1_000_000, good(), Degraded),
            (2_200_000, good(), Lost),
        ]);
    }

    #[test]
    fn ekf_flags_are_ignored_while_the_ekf_is_not_on_gnss() {
        // dead reckoning: the EKF is on our VPE (or starved of it); its "no absolute
        // position" says nothing about GNSS, so the receiver's good fixes recover alone
        let mut m = GnssMonitor::new(GnssConfig::default());
        m.step(0, &good());
        m.set_denied(100_000, true);
        m.set_denied(200_000, false);
        assert_eq!(m.state(), Lost);
        m.set_ekf_on_gnss(false);
        let mut t = 300_000;
        while t < 4_000_000 {
            m.step(t, &ekf(0x0025));
            m.step(t + 1, &good());
            t += 200_000;
        }
        assert_eq!(m.state(), Healthy);
        // back on GNSS, the same flags count again
        m.set_ekf_on_gnss(true);
        m.step(t, &ekf(0x0025));
        assert_eq!(m.state(), Degraded);
    }

    #[test]
    fn manual_denial_holds_until_lifted_then_needs_hysteresis() {
        let mut m = GnssMonitor::new(GnssConfig::default());
        m.step(0, &good());
        let tr = m.set_denied(1_000_000, true).unwrap();
        assert_eq!(
            (tr.from, tr.to, tr.reason),
            (Healthy, Lost, Some(LossReason::ManualDenial))
        );
        for k in 0..20u64 {
            let t = 1_100_000 + k * 200_000;
            m.step(t, &good());
            assert_eq!(m.state(), Lost);
            invariants(&m, t);
        }
        m.set_denied(5_000_000, false);
        m.step(5_100_000, &good());
        assert_eq!(m.state(), Recovering);
        for k in 1..=6u64 {
            m.step(5_100_000 + k * 500_000, &good());
        }
        assert_eq!(m.state(), Healthy);
    }

    #[test]
    fn random_sequences_keep_invariants() {
        let mut x: u64 = 42;
        let mut m = GnssMonitor::new(GnssConfig::default());
        let mut t = 0u64;
        for _ in 0..20_000 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            t += x % 400_000;
            let input = match x % 9 {
                0 => fix(FixType::NoFix, 4, None),
                1 => ekf(0x0025),
                2 => Input::Tick,
                3 => {
                    m.set_denied(t, (x >> 8).is_multiple_of(2));
                    Input::Tick
                }
                _ => good(),
            };
            for tr in m.step(t, &input) {
                assert_ne!(tr.from, tr.to);
                // Healthy is reached from Lost only through Recovering
                if tr.to == Healthy {
                    assert_ne!(tr.from, Lost);
                }
            }
            invariants(&m, t);
        }
    }
}
