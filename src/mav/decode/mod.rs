//! MAVLink message → engine input, with every unit and frame conversion done here and only here.
//!
//! ArduPilot RAW_IMU is not raw: it is the calibrated IMU0 sample in milli-g and mrad/s, as
//! are SCALED_IMU/2/3. HIGHRES_IMU is SI already and is used only when its `fields_updated`
//! has all accel and gyro bits (0x3F). MAVLink body axes are FRD, the engine's too, so no axis
//! flips happen here. Telemetry is taken only from the configured vehicle system id; commands
//! and acknowledgements only when addressed to us. ATTITUDE and LOCAL_POSITION_NED with a
//! non-finite or absurd float (beyond [`MAX_ANGLE_RAD`], [`MAX_RATE_RPS`], [`MAX_LOCAL_POS_M`],
//! [`MAX_SPEED_MPS`]) are [`Ignored::Invalid`]: they would otherwise reach the VPE; so are
//! HIGHRES_IMU beyond [`MAX_ACC_MPS2`] / [`MAX_RATE_RPS`] or not finite, ESTIMATOR_STATUS with a
//! non-finite accuracy and SIM_STATE with a non-finite field. Every other field the engine uses
//! is an integer on the wire.

use crate::engine::types::{
    Attitude, AutopilotKind, CommandAck, CommandIn, EkfStatus, EstimatorStatus, FixType, GnssFix,
    ImuSample, ImuSource, Input, LocalPosition, MessageInterval, ParamIn, ParamRequest, SimTruth,
    SysStatus, Timesync, VehicleHeartbeat,
};
use mavlink::dialects::ardupilotmega::{self as apm, MavAutopilot, MavMessage};

/// Standard gravity used by ArduPilot to scale milli-g (GRAVITY_MSS), m/s².
pub const GRAVITY_MPS2: f64 = crate::engine::geo::STANDARD_GRAVITY_MPS2;
/// milli-g → m/s².
pub const MG_TO_MPS2: f64 = GRAVITY_MPS2 / 1000.0;
/// mrad/s → rad/s.
pub const MRAD_TO_RAD: f64 = 1e-3;
/// HIGHRES_IMU `fields_updated` bits for x/y/z accel and gyro.
pub const HIGHRES_ACC_GYRO_BITS: u16 = 0x3F;

/// Who we are and whom we listen to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Addressing {
    /// The vehicle's system id; telemetry from any other system is ignored.
    pub vehicle_system_id: u8,
    /// The autopilot's component id; telemetry from the vehicle's other components is
    /// ignored (0 = any).
    pub vehicle_component_id: u8,
    /// Our system id (usually the vehicle's).
    pub our_system_id: u8,
    /// Our component id (197 by default).
    pub our_component_id: u8,
}

/// True when `component_id` is the autopilot's (or any component is accepted).
fn from_autopilot(a: &Addressing, component_id: u8) -> bool {
    a.vehicle_component_id == 0 || component_id == a.vehicle_component_id
}

/// Why a message did not become an input.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ignored {
    /// From a system other than the vehicle.
    OtherSystem,
    /// From the vehicle's system, but not from its autopilot component.
    OtherComponent,
    /// Addressed to another component or system.
    NotForUs,
    /// A message type the engine does not use.
    Unused,
    /// Invalid content (e.g. HIGHRES_IMU without its accel/gyro bits).
    Invalid,
    /// Our own frame (echoed by a router, or our transmit side in a session recording).
    Own,
}

/// Largest |angle| accepted in ATTITUDE, rad (autopilots send ±π; some yaw in 0..2π).
pub const MAX_ANGLE_RAD: f32 = 4.0 * std::f32::consts::PI;
/// Largest |angular rate| accepted in ATTITUDE, rad/s.
pub const MAX_RATE_RPS: f32 = 100.0;
/// Largest |coordinate| accepted in LOCAL_POSITION_NED, m (1000 km from the EKF origin).
pub const MAX_LOCAL_POS_M: f32 = 1.0e6;
/// Largest |acceleration| accepted in HIGHRES_IMU, m/s² (200 g: beyond any MEMS range).
pub const MAX_ACC_MPS2: f32 = 2000.0;
/// Largest |velocity| component accepted in LOCAL_POSITION_NED, m/s.
pub const MAX_SPEED_MPS: f32 = 1000.0;

