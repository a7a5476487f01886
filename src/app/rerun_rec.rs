//! `replay --rerun FILE.rrd` (feature `rerun`): the replay as a Rerun recording — truth, the EKF, the VPE with its 1σ ellipsoid, the trajectory plan, GNSS state and every engine event on one scrubbable timeline.
//!
//! Timelines: `log_time` (seconds of record time from the first record) and, when the log has
//! the autopilot's clock (ATTITUDE `time_boot_ms`), `fc_time` (its seconds from the same
//! record): a SITL log recorded at a speed-up scrubs in flight time. Positions are NED metres
//! in the EKF's frame (`world`, view coordinates FRD); the truth (SIM_STATE, else GPS fixes) is
//! placed in that frame by its offset at the EKF's first sample, so truth and EKF coincide
//! there and their drift apart is what the view shows. Open with `rerun FILE.rrd`.

use crate::app::score::{truth_ne, PosSample, Reference};
use crate::engine::types::Output;
use crate::eval::outages::FcClock;
use std::path::Path;

/// What went into a recording.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RrdCounts {
    /// Truth samples.
    pub truth: usize,
    /// EKF positions.
    pub ekf: usize,
    /// VPEs (with their σ).
    pub vpe: usize,
    /// Trajectory setpoints.
    pub setpoints: usize,
    /// GNSS reports.
    pub gnss: usize,
    /// Engine events and status texts.
    pub events: usize,
}

/// Recording failed (the file, or the SDK).
#[derive(Debug, thiserror::Error)]
#[error("{path}: {message}")]
pub struct RrdError {
    /// The .rrd file.
    pub path: String,
    /// What failed.
    pub message: String,
}

struct Timelines<'a> {
    rec: &'a rerun::RecordingStream,
    first_t_us: u64,
    clock: Option<FcClock>,
}

impl Timelines<'_> {
    fn at(&self, t_us: u64) {
        let log_s = t_us.saturating_sub(self.first_t_us) as f64 * 1e-6;
        self.rec.set_duration_secs("log_time", log_s);
        if let Some(c) = &self.clock {
            self.rec
                .set_duration_secs("fc_time", c.fc_s(t_us) - c.fc_s(self.first_t_us));
        }
    }
}

fn f32x3(p: [f64; 3]) -> [f32; 3] {
    p.map(|v| v as f32)
}

/// The truth in the EKF's NED frame (see the module doc).
fn truth_in_ekf_frame(r: &Reference) -> Vec<PosSample> {
    let (Some(t0), Some(&(te, e0))) = (r.truth.first(), r.ekf.first()) else {
        return Vec::new();
    };
    // the truth sample nearest the EKF's first one anchors the frames
    let anchor = r
        .truth
        .iter()
        .min_by_key(|s| s.0.abs_diff(te))
        .unwrap_or(t0);
    let a_ne = truth_ne(t0, anchor);
    r.truth
        .iter()
        .map(|s| {
            let ne = truth_ne(t0, s);
            (
                s.0,
                [
                    ne[0] - a_ne[0] + e0[0],
                    ne[1] - a_ne[1] + e0[1],
                    -(s.3 - anchor.3) + e0[2],
                ],
            )
        })
        .collect()
}

