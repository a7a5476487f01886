//! What the simulated autopilot does with what it receives: commands and their ACKs, mode changes, VPE and setpoints, stream intervals; and the PX4 mode mapping.

use super::*;

impl Autopilot {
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

    pub(super) fn for_us(&self, sys: u8, comp: u8) -> bool {
        (sys == 0 || sys == self.cfg.system_id) && (comp == 0 || comp == self.cfg.component_id)
    }

    pub(super) fn on_vpe(&mut self, t_us: u64, v: &apm::VISION_POSITION_ESTIMATE_DATA) {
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

    pub(super) fn on_setpoint(&mut self, t_us: u64, s: &apm::SET_POSITION_TARGET_LOCAL_NED_DATA) {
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

    pub(super) fn try_mode(&mut self, t_us: u64, m: u32, why: &'static str) -> MavResult {
        if !mode::known(m) {
            return MavResult::MAV_RESULT_DENIED;
        }
        if mode::needs_position(m) && !self.has_position(t_us) {
            return MavResult::MAV_RESULT_FAILED;
        }
        self.set_mode(t_us, m, why);
        MavResult::MAV_RESULT_ACCEPTED
    }

    pub(super) fn px4_to_mode(main: u32, sub: u32) -> u32 {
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

    pub(super) fn mode_to_px4(m: u32) -> u32 {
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

    pub(super) fn command(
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

    pub(super) fn supported(&self, id: u32) -> bool {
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

    pub(super) fn set_interval(&mut self, t_us: u64, id: f32, interval: f32) -> MavResult {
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
}