/// Finite and within ±`max`: a NaN, ∞ or absurd float from the wire is invalid content.
fn plausible(v: &[f32], max: f32) -> bool {
    v.iter().all(|x| x.is_finite() && x.abs() <= max)
}

fn mg(v: i16) -> f64 {
    v as f64 * MG_TO_MPS2
}

fn mrad(v: i16) -> f64 {
    v as f64 * MRAD_TO_RAD
}

/// A frame we sent (a router's echo, or our transmit side in a session recording).
fn is_own(a: &Addressing, system_id: u8, component_id: u8) -> bool {
    system_id == a.our_system_id && component_id == a.our_component_id
}

fn addressed_to_us(a: &Addressing, target_system: u8, target_component: u8) -> bool {
    (target_system == 0 || target_system == a.our_system_id)
        && (target_component == 0 || target_component == a.our_component_id)
}

fn param_in(from_system: u8, from_component: u8, request: ParamRequest) -> Input {
    Input::Param(ParamIn {
        from_system,
        from_component,
        request,
        signed: false,
    })
}

/// A parameter name: up to 16 bytes, NUL-padded when shorter; not UTF-8 is invalid content.
fn param_name(id: &[u8]) -> Result<String, Ignored> {
    let end = id.iter().position(|&b| b == 0).unwrap_or(id.len());
    std::str::from_utf8(&id[..end])
        .map(str::to_string)
        .map_err(|_| Ignored::Invalid)
}

/// The COMMAND_ACK fields the engine uses, as numbers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AckFields {
    /// MAV_CMD number (or, from ArduPilot, the id of the message acknowledged: SET_MODE = 11).
    pub command: u16,
    /// MAV_RESULT number.
    pub result: u8,
    /// Target system (a MAVLink 2 extension: 0 when the sender left it out).
    pub target_system: u8,
    /// Target component (the same).
    pub target_component: u8,
}

/// COMMAND_ACK message id.
pub const COMMAND_ACK_ID: u32 = 77;

/// The fields of a COMMAND_ACK read straight from its payload, for the acks the dialect
/// rejects: ArduPilot acknowledges the SET_MODE *message* with `command` = 11, which is no
/// MAV_CMD, so `mavlink` fails on the enum while pymavlink (which keeps enums as integers)
/// decodes the frame. Wire order (by field size): command u16, result u8, progress u8,
/// result_param2 i32, target_system u8, target_component u8; MAVLink 2 trims trailing zero
/// bytes and MAVLink 1 carries only the first three, so a short payload reads as zeros.
/// None for another message id or a payload longer than the message.
pub fn raw_command_ack(message_id: u32, payload: &[u8]) -> Option<AckFields> {
    const LEN: usize = 10;
    if message_id != COMMAND_ACK_ID || payload.len() > LEN {
        return None;
    }
    let mut p = [0u8; LEN];
    p[..payload.len()].copy_from_slice(payload);
    Some(AckFields {
        command: u16::from_le_bytes([p[0], p[1]]),
        result: p[2],
        target_system: p[8],
        target_component: p[9],
    })
}

/// A COMMAND_ACK from (`system_id`, `component_id`): an input when the autopilot sent it to us.
pub fn decode_ack(
    a: &Addressing,
    system_id: u8,
    component_id: u8,
    ack: &AckFields,
) -> Result<Input, Ignored> {
    if is_own(a, system_id, component_id) {
        return Err(Ignored::Own);
    }
    if system_id != a.vehicle_system_id {
        return Err(Ignored::OtherSystem);
    }
    if !from_autopilot(a, component_id) {
        return Err(Ignored::OtherComponent);
    }
    if !addressed_to_us(a, ack.target_system, ack.target_component) {
        return Err(Ignored::NotForUs);
    }
    Ok(Input::CommandAck(CommandAck {
        command: ack.command,
        result: ack.result,
    }))
}

