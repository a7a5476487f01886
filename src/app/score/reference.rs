//! What a log says happened, independent of our estimate: truth (SIM_STATE, else GPS), the
//! autopilot's position and velocity, GNSS states and clock; and the log's own first outage.

use super::{PosSample, TruthSample};
use crate::engine::geo::ne_from_lat_lon;

/// Which truth a log offers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TruthSource {
    /// SITL SIM_STATE.
    SimState,
    /// GPS fixes (real flights): only meaningful where GNSS really worked.
    Gps,
}

/// What a log says happened, independent of our estimate.
#[derive(Debug, Clone, Default)]
pub struct Reference {
    /// Truth (SIM_STATE), or 3D GPS fixes when there is no SIM_STATE.
    pub truth: Vec<TruthSample>,
    /// Where the truth came from.
    pub truth_source: Option<TruthSource>,
    /// The autopilot's position: GLOBAL_POSITION_INT as local NED metres (ArduPilot stops
    /// sending LOCAL_POSITION_NED while its EKF has no valid position; GLOBAL_POSITION_INT
    /// keeps coming), else LOCAL_POSITION_NED.
    pub ekf: Vec<PosSample>,
    /// GPS reports: (time, fix is 3D or better).
    pub gnss: Vec<(u64, bool)>,
    /// The autopilot's clock: (record time, ATTITUDE `time_boot_ms` in µs).
    pub fc_clock: Vec<(u64, u64)>,
    /// The EKF's velocity (LOCAL_POSITION_NED), m/s NED.
    pub ekf_velocity: Vec<(u64, [f64; 3])>,
    /// The first record's time (replay's and the engine's time origin).
    pub first_t_us: Option<u64>,
    /// The last record's time.
    pub last_t_us: Option<u64>,
}

/// Truth, EKF positions and GNSS states of a tlog read once (record time is engine time),
/// frames classified by the feeder's [`crate::feed::classify`] with the replay's addressing.
pub fn collect_reference(
    log: &crate::io::tlog::DecodedTlog,
    ids: &crate::mav::decode::Addressing,
) -> Reference {
    use crate::engine::types::Input;
    use crate::feed::{classify, Classified};
    use crate::io::tlog::TlogEvent;
    let vehicle_system_id = ids.vehicle_system_id;
    let mut r = Reference::default();
    let mut gps_truth = Vec::new();
    let mut global: Vec<PosSample> = Vec::new();
    let mut global_origin: Option<(f64, f64)> = None;
    let mut last_t = 0u64;
    for ev in &log.events {
        let TlogEvent::Record(rec) = ev else {
            continue;
        };
        let t = rec.t_us.max(last_t); // the engine clamps time the same way
        last_t = t;
        r.first_t_us.get_or_insert(t);
        r.last_t_us = Some(t);
        let Some(Classified { msg, input }) = classify(ids, &rec.frame) else {
            continue;
        };
        if let mavlink::dialects::ardupilotmega::MavMessage::GLOBAL_POSITION_INT(g) = &msg {
            if rec.frame.system_id == vehicle_system_id && (g.lat != 0 || g.lon != 0) {
                let (lat, lon) = (g.lat as f64 * 1e-7, g.lon as f64 * 1e-7);
                let (lat0, lon0) = *global_origin.get_or_insert((lat, lon));
                let [n, e] = ne_from_lat_lon(lat0, lon0, lat, lon);
                global.push((t, [n, e, -(g.relative_alt as f64) * 1e-3]));
            }
            continue;
        }
        match input {
            Ok(Input::SimTruth(s)) => r.truth.push((t, s.lat_deg, s.lon_deg, s.alt_m)),
            Ok(Input::LocalPosition(p)) => {
                r.ekf.push((t, p.pos_ned_m));
                r.ekf_velocity.push((t, p.vel_ned_mps));
            }
            Ok(Input::Attitude(a)) if rec.frame.system_id == vehicle_system_id => {
                r.fc_clock.push((t, a.boot_t_us))
            }
            Ok(Input::Gnss(g)) => {
                r.gnss.push((t, g.fix.is_3d()));
                if g.fix.is_3d() {
                    gps_truth.push((t, g.lat_deg, g.lon_deg, g.alt_msl_m));
                }
            }
            _ => {}
        }
    }
    if !global.is_empty() {
        r.ekf = global;
    }
    if !r.truth.is_empty() {
        r.truth_source = Some(TruthSource::SimState);
    } else if !gps_truth.is_empty() {
        r.truth = gps_truth;
        r.truth_source = Some(TruthSource::Gps);
    }
    r
}

/// The first real GNSS outage in a log: from the first non-3D report after a 3D fix to the
/// last non-3D report before the fix returns (or the log's end) — the autopilot's EKF jumps
/// back to GNSS at the return, so the outage's end is scored just before it. Outages
/// shorter than `min_us` are skipped.
pub fn detect_outage(gnss: &[(u64, bool)], min_us: u64) -> Option<(u64, u64)> {
    let mut had_fix = false;
    let mut span: Option<(u64, u64)> = None;
    for &(t, ok) in gnss {
        match (ok, span) {
            (true, Some((s, e))) => {
                if e - s >= min_us {
                    return Some((s, e));
                }
                span = None;
            }
            (true, None) => had_fix = true,
            (false, Some((s, _))) => span = Some((s, t)),
            (false, None) if had_fix => span = Some((t, t)),
            _ => {}
        }
    }
    span.filter(|(s, e)| e - s >= min_us)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn outage_is_found_after_a_fix_and_short_blips_are_skipped() {
        let mut g = vec![(0, false), (1, true)];
        g.push((2_000_000, false));
        g.push((3_000_000, true)); // 1 s blip
        g.push((10_000_000, false));
        g.push((49_900_000, false));
        g.push((50_000_000, true));
        assert_eq!(detect_outage(&g, 5_000_000), Some((10_000_000, 49_900_000)));
        assert_eq!(
            detect_outage(&[(0, false), (9_000_000, false)], 1),
            None,
            "never had a fix"
        );
        assert_eq!(
            detect_outage(
                &[(0, true), (1_000_000, false), (9_000_000, false)],
                5_000_000
            ),
            Some((1_000_000, 9_000_000)),
            "runs to the end of the log"
        );
    }
}
