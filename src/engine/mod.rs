//! The pure, synchronous core: no tokio, sockets, files or clocks; every input carries its time.
//!
//! [`Engine::step`] is the single entry point, identical in live mode and replay: it takes the
//! receive time `t_us` (µs, from the I/O shell's clock or the tlog record) and one [`Input`],
//! and appends what must be sent to `out`. Given the same sequence of `(t_us, input)` it
//! produces the same outputs, bit for bit.

pub mod gnss;
pub mod rates;
pub mod regressor;
pub mod types;
pub mod vehicle;

use rates::{RateEvent, RatePlan, RateRequester};
use types::{DaemonState, Input, LinkEvent, Output};
use vehicle::{VehicleEvent, VehicleTracker};

/// Engine settings (plain values; the config layer fills them).
#[derive(Debug, Clone, PartialEq)]
pub struct EngineConfig {
    /// Our HEARTBEAT period, µs (1 Hz by default).
    pub heartbeat_period_us: u64,
    /// The vehicle is considered lost after this long without its heartbeat, µs.
    pub vehicle_timeout_us: u64,
    /// Streams to request from the autopilot.
    pub rates: RatePlan,
}

impl Default for EngineConfig {
    fn default() -> Self {
        Self {
            heartbeat_period_us: 1_000_000,
            vehicle_timeout_us: 3_000_000,
            rates: RatePlan::default(),
        }
    }
}

/// The core state machine owner.
#[derive(Debug)]
pub struct Engine {
    cfg: EngineConfig,
    clock: time::MonotonicClock,
    vehicle: VehicleTracker,
    rates: RateRequester,
    next_heartbeat_us: Option<u64>,
    state: DaemonState,
}

pub mod time;

impl Engine {
    /// A new engine.
    pub fn new(cfg: EngineConfig) -> Self {
        let vehicle = VehicleTracker::new(cfg.vehicle_timeout_us);
        let rates = RateRequester::new(cfg.rates.clone());
        Self {
            cfg,
            clock: time::MonotonicClock::default(),
            vehicle,
            rates,
            next_heartbeat_us: None,
            state: DaemonState::Uninit,
        }
    }

    /// Advance to receive time `t_us` with one input; append outputs to `out`.
    pub fn step(&mut self, t_us: u64, input: &Input, out: &mut Vec<Output>) {
        let t_us = self.clock.advance(t_us);
        for ev in self.vehicle.step(t_us, input) {
            out.push(Output::Event(ev.describe()));
            match ev {
                VehicleEvent::Connected(ap) => {
                    if self.state == DaemonState::Uninit {
                        self.state = DaemonState::Standby;
                    }
                    self.rates.start(ap);
                }
                VehicleEvent::Rebooted => {
                    if let Some(ap) = self.vehicle.autopilot() {
                        self.rates.start(ap);
                    }
                }
                _ => {}
            }
        }
        if let Input::Link(LinkEvent::Up) = input {
            if let Some(ap) = self.vehicle.autopilot() {
                self.rates.start(ap);
            }
        }
        let (mut cmds, mut rate_events) = (Vec::new(), Vec::new());
        self.rates.step(t_us, input, &mut cmds, &mut rate_events);
        out.extend(cmds.into_iter().map(Output::Command));
        for ev in rate_events {
            out.push(Output::Event(format!("rates: {ev:?}")));
            if let RateEvent::NoImu = ev {
                out.push(Output::StatusText {
                    severity: types::Severity::Critical,
                    text: "QPN: autopilot sends no IMU stream".into(),
                });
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

    /// Stream requests and achieved rates.
    pub fn rates(&self) -> &RateRequester {
        &self.rates
    }

    /// Our state as announced in HEARTBEAT.
    pub fn state(&self) -> DaemonState {
        self.state
    }
}
