//! Engine output → MAVLink message: our HEARTBEAT, commands, VPE, setpoints, health telemetry.
//!
//! The inverse of [`crate::mav::decode`]: engine values are SI and NED/FRD, as MAVLink's are,
//! so this is field mapping plus the few enum and string rules MAVLink imposes (STATUSTEXT
//! at most 50 bytes, NAMED_VALUE_FLOAT names at most 10).

use crate::engine::params::PARAM_NAME_MAX;
use crate::engine::types::{DaemonState, Output, Severity};
use crate::mav::decode::Addressing;
use mavlink::dialects::ardupilotmega::{
    self as apm, MavAutopilot, MavCmd, MavFrame, MavMessage, MavModeFlag, MavSeverity, MavState,
    MavType, PositionTargetTypemask,
};
use num_traits::FromPrimitive;

/// MAV_COMP_ID_AUTOPILOT1: where commands and setpoints go.
pub const AUTOPILOT_COMPONENT_ID: u8 = 1;

/// Longest STATUSTEXT text, bytes.
pub const STATUSTEXT_MAX: usize = 50;
/// Longest NAMED_VALUE_FLOAT name, bytes.
pub const NAMED_VALUE_NAME_MAX: usize = 10;

/// `s` cut to at most `max` bytes on a character boundary.
pub fn truncate_utf8(s: &str, max: usize) -> &str {
    if s.len() <= max {
        return s;
    }
    let mut end = max;
    while !s.is_char_boundary(end) {
        end -= 1;
    }
    &s[..end]
}

fn mav_state(s: DaemonState) -> MavState {
    match s {
        DaemonState::Uninit => MavState::MAV_STATE_UNINIT,
        DaemonState::Standby => MavState::MAV_STATE_STANDBY,
        DaemonState::Active => MavState::MAV_STATE_ACTIVE,
        DaemonState::Critical => MavState::MAV_STATE_CRITICAL,
    }
}

fn mav_severity(s: Severity) -> MavSeverity {
    match s {
        Severity::Emergency => MavSeverity::MAV_SEVERITY_EMERGENCY,
        Severity::Alert => MavSeverity::MAV_SEVERITY_ALERT,
        Severity::Critical => MavSeverity::MAV_SEVERITY_CRITICAL,
        Severity::Error => MavSeverity::MAV_SEVERITY_ERROR,
        Severity::Warning => MavSeverity::MAV_SEVERITY_WARNING,
        Severity::Notice => MavSeverity::MAV_SEVERITY_NOTICE,
        Severity::Info => MavSeverity::MAV_SEVERITY_INFO,
        Severity::Debug => MavSeverity::MAV_SEVERITY_DEBUG,
    }
}

/// Our HEARTBEAT: an onboard controller, not an autopilot.
pub fn heartbeat(state: DaemonState) -> MavMessage {
    MavMessage::HEARTBEAT(apm::HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_ONBOARD_CONTROLLER,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: mav_state(state),
        mavlink_version: 3,
    })
}

