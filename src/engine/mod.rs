//! The pure, synchronous core: no tokio, sockets, files or clocks; every input carries its time.
//!
//! [`Engine::step`] is the single entry point, identical in live mode and replay: it takes the
//! receive time `t_us` (µs, from the I/O shell's clock or the tlog record) and one [`Input`],
//! and appends what must be sent to `out`. Given the same sequence of `(t_us, input)` it
//! produces the same outputs, bit for bit.

pub mod regressor;
pub mod types;
pub mod vehicle;

use types::{DaemonState, Input, Output};
use vehicle::{VehicleEvent, VehicleTracker};

/// Engine settings (plain values; the config layer fills them).
#[derive(Debug, Clone, PartialEq)]
pub struct EngineConfig {
    /// Our HEARTBEAT period, µs (1 Hz by default).
    pub heartbeat_period_us: u64,
    /// The vehicle is considered lost after this long without its heartbeat, µs.
    pub vehicle_timeout_us: u64,
}

impl Default for EngineConfig {
    fn default() -> Self {
        Self {
            heartbeat_period_us: 1_000_000,
            vehicle_timeout_us: 3_000_000,
        }
    }
}

/// The core state machine owner.
#[derive(Debug)]
pub struct Engine {
    cfg: EngineConfig,
    clock: time::MonotonicClock,
    vehicle: VehicleTracker,
    next_heartbeat_us: Option<u64>,
    state: DaemonState,
}

pub mod time;

impl Engine {
    /// A new engine.
    pub fn new(cfg: EngineConfig) -> Self {
        let vehicle = VehicleTracker::new(cfg.vehicle_timeout_us);
        Self {
            cfg,
            clock: time::MonotonicClock::default(),
            vehicle,
            next_heartbeat_us: None,
            state: DaemonState::Uninit,
        }
    }

    /// Advance to receive time `t_us` with one input; append outputs to `out`.
    pub fn step(&mut self, t_us: u64, input: &Input, out: &mut Vec<Output>) {
        let t_us = self.clock.advance(t_us);
        for ev in self.vehicle.step(t_us, input) {
            out.push(Output::Event(ev.describe()));
            if let VehicleEvent::Connected(_) = ev {
                if self.state == DaemonState::Uninit {
                    self.state = DaemonState::Standby;
                }
            }
        }
        let due = self.next_heartbeat_us.is_none_or(|n| t_us >= n);
        if due {
            out.push(Output::Heartbeat(self.state));
            let base = self.next_heartbeat_us.unwrap_or(t_us);
            // keep the cadence, but never fall behind by more than one period
            let mut next = base + self.cfg.heartbeat_period_us;
            if next <= t_us {
                next = t_us + self.cfg.heartbeat_period_us;
            }
            self.next_heartbeat_us = Some(next);
        }
    }

    /// What the vehicle tracker knows.
    pub fn vehicle(&self) -> &VehicleTracker {
        &self.vehicle
    }

    /// Our state as announced in HEARTBEAT.
    pub fn state(&self) -> DaemonState {
        self.state
    }
}
