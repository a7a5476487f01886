//! quadposnet: GNSS-denied neural dead reckoning for quadrotors, as a MAVLink companion daemon.
//!
//! # Layout
//! - [`engine`]: the pure, synchronous core (no tokio, sockets, files or clocks). One entry
//!   point, [`engine::Engine::step`], driven by timestamped inputs.
//! - [`feed`]: the one feeder around the engine (sans-IO): frames, link events and time in,
//!   outputs out; one decode-and-classify, one addressing from `[mavlink]`, one tick rule, the
//!   counters. Live mode, replay, the simulator's lock-step and the scorer all use it.
//! - [`mav`]: MAVLink framing and the translation MAVLink ⇄ engine types. Units and frames are
//!   converted here, once.
//! - [`io`]: the async shell: links, tlog files, recording. Moves bytes, decides nothing.
//! - [`app`]: run modes (live, replay, sim, demo, fly) wiring the feeder and I/O together.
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
pub mod feed;
pub mod io;
pub mod logging;
pub mod mav;
pub mod nn;
pub mod report;
pub mod sim;
#[cfg(feature = "train")]
pub mod train;
