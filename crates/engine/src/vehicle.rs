//! Tracks the autopilot: which firmware, mode, armed state, link liveness and reboots.
//!
//! A reboot shows as the autopilot's boot time going backwards (ATTITUDE / LOCAL_POSITION_NED
//! `time_boot_ms`, or RAW_IMU `time_usec` when it is boot time) or as its heartbeat being lost
//! and regained. Either means stream rates must be requested again.

use crate::types::{AutopilotKind, Input, LinkEvent, VehicleHeartbeat};

/// Something that changed about the vehicle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum VehicleEvent {
    /// First heartbeat, or heartbeat regained after a loss.
    Connected(AutopilotKind),
    /// No heartbeat for the timeout, or the link went down.
    Lost,
    /// The autopilot's boot clock went backwards.
    Rebooted,
    /// Flight mode (custom_mode) changed.
    ModeChanged {
        /// Previous custom mode.
        from: u32,
        /// New custom mode.
        to: u32,
    },
    /// Armed state changed.
    ArmedChanged(bool),
}

impl VehicleEvent {
    /// A short human-readable description (for logs).
    pub fn describe(&self) -> String {
        match self {
            VehicleEvent::Connected(k) => format!("vehicle connected: {k:?}"),
            VehicleEvent::Lost => "vehicle heartbeat lost".to_string(),
            VehicleEvent::Rebooted => "vehicle rebooted (boot time went back)".to_string(),
            VehicleEvent::ModeChanged { from, to } => format!("vehicle mode {from} -> {to}"),
            VehicleEvent::ArmedChanged(a) => {
                format!("vehicle {}", if *a { "armed" } else { "disarmed" })
            }
        }
    }
}

/// The autopilot as seen through its telemetry.
#[derive(Debug, Clone)]
pub struct VehicleTracker {
    timeout_us: u64,
    last_heartbeat_us: Option<u64>,
    heartbeat: Option<VehicleHeartbeat>,
    connected: bool,
    last_boot_us: Option<u64>,
    reboots: u32,
}

/// Boot time may jitter between message types; only a step back larger than this is a reboot.
const REBOOT_BACKSTEP_US: u64 = 2_000_000;

impl VehicleTracker {
    /// A tracker declaring the vehicle lost after `timeout_us` without a heartbeat.
    pub fn new(timeout_us: u64) -> Self {
        Self {
            timeout_us,
            last_heartbeat_us: None,
            heartbeat: None,
            connected: false,
            last_boot_us: None,
            reboots: 0,
        }
    }

    /// Feed one input at engine time `t_us`; returns what changed.
    pub fn step(&mut self, t_us: u64, input: &Input) -> Vec<VehicleEvent> {
        let mut ev = Vec::new();
        match input {
            Input::Heartbeat(hb) => {
                if !self.connected {
                    self.connected = true;
                    ev.push(VehicleEvent::Connected(hb.autopilot));
                }
                if let Some(prev) = self.heartbeat {
                    if prev.custom_mode != hb.custom_mode {
                        ev.push(VehicleEvent::ModeChanged {
                            from: prev.custom_mode,
                            to: hb.custom_mode,
                        });
                    }
                    if prev.armed() != hb.armed() {
                        ev.push(VehicleEvent::ArmedChanged(hb.armed()));
                    }
                }
                self.heartbeat = Some(*hb);
                self.last_heartbeat_us = Some(t_us);
            }
            Input::Attitude(a) => self.boot_time(a.boot_t_us, &mut ev),
            Input::LocalPosition(p) => self.boot_time(p.boot_t_us, &mut ev),
            Input::Link(LinkEvent::Down) if self.connected => {
                self.connected = false;
                ev.push(VehicleEvent::Lost);
            }
            _ => {}
        }
        if self.connected {
            if let Some(last) = self.last_heartbeat_us {
                if t_us.saturating_sub(last) > self.timeout_us {
                    self.connected = false;
                    ev.push(VehicleEvent::Lost);
                }
            }
        }
        ev
    }

    fn boot_time(&mut self, boot_us: u64, ev: &mut Vec<VehicleEvent>) {
        if let Some(last) = self.last_boot_us {
            if boot_us.saturating_add(REBOOT_BACKSTEP_US) < last {
                self.reboots += 1;
                ev.push(VehicleEvent::Rebooted);
            }
        }
        self.last_boot_us = Some(boot_us);
    }

    /// True while the heartbeat is fresh.
    pub fn connected(&self) -> bool {
        self.connected
    }
    /// The last heartbeat received.
    pub fn heartbeat(&self) -> Option<&VehicleHeartbeat> {
        self.heartbeat.as_ref()
    }
    /// The firmware family, once a heartbeat was seen.
    pub fn autopilot(&self) -> Option<AutopilotKind> {
        self.heartbeat.map(|h| h.autopilot)
    }
    /// Reboots detected so far.
    pub fn reboots(&self) -> u32 {
        self.reboots
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::types::Attitude;

    fn hb(mode: u32, armed: bool) -> Input {
        Input::Heartbeat(VehicleHeartbeat {
            mav_type: 2,
            autopilot: AutopilotKind::ArduPilot,
            base_mode: if armed { 128 | 1 } else { 1 },
            custom_mode: mode,
            system_status: 3,
        })
    }

    fn att(boot_us: u64) -> Input {
        Input::Attitude(Attitude {
            boot_t_us: boot_us,
            roll_rad: 0.0,
            pitch_rad: 0.0,
            yaw_rad: 0.0,
            rate_frd_rps: [0.0; 3],
        })
    }

    #[test]
    fn scripted_session() {
        let mut v = VehicleTracker::new(3_000_000);
        let table: Vec<(u64, Input, Vec<VehicleEvent>)> = vec![
            (
                0,
                hb(0, false),
                vec![VehicleEvent::Connected(AutopilotKind::ArduPilot)],
            ),
            (
                1_000_000,
                hb(4, false),
                vec![VehicleEvent::ModeChanged { from: 0, to: 4 }],
            ),
            (
                2_000_000,
                hb(4, true),
                vec![VehicleEvent::ArmedChanged(true)],
            ),
            (2_100_000, att(60_000_000), vec![]),
            (2_200_000, att(60_100_000), vec![]),
            (5_000_000, Input::Tick, vec![]),
            (5_000_001, Input::Tick, vec![VehicleEvent::Lost]),
            (6_000_000, att(1_000_000), vec![VehicleEvent::Rebooted]),
            (
                6_100_000,
                hb(0, false),
                vec![
                    VehicleEvent::Connected(AutopilotKind::ArduPilot),
                    VehicleEvent::ModeChanged { from: 4, to: 0 },
                    VehicleEvent::ArmedChanged(false),
                ],
            ),
            (
                6_200_000,
                Input::Link(LinkEvent::Down),
                vec![VehicleEvent::Lost],
            ),
        ];
        for (t, input, want) in table {
            let got = v.step(t, &input);
            assert_eq!(got, want, "at t={t} input={input:?}");
            // invariant: connected implies a heartbeat within the timeout
            if v.connected() {
                assert!(t - v.last_heartbeat_us.unwrap() <= 3_000_000);
            }
        }
        assert_eq!(v.reboots(), 1);
    }
}
