//! A pure model of what the autopilot (ArduCopter 4.5.5 as measured in SITL, or a minimal PX4) does on the wire: heartbeat, modes, arming, command ACKs, per-message stream scheduling, and an EKF-like position output.
//!
//! Time is an input (`t_us`, µs since boot) and randomness comes from a seeded [`SimRng`]; no
//! clocks or sockets. The behaviours reproduced are the ones `ardupilot-externalnav.md` measured:
//! - 42007 (MAV_CMD_SET_EKF_SOURCE_SET) is always ACCEPTED for sets 1..3 (0 and 4+ DENIED);
//!   set 2 is only *used* when the ExtNav buffers were allocated at boot
//!   ([`AutopilotConfig::extnav_buffers`]).
//! - On set 1 with GPS the EKF is truth plus centimetres. Without a usable source it dead-reckons
//!   (drift grows with the cube of time: 0.3 m at 7 s), EKF_STATUS_REPORT flags fall from 0x033f
//!   to 0x0025 at 7.2 s, the EKF failsafe switches an armed copter to LAND at 8.0 s, and at 15 s it
//!   "stops aiding" (0x00a7, position held constant).
//! - On set 2 it follows the VPE it receives: LOCAL_POSITION_NED moves to the VPE frame at the
//!   next sample, `pos_horiz_variance` keeps changing while VPE is fused and freezes in a gap.
//!   A jump with `reset_counter` unchanged is taken in slowly (under 5 m) or rejected for 6 s.
//! - VisOdom is healthy only with a VPE in the last 300 ms; pre-arm refuses without it.
//! - SET_MESSAGE_INTERVAL for HIGHRES_IMU is DENIED by ArduPilot ("No ap_message ...").
//! - GUIDED follows SET_POSITION_TARGET_LOCAL_NED in the EKF frame; with yaw ignored the nose
//!   turns along the velocity.

mod commands;
mod ekf;
mod ids;
mod messages;

pub use ids::{cmd, mode, msg_id};

use super::imu::{to_highres_imu, to_raw_imu, ImuReading};
use super::rng::SimRng;
use super::vehicle::Target;
use super::TruthState;
use mavlink::dialects::ardupilotmega::{
    self as apm, EkfStatusFlags, EstimatorStatusFlags, GpsFixType, MavAutopilot, MavCmd,
    MavMessage, MavModeFlag, MavResult, MavSeverity, MavState, MavSysStatusSensor, MavType,
};
use num_traits::FromPrimitive;
use std::collections::BTreeMap;

/// EKF_STATUS_REPORT flags while aiding: ATT|VEL_H|VEL_V|POS_H_REL|POS_H_ABS|POS_V_ABS|PRED_H_REL|PRED_H_ABS.
pub const EKF_FLAGS_AIDING: u16 = 0x033f;
/// Flags after horizontal position is lost (7.2 s unaided): ATT|VEL_V|POS_V_ABS.
pub const EKF_FLAGS_LOST: u16 = 0x0025;
/// Flags after "stopped aiding" (15 s): ATT|VEL_H|VEL_V|POS_V_ABS|CONST_POS.
pub const EKF_FLAGS_CONST_POS: u16 = 0x00a7;
/// AP_VISUALODOM_TIMEOUT_MS: VisOdom is healthy with a VPE in this window, µs.
pub const VISODOM_TIMEOUT_US: u64 = 300_000;
/// Unaided time after which horizontal position flags drop, µs (measured 7.15–7.24 s).
pub const POS_LOST_AFTER_US: u64 = 7_200_000;
/// Unaided time after which the EKF failsafe fires, µs (measured 7.98–8.02 s).
pub const FAILSAFE_AFTER_US: u64 = 8_000_000;
/// Unaided time after which the EKF "stops aiding", µs (measured 15.0 s).
pub const STOP_AIDING_AFTER_US: u64 = 15_000_000;
/// The failsafe clears this long after aiding returns, µs (measured 1.0–1.06 s).
pub const FAILSAFE_CLEAR_AFTER_US: u64 = 1_000_000;
/// A rebooting autopilot says nothing for this long, µs.
pub const REBOOT_SILENCE_US: u64 = 1_500_000;
/// Copter guided velocity/acceleration commands time out after this long, µs.
pub const GUIDED_TIMEOUT_US: u64 = 3_000_000;

/// Which firmware to imitate.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flavor {
    /// ArduCopter 4.5.5: RAW_IMU in mG/mrad/s, EKF_STATUS_REPORT, 42007.
    ArduPilot,
    /// PX4 (minimal): HIGHRES_IMU, ESTIMATOR_STATUS, no 42007.
    Px4,
}

