//! `quadposnet evaluate-outages`: the outage evaluation of issue 12 as one command — every
//! flight's real outages and the rule's simulated ones replayed through the engine (the replay
//! feeder, exactly as `replay` runs it), scored with `replay`'s scorer, next to the baselines;
//! the rule, the baselines and the table are [`crate::eval::outages`].

use crate::app::replay::{detect_vehicle_system_id, replay_log, ReplayOptions};
use crate::app::score::{collect_reference, normalised_errors, score, PosSample, TruthSource};
use crate::app::Error;
use crate::config::{Config, UntrustedName};
use crate::eval::outages::{
    coverage_markdown, hold_baselines, outages_markdown, plan_flight, summarise, summary_markdown,
    FcClock, OutageKind, OutageResult, OutageRule, SetSummary,
};
use crate::io::tlog::DecodedTlog;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// What `evaluate-outages` was asked to do.
#[derive(Debug, Clone, PartialEq)]
pub struct OutageEvalRequest {
    /// Tlogs given by name.
    pub files: Vec<PathBuf>,
    /// Their set label.
    pub files_label: String,
    /// The corpus manifest (`data/sitl-corpus/manifest.json`).
    pub manifest: Option<PathBuf>,
    /// Where the manifest's tlogs are.
    pub corpus: Option<PathBuf>,
    /// The manifest's splits to evaluate (each is its own set).
    pub splits: Vec<String>,
    /// The outage rule.
    pub rule: OutageRule,
    /// JSON on stdout instead of the tables.
    pub json: bool,
    /// ONNX model (overrides `[model] path`).
    pub model: Option<PathBuf>,
}

/// One flight, and what the rule made of it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FlightNote {
    /// Set label.
    pub set: String,
    /// Flight name (the tlog's stem).
    pub flight: String,
    /// The tlog.
    pub path: String,
    /// Usable span, FC s.
    pub usable_fc_s: Option<(f64, f64)>,
    /// Outages scored.
    pub outages: usize,
    /// Why it was not scored at all.
    pub skipped: Option<String>,
}

/// The whole evaluation.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OutageReport {
    /// The rule.
    pub rule: OutageRule,
    /// The model file.
    pub model: String,
    /// `[calibration] mode`.
    pub calibration: String,
    /// `[vision] estimator`.
    pub estimator: String,
    /// Every flight.
    pub flights: Vec<FlightNote>,
    /// Every outage.
    pub outages: Vec<OutageResult>,
    /// The distributions.
    pub summary: Vec<SetSummary>,
}

impl OutageReport {
    /// The tables, as Markdown.
    pub fn to_markdown(&self) -> String {
        let mut s = format!(
            "model {}, estimator {}, calibration {}\n\n{}\nσ coverage (per axis; honest: \
             68 % / 95 %):\n\n{}\nper outage:\n\n{}",
            self.model,
            self.estimator,
            self.calibration,
            summary_markdown(&self.summary),
            coverage_markdown(&self.summary),
            outages_markdown(&self.outages)
        );
        for f in self.flights.iter().filter(|f| f.skipped.is_some()) {
            s.push_str(&format!(
                "skipped {} ({}): {}\n",
                f.flight,
                f.set,
                f.skipped.as_deref().unwrap_or("")
            ));
        }
        s
    }
}

/// The manifest's flights of `splits` (status ok), as (set, name, tlog path).
pub fn manifest_flights(
    manifest: &Path,
    corpus: &Path,
    splits: &[String],
) -> Result<Vec<(String, String, PathBuf)>, Error> {
    let text = std::fs::read_to_string(manifest)
        .map_err(|e| Error::Usage(format!("{}: {e}", manifest.display())))?;
    let v: serde_json::Value = serde_json::from_str(&text)
        .map_err(|e| Error::Usage(format!("{}: {e}", manifest.display())))?;
    let flights = v["flights"]
        .as_array()
        .ok_or_else(|| Error::Usage(format!("{}: no `flights` list", manifest.display())))?;
    let mut out = Vec::new();
    for split in splits {
        for f in flights {
            if f["split"].as_str() != Some(split.as_str()) || f["status"].as_str() != Some("ok") {
                continue;
            }
            let (Some(name), Some(tlog)) = (f["name"].as_str(), f["tlog"].as_str()) else {
                continue;
            };
            out.push((split.clone(), name.to_string(), corpus.join(tlog)));
        }
    }
    Ok(out)
}

