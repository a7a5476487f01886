//! Replay: addressing, the subcommand, golden summaries and outputs, scoring, shared logs against pymavlink.
//!
//! One test binary for the group (it links once); each former `tests/<name>.rs` is a module.

#[path = "../common/mod.rs"]
mod common;

mod replay_addressing;
mod replay_bounded;
mod replay_cli;
mod replay_golden;
mod replay_outages;
#[cfg(feature = "rerun")]
mod replay_rerun;
mod replay_score;
mod replay_shared;