/// A half-open time interval `[start_s, end_s)` on the simulation clock.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Interval {
    /// Start, s.
    pub start_s: f64,
    /// End, s (infinite for "until the end").
    pub end_s: f64,
}

impl Interval {
    /// True when `t_us` is inside.
    pub fn contains_us(&self, t_us: u64) -> bool {
        let t = t_us as f64 * 1e-6;
        t >= self.start_s && t < self.end_s
    }
}

/// Autopilot settings.
#[derive(Debug, Clone, PartialEq)]
pub struct AutopilotConfig {
    /// Firmware to imitate.
    pub flavor: Flavor,
    /// Our system id.
    pub system_id: u8,
    /// Our component id (1 = autopilot).
    pub component_id: u8,
    /// EK3_SRC2_POSXY = 6 at boot: the ExtNav buffers exist and source set 2 really fuses VPE.
    pub extnav_buffers: bool,
    /// VISO_TYPE = 1: VisOdom is present and pre-arm needs it healthy.
    pub visodom: bool,
    /// Home (EKF origin): latitude, degrees.
    pub home_lat_deg: f64,
    /// Home longitude, degrees.
    pub home_lon_deg: f64,
    /// Home altitude MSL, m.
    pub home_alt_m: f64,
    /// Scripted GNSS outages (no fix inside).
    pub gps_outages: Vec<Interval>,
    /// Scripted mode changes (pilot or GCS): (time s, custom mode).
    pub mode_script: Vec<(f64, u32)>,
    /// Scripted RC stick deflection (RC_CHANNELS shows ch1 at 1700 inside).
    pub rc_override: Vec<Interval>,
    /// Scripted reboots, s: silent for [`REBOOT_SILENCE_US`], then boot time restarts from 0,
    /// streams go back to their defaults and the EKF starts over on source set 1.
    pub reboots_s: Vec<f64>,
    /// EKF position noise while aiding (1σ per axis), m.
    pub ekf_noise_m: f64,
    /// Unaided drift coefficient: horizontal error = k·t³, m/s³ (0.3 m at 7 s by default).
    pub unaided_drift_m_per_s3: f64,
    /// Fastest stream, Hz.
    pub max_stream_hz: f64,
    /// Streams at boot, (message id, Hz).
    pub default_rates: Vec<(u32, f64)>,
    /// Start armed.
    pub armed: bool,
    /// Start mode.
    pub mode: u32,
}

impl Default for AutopilotConfig {
    fn default() -> Self {
        Self {
            flavor: Flavor::ArduPilot,
            system_id: 1,
            component_id: 1,
            extnav_buffers: true,
            visodom: true,
            home_lat_deg: -35.363261,
            home_lon_deg: 149.165230,
            home_alt_m: 584.0,
            gps_outages: Vec::new(),
            mode_script: Vec::new(),
            rc_override: Vec::new(),
            reboots_s: Vec::new(),
            ekf_noise_m: 0.02,
            unaided_drift_m_per_s3: 0.3 / 343.0,
            max_stream_hz: 400.0,
            default_rates: vec![
                (msg_id::HEARTBEAT, 1.0),
                (msg_id::SYS_STATUS, 1.0),
                (msg_id::SYSTEM_TIME, 1.0),
                (msg_id::GPS_RAW_INT, 1.0),
                (msg_id::ATTITUDE, 4.0),
                (msg_id::LOCAL_POSITION_NED, 2.0),
                (msg_id::GLOBAL_POSITION_INT, 2.0),
                (msg_id::EKF_STATUS_REPORT, 1.0),
                (msg_id::ESTIMATOR_STATUS, 1.0),
                (msg_id::SIM_STATE, 10.0),
                (msg_id::NAMED_VALUE_FLOAT, 1.0),
            ],
            armed: true,
            mode: mode::GUIDED,
        }
    }
}

/// One received VPE, scored against truth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VpeSample {
    /// Arrival, s since boot.
    pub t_s: f64,
    /// The VPE position, m NED.
    pub pos_ned_m: [f64; 3],
    /// Truth at arrival, m NED.
    pub truth_ned_m: [f64; 3],
    /// Horizontal distance VPE − truth, m.
    pub err_h_m: f64,
    /// `reset_counter` sent.
    pub reset_counter: u8,
}

