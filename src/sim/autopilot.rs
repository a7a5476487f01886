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

/// ArduCopter custom modes.
pub mod mode {
    /// STABILIZE.
    pub const STABILIZE: u32 = 0;
    /// ALT_HOLD.
    pub const ALT_HOLD: u32 = 2;
    /// AUTO.
    pub const AUTO: u32 = 3;
    /// GUIDED (PX4: OFFBOARD).
    pub const GUIDED: u32 = 4;
    /// LOITER (PX4: AUTO.LOITER).
    pub const LOITER: u32 = 5;
    /// RTL.
    pub const RTL: u32 = 6;
    /// LAND (PX4: AUTO.LAND).
    pub const LAND: u32 = 9;
    /// POSHOLD (PX4: POSCTL).
    pub const POSHOLD: u32 = 16;
    /// GUIDED_NOGPS.
    pub const GUIDED_NOGPS: u32 = 20;

    /// Modes ArduCopter accepts here.
    pub fn known(m: u32) -> bool {
        matches!(
            m,
            STABILIZE | ALT_HOLD | AUTO | GUIDED | LOITER | RTL | LAND | POSHOLD | GUIDED_NOGPS
        )
    }
    /// Modes that need a horizontal position estimate.
    pub fn needs_position(m: u32) -> bool {
        matches!(m, AUTO | GUIDED | LOITER | RTL | POSHOLD)
    }
    /// Short name for logs.
    pub fn name(m: u32) -> &'static str {
        match m {
            STABILIZE => "STABILIZE",
            ALT_HOLD => "ALT_HOLD",
            AUTO => "AUTO",
            GUIDED => "GUIDED",
            LOITER => "LOITER",
            RTL => "RTL",
            LAND => "LAND",
            POSHOLD => "POSHOLD",
            GUIDED_NOGPS => "GUIDED_NOGPS",
            _ => "?",
        }
    }
}

/// MAVLink message ids the simulator can stream.
pub mod msg_id {
    /// HEARTBEAT.
    pub const HEARTBEAT: u32 = 0;
    /// SYS_STATUS.
    pub const SYS_STATUS: u32 = 1;
    /// SYSTEM_TIME.
    pub const SYSTEM_TIME: u32 = 2;
    /// GPS_RAW_INT.
    pub const GPS_RAW_INT: u32 = 24;
    /// SCALED_IMU.
    pub const SCALED_IMU: u32 = 26;
    /// RAW_IMU.
    pub const RAW_IMU: u32 = 27;
    /// ATTITUDE.
    pub const ATTITUDE: u32 = 30;
    /// LOCAL_POSITION_NED.
    pub const LOCAL_POSITION_NED: u32 = 32;
    /// GLOBAL_POSITION_INT.
    pub const GLOBAL_POSITION_INT: u32 = 33;
    /// RC_CHANNELS.
    pub const RC_CHANNELS: u32 = 65;
    /// HIGHRES_IMU.
    pub const HIGHRES_IMU: u32 = 105;
    /// SIM_STATE (ArduPilot SITL truth).
    pub const SIM_STATE: u32 = 108;
    /// EKF_STATUS_REPORT.
    pub const EKF_STATUS_REPORT: u32 = 193;
    /// ESTIMATOR_STATUS.
    pub const ESTIMATOR_STATUS: u32 = 230;
    /// MESSAGE_INTERVAL.
    pub const MESSAGE_INTERVAL: u32 = 244;
    /// NAMED_VALUE_FLOAT (the simulator's `VPE_ERR`: last VPE's horizontal distance to truth, m).
    pub const NAMED_VALUE_FLOAT: u32 = 251;
}