/// The autopilot family from a heartbeat's `autopilot` field.
pub fn autopilot_kind(a: MavAutopilot) -> AutopilotKind {
    match a {
        MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA => AutopilotKind::ArduPilot,
        MavAutopilot::MAV_AUTOPILOT_PX4 => AutopilotKind::Px4,
        other => AutopilotKind::Other(other as u32 as u8),
    }
}

/// Turn a message from (`system_id`, `component_id`) into an engine input.
pub fn decode(
    a: &Addressing,
    system_id: u8,
    component_id: u8,
    msg: &MavMessage,
) -> Result<Input, Ignored> {
    // Our own frames never feed the engine: we share the vehicle's system id, so without
    // this a recording of our transmit side would read as vehicle telemetry.
    if is_own(a, system_id, component_id) {
        return Err(Ignored::Own);
    }
    // Commands and acks are judged by their target; everything else by its sender.
    match msg {
        MavMessage::COMMAND_ACK(d) => {
            let ack = AckFields {
                command: d.command as u32 as u16,
                result: d.result as u32 as u8,
                target_system: d.target_system,
                target_component: d.target_component,
            };
            return decode_ack(a, system_id, component_id, &ack);
        }
        MavMessage::COMMAND_LONG(d) => {
            let p = [
                d.param1, d.param2, d.param3, d.param4, d.param5, d.param6, d.param7,
            ];
            let to = (d.target_system, d.target_component);
            return command_in(a, (system_id, component_id), to, d.command as u32, p);
        }
        MavMessage::COMMAND_INT(d) => {
            let p = [
                d.param1, d.param2, d.param3, d.param4, d.x as f32, d.y as f32, d.z,
            ];
            let to = (d.target_system, d.target_component);
            return command_in(a, (system_id, component_id), to, d.command as u32, p);
        }
        MavMessage::PARAM_REQUEST_LIST(d) => {
            // to every component (0) of our system, or to us
            if !addressed_to_us(a, d.target_system, d.target_component) || d.target_system == 0 {
                return Err(Ignored::NotForUs);
            }
            return Ok(param_in(system_id, component_id, ParamRequest::List));
        }
        MavMessage::PARAM_REQUEST_READ(d) => {
            if !addressed_to_us(a, d.target_system, d.target_component) || d.target_system == 0 {
                return Err(Ignored::NotForUs);
            }
            let request = match u16::try_from(d.param_index) {
                Ok(i) => ParamRequest::ReadIndex(i),
                Err(_) => ParamRequest::ReadName(param_name(&d.param_id[..])?),
            };
            return Ok(param_in(system_id, component_id, request));
        }
        MavMessage::PARAM_SET(d) => {
            if !addressed_to_us(a, d.target_system, d.target_component) || d.target_system == 0 {
                return Err(Ignored::NotForUs);
            }
            let name = param_name(&d.param_id[..])?;
            return Ok(param_in(
                system_id,
                component_id,
                ParamRequest::Set {
                    name,
                    value: d.param_value,
                },
            ));
        }
        MavMessage::RC_CHANNELS_OVERRIDE(d) => {
            // from a ground station to the vehicle: a pilot taking over
            if d.target_system != a.vehicle_system_id {
                return Err(Ignored::NotForUs);
            }
            let active = [
                d.chan1_raw,
                d.chan2_raw,
                d.chan3_raw,
                d.chan4_raw,
                d.chan5_raw,
                d.chan6_raw,
                d.chan7_raw,
                d.chan8_raw,
            ]
            .iter()
            .any(|&c| c != 0 && c != u16::MAX);
            return if active {
                Ok(Input::RcOverride)
            } else {
                Err(Ignored::Unused)
            };
        }
        _ => {}
    }
    if system_id != a.vehicle_system_id {
        return Err(Ignored::OtherSystem);
    }
    if !from_autopilot(a, component_id) {
        return Err(Ignored::OtherComponent);
    }
    match msg {
        MavMessage::RAW_IMU(d) => Ok(Input::Imu(ImuSample {
            sensor_t_us: d.time_usec,
            acc_frd_mps2: [mg(d.xacc), mg(d.yacc), mg(d.zacc)],
            gyro_frd_rps: [mrad(d.xgyro), mrad(d.ygyro), mrad(d.zgyro)],
            source: ImuSource::RawImu,
        })),
        MavMessage::SCALED_IMU(d) => Ok(scaled(
            d.time_boot_ms,
            [d.xacc, d.yacc, d.zacc],
            [d.xgyro, d.ygyro, d.zgyro],
            1,
        )),
        MavMessage::SCALED_IMU2(d) => Ok(scaled(
            d.time_boot_ms,
            [d.xacc, d.yacc, d.zacc],
            [d.xgyro, d.ygyro, d.zgyro],
            2,
        )),
        MavMessage::SCALED_IMU3(d) => Ok(scaled(
            d.time_boot_ms,
            [d.xacc, d.yacc, d.zacc],
            [d.xgyro, d.ygyro, d.zgyro],
            3,
        )),
        MavMessage::HIGHRES_IMU(d) => {
            if d.fields_updated.bits() & HIGHRES_ACC_GYRO_BITS != HIGHRES_ACC_GYRO_BITS
                || !plausible(&[d.xacc, d.yacc, d.zacc], MAX_ACC_MPS2)
                || !plausible(&[d.xgyro, d.ygyro, d.zgyro], MAX_RATE_RPS)
            {
                return Err(Ignored::Invalid);
            }
            Ok(Input::Imu(ImuSample {
                sensor_t_us: d.time_usec,
                acc_frd_mps2: [d.xacc as f64, d.yacc as f64, d.zacc as f64],
                gyro_frd_rps: [d.xgyro as f64, d.ygyro as f64, d.zgyro as f64],
                source: ImuSource::HighresImu,
            }))
        }
        MavMessage::GPS_RAW_INT(d) => Ok(Input::Gnss(gnss(d))),
        MavMessage::ATTITUDE(d)
            if !plausible(&[d.roll, d.pitch, d.yaw], MAX_ANGLE_RAD)
                || !plausible(&[d.rollspeed, d.pitchspeed, d.yawspeed], MAX_RATE_RPS) =>
        {
            Err(Ignored::Invalid)
        }
        MavMessage::ATTITUDE(d) => Ok(Input::Attitude(Attitude {
            boot_t_us: d.time_boot_ms as u64 * 1000,
            roll_rad: d.roll as f64,
            pitch_rad: d.pitch as f64,
            yaw_rad: d.yaw as f64,
            rate_frd_rps: [d.rollspeed as f64, d.pitchspeed as f64, d.yawspeed as f64],
        })),
        MavMessage::LOCAL_POSITION_NED(d)
            if !plausible(&[d.x, d.y, d.z], MAX_LOCAL_POS_M)
                || !plausible(&[d.vx, d.vy, d.vz], MAX_SPEED_MPS) =>
        {
            Err(Ignored::Invalid)
        }
        MavMessage::LOCAL_POSITION_NED(d) => Ok(Input::LocalPosition(LocalPosition {
            boot_t_us: d.time_boot_ms as u64 * 1000,
            pos_ned_m: [d.x as f64, d.y as f64, d.z as f64],
            vel_ned_mps: [d.vx as f64, d.vy as f64, d.vz as f64],
        })),
        MavMessage::EKF_STATUS_REPORT(d) => Ok(Input::EkfStatus(EkfStatus {
            flags: d.flags.bits(),
            velocity_variance: d.velocity_variance as f64,
            pos_horiz_variance: d.pos_horiz_variance as f64,
            pos_vert_variance: d.pos_vert_variance as f64,
        })),
        MavMessage::ESTIMATOR_STATUS(d) if !d.pos_horiz_accuracy.is_finite() => {
            Err(Ignored::Invalid)
        }
        MavMessage::ESTIMATOR_STATUS(d) => Ok(Input::EstimatorStatus(EstimatorStatus {
            sensor_t_us: d.time_usec,
            flags: d.flags.bits(),
            pos_horiz_accuracy_m: d.pos_horiz_accuracy as f64,
        })),
        MavMessage::HEARTBEAT(d) => {
            // Only the autopilot itself: cameras, gimbals and companions on the same system
            // announce MAV_AUTOPILOT_INVALID.
            if d.autopilot == MavAutopilot::MAV_AUTOPILOT_INVALID {
                return Err(Ignored::Unused);
            }
            Ok(Input::Heartbeat(VehicleHeartbeat {
                mav_type: d.mavtype as u32 as u8,
                autopilot: autopilot_kind(d.autopilot),
                base_mode: d.base_mode.bits(),
                custom_mode: d.custom_mode,
                system_status: d.system_status as u32 as u8,
            }))
        }
        MavMessage::SYS_STATUS(d) => Ok(Input::SysStatus(SysStatus {
            present: d.onboard_control_sensors_present.bits(),
            enabled: d.onboard_control_sensors_enabled.bits(),
            health: d.onboard_control_sensors_health.bits(),
        })),
        MavMessage::MESSAGE_INTERVAL(d) => Ok(Input::MessageInterval(MessageInterval {
            message_id: d.message_id,
            interval_us: d.interval_us,
        })),
        MavMessage::TIMESYNC(d) => Ok(Input::Timesync(Timesync {
            tc1_ns: d.tc1,
            ts1_ns: d.ts1,
        })),
        MavMessage::SIM_STATE(d)
            if !plausible(&[d.lat, d.lon, d.alt, d.vn, d.ve, d.vd], f32::MAX) =>
        {
            Err(Ignored::Invalid)
        }
        MavMessage::SIM_STATE(d) => Ok(Input::SimTruth(sim_truth(d))),
        _ => Err(Ignored::Unused),
    }
}

