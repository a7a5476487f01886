//! The error of a subcommand: one typed variant per part that can fail, each naming what failed.
//!
//! Sources stay attached (`main` prints the chain), so no site flattens an error into text.

use std::path::PathBuf;

/// Anything that stops a subcommand.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// Bad configuration (file, key, reason).
    #[error(transparent)]
    Config(#[from] crate::config::ConfigError),
    /// Replay failed (tlog unreadable or not a tlog, output not writable).
    #[error(transparent)]
    Replay(#[from] crate::app::replay::ReplayError),
    /// The log could not be read a second time for the score's truth.
    #[error("score: reading the truth")]
    Reference(#[source] crate::io::tlog::TlogError),
    /// Live mode could not run.
    #[error(transparent)]
    Live(#[from] crate::app::live::LiveError),
    /// `quadposnet sim` could not run.
    #[error(transparent)]
    Sim(#[from] crate::app::sim::SimRunError),
    /// `quadposnet demo` could not run.
    #[error(transparent)]
    Demo(#[from] crate::app::demo::DemoError),
    /// The configured model (`[model] path`) could not be loaded.
    #[error("[model] path {}", path.display())]
    ModelLoad {
        /// The model file.
        path: PathBuf,
        /// Why.
        #[source]
        source: crate::nn::ModelError,
    },
    /// The MAVLink 2 signing key file cannot be used.
    #[error(transparent)]
    SigningKey(#[from] crate::io::keyfile::KeyFileError),
    /// `model check`: the model breaks its contract.
    #[error(transparent)]
    ModelCheck(#[from] crate::nn::ModelError),
    /// `eval` failed.
    #[error(transparent)]
    Eval(#[from] crate::eval::EvalError),
    /// `fly --dry-run`: no such preset.
    #[error("unknown preset `{0}` (d4, d5, outdoor-horizontal, outdoor-vertical)")]
    UnknownPreset(String),
    /// `fly --dry-run`: the planned trajectory leaves the envelope.
    #[error("refused: the trajectory {0} (see [trajectory] limits)")]
    TrajectoryRefused(crate::engine::trajectory::EnvelopeViolation),
    /// A file or stream could not be written (named; `<stdout>` for standard output).
    #[error("{}", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// What failed.
        #[source]
        source: std::io::Error,
    },
    /// The async runtime could not start.
    #[error("cannot start the async runtime")]
    Runtime(#[source] std::io::Error),
    /// An invalid option value (the message says which).
    #[error("{0}")]
    Usage(String),
    /// Training failed.
    #[cfg(feature = "train")]
    #[error("train: {0}")]
    Train(String),
}

/// Exit status for a configuration the service cannot run with (sysexits.h EX_CONFIG); the unit
/// stops retrying it (`RestartPreventExitStatus=78`).
pub const EXIT_CONFIG: u8 = 78;
/// Exit status for a bad command line or option value (EX_USAGE).
pub const EXIT_USAGE: u8 = 64;

impl Error {
    /// The process exit status for this error: [`EXIT_CONFIG`] when restarting cannot help
    /// (configuration, model file, signing key, link address), [`EXIT_USAGE`] for a bad option,
    /// 1 otherwise.
    pub fn exit_code(&self) -> u8 {
        match self {
            Error::Config(_)
            | Error::ModelLoad { .. }
            | Error::SigningKey(_)
            | Error::Live(crate::app::live::LiveError::Address(_)) => EXIT_CONFIG,
            Error::Usage(_) | Error::UnknownPreset(_) => EXIT_USAGE,
            _ => 1,
        }
    }

    /// A write to `path` failed.
    pub fn write(path: impl Into<PathBuf>) -> impl Fn(std::io::Error) -> Self {
        let path = path.into();
        move |source| Error::Write {
            path: path.clone(),
            source,
        }
    }
}