/// What the autopilot saw of the VPE stream.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct VpeStats {
    /// VPEs received.
    pub count: u64,
    /// Largest horizontal error, m.
    pub max_err_h_m: f64,
    /// Sum of squared horizontal errors, m² (for the RMS).
    pub sum_sq_err_h_m2: f64,
    /// The last VPE.
    pub last: Option<VpeSample>,
    /// `reset_counter` changes seen.
    pub resets: u64,
}

impl VpeStats {
    /// RMS horizontal error, m.
    pub fn rms_err_h_m(&self) -> Option<f64> {
        (self.count > 0).then(|| (self.sum_sq_err_h_m2 / self.count as f64).sqrt())
    }
}

/// Something that happened, for logs and tests.
#[derive(Debug, Clone, PartialEq)]
pub enum ApEvent {
    /// A command arrived and was answered.
    Command {
        /// Time, s.
        t_s: f64,
        /// MAV_CMD number.
        command: u32,
        /// param1.
        param1: f32,
        /// MAV_RESULT number sent.
        result: u8,
    },
    /// The active EKF source set changed.
    SourceSet {
        /// Time, s.
        t_s: f64,
        /// New set.
        set: u8,
    },
    /// The mode changed.
    Mode {
        /// Time, s.
        t_s: f64,
        /// New custom mode.
        mode: u32,
        /// Why (command, failsafe, script, landed).
        why: &'static str,
    },
    /// Armed state changed.
    Armed {
        /// Time, s.
        t_s: f64,
        /// Armed now.
        armed: bool,
    },
    /// A STATUSTEXT was sent.
    Text {
        /// Time, s.
        t_s: f64,
        /// Text.
        text: String,
    },
}

#[derive(Debug, Clone, Copy)]
struct Stream {
    interval_us: u64,
    next_us: u64,
}

#[derive(Debug, Clone, Copy)]
struct GuidedTarget {
    target: Target,
    received_us: u64,
    /// Only velocity/acceleration: times out.
    expires: bool,
}

/// The EKF-like estimator state.
#[derive(Debug, Clone)]
struct Ekf {
    source_set: u8,
    /// Estimate − truth, m NED.
    offset_ned_m: [f64; 3],
    last_fused_us: Option<u64>,
    /// Offset when fusion stopped, and the drift direction.
    unaided_base_ned_m: [f64; 3],
    drift_dir: [f64; 2],
    vpe_pending: Option<(u64, [f64; 3], u8)>,
    last_vpe_us: Option<u64>,
    last_reset_counter: Option<u8>,
    /// A large VPE jump without a reset is rejected until this time; then hard reset.
    reject_until_us: Option<u64>,
    pos_horiz_variance: f32,
    velocity_variance: f32,
    const_pos: Option<[f64; 3]>,
    failsafe: bool,
    failsafe_clear_at_us: Option<u64>,
    stopped_aiding: bool,
    lost_reported: bool,
    gps_noise_ned_m: [f64; 3],
    gps_noise_stage_m: [f64; 3],
    /// PX4: VPEs EKF2 fused beside GNSS (EKF2_EV_CTRL set: it does, whatever they hold).
    px4_ev_with_gnss: u64,
    /// PX4: the last EV fusion, µs (a start after a gap resets the position to EV).
    px4_ev_last_us: Option<u64>,
}

/// The autopilot model.
#[derive(Debug, Clone)]
pub struct Autopilot {
    cfg: AutopilotConfig,
    rng: SimRng,
    streams: BTreeMap<u32, Stream>,
    mode: u32,
    armed: bool,
    on_ground: bool,
    guided: Option<GuidedTarget>,
    hold_ned_m: Option<[f64; 3]>,
    yaw_hold_rad: Option<f64>,
    ekf: Ekf,
    vpe: VpeStats,
    events: Vec<ApEvent>,
    texts: Vec<(MavSeverity, String)>,
    script_done: usize,
    last_t_us: u64,
    last_truth: Option<TruthState>,
    setpoints: u64,
    seq_cmds: u64,
    /// Simulation time of the last boot, µs (boot time = t − this).
    boot_base_us: u64,
    reboots_done: usize,
    rebooting_until_us: u64,
}

