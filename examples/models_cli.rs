//! Stand-alone CLI for the model pipeline until the daemon wires `quadposnet train|eval|model
//! check`: `cargo run --release --features train --example models_cli -- <subcommand> …`.

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(about = "QuadPosNet model pipeline: train, eval, model check")]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Train one model (needs `--features train`).
    #[cfg(feature = "train")]
    Train(quadposnet::train::cli::TrainCli),
    /// Evaluate committed models and write the table and plots.
    Eval(quadposnet::cli::model::EvalCli),
    /// Validate an ONNX model against the contract in models/README.md.
    ModelCheck(quadposnet::cli::model::ModelCheckCli),
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let res: Result<(), String> = match cli.cmd {
        #[cfg(feature = "train")]
        Cmd::Train(t) => t.run().map(|_| ()),
        Cmd::Eval(e) => e.to_args().and_then(|a| {
            let r = quadposnet::eval::eval(&a).map_err(|e| e.to_string())?;
            println!("{}", r.markdown);
            for f in &r.files {
                eprintln!("wrote {}", f.display());
            }
            Ok(())
        }),
        Cmd::ModelCheck(m) => m.run().map_err(|e| e.to_string()),
    };
    match res {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}