/// Encode one engine output. `boot_t_ms` is our time since start (for `time_boot_ms` fields).
/// Returns `None` for outputs that are not messages ([`Output::Event`]) or for a command
/// number the dialect does not know.
pub fn encode(out: &Output, ids: &Addressing, boot_t_ms: u32) -> Option<MavMessage> {
    Some(match out {
        Output::Heartbeat(s) => heartbeat(*s),
        Output::Command(c) => MavMessage::COMMAND_LONG(apm::COMMAND_LONG_DATA {
            param1: c.params[0],
            param2: c.params[1],
            param3: c.params[2],
            param4: c.params[3],
            param5: c.params[4],
            param6: c.params[5],
            param7: c.params[6],
            command: MavCmd::from_u32(c.command as u32)?,
            target_system: ids.vehicle_system_id,
            target_component: AUTOPILOT_COMPONENT_ID,
            confirmation: c.confirmation,
        }),
        Output::Vision(v) => {
            MavMessage::VISION_POSITION_ESTIMATE(apm::VISION_POSITION_ESTIMATE_DATA {
                usec: v.usec,
                x: v.pos_ned_m[0],
                y: v.pos_ned_m[1],
                z: v.pos_ned_m[2],
                roll: v.rpy_rad[0],
                pitch: v.rpy_rad[1],
                yaw: v.rpy_rad[2],
                covariance: v.covariance,
                reset_counter: v.reset_counter,
            })
        }
        Output::Setpoint(s) => {
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(apm::SET_POSITION_TARGET_LOCAL_NED_DATA {
                time_boot_ms: boot_t_ms,
                x: s.pos_ned_m[0],
                y: s.pos_ned_m[1],
                z: s.pos_ned_m[2],
                vx: s.vel_ned_mps[0],
                vy: s.vel_ned_mps[1],
                vz: s.vel_ned_mps[2],
                afx: s.acc_ned_mps2[0],
                afy: s.acc_ned_mps2[1],
                afz: s.acc_ned_mps2[2],
                yaw: s.yaw_rad,
                yaw_rate: s.yaw_rate_rps,
                type_mask: PositionTargetTypemask::from_bits_truncate(s.type_mask),
                target_system: ids.vehicle_system_id,
                target_component: AUTOPILOT_COMPONENT_ID,
                coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
            })
        }
        Output::StatusText { severity, text } => MavMessage::STATUSTEXT(apm::STATUSTEXT_DATA {
            severity: mav_severity(*severity),
            text: truncate_utf8(text, STATUSTEXT_MAX).into(),
            id: 0,
            chunk_seq: 0,
        }),
        Output::NamedValue { name, value } => {
            MavMessage::NAMED_VALUE_FLOAT(apm::NAMED_VALUE_FLOAT_DATA {
                time_boot_ms: boot_t_ms,
                value: *value,
                name: truncate_utf8(name, NAMED_VALUE_NAME_MAX).into(),
            })
        }
        Output::Timesync(t) => MavMessage::TIMESYNC(apm::TIMESYNC_DATA {
            tc1: t.tc1_ns,
            ts1: t.ts1_ns,
            target_system: ids.vehicle_system_id,
            target_component: AUTOPILOT_COMPONENT_ID,
        }),
        Output::Ack {
            to_system,
            to_component,
            command,
            result,
        } => MavMessage::COMMAND_ACK(apm::COMMAND_ACK_DATA {
            command: MavCmd::from_u32(*command as u32)?,
            result: apm::MavResult::from_u32(*result as u32)?,
            progress: 0,
            result_param2: 0,
            target_system: *to_system,
            target_component: *to_component,
        }),
        Output::ParamValue {
            name,
            value,
            index,
            count,
        } => MavMessage::PARAM_VALUE(apm::PARAM_VALUE_DATA {
            param_value: *value,
            param_count: *count,
            param_index: *index,
            param_id: truncate_utf8(name, PARAM_NAME_MAX).into(),
            param_type: apm::MavParamType::MAV_PARAM_TYPE_REAL32,
        }),
        Output::Event(_) => return None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::types::{CommandOut, VisionEstimate};
    use crate::mav::frame::{encode_v2, FrameDecoder, FrameEvent};

    const IDS: Addressing = Addressing {
        vehicle_system_id: 1,
        vehicle_component_id: 1,
        our_system_id: 1,
        our_component_id: 197,
    };

    fn round_trip(m: &MavMessage) -> MavMessage {
        let bytes = encode_v2(1, 197, 7, m);
        let mut d = FrameDecoder::new();
        d.push(&bytes);
        match d.next_event() {
            Some(FrameEvent::Frame(f)) => f.decode().unwrap(),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn heartbeat_identifies_an_onboard_controller() {
        let MavMessage::HEARTBEAT(h) = round_trip(&heartbeat(DaemonState::Active)) else {
            panic!()
        };
        assert_eq!(h.mavtype as u32, 18);
        assert_eq!(h.autopilot as u32, 8);
        assert_eq!(h.system_status as u32, 4);
    }

    #[test]
    fn vpe_keeps_covariance_and_reset_counter() {
        let mut cov = [0.0f32; 21];
        for (i, c) in cov.iter_mut().enumerate() {
            *c = i as f32 * 0.5;
        }
        let out = Output::Vision(VisionEstimate {
            usec: 123_456_789,
            pos_ned_m: [1.0, -2.0, -10.5],
            rpy_rad: [0.01, -0.02, 1.5],
            covariance: cov,
            reset_counter: 3,
        });
        let MavMessage::VISION_POSITION_ESTIMATE(v) = round_trip(&encode(&out, &IDS, 0).unwrap())
        else {
            panic!()
        };
        assert_eq!(v.covariance, cov);
        assert_eq!(v.reset_counter, 3);
        assert_eq!((v.x, v.y, v.z), (1.0, -2.0, -10.5));
    }

    #[test]
    fn command_targets_the_autopilot() {
        let out = Output::Command(CommandOut {
            command: 42007,
            params: [2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            confirmation: 1,
        });
        let MavMessage::COMMAND_LONG(c) = round_trip(&encode(&out, &IDS, 0).unwrap()) else {
            panic!()
        };
        assert_eq!(c.command as u32, 42007);
        assert_eq!(
            (c.target_system, c.target_component, c.confirmation),
            (1, 1, 1)
        );
        assert_eq!(c.param1, 2.0);
    }

    #[test]
    fn long_texts_are_cut_on_char_boundaries() {
        let text = "é".repeat(40); // 80 bytes
        let out = Output::StatusText {
            severity: Severity::Warning,
            text,
        };
        let MavMessage::STATUSTEXT(s) = encode(&out, &IDS, 0).unwrap() else {
            panic!()
        };
        assert_eq!(s.text.to_str().unwrap().len(), 50);
        assert_eq!(truncate_utf8("abcdef", 3), "abc");
        assert_eq!(truncate_utf8("aé", 2), "a");
    }
}