fn hyp(a: [f64; 3], b: [f64; 3]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

impl Autopilot {
    /// A freshly booted autopilot.
    pub fn new(cfg: AutopilotConfig, mut rng: SimRng) -> Self {
        let mut streams = BTreeMap::new();
        for &(id, hz) in &cfg.default_rates {
            if hz > 0.0 {
                streams.insert(
                    id,
                    Stream {
                        interval_us: (1e6 / hz).round() as u64,
                        next_us: 0,
                    },
                );
            }
        }
        let a = rng.uniform() * 2.0 * std::f64::consts::PI;
        Self {
            mode: cfg.mode,
            armed: cfg.armed,
            rng,
            streams,
            on_ground: false,
            guided: None,
            hold_ned_m: None,
            yaw_hold_rad: None,
            ekf: Ekf {
                source_set: 1,
                offset_ned_m: [0.0; 3],
                last_fused_us: None,
                unaided_base_ned_m: [0.0; 3],
                drift_dir: [a.cos(), a.sin()],
                vpe_pending: None,
                last_vpe_us: None,
                last_reset_counter: None,
                reject_until_us: None,
                pos_horiz_variance: 0.01,
                velocity_variance: 0.01,
                const_pos: None,
                failsafe: false,
                failsafe_clear_at_us: None,
                stopped_aiding: false,
                lost_reported: false,
                gps_noise_ned_m: [0.0; 3],
                gps_noise_stage_m: [0.0; 3],
                px4_ev_with_gnss: 0,
                px4_ev_last_us: None,
            },
            vpe: VpeStats::default(),
            events: Vec::new(),
            texts: Vec::new(),
            script_done: 0,
            last_t_us: 0,
            last_truth: None,
            setpoints: 0,
            seq_cmds: 0,
            boot_base_us: 0,
            reboots_done: 0,
            rebooting_until_us: 0,
            cfg,
        }
    }

    fn t_s(t_us: u64) -> f64 {
        t_us as f64 * 1e-6
    }

    /// Current custom mode (ArduCopter numbering).
    pub fn mode(&self) -> u32 {
        self.mode
    }
    /// Armed?
    pub fn armed(&self) -> bool {
        self.armed
    }
    /// Active EKF source set.
    pub fn source_set(&self) -> u8 {
        self.ekf.source_set
    }
    /// EKF_STATUS_REPORT flags now.
    pub fn ekf_flags(&self) -> u16 {
        self.flags(self.last_t_us)
    }
    /// True while the GNSS has a fix (outside every scripted outage).
    pub fn gps_ok(&self, t_us: u64) -> bool {
        !self.cfg.gps_outages.iter().any(|o| o.contains_us(t_us))
    }
    /// VisOdom healthy: a VPE within the last 300 ms.
    pub fn visodom_healthy(&self, t_us: u64) -> bool {
        self.ekf
            .last_vpe_us
            .is_some_and(|l| t_us.saturating_sub(l) <= VISODOM_TIMEOUT_US)
    }
    /// The VPE stream scored against truth.
    pub fn vpe_stats(&self) -> &VpeStats {
        &self.vpe
    }
    /// Everything that happened so far (drained by [`Autopilot::take_events`]).
    pub fn take_events(&mut self) -> Vec<ApEvent> {
        std::mem::take(&mut self.events)
    }
    /// PX4: VPEs EKF2 fused while it also had GNSS. While the daemon tracks, its VPE is the
    /// EKF's own position: each one counted here is the EKF's output fed back as a measurement.
    pub fn px4_ev_fused_with_gnss(&self) -> u64 {
        self.ekf.px4_ev_with_gnss
    }
    /// SET_POSITION_TARGET_LOCAL_NED messages taken in GUIDED.
    pub fn setpoints_received(&self) -> u64 {
        self.setpoints
    }
    /// Estimate − truth, m NED (what the controller flies on).
    pub fn est_offset_ned_m(&self) -> [f64; 3] {
        self.ekf.offset_ned_m
    }
    /// The EKF's position now, m NED (truth + offset).
    pub fn ekf_pos_ned_m(&self) -> Option<[f64; 3]> {
        self.last_truth.map(|t| self.est_pos(&t))
    }
    /// Current interval of a stream, µs (None = off).
    pub fn stream_interval_us(&self, id: u32) -> Option<u64> {
        self.streams.get(&id).map(|s| s.interval_us)
    }
    fn text(&mut self, t_us: u64, sev: MavSeverity, text: impl Into<String>) {
        let text = text.into();
        self.events.push(ApEvent::Text {
            t_s: Self::t_s(t_us),
            text: text.clone(),
        });
        self.texts.push((sev, text));
    }

    fn set_mode(&mut self, t_us: u64, m: u32, why: &'static str) {
        if self.mode == m {
            return;
        }
        self.mode = m;
        self.guided = None;
        self.hold_ned_m = self.last_truth.map(|t| self.est_pos(&t));
        self.events.push(ApEvent::Mode {
            t_s: Self::t_s(t_us),
            mode: m,
            why,
        });
    }

    fn set_armed(&mut self, t_us: u64, armed: bool) {
        if self.armed != armed {
            self.armed = armed;
            self.events.push(ApEvent::Armed {
                t_s: Self::t_s(t_us),
                armed,
            });
        }
    }

    /// What the airframe should fly now (in the estimate frame).
    pub fn vehicle_target(&self, t_us: u64) -> Target {
        let hold = Target {
            pos_ned_m: self.hold_ned_m,
            yaw_rad: self.yaw_hold_rad,
            ..Default::default()
        };
        match self.mode {
            mode::GUIDED => match self.guided {
                Some(g)
                    if !(g.expires && t_us.saturating_sub(g.received_us) > GUIDED_TIMEOUT_US) =>
                {
                    g.target
                }
                Some(_) => Target {
                    // timed out: stop and hold where we are
                    pos_ned_m: None,
                    vel_ned_mps: Some([0.0; 3]),
                    acc_ned_mps2: None,
                    yaw_rad: self.yaw_hold_rad,
                },
                None => hold,
            },
            mode::LAND => {
                let alt = self.last_truth.map(|t| -t.pos_ned_m[2]).unwrap_or(0.0);
                let vz = if alt > 10.0 { 1.5 } else { 0.5 };
                let mut v = [0.0, 0.0, vz];
                let mut pos = None;
                if let (Some(h), true) = (self.hold_ned_m, self.has_position(t_us)) {
                    pos = Some(h);
                    v = [0.0, 0.0, vz];
                }
                Target {
                    pos_ned_m: pos.map(|p| {
                        // hold horizontal, descend: the vertical part comes from velocity
                        let z = self.last_truth.map(|t| self.est_pos(&t)[2]).unwrap_or(p[2]);
                        [p[0], p[1], z]
                    }),
                    vel_ned_mps: Some(v),
                    acc_ned_mps2: None,
                    yaw_rad: self.yaw_hold_rad,
                }
            }
            _ => hold,
        }
    }

    /// Tell the autopilot whether the airframe rests on the ground.
    pub fn set_on_ground(&mut self, t_us: u64, on_ground: bool) {
        if on_ground && !self.on_ground && self.mode == mode::LAND && self.armed {
            self.set_armed(t_us, false); // ArduCopter disarms after landing in LAND
        }
        self.on_ground = on_ground;
    }

    /// Advance the estimator and scripts to `t_us` with the current truth; emit due streams and
    /// queued texts into `out`. `imu` is the reading to send if an IMU stream is due.
    pub fn tick(
        &mut self,
        t_us: u64,
        truth: &TruthState,
        imu: &ImuReading,
        out: &mut Vec<MavMessage>,
    ) {
        let dt_s = t_us.saturating_sub(self.last_t_us) as f64 * 1e-6;
        self.last_t_us = t_us;
        if self.hold_ned_m.is_none() {
            self.hold_ned_m = Some(self.est_pos(truth));
        }
        if self.yaw_hold_rad.is_none() {
            self.yaw_hold_rad = Some(truth.rpy_rad[2]);
        }
        self.last_truth = Some(*truth);
        while let Some(&(at_s, m)) = self.cfg.mode_script.get(self.script_done) {
            if Self::t_s(t_us) < at_s {
                break;
            }
            self.script_done += 1;
            self.set_mode(t_us, m, "script");
        }
        if let Some(&at_s) = self.cfg.reboots_s.get(self.reboots_done) {
            if Self::t_s(t_us) >= at_s {
                self.reboots_done += 1;
                self.reboot(t_us);
            }
        }
        self.update_ekf(t_us, dt_s, truth);
        if t_us < self.rebooting_until_us {
            self.texts.clear();
            return;
        }
        let imu = ImuReading {
            t_us: imu.t_us.saturating_sub(self.boot_base_us),
            ..*imu
        };
        self.emit_streams(t_us, truth, &imu, out);
        for (sev, text) in std::mem::take(&mut self.texts) {
            out.push(MavMessage::STATUSTEXT(apm::STATUSTEXT_DATA {
                severity: sev,
                text: text.as_str().into(),
                id: 0,
                chunk_seq: 0,
            }));
        }
    }

    /// True while a scripted reboot keeps the autopilot silent.
    pub fn rebooting(&self, t_us: u64) -> bool {
        t_us < self.rebooting_until_us
    }
}

#[cfg(test)]
mod tests;
