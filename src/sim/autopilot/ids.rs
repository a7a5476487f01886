//! The numbers of the simulated autopilot's world: ArduCopter custom modes, message ids and command ids.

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
