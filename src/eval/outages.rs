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

use serde::Serialize;
use std::fmt::Write as _;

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

/// One scored outage.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OutageResult {
    /// The flights' label (a corpus split, or the label of the files given).
    pub set: String,
    /// Flight name.
    pub flight: String,
    /// Real or simulated.
    pub kind: OutageKind,
    /// Start, FC s.
    pub start_fc_s: f64,
    /// Duration, FC s.
    pub duration_s: f64,
    /// Record seconds from the log's start (what `replay --deny-gnss-from A --until B` takes).
    pub log_s: (f64, f64),
    /// Ours at the end, m (None: no estimate at the end).
    pub final_m: Option<f64>,
    /// EKF3 at the end, m (real outages only).
    pub ekf_m: Option<f64>,
    /// Hold position, m.
    pub hold_position_m: f64,
    /// Hold the last GNSS velocity, m.
    pub hold_velocity_m: f64,
    /// Distance the truth travelled, m.
    pub truth_path_m: f64,
    /// Our per-axis (north, east) error at the end ÷ the 1σ the VPE carried then.
    pub z_final: Option<[f64; 2]>,
    /// The per-axis 1σ the VPE carried at the end, m.
    pub sigma_final_m: Option<f64>,
    /// How often the VPE's σ covered its per-axis error over the whole outage.
    pub cover: SigmaCover,
}

/// Counts of per-axis errors within 1σ and 2σ of the covariance the VPE carried.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct SigmaCover {
    /// Axis errors counted (two per sample: north, east).
    pub n: usize,
    /// Of them, within 1σ.
    pub within_1: usize,
    /// Of them, within 2σ.
    pub within_2: usize,
}

impl SigmaCover {
    /// Count normalised errors (error ÷ σ, per axis).
    pub fn of(z: &[[f64; 2]]) -> Self {
        let mut c = Self::default();
        for v in z.iter().flatten() {
            c.n += 1;
            c.within_1 += usize::from(v.abs() <= 1.0);
            c.within_2 += usize::from(v.abs() <= 2.0);
        }
        c
    }

    /// The two counts summed.
    pub fn plus(self, o: Self) -> Self {
        Self {
            n: self.n + o.n,
            within_1: self.within_1 + o.within_1,
            within_2: self.within_2 + o.within_2,
        }
    }

    /// Shares within 1σ and 2σ (None when nothing was counted).
    pub fn shares(&self) -> Option<(f64, f64)> {
        (self.n > 0).then(|| {
            (
                self.within_1 as f64 / self.n as f64,
                self.within_2 as f64 / self.n as f64,
            )
        })
    }
}

impl OutageResult {
    /// The set and outage class it is summarised in.
    pub fn class(&self) -> (String, String) {
        let c = match self.kind {
            OutageKind::Real => "real".to_string(),
            OutageKind::Simulated => format!("simulated {} s", fmt_duration(self.duration_s)),
        };
        (self.set.clone(), c)
    }
}

/// Median, p90 (nearest rank) and worst.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Dist {
    /// Median (mean of the middle two for an even count).
    pub median: f64,
    /// 90th percentile, nearest rank.
    pub p90: f64,
    /// Largest.
    pub worst: f64,
}

impl Dist {
    /// Of a non-empty set of values (None when empty). Infinite values count as worse than any.
    pub fn of(v: &[f64]) -> Option<Self> {
        if v.is_empty() {
            return None;
        }
        let mut s = v.to_vec();
        s.sort_by(|a, b| a.total_cmp(b));
        let n = s.len();
        let median = if n % 2 == 1 {
            s[n / 2]
        } else {
            0.5 * (s[n / 2 - 1] + s[n / 2])
        };
        let rank = ((0.9 * n as f64).ceil() as usize).clamp(1, n);
        Some(Dist {
            median,
            p90: s[rank - 1],
            worst: s[n - 1],
        })
    }

    fn cell(d: Option<Dist>, digits: usize) -> String {
        match d {
            Some(d) => format!(
                "{} / {} / {}",
                fmt_num(d.median, digits),
                fmt_num(d.p90, digits),
                fmt_num(d.worst, digits)
            ),
            None => "–".into(),
        }
    }
}