fn scaled(time_boot_ms: u32, acc_mg: [i16; 3], gyro_mrad: [i16; 3], instance: u8) -> Input {
    Input::Imu(ImuSample {
        sensor_t_us: time_boot_ms as u64 * 1000,
        acc_frd_mps2: acc_mg.map(mg),
        gyro_frd_rps: gyro_mrad.map(mrad),
        source: ImuSource::ScaledImu(instance),
    })
}

fn gnss(d: &apm::GPS_RAW_INT_DATA) -> GnssFix {
    GnssFix {
        sensor_t_us: d.time_usec,
        fix: FixType::from_u8(d.fix_type as u32 as u8),
        satellites: (d.satellites_visible != u8::MAX).then_some(d.satellites_visible),
        lat_deg: d.lat as f64 * 1e-7,
        lon_deg: d.lon as f64 * 1e-7,
        alt_msl_m: d.alt as f64 * 1e-3,
        // h_acc is an extension: 0 when the sender left it out (or unknown)
        h_acc_m: (d.h_acc != 0).then_some(d.h_acc as f64 * 1e-3),
        hdop: (d.eph != u16::MAX).then_some(d.eph as f64 * 0.01),
        ground_speed_mps: (d.vel != u16::MAX).then_some(d.vel as f64 * 0.01),
    }
}

