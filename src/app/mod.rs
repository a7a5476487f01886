//! Run modes wiring the engine to its edges: live (links) and replay (tlog files).

pub mod replay;
pub mod replay_cli;

use crate::cli::{Cli, Command};
use crate::error::Error;
use std::process::ExitCode;

/// Run the subcommand the command line asks for.
pub fn main(cli: Cli) -> Result<ExitCode, Error> {
    let mut cfg = cli.load_config()?;
    match &cli.command {
        Command::CheckConfig(o) => {
            o.apply(&mut cfg)?;
            print!("{}", cfg.to_toml());
            Ok(ExitCode::SUCCESS)
        }
        Command::Replay(args) => {
            let stdout = std::io::stdout();
            let mut engine = crate::engine::Engine::new(cfg.engine_config(), None);
            replay_cli::run(
                args,
                &mut engine,
                cfg.mavlink.component_id,
                &mut stdout.lock(),
            )?;
            Ok(ExitCode::SUCCESS)
        }
    }
}
