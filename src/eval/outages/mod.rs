//! Outage evaluation (issue 12): which outages a flight gets, the baselines on the same
//! interval, and the distribution table — pure functions on a log's reference data; the
//! replays that fill them in are `crate::app::outages`.
//!
//! The rule (fixed before any result was looked at; `OutageRule::default()`):
//! * Time is the autopilot's (FC) clock: ATTITUDE `time_boot_ms`, mapped to record time by
//!   linear interpolation (corpus tlogs run at SITL speed-up 8, the shared periodic ones at 4).
//! * Airborne: the EKF's height above home (GLOBAL_POSITION_INT `relative_alt`) over
//!   `airborne_m` (3 m). The usable span is the first to the last airborne sample, shortened by
//!   `margin_s` (10 s) at both ends (take-off climb, landing).
//! * Real outages: after the first 3D fix, from the first GPS_RAW_INT report without a 3D fix
//!   to the last one before the fix returns (or the log ends), at least `min_real_s` (2 s) of
//!   FC time, starting inside the airborne span. Each is scored over that span: the EKF jumps
//!   back to GNSS at the return.
//! * Simulated outages only on GNSS-healthy flights (no real outage): starts at the fractions
//!   `start_fractions` (0.1, 0.3, 0.5, 0.7) of the usable span, durations `durations_s` (30, 60,
//!   120 s of FC time); a (start, duration) is kept when it ends inside the usable span.
//! * Scored: the horizontal error at the end of the outage of the engine's estimate (VPE)
//!   against SIM_STATE truth, both as displacements from the outage start
//!   (`crate::app::score`). The engine runs with `[vision] on_untrusted = "continue"`, so the
//!   estimate is scored to the end however far off it is.
//! * Baselines on the same interval: EKF3 (from the log, real outages only: on simulated ones
//!   it still had GNSS); hold position (the truth's net displacement); hold the last GNSS
//!   velocity (the EKF's LOCAL_POSITION_NED velocity at the last sample at or before the start,
//!   times the FC duration).
//! * Statistics per set (flights' label × real / simulated duration): median, p90 (nearest
//!   rank) and worst of the final error and of its ratio to each baseline.
//! * σ coverage (issue 12 item 4): per axis (north, east), the error ÷ the 1σ of the VPE
//!   covariance; the share within 1σ and 2σ (honest: 68.3 % and 95.4 %) at each outage's end
//!   and over all its samples.
//!
//! Here: the rule, the FC clock and the plan of a flight; `results.rs` the scored outages and
//! their statistics per set; `tables.rs` the Markdown tables.

mod results;
mod tables;

pub use results::{summarise, Dist, OutageResult, SetSummary, SigmaCover};
pub use tables::{coverage_markdown, outages_markdown, summary_markdown};

use serde::Serialize;

/// The outage rule.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OutageRule {
    /// Simulated outage durations, s of FC time.
    pub durations_s: Vec<f64>,
    /// Simulated outage starts, as fractions of the usable span.
    pub start_fractions: Vec<f64>,
    /// Height above home that counts as airborne, m.
    pub airborne_m: f64,
    /// Cut from both ends of the airborne span, s of FC time.
    pub margin_s: f64,
    /// Shortest real outage scored, s of FC time.
    pub min_real_s: f64,
}

impl Default for OutageRule {
    fn default() -> Self {
        Self {
            durations_s: vec![30.0, 60.0, 120.0],
            start_fractions: vec![0.1, 0.3, 0.5, 0.7],
            airborne_m: 3.0,
            margin_s: 10.0,
            min_real_s: 2.0,
        }
    }
}

/// Record time ↔ FC time, from (record µs, FC µs) pairs.
#[derive(Debug, Clone)]
pub struct FcClock {
    pairs: Vec<(u64, u64)>,
}

impl FcClock {
    /// From ATTITUDE (record time, `time_boot_ms` µs) pairs; only the stretch after the last
    /// reboot (FC time going back) is kept. None with fewer than two pairs.
    pub fn new(pairs: &[(u64, u64)]) -> Option<Self> {
        let start = pairs
            .windows(2)
            .rposition(|w| w[1].1 < w[0].1)
            .map(|i| i + 1)
            .unwrap_or(0);
        let mut p: Vec<(u64, u64)> = Vec::with_capacity(pairs.len() - start);
        for &(t, fc) in &pairs[start..] {
            if p.last().is_none_or(|l| fc > l.1 && t >= l.0) {
                p.push((t, fc));
            }
        }
        (p.len() >= 2).then_some(Self { pairs: p })
    }

    fn interp(pairs: &[(u64, u64)], x: f64, from_fc: bool) -> f64 {
        let key = |p: &(u64, u64)| if from_fc { p.1 as f64 } else { p.0 as f64 };
        let val = |p: &(u64, u64)| if from_fc { p.0 as f64 } else { p.1 as f64 };
        let i = pairs
            .partition_point(|p| key(p) <= x)
            .clamp(1, pairs.len() - 1);
        let (a, b) = (&pairs[i - 1], &pairs[i]);
        let w = (x - key(a)) / (key(b) - key(a)).max(1.0);
        crate::engine::interp::lerp([val(a)], [val(b)], w)[0]
    }

