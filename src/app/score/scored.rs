//! `quadposnet replay` with scoring: the engine over the log (GNSS denied when asked), then
//! its VPE and the autopilot's EKF scored against the log's truth; `--rerun` recordings.

#[cfg(feature = "rerun")]
use super::TruthSample;
use super::{collect_reference, detect_outage, score, PosSample, Reference, Score, TruthSource};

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
    // the one read of the file: the denial check, the replay and the reference share it
    let log = crate::io::tlog::DecodedTlog::read(&args.file)
        .map_err(crate::app::replay::ReplayError::from)?;
    // the replay's own addressing (the vehicle as given or as the replay will find it)
    let addressing = |cfg: &crate::config::Config, vehicle_system_id: u8| {
        args.options(cfg).addressing(vehicle_system_id)
    };
    // the reference read before the replay (`--deny-time fc` needs the log's clock first)
    let mut early: Option<(u8, Reference)> = None;
    // the denial in record seconds from the first record (what the engine and score take)
    let mut deny_log_s: Option<(f64, Option<f64>)> = None;
    if let Some(from) = args.deny_gnss_from {
        let (from_s, until_s) = match args.deny_time {
            DenyTime::Log => {
                crate::app::replay::check_denial_inside(&log, from, args.until)?;
                (from, args.until)
            }
            DenyTime::Fc => {
                let vehicle = match args.vehicle_sysid {
                    Some(v) => Some(v),
                    None => crate::app::replay::detect_vehicle_system_id(&log),
                };
                let Some(vehicle) = vehicle else {
                    return Err(Error::Usage(format!(
                        "--deny-time fc: {} has no autopilot HEARTBEAT, so no vehicle whose \
                         clock to use; give --vehicle-sysid or --deny-time log",
                        args.file.display()
                    )));
                };
                let r = collect_reference(&log, &addressing(&cfg, vehicle));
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
    let summary = crate::app::replay_run::run(args, &log, &cfg, engine, out, &mut |t, o| {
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
        _ => collect_reference(&log, &addressing(&cfg, vehicle)),
    };
    drop(log);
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
    let other = crate::io::tlog::DecodedTlog::read(path).map_err(Error::Reference)?;
    let other = collect_reference(&other, ids);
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
