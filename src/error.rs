//! The top-level error: one variant per layer, each naming what failed.

/// Anything that stops a subcommand.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// Bad configuration (file, key, reason).
    #[error(transparent)]
    Config(#[from] crate::config::ConfigError),
    /// Replay failed (tlog unreadable or not a tlog, output not writable).
    #[error(transparent)]
    Replay(#[from] crate::app::replay::ReplayError),
    /// An I/O failure outside the link loop (files named in the message).
    #[error("{0}")]
    Io(String),
    /// Live mode could not run.
    #[error(transparent)]
    Live(#[from] crate::app::live::LiveError),
}