/// Whole seconds without decimals, else one.
fn fmt_duration(d: f64) -> String {
    if d.fract() == 0.0 {
        format!("{d:.0}")
    } else {
        format!("{d:.1}")
    }
}

fn fmt_num(x: f64, digits: usize) -> String {
    if x.is_finite() {
        format!("{x:.digits$}")
    } else {
        "∞".into()
    }
}

/// One row of the summary.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SetSummary {
    /// The flights' label.
    pub set: String,
    /// "real" or "simulated N s".
    pub class: String,
    /// Outages.
    pub n: usize,
    /// Outages without an estimate at the end (counted as infinitely bad).
    pub missing: usize,
    /// Our final error, m.
    pub final_m: Option<Dist>,
    /// Ours ÷ EKF3 (real outages).
    pub ratio_ekf: Option<Dist>,
    /// Ours ÷ hold the last GNSS velocity.
    pub ratio_hold_velocity: Option<Dist>,
    /// Ours ÷ hold position.
    pub ratio_hold_position: Option<Dist>,
    /// EKF3's final error, m (real outages).
    pub ekf_m: Option<Dist>,
    /// Hold velocity's final error, m.
    pub hold_velocity_m: Option<Dist>,
    /// Hold position's final error, m.
    pub hold_position_m: Option<Dist>,
    /// σ at the end of each outage: per-axis errors within 1σ / 2σ.
    pub cover_final: SigmaCover,
    /// σ over every sample of every outage: per-axis errors within 1σ / 2σ.
    pub cover_all: SigmaCover,
    /// The factor σ at the end would need for 68.3 % of the end errors to fall within it
    /// (the 68.3rd percentile of |error ÷ σ|; 1 for an honest σ, over 1 for an optimistic one).
    pub sigma_scale_68: Option<f64>,
    /// The per-axis σ at the end, m.
    pub sigma_final_m: Option<Dist>,
}

fn ratio(ours: Option<f64>, base: f64) -> f64 {
    match ours {
        Some(o) if base > 0.0 => o / base,
        Some(0.0) => 1.0,
        _ => f64::INFINITY,
    }
}

/// The summary rows, one per (set, class), in order of set then class.
pub fn summarise(results: &[OutageResult]) -> Vec<SetSummary> {
    let mut keys: Vec<(String, String)> = results.iter().map(|r| r.class()).collect();
    keys.sort_by(|a, b| {
        a.0.cmp(&b.0).then_with(|| {
            // real first, then durations ascending
            let n = |c: &str| {
                c.strip_prefix("simulated ")
                    .and_then(|d| d.trim_end_matches(" s").parse::<f64>().ok())
                    .unwrap_or(-1.0)
            };
            n(&a.1).total_cmp(&n(&b.1))
        })
    });
    keys.dedup();
    keys.into_iter()
        .map(|(set, class)| {
            let rs: Vec<&OutageResult> = results
                .iter()
                .filter(|r| r.class() == (set.clone(), class.clone()))
                .collect();
            let ours: Vec<f64> = rs
                .iter()
                .map(|r| r.final_m.unwrap_or(f64::INFINITY))
                .collect();
            let ekf: Vec<f64> = rs.iter().filter_map(|r| r.ekf_m).collect();
            let r_ekf: Vec<f64> = rs
                .iter()
                .filter_map(|r| r.ekf_m.map(|e| ratio(r.final_m, e)))
                .collect();
            SetSummary {
                n: rs.len(),
                missing: rs.iter().filter(|r| r.final_m.is_none()).count(),
                final_m: Dist::of(&ours),
                ratio_ekf: Dist::of(&r_ekf),
                ratio_hold_velocity: Dist::of(
                    &rs.iter()
                        .map(|r| ratio(r.final_m, r.hold_velocity_m))
                        .collect::<Vec<_>>(),
                ),
                ratio_hold_position: Dist::of(
                    &rs.iter()
                        .map(|r| ratio(r.final_m, r.hold_position_m))
                        .collect::<Vec<_>>(),
                ),
                ekf_m: Dist::of(&ekf),
                hold_velocity_m: Dist::of(
                    &rs.iter().map(|r| r.hold_velocity_m).collect::<Vec<_>>(),
                ),
                hold_position_m: Dist::of(
                    &rs.iter().map(|r| r.hold_position_m).collect::<Vec<_>>(),
                ),
                cover_final: rs
                    .iter()
                    .filter_map(|r| r.z_final)
                    .map(|z| SigmaCover::of(&[z]))
                    .fold(SigmaCover::default(), SigmaCover::plus),
                cover_all: rs
                    .iter()
                    .map(|r| r.cover)
                    .fold(SigmaCover::default(), SigmaCover::plus),
                sigma_scale_68: quantile_abs(
                    &rs.iter()
                        .filter_map(|r| r.z_final)
                        .flatten()
                        .collect::<Vec<_>>(),
                    0.683,
                ),
                sigma_final_m: Dist::of(
                    &rs.iter()
                        .filter_map(|r| r.sigma_final_m)
                        .collect::<Vec<_>>(),
                ),
                set,
                class,
            }
        })
        .collect()
}