/// Write the recording of one replay: `outputs` are the engine's (time, output) as replay
/// produced them, `reference` what the log itself says (truth, EKF, GNSS, FC clock).
pub fn write_rrd(
    path: &Path,
    outputs: &[(u64, Output)],
    reference: &Reference,
    first_t_us: u64,
) -> Result<RrdCounts, RrdError> {
    let err = |e: &dyn std::fmt::Display| RrdError {
        path: path.display().to_string(),
        message: e.to_string(),
    };
    let rec = rerun::RecordingStreamBuilder::new("quadposnet_replay")
        .save(path)
        .map_err(|e| err(&e))?;
    let tl = Timelines {
        rec: &rec,
        first_t_us,
        clock: FcClock::new(&reference.fc_clock),
    };
    let mut n = RrdCounts::default();
    rec.log_static("world", &rerun::ViewCoordinates::FRD())
        .map_err(|e| err(&e))?;
    let truth = truth_in_ekf_frame(reference);
    let tracks = [
        ("world/truth/track", &truth, [0, 0, 0]),
        ("world/ekf/track", &reference.ekf, [31, 119, 180]),
    ];
    for (entity, samples, rgb) in tracks {
        if samples.is_empty() {
            continue;
        }
        let strip: Vec<[f32; 3]> = samples.iter().map(|s| f32x3(s.1)).collect();
        rec.log_static(
            entity,
            &rerun::LineStrips3D::new([strip])
                .with_colors([rerun::Color::from_rgb(rgb[0], rgb[1], rgb[2])]),
        )
        .map_err(|e| err(&e))?;
    }
    for &(t, p) in &truth {
        tl.at(t);
        rec.log("world/truth", &rerun::Points3D::new([f32x3(p)]))
            .map_err(|e| err(&e))?;
        n.truth += 1;
    }
    for &(t, p) in &reference.ekf {
        tl.at(t);
        rec.log("world/ekf", &rerun::Points3D::new([f32x3(p)]))
            .map_err(|e| err(&e))?;
        n.ekf += 1;
    }
    for &(t, ok) in &reference.gnss {
        tl.at(t);
        rec.log(
            "gnss/fix_3d",
            &rerun::Scalars::single(f64::from(u8::from(ok))),
        )
        .map_err(|e| err(&e))?;
        n.gnss += 1;
    }
    let mut vpe_track: Vec<[f32; 3]> = Vec::new();
    for (t, o) in outputs {
        tl.at(*t);
        match o {
            Output::Vision(v) => {
                // 1σ from the covariance's diagonal (upper triangle, row-major: 0, 6, 11)
                let sigma =
                    [v.covariance[0], v.covariance[6], v.covariance[11]].map(|c| c.max(0.0).sqrt());
                rec.log(
                    "world/vpe",
                    &rerun::Ellipsoids3D::from_centers_and_half_sizes([v.pos_ned_m], [sigma])
                        .with_colors([rerun::Color::from_rgb(214, 39, 40)]),
                )
                .map_err(|e| err(&e))?;
                let sigma_h_m = f64::from(sigma[0]).hypot(f64::from(sigma[1]));
                rec.log("vpe/sigma_h_m", &rerun::Scalars::single(sigma_h_m))
                    .map_err(|e| err(&e))?;
                vpe_track.push(v.pos_ned_m);
                n.vpe += 1;
            }
            Output::Setpoint(sp) => {
                rec.log(
                    "world/plan",
                    &rerun::Points3D::new([sp.pos_ned_m])
                        .with_colors([rerun::Color::from_rgb(44, 160, 44)]),
                )
                .map_err(|e| err(&e))?;
                n.setpoints += 1;
            }
            Output::Event(e) => {
                let text = serde_json::to_string(e).unwrap_or_else(|x| x.to_string());
                rec.log("events", &rerun::TextLog::new(text))
                    .map_err(|x| err(&x))?;
                n.events += 1;
            }
            Output::StatusText { text, .. } => {
                rec.log(
                    "events",
                    &rerun::TextLog::new(format!("STATUSTEXT {text}"))
                        .with_level(rerun::TextLogLevel::INFO),
                )
                .map_err(|e| err(&e))?;
                n.events += 1;
            }
            _ => {}
        }
    }
    if !vpe_track.is_empty() {
        rec.log_static(
            "world/vpe/track",
            &rerun::LineStrips3D::new([vpe_track])
                .with_colors([rerun::Color::from_rgb(214, 39, 40)]),
        )
        .map_err(|e| err(&e))?;
    }
    rec.flush_blocking().map_err(|e| err(&e))?;
    Ok(n)
}
