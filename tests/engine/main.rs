//! Engine scenarios on scripted inputs, and the dead-reckoning target on the shared SITL outage.
//!
//! One test binary for the group (it links once); each former `tests/<name>.rs` is a module.

#[path = "../common/mod.rs"]
mod common;

mod config_hostile;
mod dr_target_shared;
mod drag_in_flight;
mod engine_hostile;
mod engine_params;
mod engine_scenarios;
mod lifecycle;
mod px4_ev;
