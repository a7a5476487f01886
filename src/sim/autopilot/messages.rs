//! What the simulated autopilot sends: the per-message stream schedule and each message built from its state (ArduPilot or PX4 flavour).

use super::*;

impl Autopilot {
    pub(super) fn emit_streams(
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

    pub(super) fn message(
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