/// The VPEs of one replay: positions, and the per-axis horizontal 1σ of their covariance.
type VpeTrack = (Vec<PosSample>, Vec<(u64, f64)>);

/// Replay `log` through a fresh engine (GNSS denied over `deny_s` seconds after the log's
/// start when given) and return its VPEs.
fn run_engine(
    log: &DecodedTlog,
    cfg: &Config,
    deny_s: Option<(f64, f64)>,
) -> Result<VpeTrack, Error> {
    let mut cfg = cfg.clone();
    cfg.vision.on_untrusted = UntrustedName::Continue;
    if let Some((from, until)) = deny_s {
        cfg.gnss.deny_after_s = from.max(1e-6);
        cfg.gnss.deny_until_s = until;
        cfg.validate("evaluate-outages")?;
    }
    let regressor = crate::app::load_model(&cfg)?;
    let engine = crate::engine::Engine::new(cfg.engine_config(), regressor);
    let mut vpe: Vec<PosSample> = Vec::new();
    let mut sigma: Vec<(u64, f64)> = Vec::new();
    replay_log(
        log,
        &ReplayOptions::from_config(&cfg),
        engine,
        &mut |t, o| {
            if let crate::engine::types::Output::Vision(v) = o {
                vpe.push((t, v.pos_ned_m.map(|x| x as f64)));
                // covariance diagonal x, y (upper triangle, row-major: 0, 6)
                let var = f64::from(v.covariance[0]).max(f64::from(v.covariance[6]));
                sigma.push((t, var.max(0.0).sqrt()));
            }
        },
    )?;
    Ok((vpe, sigma))
}

/// Apply the rule to one flight and score every outage.
pub fn evaluate_flight(
    cfg: &Config,
    rule: &OutageRule,
    set: &str,
    path: &Path,
) -> Result<(FlightNote, Vec<OutageResult>), Error> {
    let flight = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let mut note = FlightNote {
        set: set.to_string(),
        flight: flight.clone(),
        path: path.display().to_string(),
        usable_fc_s: None,
        outages: 0,
        skipped: None,
    };
    let skip = |mut n: FlightNote, why: &str| {
        n.skipped = Some(why.to_string());
        Ok((n, Vec::new()))
    };
    // read once: the reference and every outage's replay share it
    let log = DecodedTlog::read(path).map_err(Error::Reference)?;
    let Some(vehicle) = detect_vehicle_system_id(&log) else {
        return skip(note, "no vehicle HEARTBEAT");
    };
    let opts = ReplayOptions::from_config(cfg);
    let r = collect_reference(&log, &opts.addressing(vehicle));
    if r.truth_source != Some(TruthSource::SimState) {
        return skip(note, "no SIM_STATE truth");
    }
    let (Some(clock), Some(first)) = (FcClock::new(&r.fc_clock), r.first_t_us) else {
        return skip(note, "no ATTITUDE clock");
    };
    let height: Vec<(u64, f64)> = r.ekf.iter().map(|(t, p)| (*t, -p[2])).collect();
    let plan = plan_flight(rule, &clock, &r.gnss, &height);
    note.usable_fc_s = plan.usable_fc_s;
    if plan.outages.is_empty() {
        return skip(note, "no outage fits the rule");
    }
    let log_s = |t: u64| t.saturating_sub(first) as f64 * 1e-6;
    // one replay per start: the engine is causal, so its estimate at start + D is the one a
    // D-long outage ends with (GNSS is denied until the longest one ends)
    let mut starts: Vec<(OutageKind, f64)> = plan
        .outages
        .iter()
        .map(|o| (o.kind, o.start_fc_s))
        .collect();
    starts.dedup();
    let mut results = Vec::new();
    for (kind, start) in starts {
        let group: Vec<_> = plan
            .outages
            .iter()
            .filter(|o| o.kind == kind && o.start_fc_s == start)
            .collect();
        let deny = match kind {
            OutageKind::Real => None,
            OutageKind::Simulated => {
                let longest = group.iter().map(|o| o.duration_s).fold(0.0, f64::max);
                let from = log_s(clock.record_us(start));
                let until = log_s(clock.record_us(start + longest)) + 1.0;
                Some((from, until))
            }
        };
        let (vpe, sigma) = run_engine(&log, cfg, deny)?;
        for o in group {
            let (from_us, until_us) = (
                clock.record_us(o.start_fc_s),
                clock.record_us(o.start_fc_s + o.duration_s),
            );
            // what is known of the interval before it is scored (all of it when it cannot be)
            let unscored = OutageResult {
                set: set.to_string(),
                flight: flight.clone(),
                kind,
                start_fc_s: o.start_fc_s,
                duration_s: o.duration_s,
                log_s: (log_s(from_us), log_s(until_us)),
                final_m: None,
                ekf_m: None,
                hold_position_m: f64::NAN,
                hold_velocity_m: f64::NAN,
                truth_path_m: f64::NAN,
                z_final: None,
                sigma_final_m: None,
                cover: Default::default(),
            };
            let Some(s) = score(&r.truth, &vpe, &r.ekf, from_us, until_us) else {
                results.push(unscored);
                continue;
            };
            let last = s.samples.last();
            let disp = s
                .tracks
                .truth
                .last()
                .map(|&(e, n)| [n, e])
                .unwrap_or([0.0; 2]);
            let v0 = r
                .ekf_velocity
                .iter()
                .rev()
                .find(|v| v.0 <= s.from_us)
                .map(|v| [v.1[0], v.1[1]])
                .unwrap_or([0.0; 2]);
            let dt_fc = clock.fc_s(s.until_us) - clock.fc_s(s.from_us);
            let (hold_position_m, hold_velocity_m) = hold_baselines(disp, v0, dt_fc);
            let z = normalised_errors(&r.truth, &vpe, &sigma, from_us, until_us);
            let sigma_end = sigma.iter().rev().find(|x| x.0 <= s.until_us).map(|x| x.1);
            results.push(OutageResult {
                final_m: last.and_then(|l| l.1),
                ekf_m: match kind {
                    OutageKind::Real => last.and_then(|l| l.2),
                    OutageKind::Simulated => None,
                },
                hold_position_m,
                hold_velocity_m,
                truth_path_m: s.truth_path_m,
                z_final: last.and_then(|l| l.1).and(z.last().copied()),
                sigma_final_m: last.and_then(|l| l.1).and(sigma_end),
                cover: crate::eval::outages::SigmaCover::of(&z),
                ..unscored
            });
        }
    }
    note.outages = results.len();
    Ok((note, results))
}

