//! Run modes wiring the engine to its edges: live (links) and replay (tlog files).

pub mod live;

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
    }
}
