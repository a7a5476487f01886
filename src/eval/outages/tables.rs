//! The outage evaluation as Markdown tables: the summary per set, the σ coverage, every outage.

use super::{Dist, OutageKind, OutageResult, SetSummary, SigmaCover};
use std::fmt::Write as _;

impl Dist {
    /// "median / p90 / worst", or a dash.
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
pub(super) fn fmt_duration(d: f64) -> String {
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