fn sim_truth(d: &apm::SIM_STATE_DATA) -> SimTruth {
    // lat_int/lon_int (degE7) are extensions with full precision; the float fields lose
    // decimetres at this magnitude. ArduPilot 4.x fills both.
    let (lat_deg, lon_deg) = if d.lat_int != 0 || d.lon_int != 0 {
        (d.lat_int as f64 * 1e-7, d.lon_int as f64 * 1e-7)
    } else {
        (d.lat as f64, d.lon as f64)
    };
    SimTruth {
        lat_deg,
        lon_deg,
        alt_m: d.alt as f64,
        vel_ned_mps: [d.vn as f64, d.ve as f64, d.vd as f64],
    }
}

/// A COMMAND_LONG / COMMAND_INT from `from` (system, component) to `target`: ours, or
/// [`Ignored::NotForUs`].
fn command_in(
    a: &Addressing,
    (from_system, from_component): (u8, u8),
    target: (u8, u8),
    command: u32,
    params: [f32; 7],
) -> Result<Input, Ignored> {
    if target != (a.our_system_id, a.our_component_id) {
        return Err(Ignored::NotForUs);
    }
    Ok(Input::Command(CommandIn {
        from_system,
        from_component,
        command: command as u16,
        params,
        signed: false,
    }))
}

#[cfg(test)]
mod tests;
