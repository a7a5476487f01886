//! quadposnet: GNSS-denied neural dead reckoning for quadrotors, as a MAVLink companion daemon.
//!
//! # Layout
//! Imports point down this list, never up (except `cli`, the top, which only `main.rs` uses).
//! - [`cli`]: the command line (clap): parses flags, applies them to the configuration and
//!   converts them to the clap-free [`app::Request`]; `cli/replay.rs`, `cli/model.rs` per
//!   subcommand.
//! - [`app`]: run modes wiring the feeder and I/O together: `live.rs` (links), `replay.rs`
//!   (tlog files; `replay_run.rs` the subcommand's driver), `score.rs`, `sim.rs`, `demo.rs`,
//!   `fly.rs`; `journal.rs` logs engine events and STATUSTEXTs at their level; `error.rs` is
//!   the subcommands' typed error.
//! - [`sim`]: the simulated flight controller (`quadposnet sim`, `quadposnet demo`): a pure,
//!   seeded core and a thin MAVLink server.
//! - [`io`]: the async shell: links, tlog files, recording. Moves bytes, decides nothing.
//! - [`feed`]: the one feeder around the engine (sans-IO): frames, link events and time in,
//!   outputs out; one decode-and-classify, one addressing from `[mavlink]`, one tick rule, the
//!   counters. Live mode, replay, the simulator's lock-step and the scorer all use it.
//! - [`mav`]: MAVLink framing and the translation MAVLink ⇄ engine types. Units and frames are
//!   converted here, once.
//! - [`engine`]: the pure, synchronous core, its own crate (`crates/engine`, re-exported here):
//!   no tokio, sockets, files or clocks — its dependencies are nalgebra and serde, and its
//!   `clippy.toml` refuses std's clocks, files, sockets and threads. One entry
//!   point, [`engine::Engine::step`], driven by timestamped inputs; it reports typed
//!   [`engine::event::Event`]s (`engine/event.rs`) and never logs. `lib.rs` holds the
//!   configuration, the state and `step`; the engine's own parts are `commands.rs` (31010–31012,
//!   scheduled denial), `params.rs` (the MAVLink parameters), `recovery.rs` (loss, switch,
//!   blend back, trust), `flying.rs` (the trajectory runner wired in), `telemetry.rs` (texts,
//!   named values, status), `model_fit.rs` (the model against the stream); its components are
//!   `nav/` (the navigator: `imu.rs`, `bias.rs`, `blend.rs`, `estimate.rs`), `gnss.rs`,
//!   `switching.rs`, `flight.rs` and `trajectory.rs`, `rates.rs`, `vehicle.rs`, `authority.rs`,
//!   `plausibility.rs`, `window.rs`, `dr*.rs`, `drag.rs`, `calib.rs`.
//! - [`config`]: the configuration, one file per group of sections (`link.rs`: link, mavlink,
//!   rates; `nav.rs`: gnss, model, vision, calibration, switching; `trajectory.rs`;
//!   `service.rs`: record, log), each with its own `validate` and conversion to the engine's
//!   settings. [`logging`]: tracing.
//! - `train` (feature `train`), [`eval`], [`nn`], [`dataset`], [`report`]: burn training and
//!   ONNX export, evaluation, tract inference behind the engine's regressor seam (and
//!   `raw_to_ned`, what a window's output means), flight datasets, SVG plots.

pub mod app;
pub mod cli;
pub mod config;
pub mod dataset;
pub use quadposnet_engine as engine;
pub mod eval;
pub mod feed;
pub mod io;
pub mod logging;
pub mod mav;
pub mod nn;
pub mod report;
pub mod sim;
#[cfg(feature = "train")]
pub mod train;
