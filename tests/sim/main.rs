//! The simulated flight controller: autopilot, server, lock-step flights, purity, live against the simulator, the demo.
//!
//! One test binary for the group (it links once); each former `tests/<name>.rs` is a module.

#[path = "../common/mod.rs"]
mod common;

mod demo;
mod sim_autopilot;
mod sim_flight;
mod sim_live;
mod sim_lockstep;
mod sim_purity;
mod sim_server;