/// The `q` quantile (nearest rank) of |v| (None when empty).
fn quantile_abs(v: &[f64], q: f64) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    let mut a: Vec<f64> = v.iter().map(|x| x.abs()).collect();
    a.sort_by(|x, y| x.total_cmp(y));
    let rank = ((q * a.len() as f64).ceil() as usize).clamp(1, a.len());
    Some(a[rank - 1])
}

/// How well the VPE's σ covered its error, as a Markdown table: per axis (north, east), the
/// share of errors within 1σ and 2σ of the covariance sent (honest: 68.3 % and 95.4 %), at
/// the end of each outage and over every sample of it.
pub fn coverage_markdown(rows: &[SetSummary]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "| set | outages | n | σ at the end [m] | within 1σ / 2σ at the end | within 1σ / 2σ over the outage | σ × this covers 68 % at the end |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|");
    let pct = |c: &SigmaCover| match c.shares() {
        Some((a, b)) => format!("{:.0} % / {:.0} %", a * 100.0, b * 100.0),
        None => "–".into(),
    };
    for r in rows {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} | {} |",
            r.set,
            r.class,
            r.n,
            Dist::cell(r.sigma_final_m, 1),
            pct(&r.cover_final),
            pct(&r.cover_all),
            r.sigma_scale_68
                .map(|x| fmt_num(x, 2))
                .unwrap_or_else(|| "–".into()),
        );
    }
    s
}

/// The summary as a Markdown table (median / p90 / worst in each cell).
pub fn summary_markdown(rows: &[SetSummary]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "| set | outages | n | ours, final [m] | ours ÷ EKF3 | ours ÷ hold velocity | ours ÷ hold position | EKF3 [m] | hold velocity [m] | hold position [m] |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|");
    for r in rows {
        let miss = if r.missing > 0 {
            format!(" ({} without an estimate)", r.missing)
        } else {
            String::new()
        };
        let _ = writeln!(
            s,
            "| {} | {} | {}{} | {} | {} | {} | {} | {} | {} | {} |",
            r.set,
            r.class,
            r.n,
            miss,
            Dist::cell(r.final_m, 1),
            Dist::cell(r.ratio_ekf, 2),
            Dist::cell(r.ratio_hold_velocity, 2),
            Dist::cell(r.ratio_hold_position, 2),
            Dist::cell(r.ekf_m, 1),
            Dist::cell(r.hold_velocity_m, 1),
            Dist::cell(r.hold_position_m, 1),
        );
    }
    s
}

