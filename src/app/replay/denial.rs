//! `replay --deny-gnss-from FROM [--until UNTIL]`: the denied interval checked against the
//! log, and mapped from FC seconds to record seconds (`--deny-time fc`).

use super::ReplayError;
use crate::eval::outages::FcClock;
use crate::io::tlog::DecodedTlog;
use std::path::Path;

/// `--deny-gnss-from FROM [--until UNTIL]` (seconds after the log's first record) must lie
/// inside the log, else nothing would be denied and nothing scored.
pub fn check_denial_inside(
    log: &DecodedTlog,
    from_s: f64,
    until_s: Option<f64>,
) -> Result<(), ReplayError> {
    let span_s = log.span_s();
    if from_s >= span_s {
        return Err(ReplayError::Option(format!(
            "--deny-gnss-from {from_s} s is past the end of the log: {} spans {span_s:.1} s \
             (record time, from its first record)",
            log.path.display()
        )));
    }
    if let Some(u) = until_s {
        if u <= from_s {
            return Err(ReplayError::Option(format!(
                "--until {u} s is not after --deny-gnss-from {from_s} s"
            )));
        }
    }
    Ok(())
}

/// `--deny-gnss-from FROM [--until UNTIL]` given in FC seconds from the log's first record
/// (`--deny-time fc`), as the record seconds from the first record that the engine's denial
/// and the score take, mapped by the autopilot's clock `clock` (ATTITUDE `time_boot_ms`). The
/// record times `first_t_us`..`last_t_us` span the log. An interval the log's FC span does not
/// hold, or a log without that clock, is an error that names the axis.
pub fn denial_fc_to_log_s(
    path: &Path,
    clock: Option<&FcClock>,
    (first_t_us, last_t_us): (u64, u64),
    from_fc_s: f64,
    until_fc_s: Option<f64>,
) -> Result<(f64, Option<f64>), ReplayError> {
    let Some(c) = clock else {
        return Err(ReplayError::Option(format!(
            "--deny-time fc: {} has no ATTITUDE (time_boot_ms) from the vehicle, so no \
             flight-controller clock; give --deny-gnss-from/--until in record seconds \
             (--deny-time log)",
            path.display()
        )));
    };
    let fc0_s = c.fc_s(first_t_us);
    let span_fc_s = c.fc_s(last_t_us) - fc0_s;
    let span_log_s = last_t_us.saturating_sub(first_t_us) as f64 * 1e-6;
    if from_fc_s >= span_fc_s {
        return Err(ReplayError::Option(format!(
            "--deny-gnss-from {from_fc_s} s (FC time) is past the end of the log: {} spans \
             {span_fc_s:.1} s of FC time ({span_log_s:.1} s of record time), from its first \
             record",
            path.display()
        )));
    }
    if let Some(u) = until_fc_s {
        if u <= from_fc_s {
            return Err(ReplayError::Option(format!(
                "--until {u} s is not after --deny-gnss-from {from_fc_s} s (FC time)"
            )));
        }
    }
    let log_s = |fc_s: f64| c.record_us(fc0_s + fc_s).saturating_sub(first_t_us) as f64 * 1e-6;
    Ok((log_s(from_fc_s), until_fc_s.map(log_s)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_denial_in_fc_seconds_maps_to_record_seconds_by_the_clock() {
        // record time runs at a quarter of FC time (speed-up 4); FC is at 40 s at the first record
        let pairs: Vec<(u64, u64)> = (0..=100u64)
            .map(|i| (1_000_000 + i * 250_000, 40_000_000 + i * 1_000_000))
            .collect();
        let c = FcClock::new(&pairs).unwrap();
        let span = (1_000_000, 26_000_000); // 25 s of record time, 100 s of FC time
        let path = Path::new("a.tlog");
        let (from, until) = denial_fc_to_log_s(path, Some(&c), span, 20.0, Some(60.0)).unwrap();
        assert!((from - 5.0).abs() < 1e-6, "{from}");
        assert!((until.unwrap() - 15.0).abs() < 1e-6, "{until:?}");
        let e = denial_fc_to_log_s(path, Some(&c), span, 100.0, None)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("100 s (FC time) is past the end of the log: a.tlog spans 100.0 s of FC time (25.0 s of record time)"),
            "{e}"
        );
        let e = denial_fc_to_log_s(path, Some(&c), span, 20.0, Some(20.0))
            .unwrap_err()
            .to_string();
        assert!(e.contains("--until 20 s is not after"), "{e}");
        let e = denial_fc_to_log_s(path, None, span, 1.0, None)
            .unwrap_err()
            .to_string();
        assert!(e.contains("no ATTITUDE"), "{e}");
    }
}
