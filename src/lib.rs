//! quadposnet: GNSS-denied neural dead reckoning for quadrotors, as a MAVLink companion daemon.
//!
//! # Layout
//! - [`engine`]: the pure, synchronous core (no tokio, sockets, files or clocks). One entry
//!   point, [`engine::Engine::step`], driven by timestamped inputs; live mode and replay call
//!   it identically.
//! - [`mav`]: MAVLink framing and the translation MAVLink ⇄ engine types. Units and frames are
//!   converted here, once.
//! - [`io`]: the async shell: links, tlog files, recording. Moves bytes, decides nothing.
//! - [`app`]: run modes (live, replay) wiring engine and I/O together.
//! - [`sim`]: the simulated flight controller (`quadposnet sim`, `quadposnet demo`): a pure,
//!   seeded core and a thin MAVLink server.
//! - [`config`], [`cli`], [`logging`], [`error`]: configuration, command line, tracing, errors.
//! - [`dataset`], [`nn`], [`eval`], `train` (feature `train`): flight datasets, tract
//!   inference behind the engine's regressor seam, evaluation, burn training and ONNX export.

pub mod app;
pub mod cli;
pub mod config;
pub mod dataset;
pub mod engine;
pub mod error;
pub mod eval;
pub mod io;
pub mod logging;
pub mod mav;
pub mod nn;
pub mod report;
pub mod sim;
#[cfg(feature = "train")]
pub mod train;