/// Run the evaluation; progress goes to stderr.
pub fn run(req: &OutageEvalRequest, cfg: &Config) -> Result<OutageReport, Error> {
    let mut cfg = cfg.clone();
    if let Some(m) = &req.model {
        cfg.model.path = m.clone();
    }
    if cfg.model.path.as_os_str().is_empty() {
        return Err(Error::Usage(
            "evaluate-outages needs a model: --model FILE.onnx or [model] path".into(),
        ));
    }
    let mut flights: Vec<(String, PathBuf)> = Vec::new();
    if !req.splits.is_empty() {
        let (Some(m), Some(c)) = (&req.manifest, &req.corpus) else {
            return Err(Error::Usage("--split needs --manifest and --corpus".into()));
        };
        flights.extend(
            manifest_flights(m, c, &req.splits)?
                .into_iter()
                .map(|(s, _, p)| (s, p)),
        );
    }
    flights.extend(
        req.files
            .iter()
            .map(|p| (req.files_label.clone(), p.clone())),
    );
    if flights.is_empty() {
        return Err(Error::Usage(
            "no flights: give tlogs, or --manifest, --corpus and --split".into(),
        ));
    }
    let mut notes = Vec::new();
    let mut outages = Vec::new();
    for (set, path) in &flights {
        let (n, r) = evaluate_flight(&cfg, &req.rule, set, path)?;
        eprintln!(
            "{set}: {} — {} outage(s){}",
            n.flight,
            n.outages,
            n.skipped
                .as_deref()
                .map(|s| format!(" (skipped: {s})"))
                .unwrap_or_default()
        );
        notes.push(n);
        outages.extend(r);
    }
    let name = |v: &dyn std::fmt::Debug| format!("{v:?}").to_lowercase();
    Ok(OutageReport {
        rule: req.rule.clone(),
        model: cfg.model.path.display().to_string(),
        calibration: name(&cfg.calibration.mode),
        estimator: name(&cfg.vision.estimator),
        summary: summarise(&outages),
        flights: notes,
        outages,
    })
}
