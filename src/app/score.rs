//! Scores a dead-reckoning run against truth: our VPE and the autopilot's EKF, side by side.
//!
//! Both estimates and the truth are compared as displacements from the start of the scored
//! interval (the anchor), so a constant offset between the EKF frame and the truth's frame
//! does not count: error(t) = |(est(t) − est(t0)) − (truth(t) − truth(t0))|, horizontal.
//! Truth is SIM_STATE in SITL logs (else GPS fixes), turned into local north/east metres.

use crate::app::replay::SPEEDUP_REPORTED;
use crate::report::svg::{Plot, Series};
use std::fmt::Write as _;

/// A truth sample: engine time, latitude and longitude (deg), altitude (m).
pub type TruthSample = (u64, f64, f64, f64);
/// An estimate sample: engine time, NED position (m).
pub type PosSample = (u64, [f64; 3]);

/// The errors over one interval.
#[derive(Debug, Clone, PartialEq)]
pub struct Score {
    /// Interval start (engine µs).
    pub from_us: u64,
    /// Interval end (engine µs).
    pub until_us: u64,
    /// (seconds since start, our horizontal error m, EKF horizontal error m); None where
    /// that estimate was missing.
    pub samples: Vec<(f64, Option<f64>, Option<f64>)>,
    /// Our error at the end, m.
    pub final_m: f64,
    /// Our RMS error over the interval, m.
    pub rmse_m: f64,
    /// Our largest error, m.
    pub max_m: f64,
    /// The EKF's error at the end, m.
    pub ekf_final_m: Option<f64>,
    /// The EKF's RMS error, m.
    pub ekf_rmse_m: Option<f64>,
    /// The EKF's largest error, m.
    pub ekf_max_m: Option<f64>,
    /// Distance the truth travelled in the interval, m.
    pub truth_path_m: f64,
    /// Share of truth samples for which we had an estimate.
    pub coverage: f64,
    /// Truth and estimate tracks relative to the start (north, east), for plots.
    pub tracks: Tracks,
    /// The interval in the autopilot's (FC) time, s, once [`Score::in_fc_time`] mapped it
    /// (a SITL log recorded at a speed-up: record time runs faster than flight time).
    pub fc_duration_s: Option<f64>,
}

/// Relative tracks (north, east) in metres.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Tracks {
    /// Truth.
    pub truth: Vec<(f64, f64)>,
    /// Ours.
    pub ours: Vec<(f64, f64)>,
    /// The EKF's.
    pub ekf: Vec<(f64, f64)>,
}

use crate::engine::geo::ne_from_lat_lon;

fn interp_pos(s: &[PosSample], t: u64) -> Option<[f64; 3]> {
    let i = s.partition_point(|x| x.0 <= t);
    if i == 0 {
        return None; // before the first sample
    }
    if i == s.len() {
        // after the last sample: only if it is recent
        let last = s[i - 1];
        return (t - last.0 < 200_000).then_some(last.1);
    }
    let (a, b) = (s[i - 1], s[i]);
    if b.0 - a.0 > MAX_INTERP_GAP_US {
        return None; // no estimate across a gap: the sample counts as missing
    }
    let w = (t - a.0) as f64 / (b.0 - a.0).max(1) as f64;
    Some([0, 1, 2].map(|k| a.1[k] + (b.1[k] - a.1[k]) * w))
}

/// Estimates further apart than this are not interpolated between, µs.
const MAX_INTERP_GAP_US: u64 = 1_000_000;

/// North/east metres of `s` from `origin` (local flat earth).
pub fn truth_ne(origin: &TruthSample, s: &TruthSample) -> [f64; 2] {
    ne_from_lat_lon(origin.1, origin.2, s.1, s.2)
}

