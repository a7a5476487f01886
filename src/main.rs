//! The `quadposnet` binary: parse the command line, hand over to the library, map errors to an exit code.

use clap::Parser;
use std::process::ExitCode;

fn main() -> ExitCode {
    let cli = match quadposnet::cli::Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            // help and --version print and succeed; a bad command line is EX_USAGE (64)
            let _ = e.print();
            return if e.use_stderr() {
                ExitCode::from(quadposnet::app::error::EXIT_USAGE)
            } else {
                ExitCode::SUCCESS
            };
        }
    };
    match quadposnet::cli::run(cli) {
        Ok(code) => code,
        Err(e) => {
            let mut said = e.to_string();
            eprintln!("error: {said}");
            let mut src = std::error::Error::source(&e);
            while let Some(s) = src {
                // a cause its error already quoted (`{path}: {source}`) is not said twice
                let text = s.to_string();
                if !said.contains(&text) {
                    eprintln!("  caused by: {text}");
                    said = text;
                }
                src = s.source();
            }
            ExitCode::from(e.exit_code())
        }
    }
}
