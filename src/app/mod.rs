//! Run modes wiring the engine to its edges: live (links) and replay (tlog files).

pub mod demo;
pub mod fly;
pub mod journal;
pub mod live;
pub mod replay;
pub mod replay_cli;
pub mod score;
pub mod sim;

use crate::cli::{Cli, Command};
use crate::error::Error;
use std::process::ExitCode;

/// The configured model, or None when `[model] path` is empty.
pub fn load_model(
    cfg: &crate::config::Config,
) -> Result<Option<Box<dyn crate::engine::regressor::Regressor>>, Error> {
    if cfg.model.path.as_os_str().is_empty() {
        return Ok(None);
    }
    let r = crate::nn::TractRegressor::load(&cfg.model.path)
        .map_err(|e| Error::Io(format!("[model] path: {e}")))?;
    Ok(Some(Box::new(r)))
}

/// `quadposnet run`: live mode with the configured model until ctrl-c or SIGTERM.
fn run_live_mode(cfg: &crate::config::Config, fly: bool) -> Result<ExitCode, Error> {
    crate::logging::init(&cfg.log);
    let regressor = load_model(cfg)?;
    let mut opts = live::LiveOptions::from_config(cfg)?;
    opts.regressor = regressor;
    opts.engine.fly_when_ready = fly;
    // One thread does all of live mode's work (link, engine, encoding; see `app::live`):
    // a frame wakes one thread, not a worker pool.
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(|e| Error::Io(format!("cannot start the async runtime: {e}")))?;
    let summary = rt.block_on(async {
        let token = live::shutdown_on_signals();
        live::run_live(opts, token).await
    })?;
    tracing::info!(?summary, "live mode stopped");
    Ok(ExitCode::SUCCESS)
}

/// Run the subcommand the command line asks for.
pub fn main(cli: Cli) -> Result<ExitCode, Error> {
    let mut cfg = cli.load_config()?;
    match &cli.command {
        Command::Run(o) => {
            o.apply(&mut cfg)?;
            run_live_mode(&cfg, o.fly)
        }
        Command::CheckConfig(o) => {
            o.apply(&mut cfg)?;
            print!("{}", cfg.to_toml());
            Ok(ExitCode::SUCCESS)
        }
        Command::Sim(args) => {
            sim::run_sim(args)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Demo(args) => {
            demo::run_demo(args)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Fly(args) => {
            args.overrides.apply(&mut cfg)?;
            if !args.dry_run {
                // the same as `run --fly`: the daemon, flying once armed and in GUIDED/OFFBOARD
                return run_live_mode(&cfg, true);
            }
            let r = fly::dry_run(&cfg, args.preset.as_deref(), &args.out)?;
            println!(
                "planned {:.1} s, {} setpoints, peak {:.2} m/s, {:.2} m/s^2; nothing sent",
                r.duration_s, r.setpoints, r.max_speed_mps, r.max_accel_mps2
            );
            println!("wrote {} and {}", r.csv.display(), r.svg.display());
            Ok(ExitCode::SUCCESS)
        }
        Command::Model(crate::cli::ModelCommand::Check(m)) => {
            m.run().map_err(|e| Error::Io(e.to_string()))?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Eval(e) => {
            let a = e.to_args().map_err(Error::Io)?;
            let r = crate::eval::eval(&a).map_err(|e| Error::Io(e.to_string()))?;
            println!("{}", r.markdown);
            for f in &r.files {
                eprintln!("wrote {}", f.display());
            }
            Ok(ExitCode::SUCCESS)
        }
        #[cfg(feature = "train")]
        Command::Train(t) => {
            let r = t.run().map_err(Error::Io)?;
            println!("{r:?}");
            Ok(ExitCode::SUCCESS)
        }
        Command::Replay(args) => {
            if let Some(m) = &args.model {
                cfg.model.path = m.clone();
            }
            let regressor = load_model(&cfg)?;
            let stdout = std::io::stdout();
            score::replay_scored(args, &cfg, regressor, &mut stdout.lock())?;
            Ok(ExitCode::SUCCESS)
        }
    }
}