/// Command numbers handled.
pub mod cmd {
    /// MAV_CMD_NAV_TAKEOFF.
    pub const NAV_TAKEOFF: u32 = 22;
    /// MAV_CMD_DO_SET_MODE.
    pub const DO_SET_MODE: u32 = 176;
    /// MAV_CMD_COMPONENT_ARM_DISARM.
    pub const ARM_DISARM: u32 = 400;
    /// MAV_CMD_SET_MESSAGE_INTERVAL.
    pub const SET_MESSAGE_INTERVAL: u32 = 511;
    /// MAV_CMD_REQUEST_MESSAGE.
    pub const REQUEST_MESSAGE: u32 = 512;
    /// MAV_CMD_SET_EKF_SOURCE_SET.
    pub const SET_EKF_SOURCE_SET: u32 = 42007;
}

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
    /// Seconds the EKF has been without a usable position source (0 while fusing).
    pub fn unaided_s(&self, t_us: u64) -> f64 {
        match self.ekf.last_fused_us {
            Some(l) => t_us.saturating_sub(l) as f64 * 1e-6,
            None => Self::t_s(t_us),
        }
    }

    /// The unaided drift (horizontal, m NED) `dt_s` after fusion stopped.
    pub fn drift_ned_m(&self, dt_s: f64) -> [f64; 3] {
        let d = self.cfg.unaided_drift_m_per_s3 * dt_s.max(0.0).powi(3);
        [d * self.ekf.drift_dir[0], d * self.ekf.drift_dir[1], 0.0]
    }

    fn est_pos(&self, truth: &TruthState) -> [f64; 3] {
        let mut p = [0.0; 3];
        for (k, pk) in p.iter_mut().enumerate() {
            *pk = truth.pos_ned_m[k] + self.ekf.offset_ned_m[k];
        }
        p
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

    fn flags(&self, t_us: u64) -> u16 {
        if self.ekf.last_fused_us.is_none() {
            return EKF_FLAGS_CONST_POS;
        }
        let u = (self.unaided_s(t_us) * 1e6) as u64;
        if u >= STOP_AIDING_AFTER_US {
            EKF_FLAGS_CONST_POS
        } else if u >= POS_LOST_AFTER_US {
            EKF_FLAGS_LOST
        } else {
            EKF_FLAGS_AIDING
        }
    }

    fn has_position(&self, t_us: u64) -> bool {
        self.flags(t_us) & 0x10 != 0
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

    fn update_ekf(&mut self, t_us: u64, dt_s: f64, truth: &TruthState) {
        let gps_ok = self.gps_ok(t_us);
        let was_unaided_s = self.unaided_s(t_us);
        let was_stopped = self.ekf.stopped_aiding;
        // GPS/EKF noise: white noise through two first-order lags (τ 1 s each), so the
        // estimate wanders smoothly like a real EKF instead of jittering the controller
        let a = (dt_s / 1.0).min(1.0);
        let gain = if a > 0.0 {
            (4.0 / a).sqrt().min(100.0)
        } else {
            0.0
        };
        for k in 0..3 {
            let n = self.rng.normal() * self.cfg.ekf_noise_m * gain;
            self.ekf.gps_noise_stage_m[k] += (n - self.ekf.gps_noise_stage_m[k]) * a;
            self.ekf.gps_noise_ned_m[k] +=
                (self.ekf.gps_noise_stage_m[k] - self.ekf.gps_noise_ned_m[k]) * a;
        }
        let vpe = self.ekf.vpe_pending.take();
        let mut fused = false;
        let mut hard = false;
        let mut target = self.ekf.offset_ned_m;
        let mut tau_s = 0.03;
        // PX4 EKF2 (EKF2_EV_CTRL set) fuses external vision beside GPS, no source switch:
        // modelled as GPS while there is a fix (the VPE counted as fused beside it), the VPE
        // otherwise; EV taking over after a gap resets the position to the VPE (PX4 SITL:
        // EKF2 resets to EV when it drops GNSS, about 7 s after the fix went; here at once)
        let px4_ev_start = self.cfg.flavor == Flavor::Px4
            && self
                .ekf
                .px4_ev_last_us
                .is_none_or(|l| t_us.saturating_sub(l) > VISODOM_TIMEOUT_US);
        if self.cfg.flavor == Flavor::Px4 && self.cfg.visodom && gps_ok && vpe.is_some() {
            self.ekf.px4_ev_with_gnss += 1;
        }
        let set = match self.cfg.flavor {
            Flavor::Px4 if !gps_ok && self.cfg.visodom => 2,
            Flavor::Px4 => 1,
            Flavor::ArduPilot => self.ekf.source_set,
        };
        match set {
            2 if self.cfg.extnav_buffers => {
                if let Some((_, p, rc)) = vpe {
                    fused = true;
                    let new_off = [
                        p[0] - truth.pos_ned_m[0],
                        p[1] - truth.pos_ned_m[1],
                        p[2] - truth.pos_ned_m[2],
                    ];
                    let reset = self.ekf.last_reset_counter.is_some_and(|l| l != rc);
                    self.ekf.last_reset_counter = Some(rc);
                    let jump = hyp(new_off, self.ekf.offset_ned_m);
                    if self.cfg.flavor == Flavor::Px4 {
                        // EKF2 resets to EV at a start and at a reset_counter change
                        hard = px4_ev_start || reset;
                        self.ekf.px4_ev_last_us = Some(t_us);
                    } else if reset || self.ekf.const_pos.is_some() {
                        hard = true;
                        self.ekf.reject_until_us = None;
                    } else if let Some(until) = self.ekf.reject_until_us {
                        if t_us >= until {
                            hard = true;
                            self.ekf.reject_until_us = None;
                        } else {
                            fused = false; // still rejecting
                        }
                    } else if jump > 5.0 && self.ekf.last_fused_us.is_some() {
                        self.ekf.reject_until_us = Some(t_us + 6_000_000);
                        fused = false;
                    } else if jump > 0.5 {
                        tau_s = 0.5; // taken in over about 1.5 s
                    }
                    target = new_off;
                }
            }
            2 => {}
            _ => {
                if gps_ok {
                    fused = true;
                    target = self.ekf.gps_noise_ned_m;
                }
            }
        }
        // VPE z is ignored with EK3_SRCn_POSZ = baro, except when the EKF comes back from
        // "stopped aiding" through ExtNav: then it resets its height to the VPE z (measured)
        if fused && set == 2 && !was_stopped {
            target[2] = self.ekf.gps_noise_ned_m[2];
        }
        if fused {
            if was_unaided_s * 1e6 >= POS_LOST_AFTER_US as f64 && self.ekf.last_fused_us.is_some() {
                self.ekf.failsafe_clear_at_us = Some(t_us + FAILSAFE_CLEAR_AFTER_US);
            }
            if was_stopped && set == 2 {
                let p = [
                    truth.pos_ned_m[0] + target[0],
                    truth.pos_ned_m[1] + target[1],
                    truth.pos_ned_m[2] + target[2],
                ];
                self.text(
                    t_us,
                    MavSeverity::MAV_SEVERITY_INFO,
                    "EKF3 IMU0 is using external nav data",
                );
                self.text(
                    t_us,
                    MavSeverity::MAV_SEVERITY_INFO,
                    format!(
                        "EKF3 IMU0 initial pos NED = {:.1},{:.1},{:.1} (m)",
                        p[0], p[1], p[2]
                    ),
                );
            }
            self.ekf.stopped_aiding = false;
            self.ekf.lost_reported = false;
            self.ekf.const_pos = None;
            // each fusion pulls towards its measurement over the time since the last one
            let since_s = self
                .ekf
                .last_fused_us
                .map(|l| t_us.saturating_sub(l) as f64 * 1e-6)
                .unwrap_or(dt_s)
                .max(dt_s);
            let w = if hard {
                1.0
            } else {
                (since_s / tau_s).min(1.0)
            };
            for (o, t) in self.ekf.offset_ned_m.iter_mut().zip(target) {
                *o += (t - *o) * w;
            }
            self.ekf.last_fused_us = Some(t_us);
            self.ekf.unaided_base_ned_m = self.ekf.offset_ned_m;
            self.ekf.pos_horiz_variance = (0.002 + 0.045 * self.rng.uniform()) as f32;
            self.ekf.velocity_variance = (0.005 + 0.04 * self.rng.uniform()) as f32;
        } else if let Some(last) = self.ekf.last_fused_us {
            let u_us = t_us.saturating_sub(last);
            let u_s = u_us as f64 * 1e-6;
            let d = self.drift_ned_m(u_s);
            if u_us >= STOP_AIDING_AFTER_US {
                if self.ekf.const_pos.is_none() {
                    self.ekf.const_pos = Some(self.est_pos(truth));
                }
                if !self.ekf.stopped_aiding {
                    self.ekf.stopped_aiding = true;
                    self.text(
                        t_us,
                        MavSeverity::MAV_SEVERITY_INFO,
                        "EKF3 IMU0 stopped aiding",
                    );
                    self.text(
                        t_us,
                        MavSeverity::MAV_SEVERITY_INFO,
                        "EKF3 IMU1 stopped aiding",
                    );
                }
                let c = self.ekf.const_pos.unwrap_or(truth.pos_ned_m);
                self.ekf.offset_ned_m[0] = c[0] - truth.pos_ned_m[0];
                self.ekf.offset_ned_m[1] = c[1] - truth.pos_ned_m[1];
            } else {
                self.ekf.offset_ned_m[0] = self.ekf.unaided_base_ned_m[0] + d[0];
                self.ekf.offset_ned_m[1] = self.ekf.unaided_base_ned_m[1] + d[1];
            }
            if u_us >= POS_LOST_AFTER_US && !self.ekf.lost_reported {
                self.ekf.lost_reported = true;
            }
            if u_us >= FAILSAFE_AFTER_US && !self.ekf.failsafe {
                self.ekf.failsafe = true;
                self.ekf.failsafe_clear_at_us = None;
                self.text(t_us, MavSeverity::MAV_SEVERITY_CRITICAL, "EKF variance");
                if self.armed && self.mode != mode::LAND {
                    self.set_mode(t_us, mode::LAND, "EKF failsafe");
                    self.text(
                        t_us,
                        MavSeverity::MAV_SEVERITY_CRITICAL,
                        "EKF Failsafe: changed to LAND Mode",
                    );
                }
            }
        }
        if let Some(at) = self.ekf.failsafe_clear_at_us {
            if t_us >= at && self.ekf.failsafe {
                self.ekf.failsafe = false;
                self.ekf.failsafe_clear_at_us = None;
                self.text(
                    t_us,
                    MavSeverity::MAV_SEVERITY_CRITICAL,
                    "EKF Failsafe Cleared",
                );
            }
        }
    }

    /// Reboot now: silent for a while, then boot time from 0, default streams, EKF on set 1.
    fn reboot(&mut self, t_us: u64) {
        self.rebooting_until_us = t_us + REBOOT_SILENCE_US;
        self.boot_base_us = self.rebooting_until_us;
        self.streams.clear();
        for &(id, hz) in &self.cfg.default_rates {
            if hz > 0.0 {
                self.streams.insert(
                    id,
                    Stream {
                        interval_us: (1e6 / hz).round() as u64,
                        next_us: self.rebooting_until_us,
                    },
                );
            }
        }
        self.ekf.source_set = 1;
        self.ekf.last_vpe_us = None;
        self.ekf.last_reset_counter = None;
        self.events.push(ApEvent::Text {
            t_s: Self::t_s(t_us),
            text: "(rebooting)".into(),
        });
    }

    /// True while a scripted reboot keeps the autopilot silent.
    pub fn rebooting(&self, t_us: u64) -> bool {
        t_us < self.rebooting_until_us
    }

    /// Take one received message from (`from_system`, `from_component`); replies go to `out`.
    pub fn handle(
        &mut self,
        t_us: u64,
        from_system: u8,
        from_component: u8,
        msg: &MavMessage,
        out: &mut Vec<MavMessage>,
    ) {
        if self.rebooting(t_us) {
            return;
        }
        match msg {
            MavMessage::COMMAND_LONG(c) => {
                if !self.for_us(c.target_system, c.target_component) {
                    return;
                }
                let p = [
                    c.param1, c.param2, c.param3, c.param4, c.param5, c.param6, c.param7,
                ];
                self.command(t_us, from_system, from_component, c.command as u32, p, out);
            }
            MavMessage::COMMAND_INT(c) => {
                if !self.for_us(c.target_system, c.target_component) {
                    return;
                }
                let p = [
                    c.param1, c.param2, c.param3, c.param4, c.x as f32, c.y as f32, c.z,
                ];
                self.command(t_us, from_system, from_component, c.command as u32, p, out);
            }
            #[allow(deprecated)] // ArduCopter still honours SET_MODE
            MavMessage::SET_MODE(m) if m.target_system == self.cfg.system_id => {
                let _ = self.try_mode(t_us, m.custom_mode, "SET_MODE");
            }
            MavMessage::VISION_POSITION_ESTIMATE(v) => self.on_vpe(t_us, v),
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(s)
                if self.for_us(s.target_system, s.target_component) =>
            {
                self.on_setpoint(t_us, s);
            }
            MavMessage::TIMESYNC(ts) if ts.tc1 == 0 => {
                out.push(MavMessage::TIMESYNC(apm::TIMESYNC_DATA {
                    tc1: t_us as i64 * 1000,
                    ts1: ts.ts1,
                    target_system: from_system,
                    target_component: from_component,
                }));
            }
            _ => {}
        }
    }

    fn for_us(&self, sys: u8, comp: u8) -> bool {
        (sys == 0 || sys == self.cfg.system_id) && (comp == 0 || comp == self.cfg.component_id)
    }

    fn on_vpe(&mut self, t_us: u64, v: &apm::VISION_POSITION_ESTIMATE_DATA) {
        let p = [v.x as f64, v.y as f64, v.z as f64];
        if !p.iter().all(|x| x.is_finite()) {
            return;
        }
        if !self.cfg.visodom {
            return;
        }
        let truth = self.last_truth.map(|t| t.pos_ned_m).unwrap_or([0.0; 3]);
        let err = hyp(p, truth);
        if let Some(l) = self.vpe.last {
            if l.reset_counter != v.reset_counter {
                self.vpe.resets += 1;
            }
        }
        self.vpe.count += 1;
        self.vpe.max_err_h_m = self.vpe.max_err_h_m.max(err);
        self.vpe.sum_sq_err_h_m2 += err * err;
        self.vpe.last = Some(VpeSample {
            t_s: Self::t_s(t_us),
            pos_ned_m: p,
            truth_ned_m: truth,
            err_h_m: err,
            reset_counter: v.reset_counter,
        });
        // EKF3 drops ext-nav samples closer than 20 ms apart
        if self
            .ekf
            .last_vpe_us
            .is_some_and(|l| t_us.saturating_sub(l) < 20_000)
        {
            return;
        }
        self.ekf.last_vpe_us = Some(t_us);
        self.ekf.vpe_pending = Some((t_us, p, v.reset_counter));
    }

    fn on_setpoint(&mut self, t_us: u64, s: &apm::SET_POSITION_TARGET_LOCAL_NED_DATA) {
        if self.mode != mode::GUIDED || s.coordinate_frame as u32 != 1 {
            return;
        }
        let m = s.type_mask.bits();
        let f3 = |a: f32, b: f32, c: f32| {
            let v = [a as f64, b as f64, c as f64];
            v.iter().all(|x| x.is_finite()).then_some(v)
        };
        let pos = (m & 0x7 == 0).then(|| f3(s.x, s.y, s.z)).flatten();
        let vel = (m & 0x38 == 0).then(|| f3(s.vx, s.vy, s.vz)).flatten();
        let acc = (m & 0x1c0 == 0).then(|| f3(s.afx, s.afy, s.afz)).flatten();
        let yaw = if m & 0x400 == 0 && s.yaw.is_finite() {
            Some(s.yaw as f64)
        } else if m & 0x800 != 0 {
            // yaw and yaw rate ignored: ArduCopter points the nose along the velocity
            vel.filter(|v| v[0].hypot(v[1]) > 0.5)
                .map(|v| v[1].atan2(v[0]))
                .or(self.yaw_hold_rad)
        } else {
            self.yaw_hold_rad
        };
        if pos.is_none() && vel.is_none() && acc.is_none() {
            return;
        }
        if let Some(y) = yaw {
            self.yaw_hold_rad = Some(y);
        }
        self.setpoints += 1;
        self.guided = Some(GuidedTarget {
            target: Target {
                pos_ned_m: pos,
                vel_ned_mps: vel,
                acc_ned_mps2: acc,
                yaw_rad: yaw,
            },
            received_us: t_us,
            expires: pos.is_none(),
        });
    }

    fn try_mode(&mut self, t_us: u64, m: u32, why: &'static str) -> MavResult {
        if !mode::known(m) {
            return MavResult::MAV_RESULT_DENIED;
        }
        if mode::needs_position(m) && !self.has_position(t_us) {
            return MavResult::MAV_RESULT_FAILED;
        }
        self.set_mode(t_us, m, why);
        MavResult::MAV_RESULT_ACCEPTED
    }

    fn px4_to_mode(main: u32, sub: u32) -> u32 {
        match (main, sub) {
            (6, _) => mode::GUIDED,
            (4, 6) => mode::LAND,
            (4, 3) => mode::LOITER,
            (4, 5) => mode::RTL,
            (3, _) => mode::POSHOLD,
            (2, _) => mode::ALT_HOLD,
            _ => mode::STABILIZE,
        }
    }

    fn mode_to_px4(m: u32) -> u32 {
        let (main, sub) = match m {
            mode::GUIDED => (6, 0),
            mode::LAND => (4, 6),
            mode::LOITER => (4, 3),
            mode::RTL => (4, 5),
            mode::POSHOLD => (3, 0),
            mode::ALT_HOLD => (2, 0),
            _ => (7, 0),
        };
        (main << 16) | (sub << 24)
    }

    fn command(
        &mut self,
        t_us: u64,
        from_system: u8,
        from_component: u8,
        command: u32,
        p: [f32; 7],
        out: &mut Vec<MavMessage>,
    ) {
        self.seq_cmds += 1;
        let ap = self.cfg.flavor == Flavor::ArduPilot;
        let result = match command {
            cmd::SET_MESSAGE_INTERVAL => self.set_interval(t_us, p[0], p[1]),
            cmd::REQUEST_MESSAGE if p[0] as u32 == msg_id::MESSAGE_INTERVAL => {
                let id = p[1] as u32;
                let interval_us = self
                    .streams
                    .get(&id)
                    .map(|s| s.interval_us as i32)
                    .unwrap_or(-1);
                out.push(MavMessage::MESSAGE_INTERVAL(apm::MESSAGE_INTERVAL_DATA {
                    interval_us,
                    message_id: id as u16,
                }));
                MavResult::MAV_RESULT_ACCEPTED
            }
            cmd::SET_EKF_SOURCE_SET if ap => {
                let set = p[0].round();
                if (1.0..=3.0).contains(&set) {
                    let set = set as u8;
                    if set != self.ekf.source_set {
                        self.ekf.source_set = set;
                        self.events.push(ApEvent::SourceSet {
                            t_s: Self::t_s(t_us),
                            set,
                        });
                    }
                    MavResult::MAV_RESULT_ACCEPTED // even when set 2 cannot fuse
                } else {
                    MavResult::MAV_RESULT_DENIED
                }
            }
            cmd::DO_SET_MODE => {
                let m = if ap {
                    p[1] as u32
                } else {
                    Self::px4_to_mode(p[1] as u32, p[2] as u32)
                };
                self.try_mode(t_us, m, "command")
            }
            cmd::ARM_DISARM => {
                if p[0] >= 0.5 {
                    if self.armed {
                        MavResult::MAV_RESULT_ACCEPTED
                    } else if ap && self.cfg.visodom && !self.visodom_healthy(t_us) {
                        self.text(
                            t_us,
                            MavSeverity::MAV_SEVERITY_CRITICAL,
                            "PreArm: VisOdom: not healthy",
                        );
                        MavResult::MAV_RESULT_FAILED
                    } else if mode::needs_position(self.mode) && !self.has_position(t_us) {
                        self.text(
                            t_us,
                            MavSeverity::MAV_SEVERITY_CRITICAL,
                            "PreArm: Need Position Estimate",
                        );
                        MavResult::MAV_RESULT_FAILED
                    } else {
                        self.set_armed(t_us, true);
                        MavResult::MAV_RESULT_ACCEPTED
                    }
                } else if self.on_ground || p[1] as i32 == 21196 {
                    self.set_armed(t_us, false);
                    MavResult::MAV_RESULT_ACCEPTED
                } else {
                    MavResult::MAV_RESULT_FAILED
                }
            }
            cmd::NAV_TAKEOFF => {
                if self.armed && self.mode == mode::GUIDED && self.on_ground {
                    let alt = if p[6].is_finite() { p[6] as f64 } else { 0.0 };
                    if let Some(t) = self.last_truth {
                        let e = self.est_pos(&t);
                        self.guided = Some(GuidedTarget {
                            target: Target {
                                pos_ned_m: Some([e[0], e[1], -alt.abs()]),
                                yaw_rad: self.yaw_hold_rad,
                                ..Default::default()
                            },
                            received_us: t_us,
                            expires: false,
                        });
                    }
                    MavResult::MAV_RESULT_ACCEPTED
                } else {
                    MavResult::MAV_RESULT_FAILED
                }
            }
            _ => MavResult::MAV_RESULT_UNSUPPORTED,
        };
        self.events.push(ApEvent::Command {
            t_s: Self::t_s(t_us),
            command,
            param1: p[0],
            result: result as u8,
        });
        if let Some(c) = MavCmd::from_u32(command) {
            out.push(MavMessage::COMMAND_ACK(apm::COMMAND_ACK_DATA {
                command: c,
                result,
                progress: 0,
                result_param2: 0,
                target_system: from_system,
                target_component: from_component,
            }));
        }
    }

    fn supported(&self, id: u32) -> bool {
        use msg_id::*;
        match self.cfg.flavor {
            Flavor::ArduPilot => matches!(
                id,
                HEARTBEAT
                    | SYS_STATUS
                    | SYSTEM_TIME
                    | GPS_RAW_INT
                    | SCALED_IMU
                    | RAW_IMU
                    | ATTITUDE
                    | LOCAL_POSITION_NED
                    | GLOBAL_POSITION_INT
                    | RC_CHANNELS
                    | SIM_STATE
                    | EKF_STATUS_REPORT
                    | NAMED_VALUE_FLOAT
            ),
            Flavor::Px4 => matches!(
                id,
                HEARTBEAT
                    | SYS_STATUS
                    | SYSTEM_TIME
                    | GPS_RAW_INT
                    | SCALED_IMU
                    | ATTITUDE
                    | LOCAL_POSITION_NED
                    | GLOBAL_POSITION_INT
                    | RC_CHANNELS
                    | HIGHRES_IMU
                    | ESTIMATOR_STATUS
                    | NAMED_VALUE_FLOAT
            ),
        }
    }

    fn set_interval(&mut self, t_us: u64, id: f32, interval: f32) -> MavResult {
        if !id.is_finite() || !interval.is_finite() || id < 0.0 {
            return MavResult::MAV_RESULT_DENIED;
        }
        let id = id as u32;
        if !self.supported(id) {
            if self.cfg.flavor == Flavor::ArduPilot {
                self.text(
                    t_us,
                    MavSeverity::MAV_SEVERITY_INFO,
                    format!("No ap_message for mavlink id ({id})"),
                );
            }
            return MavResult::MAV_RESULT_DENIED;
        }
        let interval = interval as i64;
        if interval < 0 {
            self.streams.remove(&id);
            return MavResult::MAV_RESULT_ACCEPTED;
        }
        let us = if interval == 0 {
            let hz = self
                .cfg
                .default_rates
                .iter()
                .find(|(i, _)| *i == id)
                .map(|(_, hz)| *hz)
                .unwrap_or(0.0);
            if hz <= 0.0 {
                self.streams.remove(&id);
                return MavResult::MAV_RESULT_ACCEPTED;
            }
            (1e6 / hz) as u64
        } else {
            (interval as u64).max((1e6 / self.cfg.max_stream_hz) as u64)
        };
        self.streams.insert(
            id,
            Stream {
                interval_us: us,
                next_us: t_us,
            },
        );
        MavResult::MAV_RESULT_ACCEPTED
    }

    fn emit_streams(
        &mut self,
        t_us: u64,
        truth: &TruthState,
        imu: &ImuReading,
        out: &mut Vec<MavMessage>,
    ) {
        let due: Vec<u32> = self
            .streams
            .iter_mut()
            .filter_map(|(&id, s)| {
                if t_us < s.next_us {
                    return None;
                }
                s.next_us += s.interval_us;
                if s.next_us <= t_us {
                    s.next_us = t_us + s.interval_us; // fell behind: do not burst
                }
                Some(id)
            })
            .collect();
        for id in due {
            if let Some(m) = self.message(id, t_us, truth, imu) {
                out.push(m);
            }
        }
    }

    fn message(
        &mut self,
        id: u32,
        t_us: u64,
        truth: &TruthState,
        imu: &ImuReading,
    ) -> Option<MavMessage> {
        let ap = self.cfg.flavor == Flavor::ArduPilot;
        let boot_us = t_us.saturating_sub(self.boot_base_us);
        let boot_ms = (boot_us / 1000) as u32;
        let est = self.est_pos(truth);
        Some(match id {
            msg_id::HEARTBEAT => {
                let mut base = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
                    | MavModeFlag::MAV_MODE_FLAG_STABILIZE_ENABLED;
                if self.mode == mode::GUIDED {
                    base |= MavModeFlag::MAV_MODE_FLAG_GUIDED_ENABLED;
                }
                if self.armed {
                    base |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
                }
                MavMessage::HEARTBEAT(apm::HEARTBEAT_DATA {
                    custom_mode: if ap {
                        self.mode
                    } else {
                        Self::mode_to_px4(self.mode)
                    },
                    mavtype: MavType::MAV_TYPE_QUADROTOR,
                    autopilot: if ap {
                        MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA
                    } else {
                        MavAutopilot::MAV_AUTOPILOT_PX4
                    },
                    base_mode: base,
                    system_status: if self.ekf.failsafe {
                        MavState::MAV_STATE_CRITICAL
                    } else if self.armed {
                        MavState::MAV_STATE_ACTIVE
                    } else {
                        MavState::MAV_STATE_STANDBY
                    },
                    mavlink_version: 3,
                })
            }
            msg_id::SYS_STATUS => {
                let base = MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_GYRO
                    | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_ACCEL
                    | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_MAG
                    | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
                    | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_GPS
                    | MavSysStatusSensor::MAV_SYS_STATUS_AHRS;
                let vis = MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_VISION_POSITION;
                let present = if self.cfg.visodom { base | vis } else { base };
                let mut health = base;
                if !self.gps_ok(t_us) {
                    health.remove(MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_GPS);
                }
                if self.ekf.failsafe {
                    health.remove(MavSysStatusSensor::MAV_SYS_STATUS_AHRS);
                }
                if self.cfg.visodom && self.visodom_healthy(t_us) {
                    health |= vis;
                }
                MavMessage::SYS_STATUS(apm::SYS_STATUS_DATA {
                    onboard_control_sensors_present: present,
                    onboard_control_sensors_enabled: present,
                    onboard_control_sensors_health: health,
                    load: 200,
                    voltage_battery: 12_600,
                    current_battery: 1500,
                    battery_remaining: 80,
                    ..Default::default()
                })
            }
            msg_id::SYSTEM_TIME => MavMessage::SYSTEM_TIME(apm::SYSTEM_TIME_DATA {
                // a fixed, plausible UNIX epoch at boot (2026-12-12T09:00:00Z) plus sim time
                time_unix_usec: 1_796_979_600_000_000 + t_us,
                time_boot_ms: boot_ms,
            }),
            msg_id::GPS_RAW_INT => {
                let ok = self.gps_ok(t_us);
                let gp = [
                    truth.pos_ned_m[0] + self.ekf.gps_noise_ned_m[0] * 2.0,
                    truth.pos_ned_m[1] + self.ekf.gps_noise_ned_m[1] * 2.0,
                    truth.pos_ned_m[2],
                ];
                let (lat, lon, alt) = self.ned_to_global(gp);
                let v = truth.vel_ned_mps;
                let spd = v[0].hypot(v[1]);
                MavMessage::GPS_RAW_INT(apm::GPS_RAW_INT_DATA {
                    time_usec: boot_us,
                    lat: if ok { (lat * 1e7).round() as i32 } else { 0 },
                    lon: if ok { (lon * 1e7).round() as i32 } else { 0 },
                    alt: if ok { (alt * 1e3).round() as i32 } else { 0 },
                    eph: if ok { 70 } else { 9999 },
                    epv: if ok { 110 } else { 9999 },
                    vel: if ok {
                        (spd * 100.0).round().min(65534.0) as u16
                    } else {
                        0
                    },
                    cog: if ok {
                        ((v[1].atan2(v[0]).to_degrees().rem_euclid(360.0)) * 100.0) as u16
                    } else {
                        0
                    },
                    fix_type: if ok {
                        GpsFixType::GPS_FIX_TYPE_3D_FIX
                    } else {
                        GpsFixType::GPS_FIX_TYPE_NO_FIX
                    },
                    satellites_visible: if ok { 14 } else { 0 },
                    alt_ellipsoid: if ok { (alt * 1e3).round() as i32 } else { 0 },
                    h_acc: if ok { 300 } else { 0 },
                    v_acc: if ok { 500 } else { 0 },
                    vel_acc: if ok { 100 } else { 0 },
                    hdg_acc: 0,
                    yaw: 0,
                })
            }
            msg_id::RAW_IMU => MavMessage::RAW_IMU(to_raw_imu(imu)),
            msg_id::SCALED_IMU => {
                let r = to_raw_imu(imu);
                MavMessage::SCALED_IMU(apm::SCALED_IMU_DATA {
                    time_boot_ms: (imu.t_us / 1000) as u32,
                    xacc: r.xacc,
                    yacc: r.yacc,
                    zacc: r.zacc,
                    xgyro: r.xgyro,
                    ygyro: r.ygyro,
                    zgyro: r.zgyro,
                    xmag: 0,
                    ymag: 0,
                    zmag: 0,
                    temperature: 4500,
                })
            }
            msg_id::HIGHRES_IMU => MavMessage::HIGHRES_IMU(to_highres_imu(imu)),
            msg_id::ATTITUDE => MavMessage::ATTITUDE(apm::ATTITUDE_DATA {
                time_boot_ms: boot_ms,
                roll: truth.rpy_rad[0] as f32,
                pitch: truth.rpy_rad[1] as f32,
                yaw: truth.rpy_rad[2] as f32,
                rollspeed: truth.rate_frd_rps[0] as f32,
                pitchspeed: truth.rate_frd_rps[1] as f32,
                yawspeed: truth.rate_frd_rps[2] as f32,
            }),
            msg_id::LOCAL_POSITION_NED => {
                MavMessage::LOCAL_POSITION_NED(apm::LOCAL_POSITION_NED_DATA {
                    time_boot_ms: boot_ms,
                    x: est[0] as f32,
                    y: est[1] as f32,
                    z: est[2] as f32,
                    vx: truth.vel_ned_mps[0] as f32,
                    vy: truth.vel_ned_mps[1] as f32,
                    vz: truth.vel_ned_mps[2] as f32,
                })
            }
            msg_id::GLOBAL_POSITION_INT => {
                let (lat, lon, alt) = self.ned_to_global(est);
                MavMessage::GLOBAL_POSITION_INT(apm::GLOBAL_POSITION_INT_DATA {
                    time_boot_ms: boot_ms,
                    lat: (lat * 1e7).round() as i32,
                    lon: (lon * 1e7).round() as i32,
                    alt: (alt * 1e3).round() as i32,
                    relative_alt: (-est[2] * 1e3).round() as i32,
                    vx: (truth.vel_ned_mps[0] * 100.0) as i16,
                    vy: (truth.vel_ned_mps[1] * 100.0) as i16,
                    vz: (truth.vel_ned_mps[2] * 100.0) as i16,
                    hdg: ((truth.rpy_rad[2].to_degrees().rem_euclid(360.0)) * 100.0) as u16,
                })
            }
            msg_id::RC_CHANNELS => {
                let over = self.cfg.rc_override.iter().any(|o| o.contains_us(t_us));
                MavMessage::RC_CHANNELS(apm::RC_CHANNELS_DATA {
                    time_boot_ms: boot_ms,
                    chan1_raw: if over { 1700 } else { 1500 },
                    chan2_raw: 1500,
                    chan3_raw: 1500,
                    chan4_raw: 1500,
                    chan5_raw: 1000,
                    chancount: 8,
                    rssi: 255,
                    ..Default::default()
                })
            }
            msg_id::SIM_STATE => {
                let (lat, lon, alt) = self.ned_to_global(truth.pos_ned_m);
                MavMessage::SIM_STATE(apm::SIM_STATE_DATA {
                    roll: truth.rpy_rad[0] as f32,
                    pitch: truth.rpy_rad[1] as f32,
                    yaw: truth.rpy_rad[2] as f32,
                    xacc: truth.specific_force_frd_mps2[0] as f32,
                    yacc: truth.specific_force_frd_mps2[1] as f32,
                    zacc: truth.specific_force_frd_mps2[2] as f32,
                    xgyro: truth.rate_frd_rps[0] as f32,
                    ygyro: truth.rate_frd_rps[1] as f32,
                    zgyro: truth.rate_frd_rps[2] as f32,
                    lat: lat as f32,
                    lon: lon as f32,
                    alt: alt as f32,
                    vn: truth.vel_ned_mps[0] as f32,
                    ve: truth.vel_ned_mps[1] as f32,
                    vd: truth.vel_ned_mps[2] as f32,
                    lat_int: (lat * 1e7).round() as i32,
                    lon_int: (lon * 1e7).round() as i32,
                    ..Default::default()
                })
            }
            msg_id::EKF_STATUS_REPORT => {
                MavMessage::EKF_STATUS_REPORT(apm::EKF_STATUS_REPORT_DATA {
                    velocity_variance: self.ekf.velocity_variance,
                    pos_horiz_variance: self.ekf.pos_horiz_variance,
                    pos_vert_variance: 0.02,
                    compass_variance: 0.01,
                    terrain_alt_variance: 0.0,
                    flags: EkfStatusFlags::from_bits_truncate(self.flags(t_us)),
                    airspeed_variance: 0.0,
                })
            }
            msg_id::ESTIMATOR_STATUS => {
                let ok = self.has_position(t_us);
                let flags = if ok { 0x7f } else { 0x25 };
                MavMessage::ESTIMATOR_STATUS(apm::ESTIMATOR_STATUS_DATA {
                    time_usec: boot_us,
                    pos_horiz_ratio: self.ekf.pos_horiz_variance,
                    pos_horiz_accuracy: if ok { 0.3 } else { 50.0 },
                    pos_vert_accuracy: 0.5,
                    flags: EstimatorStatusFlags::from_bits_truncate(flags),
                    ..Default::default()
                })
            }
            msg_id::NAMED_VALUE_FLOAT => {
                let last = self.vpe.last?;
                MavMessage::NAMED_VALUE_FLOAT(apm::NAMED_VALUE_FLOAT_DATA {
                    time_boot_ms: boot_ms,
                    value: last.err_h_m as f32,
                    name: "VPE_ERR".into(),
                })
            }
            _ => return None,
        })
    }

    /// NED metres about home → (lat deg, lon deg, alt m MSL), flat earth.
    pub fn ned_to_global(&self, ned_m: [f64; 3]) -> (f64, f64, f64) {
        let (lat, lon) = crate::engine::geo::lat_lon_from_ne(
            self.cfg.home_lat_deg,
            self.cfg.home_lon_deg,
            [ned_m[0], ned_m[1]],
        );
        (lat, lon, self.cfg.home_alt_m - ned_m[2])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ekf_noise_is_centimetres_and_smooth() {
        let mut ap = Autopilot::new(AutopilotConfig::default(), SimRng::new(9));
        let truth = TruthState::default();
        let mut out = Vec::new();
        let (mut max, mut max_step) = (0.0f64, 0.0f64);
        let mut prev = 0.0;
        for k in 1..=40_000u64 {
            ap.tick(k * 2500, &truth, &ImuReading::default(), &mut out);
            out.clear();
            let x = ap.est_offset_ned_m()[0];
            max = max.max(x.abs());
            max_step = max_step.max((x - prev).abs());
            prev = x;
        }
        assert!(max < 0.15 && max > 0.005, "{max}");
        assert!(max_step < 2e-4, "{max_step}");
    }
}