/// Every outage as a Markdown table.
pub fn outages_markdown(results: &[OutageResult]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "| set | flight | outage | FC s | log s | ours [m] | EKF3 [m] | hold velocity [m] | hold position [m] | truth path [m] |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|");
    let f = |v: Option<f64>| v.map(|x| format!("{x:.1}")).unwrap_or_else(|| "–".into());
    for r in results {
        let kind = match r.kind {
            OutageKind::Real => format!("real {:.0} s", r.duration_s),
            OutageKind::Simulated => format!("simulated {:.0} s", r.duration_s),
        };
        let _ = writeln!(
            s,
            "| {} | {} | {} | {:.1}+{:.1} | {:.2}–{:.2} | {} | {} | {:.1} | {:.1} | {:.0} |",
            r.set,
            r.flight,
            kind,
            r.start_fc_s,
            r.duration_s,
            r.log_s.0,
            r.log_s.1,
            f(r.final_m),
            f(r.ekf_m),
            r.hold_velocity_m,
            r.hold_position_m,
            r.truth_path_m,
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Record time runs at 1/8 of FC time (speed-up 8), FC starts at 40 s.
    fn clock8() -> FcClock {
        let pairs: Vec<(u64, u64)> = (0..=400)
            .map(|k| (k * 100_000, 40_000_000 + k * 800_000))
            .collect();
        FcClock::new(&pairs).unwrap()
    }

    #[test]
    fn fc_clock_maps_both_ways_and_skips_a_reboot() {
        let c = clock8();
        assert!((c.fc_s(1_000_000) - 48.0).abs() < 1e-9);
        assert_eq!(c.record_us(48.0), 1_000_000);
        // a reboot: only what follows it counts
        let mut pairs = vec![(0, 500_000_000), (100_000, 500_100_000)];
        pairs.extend((0..10u64).map(|k| (200_000 + k * 100_000, k * 100_000)));
        let c = FcClock::new(&pairs).unwrap();
        assert!((c.fc_s(300_000) - 0.1).abs() < 1e-9);
        assert!(FcClock::new(&[(0, 1)]).is_none());
    }

    /// Airborne (12 m) from FC 60 s to 220 s; GNSS reports every FC 0.8 s.
    /// GNSS reports and heights of a test flight.
    type Logs = (Vec<(u64, bool)>, Vec<(u64, f64)>);

    fn flight(outage_fc: Option<(f64, f64)>) -> Logs {
        let c = clock8();
        let mut gnss = Vec::new();
        let mut h = Vec::new();
        for k in 0..=400u64 {
            let t = k * 100_000;
            let fc = c.fc_s(t);
            let lost = outage_fc.is_some_and(|(a, b)| fc >= a && fc < b);
            gnss.push((t, !lost));
            h.push((
                t,
                if (60.0..=220.0).contains(&fc) {
                    12.0
                } else {
                    0.0
                },
            ));
        }
        (gnss, h)
    }

    #[test]
    fn healthy_flight_gets_simulated_outages_that_fit() {
        let (g, h) = flight(None);
        let p = plan_flight(&OutageRule::default(), &clock8(), &g, &h);
        let (a, b) = p.usable_fc_s.unwrap();
        assert!(
            (a - 70.0).abs() < 1e-6 && (b - 210.0).abs() < 1e-6,
            "{a} {b}"
        );
        assert!(p.outages.iter().all(|o| o.kind == OutageKind::Simulated));
        assert!(p
            .outages
            .iter()
            .all(|o| o.start_fc_s >= a && o.start_fc_s + o.duration_s <= b));
        let n = |d: f64| p.outages.iter().filter(|o| o.duration_s == d).count();
        // span 140 s: starts at 84, 112, 140, 168
        assert_eq!((n(30.0), n(60.0), n(120.0)), (4, 3, 1));
    }

    #[test]
    fn flight_with_a_real_outage_gets_only_that_one() {
        let (g, h) = flight(Some((100.0, 140.0)));
        let p = plan_flight(&OutageRule::default(), &clock8(), &g, &h);
        assert_eq!(p.outages.len(), 1);
        let o = p.outages[0];
        assert_eq!(o.kind, OutageKind::Real);
        // reports every 0.8 s of FC: the first lost at 100.0, the last lost at 139.2
        assert!((o.start_fc_s - 100.0).abs() < 0.01, "{o:?}");
        assert!((o.duration_s - 39.2).abs() < 0.01, "{o:?}");
        // a blip shorter than min_real_s is not an outage, and no simulated ones either
        let (g, h) = flight(Some((100.0, 101.0)));
        let p = plan_flight(&OutageRule::default(), &clock8(), &g, &h);
        assert!(p.outages.is_empty(), "{:?}", p.outages);
        // never airborne: nothing
        let (g, _) = flight(None);
        let flat: Vec<(u64, f64)> = g.iter().map(|x| (x.0, 0.5)).collect();
        let p = plan_flight(&OutageRule::default(), &clock8(), &g, &flat);
        assert!(p.usable_fc_s.is_none() && p.outages.is_empty());
    }

    #[test]
    fn baselines_and_distributions() {
        // truth went 30 m north; the last velocity said 1 m/s east for 40 s
        let (hp, hv) = hold_baselines([30.0, 0.0], [0.0, 1.0], 40.0);
        assert!((hp - 30.0).abs() < 1e-9 && (hv - 50.0).abs() < 1e-9);
        let d = Dist::of(&[5.0, 1.0, 3.0, 2.0, 4.0, 6.0, 7.0, 8.0, 9.0, 10.0]).unwrap();
        assert_eq!((d.median, d.p90, d.worst), (5.5, 9.0, 10.0));
        assert!(Dist::of(&[]).is_none());
        let r = |set: &str, kind, d, fin: Option<f64>, ekf| OutageResult {
            set: set.into(),
            flight: "f".into(),
            kind,
            start_fc_s: 0.0,
            duration_s: d,
            log_s: (0.0, 1.0),
            final_m: fin,
            ekf_m: ekf,
            hold_position_m: 10.0,
            hold_velocity_m: 20.0,
            truth_path_m: 50.0,
            z_final: fin.map(|f| [f / 5.0, -0.5]),
            sigma_final_m: fin.map(|_| 5.0),
            cover: SigmaCover::of(&[[0.5, -1.5], [2.5, 0.0]]),
        };
        let rows = summarise(&[
            r("val", OutageKind::Simulated, 60.0, Some(4.0), None),
            r("val", OutageKind::Simulated, 30.0, Some(2.0), None),
            r("test", OutageKind::Real, 40.0, Some(5.0), Some(50.0)),
            r("val", OutageKind::Simulated, 30.0, None, None),
        ]);
        let names: Vec<(&str, &str)> = rows
            .iter()
            .map(|r| (r.set.as_str(), r.class.as_str()))
            .collect();
        assert_eq!(
            names,
            [
                ("test", "real"),
                ("val", "simulated 30 s"),
                ("val", "simulated 60 s")
            ]
        );
        assert!((rows[0].ratio_ekf.unwrap().median - 0.1).abs() < 1e-12);
        assert!((rows[0].ratio_hold_position.unwrap().worst - 0.5).abs() < 1e-12);
        // a missing estimate counts as the worst
        assert_eq!(rows[1].missing, 1);
        assert!(rows[1].final_m.unwrap().worst.is_infinite());
        let md = summary_markdown(&rows);
        assert!(
            md.contains("| test | real | 1 | 5.0 / 5.0 / 5.0 | 0.10 / 0.10 / 0.10 |"),
            "{md}"
        );
        assert!(md.contains("2 (1 without an estimate)"), "{md}");
        // σ coverage: the real outage ended at z = (1.0, −0.5), both within 1σ; over the
        // outage 2 of 4 axis errors within 1σ, 3 of 4 within 2σ
        assert_eq!(
            rows[0].cover_final,
            SigmaCover {
                n: 2,
                within_1: 2,
                within_2: 2
            }
        );
        assert_eq!(rows[0].cover_all.shares(), Some((0.5, 0.75)));
        assert_eq!(rows[0].sigma_scale_68, Some(1.0));
        // val 30 s: one outage scored (z 0.4, −0.5), one without an estimate (not counted)
        assert_eq!(rows[1].cover_final.n, 2);
        let cm = coverage_markdown(&rows);
        assert!(
            cm.contains(
                "| test | real | 1 | 5.0 / 5.0 / 5.0 | 100 % / 100 % | 50 % / 75 % | 1.00 |"
            ),
            "{cm}"
        );
    }

    #[test]
    fn sigma_cover_counts_both_axes() {
        let c = SigmaCover::of(&[[0.0, 1.0], [-1.01, 2.0], [3.0, -2.01]]);
        assert_eq!((c.n, c.within_1, c.within_2), (6, 2, 4));
        assert!(SigmaCover::default().shares().is_none());
        assert_eq!(quantile_abs(&[-3.0, 1.0, 2.0], 0.683), Some(3.0));
        assert_eq!(quantile_abs(&[-3.0, 1.0, 2.0, 0.5], 0.5), Some(1.0));
    }
}