    /// FC seconds at record time `t_us`.
    pub fn fc_s(&self, t_us: u64) -> f64 {
        Self::interp(&self.pairs, t_us as f64, false) * 1e-6
    }

    /// Whether record time `t_us` is inside the pairs kept (no extrapolation needed).
    pub fn covers(&self, t_us: u64) -> bool {
        self.pairs.first().is_some_and(|a| a.0 <= t_us)
            && self.pairs.last().is_some_and(|b| t_us <= b.0)
    }

    /// Record time at FC seconds `fc_s`.
    pub fn record_us(&self, fc_s: f64) -> u64 {
        Self::interp(&self.pairs, fc_s * 1e6, true).max(0.0).round() as u64
    }
}

/// Real or simulated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, PartialOrd, Ord)]
#[serde(rename_all = "lowercase")]
pub enum OutageKind {
    /// The log's own GNSS loss.
    Real,
    /// GNSS denied to the engine (`--deny-gnss-from`).
    Simulated,
}

/// One planned outage, in FC time.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PlannedOutage {
    /// Real or simulated.
    pub kind: OutageKind,
    /// Start, FC s.
    pub start_fc_s: f64,
    /// Duration, FC s (real: as it happened).
    pub duration_s: f64,
}

/// What a flight offers the rule.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FlightPlan {
    /// Usable (airborne, minus margins) span, FC s; None when never airborne.
    pub usable_fc_s: Option<(f64, f64)>,
    /// The outages to score.
    pub outages: Vec<PlannedOutage>,
}

/// Apply the rule to one log: GNSS reports (record µs, 3D fix), the EKF's height above home
/// (record µs, m), and its clock.
pub fn plan_flight(
    rule: &OutageRule,
    clock: &FcClock,
    gnss: &[(u64, bool)],
    height_m: &[(u64, f64)],
) -> FlightPlan {
    let airborne: Vec<f64> = height_m
        .iter()
        .filter(|h| h.1 > rule.airborne_m)
        .map(|h| clock.fc_s(h.0))
        .collect();
    let (Some(&a0), Some(&b0)) = (airborne.first(), airborne.last()) else {
        return FlightPlan {
            usable_fc_s: None,
            outages: Vec::new(),
        };
    };
    let (a, b) = (a0 + rule.margin_s, b0 - rule.margin_s);
    let usable = (b > a).then_some((a, b));
    // real outages: spans of non-3D reports after a 3D fix, in FC time
    let mut real = Vec::new();
    let mut had_fix = false;
    let mut span: Option<(f64, f64)> = None;
    let mut any_loss = false;
    for &(t, ok) in gnss {
        let fc = clock.fc_s(t);
        match (ok, span) {
            (true, Some(s)) => {
                real.push(s);
                span = None;
            }
            (true, None) => had_fix = true,
            (false, Some((s, _))) => span = Some((s, fc)),
            (false, None) if had_fix && fc >= a0 && fc <= b0 => {
                span = Some((fc, fc));
                any_loss = true;
            }
            _ => {}
        }
    }
    real.extend(span);
    let mut outages: Vec<PlannedOutage> = real
        .into_iter()
        .filter(|(s, e)| e - s >= rule.min_real_s)
        .map(|(s, e)| PlannedOutage {
            kind: OutageKind::Real,
            start_fc_s: s,
            duration_s: e - s,
        })
        .collect();
    if !any_loss {
        if let Some((a, b)) = usable {
            for f in &rule.start_fractions {
                let s = crate::engine::interp::lerp([a], [b], *f)[0];
                for &d in &rule.durations_s {
                    if s + d <= b {
                        outages.push(PlannedOutage {
                            kind: OutageKind::Simulated,
                            start_fc_s: s,
                            duration_s: d,
                        });
                    }
                }
            }
        }
    }
    FlightPlan {
        usable_fc_s: usable,
        outages,
    }
}

/// The hold baselines on one interval: the truth's displacement (north, east, m) over it, the
/// last GNSS velocity (m/s) and the interval's FC duration. Returns (hold position, hold
/// velocity) final errors, m.
pub fn hold_baselines(truth_disp_ne_m: [f64; 2], v0_ne_mps: [f64; 2], dt_fc_s: f64) -> (f64, f64) {
    let hold_pos = truth_disp_ne_m[0].hypot(truth_disp_ne_m[1]);
    let hold_vel = (v0_ne_mps[0] * dt_fc_s - truth_disp_ne_m[0])
        .hypot(v0_ne_mps[1] * dt_fc_s - truth_disp_ne_m[1]);
    (hold_pos, hold_vel)
}

#[cfg(test)]
mod tests;
