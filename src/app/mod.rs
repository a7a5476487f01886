//! Run modes wiring the feeder to its edges (live: links; replay: tlog files; sim, demo, fly), and
//! the clap-free [`Request`] each subcommand is.

pub mod demo;
pub mod error;
pub mod fly;
pub mod journal;
pub mod live;
pub mod outages;
pub mod replay;
pub mod replay_run;
#[cfg(feature = "rerun")]
pub mod rerun_rec;
pub mod score;
pub mod sim;

use crate::config::Config;
pub use error::Error;
use std::process::ExitCode;

/// The configured model, or None when `[model] path` is empty.
pub fn load_model(
    cfg: &crate::config::Config,
) -> Result<Option<Box<dyn crate::engine::regressor::Regressor>>, Error> {
    if cfg.model.path.as_os_str().is_empty() {
        if let Some(p) = cfg.model.ensemble.first() {
            return Err(Error::Usage(format!(
                "[model] ensemble ({}) needs [model] path, its first member",
                p.display()
            )));
        }
        return Ok(None);
    }
    if !cfg.model.ensemble.is_empty() {
        let mut paths = vec![cfg.model.path.clone()];
        paths.extend(cfg.model.ensemble.iter().cloned());
        let e = crate::nn::ensemble::Ensemble::load(&paths).map_err(|source| Error::ModelLoad {
            path: cfg.model.path.clone(),
            source,
        })?;
        for m in e.members() {
            log_model(m, "ensemble member loaded");
        }
        return Ok(Some(Box::new(e)));
    }
    let r = crate::nn::TractRegressor::load(&cfg.model.path)
        .and_then(crate::nn::TractRegressor::for_engine)
        .map_err(|source| Error::ModelLoad {
            path: cfg.model.path.clone(),
            source,
        })?;
    log_model(&r, "model loaded");
    Ok(Some(Box::new(r)))
}

/// Which model, trained on what, from which commit: the first thing to check in a log.
fn log_model(r: &crate::nn::TractRegressor, what: &str) {
    let m = r.meta();
    tracing::info!(
        path = %r.path().display(),
        arch = %m.arch,
        dataset = %m.dataset,
        imu = %m.imu,
        rate_hz = m.rate_hz,
        window = m.window,
        seed = m.seed,
        git_commit = %m.git_commit,
        onnx_sha256 = %m.onnx_sha256,
        "{what}"
    );
}

/// MAVLink 2 signing from `[mavlink]`: None without a key file.
pub fn load_signing(cfg: &Config) -> Result<Option<crate::mav::signing::Signing>, Error> {
    if !cfg.mavlink.signing() {
        return Ok(None);
    }
    let key = crate::io::keyfile::load_signing_key(&cfg.mavlink.signing_key_file)?;
    Ok(Some(crate::mav::signing::Signing::new(
        key,
        cfg.mavlink.signing_link_id,
    )))
}

/// `quadposnet run`: live mode with the configured model until ctrl-c or SIGTERM.
pub fn run_live_mode(cfg: &Config, fly: bool) -> Result<ExitCode, Error> {
    crate::logging::init(&cfg.log);
    let regressor = load_model(cfg)?;
    let mut opts = live::LiveOptions::from_config(cfg)?;
    opts.regressor = regressor;
    opts.signing = load_signing(cfg)?;
    opts.engine.fly_when_ready = fly;
    // One thread does all of live mode's work (link, engine, encoding; see `app::live`):
    // a frame wakes one thread, not a worker pool.
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(Error::Runtime)?;
    // live mode logs its own one-line summary when it stops
    rt.block_on(async {
        let token = live::shutdown_on_signals();
        live::run_live(opts, token).await
    })?;
    Ok(ExitCode::SUCCESS)
}

