//! quadposnet: GNSS-denied neural dead reckoning for quadrotors, as a MAVLink companion daemon.
//!
//! # Layout
//! Imports point down this list, never up (except `cli`, the top, which only `main.rs` uses).
//! A folder is a module whose parts hold one responsibility each; a `tests.rs` beside a
//! `mod.rs` is that module's unit tests.
//! - [`cli`]: the command line (clap): parses flags, applies them to the configuration and
//!   converts them to the clap-free [`app::Request`]; `cli/replay.rs`, `cli/model.rs`,
//!   `cli/outages.rs` per subcommand.
//! - [`app`]: run modes wiring the feeder and I/O together; `mod.rs` dispatches a
//!   [`app::Request`] and loads the model; `error.rs` is the subcommands' typed error.
//!   - `live/`: `quadposnet run` — `mod.rs` wires a session (options, tasks, shutdown),
//!     `engine_task.rs` owns the feeder (stepping, encoding, the tick timer), `counters.rs`
//!     the shell's counters and the stats line.
//!   - `replay/`: a tlog through the feeder — `mod.rs` the driver (read once, find the
//!     vehicle, pace), `feeding.rs` the [`app::replay::Replayer`], `inspect.rs` what the file
//!     holds (rates, gaps, sensor timing, GNSS fix, bad frames), `summary.rs` the summary's
//!     types, `text.rs` the summary as text/JSON and `--outputs` lines, `csv.rs` `--csv`,
//!     `denial.rs` `--deny-gnss-from` against the log; `replay_run.rs` the subcommand's
//!     driver; `rerun_rec.rs` `--rerun` (feature `rerun`).
//!   - `score/`: the one scorer — `mod.rs` [`app::score::score`], the interpolation of
//!     estimates and [`app::score::ErrorStats`], `reference.rs` what a log says happened
//!     (truth, EKF, GNSS, clock), `render.rs` table/CSV/plots, `scored.rs` `replay` with
//!     scoring.
//!   - `outages.rs`: `evaluate-outages`; `demo/` (`runners.rs` lock-step and real time,
//!     `baselines.rs` the score against truth, `output.rs` files and summary); `sim.rs`,
//!     `fly.rs`; `journal.rs` logs engine events and STATUSTEXTs at their level.
//! - [`sim`]: the simulated flight controller (`quadposnet sim`, `quadposnet demo`): a pure,
//!   seeded core (`vehicle.rs`, `imu.rs`, `dataset.rs` a real flight's replay, `autopilot/`:
//!   ids, EKF, commands, messages), `lockstep.rs` (one virtual clock) and `server.rs` (the
//!   thin MAVLink server).
//! - [`io`]: the async shell: moves bytes, decides nothing. `link/` (addresses and
//!   transports), `reconnect.rs` (the link loop), `tlog/` (`decoder.rs` the sans-IO record
//!   decoder, `reader.rs` the sync/async readers with their one end-of-stream rule and the
//!   read-once [`io::tlog::DecodedTlog`], `writer.rs`), `recorder/` (session tlogs:
//!   `writer.rs` rotation and failures, `names.rs` file names), `clock.rs` (the one clock),
//!   `keyfile.rs`, `sdnotify.rs`.
//! - [`feed`]: the one feeder around the engine (sans-IO): frames, link events and time in,
//!   outputs out; one decode-and-classify, one addressing from `[mavlink]`, one tick rule, the
//!   counters. Live mode, replay, the simulator's lock-step and the scorer all use it.
//! - [`mav`]: MAVLink framing (`frame/`), the translation MAVLink → engine types
//!   (`decode/`) and back (`encode.rs`), signing (`signing.rs`). Units and frames are
//!   converted here, once.
//! - [`engine`]: the pure, synchronous core, its own crate (`crates/engine`, re-exported here):
//!   no tokio, sockets, files or clocks — its dependencies are nalgebra and serde, and its
//!   `clippy.toml` refuses std's clocks, files, sockets and threads. One entry
//!   point, [`engine::Engine::step`], driven by timestamped inputs; it reports typed
//!   [`engine::event::Event`]s (`engine/event/`) and never logs. `lib.rs` holds the
//!   configuration, the state and `step`; the engine's own parts are `commands.rs` (31010–31012,
//!   scheduled denial), `params.rs` (the MAVLink parameters), `recovery.rs` (loss, switch,
//!   blend back, trust), `flying.rs` (the trajectory runner wired in), `telemetry.rs` (texts,
//!   named values, status), `model_fit.rs` (the model against the stream); its components are
//!   `nav/` (the navigator: `imu.rs`, `bias.rs`, `blend.rs`, `estimate.rs`), `gnss.rs`,
//!   `switching.rs`, `flight/` and `trajectory/`, `rates/`, `vehicle.rs`, `authority.rs`,
//!   `plausibility.rs`, `window.rs`, `dr.rs`, `dr_filter/`, `drag.rs`, `calib.rs`; shared
//!   maths: `geo.rs` (geodesy and g₀, once), `interp.rs` (the one linear interpolation).
//! - [`config`]: the configuration, one file per group of sections (`link.rs`: link, mavlink,
//!   rates; `nav.rs`: gnss, model, vision, calibration, switching; `trajectory.rs`;
//!   `service.rs`: record, log), each with its own `validate` and conversion to the engine's
//!   settings. [`logging`]: tracing.
//! - `train` (feature `train`), [`eval`], [`nn`], [`dataset`], [`report`]: burn training and
//!   ONNX export; evaluation (`eval/mod.rs` the paper's table, `ins.rs` the one strapdown
//!   baseline, `outages/` the outage rule, its statistics and tables); tract inference behind
//!   the engine's regressor seam (and `raw_to_ned`, what a window's output means); flight
//!   datasets; SVG plots and CSV files.
//!
//! A file over ~600 lines says why in its own header (none in `src/` or `crates/` today).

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
