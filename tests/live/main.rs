//! Live mode end to end: logs, ticks, shutdown, reconnects, recording, live = replay, and pymavlink as flight controller and judge.
//!
//! One test binary for the group (it links once); each former `tests/<name>.rs` is a module.

#[path = "../common/mod.rs"]
mod common;
#[path = "../link_support/mod.rs"]
mod link_support;
#[path = "../live_support/mod.rs"]
mod live_support;
#[path = "../py_support/mod.rs"]
mod py_support;

mod clock_step;
mod live_kill;
mod live_logs;
mod live_matches_replay;
mod live_reconnect;
mod live_record;
mod live_shutdown;
mod live_ticks;
mod params;
mod pymavlink_fake_fc;
mod pymavlink_judge;
mod sd_notify_watchdog;
mod signing;