/// Score `ours` (VPE) and `ekf` (LOCAL_POSITION_NED) against `truth` over `[from_us, until_us]`.
/// Samples are taken at the truth's times. Returns None when the interval holds no truth or
/// no estimate at its start.
pub fn score(
    truth: &[TruthSample],
    ours: &[PosSample],
    ekf: &[PosSample],
    from_us: u64,
    until_us: u64,
) -> Option<Score> {
    let tr: Vec<&TruthSample> = truth
        .iter()
        .filter(|s| s.0 >= from_us && s.0 <= until_us)
        .collect();
    let t0 = tr.first()?;
    let o0 = interp_pos(ours, t0.0)?;
    let e0 = interp_pos(ekf, t0.0);
    let mut samples: Vec<(f64, Option<f64>, Option<f64>)> = Vec::new();
    let mut tracks = Tracks::default();
    let mut path = 0.0;
    let mut prev: Option<[f64; 2]> = None;
    for s in &tr {
        let d_truth = truth_ne(t0, s);
        if let Some(p) = prev {
            path += (d_truth[0] - p[0]).hypot(d_truth[1] - p[1]);
        }
        prev = Some(d_truth);
        tracks.truth.push((d_truth[1], d_truth[0]));
        let ours_err = interp_pos(ours, s.0).map(|o| {
            let d = [o[0] - o0[0], o[1] - o0[1]];
            tracks.ours.push((d[1], d[0]));
            (d[0] - d_truth[0]).hypot(d[1] - d_truth[1])
        });
        let ekf_err = match (e0, interp_pos(ekf, s.0)) {
            (Some(e0), Some(e)) => {
                let d = [e[0] - e0[0], e[1] - e0[1]];
                tracks.ekf.push((d[1], d[0]));
                Some((d[0] - d_truth[0]).hypot(d[1] - d_truth[1]))
            }
            _ => None,
        };
        samples.push(((s.0 - t0.0) as f64 * 1e-6, ours_err, ekf_err));
    }
    let ours_v: Vec<f64> = samples.iter().filter_map(|s| s.1).collect();
    let ekf_v: Vec<f64> = samples.iter().filter_map(|s| s.2).collect();
    let rms = |v: &[f64]| {
        (!v.is_empty()).then(|| (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt())
    };
    Some(Score {
        from_us: t0.0,
        until_us: tr.last().map(|s| s.0).unwrap_or(t0.0),
        final_m: *ours_v.last()?,
        rmse_m: rms(&ours_v).unwrap_or(0.0),
        max_m: ours_v.iter().copied().fold(0.0, f64::max),
        ekf_final_m: ekf_v.last().copied(),
        ekf_rmse_m: rms(&ekf_v),
        ekf_max_m: ekf_v.iter().copied().reduce(f64::max),
        truth_path_m: path,
        coverage: ours_v.len() as f64 / samples.len().max(1) as f64,
        samples,
        tracks,
        fc_duration_s: None,
    })
}

/// Our per-axis (north, east) errors over `[from_us, until_us]`, each divided by the per-axis
/// 1σ the estimate carried (the VPE covariance's horizontal diagonal): one pair per truth
/// sample with an estimate, in time order. Errors are displacements from the interval's start,
/// as in [`score`]. The σ of a sample is the last one sent at or before it. If the covariance
/// tells the truth, each value is a standard normal draw: 68.3 % within ±1, 95.4 % within ±2.
pub fn normalised_errors(
    truth: &[TruthSample],
    ours: &[PosSample],
    sigma_m: &[(u64, f64)],
    from_us: u64,
    until_us: u64,
) -> Vec<[f64; 2]> {
    let tr: Vec<&TruthSample> = truth
        .iter()
        .filter(|s| s.0 >= from_us && s.0 <= until_us)
        .collect();
    let Some(t0) = tr.first() else {
        return Vec::new();
    };
    let Some(o0) = interp_pos(ours, t0.0) else {
        return Vec::new();
    };
    let mut out = Vec::with_capacity(tr.len());
    for s in &tr {
        let (Some(o), Some(sig)) = (interp_pos(ours, s.0), sigma_at(sigma_m, s.0)) else {
            continue;
        };
        if !(sig > 0.0 && sig.is_finite()) {
            continue;
        }
        let d_truth = truth_ne(t0, s);
        out.push([
            (o[0] - o0[0] - d_truth[0]) / sig,
            (o[1] - o0[1] - d_truth[1]) / sig,
        ]);
    }
    out
}

/// The last σ sent at or before `t`.
fn sigma_at(s: &[(u64, f64)], t: u64) -> Option<f64> {
    let i = s.partition_point(|x| x.0 <= t);
    (i > 0).then(|| s[i - 1].1)
}

impl Score {
    /// The interval's length in record (log) time, s.
    pub fn record_duration_s(&self) -> f64 {
        (self.until_us - self.from_us) as f64 * 1e-6
    }

    /// Sample times (`samples`, the CSV's `t_s`, the error plot's axis) and the scored
    /// duration in the autopilot's time, by `clock` (ATTITUDE `time_boot_ms` against record
    /// time).
    pub fn in_fc_time(&mut self, clock: &crate::eval::outages::FcClock) {
        let fc0 = clock.fc_s(self.from_us);
        for s in &mut self.samples {
            let t_us = self.from_us + (s.0 * 1e6).round() as u64;
            s.0 = clock.fc_s(t_us) - fc0;
        }
        self.fc_duration_s = Some(clock.fc_s(self.until_us) - fc0);
    }

    /// A Markdown table, ours next to the EKF.
    pub fn table(&self, label: &str) -> String {
        let f = |v: Option<f64>| v.map(|x| format!("{x:.1}")).unwrap_or_else(|| "–".into());
        let mut s = String::new();
        let rec_s = self.record_duration_s();
        let duration = match self.fc_duration_s {
            Some(fc_s) if rec_s > 0.0 && (fc_s / rec_s - 1.0).abs() > SPEEDUP_REPORTED => format!(
                "{fc_s:.1} s of FC time ({rec_s:.1} s of log time, recorded at ×{:.2})",
                fc_s / rec_s
            ),
            Some(fc_s) => format!("{fc_s:.1} s"),
            None => format!("{rec_s:.1} s"),
        };
        let _ = writeln!(
            s,
            "scored {duration} ({:.0} m travelled), horizontal error vs truth:",
            self.truth_path_m
        );
        let _ = writeln!(s, "| estimate | final [m] | RMSE [m] | max [m] |");
        let _ = writeln!(s, "|---|---|---|---|");
        let cov = if self.coverage < 0.999 {
            format!(" (estimate for {:.0} % of the time)", self.coverage * 100.0)
        } else {
            String::new()
        };
        let _ = writeln!(
            s,
            "| {label}{cov} | {:.1} | {:.1} | {:.1} |",
            self.final_m, self.rmse_m, self.max_m
        );
        let _ = writeln!(
            s,
            "| autopilot EKF (from the log) | {} | {} | {} |",
            f(self.ekf_final_m),
            f(self.ekf_rmse_m),
            f(self.ekf_max_m)
        );
        s
    }

    /// CSV of the error over time (`t_s`: seconds since the start, FC time once
    /// [`Score::in_fc_time`] mapped it), to the millimetre.
    pub fn csv(&self) -> std::io::Result<String> {
        #[derive(serde::Serialize)]
        struct Row {
            #[serde(serialize_with = "crate::report::csv::dp3")]
            t_s: f64,
            #[serde(serialize_with = "crate::report::csv::opt_dp3")]
            ours_err_m: Option<f64>,
            #[serde(serialize_with = "crate::report::csv::opt_dp3")]
            ekf_err_m: Option<f64>,
        }
        let rows = self
            .samples
            .iter()
            .map(|&(t_s, ours_err_m, ekf_err_m)| Row {
                t_s,
                ours_err_m,
                ekf_err_m,
            });
        crate::report::csv::to_string(&["t_s", "ours_err_m", "ekf_err_m"], rows)
    }

    /// Two SVG plots: error over time, and the tracks from above.
    pub fn plots(&self, label: &str) -> (String, String) {
        let err = Plot {
            title: "horizontal error vs truth during the denied interval".into(),
            x_label: if self.fc_duration_s.is_some() {
                "time since GNSS loss [s, autopilot clock]".into()
            } else {
                "time since GNSS loss [s]".into()
            },
            y_label: "error [m]".into(),
            series: vec![
                Series::new(
                    label,
                    "#d62728",
                    self.samples
                        .iter()
                        .map(|s| (s.0, s.1.unwrap_or(f64::NAN)))
                        .collect(),
                ),
                Series::new(
                    "autopilot EKF",
                    "#1f77b4",
                    self.samples
                        .iter()
                        .filter_map(|s| s.2.map(|e| (s.0, e)))
                        .collect(),
                )
                .dashed(),
            ],
            equal_aspect: false,
        };
        let map = Plot {
            title: "tracks from the GNSS loss (top view)".into(),
            x_label: "east [m]".into(),
            y_label: "north [m]".into(),
            series: vec![
                Series::new("truth", "black", self.tracks.truth.clone()),
                Series::new(label, "#d62728", self.tracks.ours.clone()),
                Series::new("autopilot EKF", "#1f77b4", self.tracks.ekf.clone()).dashed(),
            ],
            equal_aspect: true,
        };
        (err.to_svg(), map.to_svg())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn displacement_errors_ignore_frame_offsets() {
        // truth flies north 1 m/s for 10 s; ours is perfect but 100 m off in frame,
        // the EKF stops after 5 s
        let lat0 = -35.0;
        let deg_per_m = (1.0 / crate::engine::geo::EARTH_RADIUS_M).to_degrees();
        let truth: Vec<TruthSample> = (0..=100)
            .map(|k| (k * 100_000, lat0 + k as f64 * 0.1 * deg_per_m, 149.0, 600.0))
            .collect();
        let ours: Vec<PosSample> = (0..=100)
            .map(|k| (k * 100_000, [100.0 + k as f64 * 0.1, 7.0, -20.0]))
            .collect();
        let ekf: Vec<PosSample> = (0..=100)
            .map(|k| (k * 100_000, [(k as f64 * 0.1).min(5.0), 0.0, -20.0]))
            .collect();
        let s = score(&truth, &ours, &ekf, 0, 10_000_000).unwrap();
        assert!(s.final_m < 1e-6, "{}", s.final_m);
        assert!((s.ekf_final_m.unwrap() - 5.0).abs() < 1e-6);
        assert!((s.truth_path_m - 10.0).abs() < 1e-3);
        assert!(s
            .table("QuadPosNet")
            .contains("| autopilot EKF (from the log) | 5.0 |"));
        assert_eq!(s.csv().unwrap().lines().count(), 102);
        let (a, b) = s.plots("QuadPosNet");
        assert!(a.contains("<polyline") && b.contains("<polyline"));
    }

    #[test]
    fn no_truth_no_score() {
        assert!(score(&[], &[(0, [0.0; 3])], &[], 0, 10).is_none());
    }
}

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

/// Read truth, EKF positions and GNSS states from a tlog (record time is engine time),
/// frames classified by the feeder's [`crate::feed::classify`] with the replay's addressing.
pub fn collect_reference(
    path: &std::path::Path,
    ids: &crate::mav::decode::Addressing,
) -> Result<Reference, crate::io::tlog::TlogError> {
    use crate::engine::types::Input;
    use crate::feed::{classify, Classified};
    use crate::io::tlog::{TlogEvent, TlogReader};
    let vehicle_system_id = ids.vehicle_system_id;
    let mut r = Reference::default();
    let mut gps_truth = Vec::new();
    let mut global: Vec<PosSample> = Vec::new();
    let mut global_origin: Option<(f64, f64)> = None;
    let mut last_t = 0u64;
    for ev in TlogReader::open(path)? {
        let TlogEvent::Record(rec) = ev? else {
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
    Ok(r)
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

/// The replay subcommand with scoring: run the engine over the log (with GNSS denied when
/// asked), then score its VPE and the autopilot's EKF against the log's truth.
pub fn replay_scored(
    args: &crate::app::replay_run::ReplayRequest,
    cfg: &crate::config::Config,
    regressor: Option<Box<dyn crate::engine::regressor::Regressor>>,
    out: &mut dyn std::io::Write,
) -> Result<Option<Score>, crate::app::Error> {
    use crate::app::replay_run::DenyTime;
    use crate::app::Error;
    use crate::engine::types::Output;
    let mut cfg = cfg.clone();
    // the replay's own addressing (the vehicle as given or as the replay will find it)
    let addressing = |cfg: &crate::config::Config, vehicle_system_id: u8| {
        let opts = args.options(cfg);
        crate::mav::decode::Addressing {
            vehicle_system_id,
            vehicle_component_id: opts.vehicle_component_id,
            our_system_id: opts.our_system_id,
            our_component_id: opts.our_component_id,
        }
    };
    // the reference read before the replay (`--deny-time fc` needs the log's clock first)
    let mut early: Option<(u8, Reference)> = None;
    // the denial in record seconds from the first record (what the engine and score take)
    let mut deny_log_s: Option<(f64, Option<f64>)> = None;
    if let Some(from) = args.deny_gnss_from {
        let (from_s, until_s) = match args.deny_time {
            DenyTime::Log => {
                crate::app::replay::check_denial_inside(&args.file, from, args.until)?;
                (from, args.until)
            }
            DenyTime::Fc => {
                let vehicle = match args.vehicle_sysid {
                    Some(v) => Some(v),
                    None => crate::app::replay::detect_vehicle_system_id(&args.file)
                        .map_err(crate::app::replay::ReplayError::from)?,
                };
                let Some(vehicle) = vehicle else {
                    return Err(Error::Usage(format!(
                        "--deny-time fc: {} has no autopilot HEARTBEAT, so no vehicle whose \
                         clock to use; give --vehicle-sysid or --deny-time log",
                        args.file.display()
                    )));
                };
                let r = collect_reference(&args.file, &addressing(&cfg, vehicle))
                    .map_err(Error::Reference)?;
                let clock = crate::eval::outages::FcClock::new(&r.fc_clock);
                let span = (r.first_t_us.unwrap_or(0), r.last_t_us.unwrap_or(0));
                let d = crate::app::replay::denial_fc_to_log_s(
                    &args.file,
                    clock.as_ref(),
                    span,
                    from,
                    args.until,
                )?;
                early = Some((vehicle, r));
                d
            }
        };
        cfg.gnss.deny_after_s = from_s.max(1e-6);
        cfg.gnss.deny_until_s = until_s.unwrap_or(0.0);
        cfg.validate("command line")?;
        deny_log_s = Some((from_s, until_s));
    }
    let label = if regressor.is_some() {
        "QuadPosNet (ours)"
    } else {
        "ours (no model)"
    };
    if args.rerun.is_some() && !cfg!(feature = "rerun") {
        return Err(Error::Usage(
            "--rerun: this build has no Rerun support; build with `cargo build --release \
             --features rerun`"
                .to_string(),
        ));
    }
    let engine = crate::engine::Engine::new(cfg.engine_config(), regressor);
    let mut vpe: Vec<PosSample> = Vec::new();
    // the outputs a recording shows (only kept when one is asked for)
    let mut shown: Vec<(u64, Output)> = Vec::new();
    let summary = crate::app::replay_run::run(args, &cfg, engine, out, &mut |t, o| {
        if let Output::Vision(v) = o {
            vpe.push((t, v.pos_ned_m.map(|x| x as f64)));
        }
        let kept = matches!(
            o,
            Output::Vision(_) | Output::Setpoint(_) | Output::Event(_) | Output::StatusText { .. }
        );
        if args.rerun.is_some() && kept {
            shown.push((t, o.clone()));
        }
    })?;
    if args.no_score && args.rerun.is_none() {
        return Ok(None);
    }
    let Some(vehicle) = summary.vehicle_system_id else {
        return Ok(None);
    };
    let reference = match early {
        Some((v, r)) if v == vehicle => r,
        _ => collect_reference(&args.file, &addressing(&cfg, vehicle)).map_err(Error::Reference)?,
    };
    #[cfg(feature = "rerun")]
    if let Some(rrd) = &args.rerun {
        let with_truth = match &args.rerun_truth {
            Some(p) => Some(truth_from(
                p,
                &addressing(&cfg, vehicle),
                &reference,
                (summary.first_t_us, summary.last_t_us),
            )?),
            None => None,
        };
        let shown_ref = with_truth.as_ref().unwrap_or(&reference);
        write_recording(rrd, &shown, shown_ref, summary.first_t_us, out)?;
    }
    drop(shown);
    if args.no_score {
        return Ok(None);
    }
    let first = summary.first_t_us;
    let interval = match deny_log_s {
        Some((from, until)) => Some((
            first + (from * 1e6) as u64,
            until
                .map(|u| first + (u * 1e6) as u64)
                .unwrap_or(summary.last_t_us),
        )),
        None => detect_outage(&reference.gnss, 5_000_000),
    };
    // with --json, stdout holds exactly one JSON document: the score text goes to stderr
    let mut stderr = std::io::stderr();
    let out: &mut dyn std::io::Write = if args.json { &mut stderr } else { out };
    let w = Error::write("<stdout>");
    let Some((from_us, until_us)) = interval else {
        writeln!(
            out,
            "score: no GNSS outage in the log; use --deny-gnss-from T to make one"
        )
        .map_err(&w)?;
        return Ok(None);
    };
    if reference.truth_source == Some(TruthSource::Gps) && args.deny_gnss_from.is_none() {
        writeln!(
            out,
            "score: no SIM_STATE truth, and GPS is what was lost: cannot score"
        )
        .map_err(&w)?;
        return Ok(None);
    }
    if vpe.is_empty() {
        writeln!(
            out,
            "score: the engine sent no VPE (no LOCAL_POSITION_NED or ATTITUDE?)"
        )
        .map_err(&w)?;
        return Ok(None);
    }
    let Some(mut s) = score(&reference.truth, &vpe, &reference.ekf, from_us, until_us) else {
        writeln!(out, "score: no truth inside the interval").map_err(&w)?;
        return Ok(None);
    };
    let clock = crate::eval::outages::FcClock::new(&reference.fc_clock);
    let fc_span = match &clock {
        Some(c) => {
            s.in_fc_time(c);
            let fc0 = c.fc_s(first);
            format!(
                " (FC {:.1}..{:.1} s)",
                c.fc_s(from_us) - fc0,
                c.fc_s(until_us) - fc0
            )
        }
        None => String::new(),
    };
    writeln!(
        out,
        "\nscore over {:.1}..{:.1} s of the log{fc_span} (truth: {:?}){}",
        (from_us - first) as f64 * 1e-6,
        (until_us - first) as f64 * 1e-6,
        reference.truth_source.unwrap_or(TruthSource::Gps),
        if args.deny_gnss_from.is_some() {
            ", GNSS denied"
        } else {
            ", the log's own outage"
        }
    )
    .map_err(&w)?;
    let table = s.table(label);
    if label.contains("no model") {
        // without a model the VPE only echoes the EKF: show the baseline alone
        for line in table
            .lines()
            .filter(|l| !l.starts_with(&format!("| {label}")))
        {
            writeln!(out, "{line}").map_err(&w)?;
        }
        writeln!(
            out,
            "(no model loaded, so no estimate of ours to score; pass --model models/<name>.onnx)"
        )
        .map_err(&w)?;
    } else {
        write!(out, "{table}").map_err(&w)?;
    }
    let dir = &args.score_dir;
    std::fs::create_dir_all(dir).map_err(Error::write(dir))?;
    let (err_svg, map_svg) = s.plots(label);
    let csv_path = dir.join("score.csv");
    let csv = s.csv().map_err(Error::write(&csv_path))?;
    for (name, body) in [
        ("score.csv", csv),
        ("error.svg", err_svg),
        ("tracks.svg", map_svg),
    ] {
        let p = dir.join(name);
        std::fs::write(&p, body).map_err(Error::write(&p))?;
    }
    writeln!(
        out,
        "wrote {}/{{score.csv,error.svg,tracks.svg}}",
        dir.display()
    )
    .map_err(&w)?;
    Ok(Some(s))
}

/// `--rerun-truth FILE.tlog`: `reference` with its truth replaced by the SIM_STATE of another
/// tlog of the same flight (recorded on the same clock), cut to the replayed log's record span
/// `first_t_us..=last_t_us`. A file without SIM_STATE is an error, not a silent GPS fallback.
#[cfg(feature = "rerun")]
fn truth_from(
    path: &std::path::Path,
    ids: &crate::mav::decode::Addressing,
    reference: &Reference,
    (first_t_us, last_t_us): (u64, u64),
) -> Result<Reference, crate::app::Error> {
    use crate::app::Error;
    let other = collect_reference(path, ids).map_err(Error::Reference)?;
    if other.truth_source != Some(TruthSource::SimState) {
        return Err(Error::Usage(format!(
            "--rerun-truth {}: no SIM_STATE in it (a SITL ground station's tlog has it)",
            path.display()
        )));
    }
    let truth: Vec<TruthSample> = other
        .truth
        .into_iter()
        .filter(|s| (first_t_us..=last_t_us).contains(&s.0))
        .collect();
    if truth.is_empty() {
        return Err(Error::Usage(format!(
            "--rerun-truth {}: none of its SIM_STATE falls inside the replayed log's time span \
             (not the same flight, or another clock?)",
            path.display()
        )));
    }
    Ok(Reference {
        truth,
        truth_source: Some(TruthSource::SimState),
        ..reference.clone()
    })
}

/// `--rerun FILE.rrd`: the recording, and a line saying what went into it.
#[cfg(feature = "rerun")]
fn write_recording(
    rrd: &std::path::Path,
    shown: &[(u64, crate::engine::types::Output)],
    reference: &Reference,
    first_t_us: u64,
    out: &mut dyn std::io::Write,
) -> Result<(), crate::app::Error> {
    use crate::app::Error;
    let n = crate::app::rerun_rec::write_rrd(rrd, shown, reference, first_t_us)
        .map_err(|e| Error::Usage(format!("--rerun {e}")))?;
    writeln!(
        out,
        "wrote {} (Rerun: {} truth, {} EKF, {} VPE, {} setpoints, {} GNSS, {} events)",
        rrd.display(),
        n.truth,
        n.ekf,
        n.vpe,
        n.setpoints,
        n.gnss,
        n.events
    )
    .map_err(Error::write("<stdout>"))
}

#[cfg(test)]
mod outage_tests {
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
