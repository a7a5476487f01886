//! Scored outages and their statistics per (set, class): median, p90 and worst of the final
//! error and of its ratio to each baseline; σ coverage.

use super::tables::fmt_duration;
use super::OutageKind;
use serde::Serialize;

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
pub(super) fn quantile_abs(v: &[f64], q: f64) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    let mut a: Vec<f64> = v.iter().map(|x| x.abs()).collect();
    a.sort_by(|x, y| x.total_cmp(y));
    let rank = ((q * a.len() as f64).ceil() as usize).clamp(1, a.len());
    Some(a[rank - 1])
}