/// A subcommand, clap-free: the command line (`quadposnet::cli`) converts to it, after applying
/// its flags to the configuration.
#[derive(Debug)]
pub enum Request {
    /// The daemon (`run`; `fly --live` is `run --fly`).
    Run {
        /// Fly the configured trajectory once armed and in GUIDED/OFFBOARD.
        fly: bool,
    },
    /// Print the merged configuration, saying which file it was read from.
    CheckConfig {
        /// The file read (None: none found, built-in defaults).
        source: Option<std::path::PathBuf>,
    },
    /// Replay (and score) a tlog.
    Replay(replay_run::ReplayRequest),
    /// Plan the trajectory and write it; send nothing.
    FlyDryRun {
        /// A preset instead of `[trajectory]`.
        preset: Option<String>,
        /// Output directory.
        out: std::path::PathBuf,
    },
    /// The simulated flight controller.
    Sim(sim::SimArgs),
    /// The whole system with no hardware.
    Demo(demo::DemoArgs),
    /// Validate an ONNX model.
    ModelCheck {
        /// The model file.
        file: std::path::PathBuf,
    },
    /// Evaluate committed models.
    Eval(crate::eval::EvalArgs),
    /// The outage evaluation.
    EvaluateOutages(outages::OutageEvalRequest),
    /// Train one model.
    #[cfg(feature = "train")]
    Train(crate::train::cli::TrainCli),
}

/// The comment lines `check-config` prints above the TOML: which file it read (TOML comments,
/// so the output still parses as a configuration).
pub fn check_config_header(source: Option<&std::path::Path>) -> String {
    match source {
        Some(p) => format!(
            "# read: {} (then command-line flags)\n",
            std::fs::canonicalize(p)
                .unwrap_or_else(|_| p.to_path_buf())
                .display()
        ),
        None => format!(
            "# read: no file (${} unset, {} absent): built-in defaults, then command-line flags\n",
            crate::config::CONFIG_ENV,
            crate::config::SYSTEM_CONFIG
        ),
    }
}

/// `model check FILE`: print the report; an error on any contract violation.
pub fn model_check(file: &std::path::Path) -> Result<(), Error> {
    let r = crate::nn::model_check(file)?;
    for l in &r.lines {
        println!("{l}");
    }
    for w in &r.warnings {
        println!("WARNING: {w}");
    }
    let note = match r.warnings.len() {
        0 => String::new(),
        n => format!(" ({n} warning{} above)", if n == 1 { "" } else { "s" }),
    };
    println!("OK: {} satisfies the model contract{note}", file.display());
    Ok(())
}

/// Run one subcommand with the merged configuration.
pub fn main(mut cfg: Config, request: Request) -> Result<ExitCode, Error> {
    match request {
        Request::Run { fly } => run_live_mode(&cfg, fly),
        Request::CheckConfig { source } => {
            print!(
                "{}{}",
                check_config_header(source.as_deref()),
                cfg.to_toml()
            );
            Ok(ExitCode::SUCCESS)
        }
        Request::Sim(args) => {
            sim::run_sim(&args)?;
            Ok(ExitCode::SUCCESS)
        }
        Request::Demo(args) => {
            demo::run_demo(&args)?;
            Ok(ExitCode::SUCCESS)
        }
        Request::FlyDryRun { preset, out } => {
            let r = fly::dry_run(&cfg, preset.as_deref(), &out)?;
            println!(
                "planned {:.1} s, {} setpoints, peak {:.2} m/s, {:.2} m/s^2; nothing sent",
                r.duration_s, r.setpoints, r.max_speed_mps, r.max_accel_mps2
            );
            println!("wrote {} and {}", r.csv.display(), r.svg.display());
            Ok(ExitCode::SUCCESS)
        }
        Request::ModelCheck { file } => {
            model_check(&file)?;
            Ok(ExitCode::SUCCESS)
        }
        Request::Eval(a) => {
            let r = crate::eval::eval(&a)?;
            println!("{}", r.markdown);
            for f in &r.files {
                eprintln!("wrote {}", f.display());
            }
            Ok(ExitCode::SUCCESS)
        }
        Request::EvaluateOutages(req) => {
            let report = outages::run(&req, &cfg)?;
            if req.json {
                let text = serde_json::to_string_pretty(&report)
                    .map_err(|e| Error::Usage(format!("json: {e}")))?;
                println!("{text}");
            } else {
                print!("{}", report.to_markdown());
            }
            Ok(ExitCode::SUCCESS)
        }
        #[cfg(feature = "train")]
        Request::Train(t) => {
            let r = t.run().map_err(Error::Train)?;
            println!("{r:?}");
            Ok(ExitCode::SUCCESS)
        }
        Request::Replay(args) => {
            if let Some(m) = &args.model {
                cfg.model.path = m.clone();
            }
            let regressor = load_model(&cfg)?;
            let stdout = std::io::stdout();
            score::replay_scored(&args, &cfg, regressor, &mut stdout.lock())?;
            Ok(ExitCode::SUCCESS)
        }
    }
}
