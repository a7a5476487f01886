//! Unit tests of the MAVLink → engine translation: units, frames, refusals of absurd values.

use super::*;
use apm::{HighresImuUpdatedFlags, HIGHRES_IMU_DATA, RAW_IMU_DATA, SCALED_IMU2_DATA};

const A: Addressing = Addressing {
    vehicle_system_id: 1,
    vehicle_component_id: 1,
    our_system_id: 1,
    our_component_id: 197,
};

fn imu(input: Input) -> ImuSample {
    match input {
        Input::Imu(s) => s,
        other => panic!("{other:?}"),
    }
}

/// Issue 14 item 3: good GPS_RAW_INT from component 154 of the vehicle's system held off
/// loss detection while the autopilot reported no fix. Telemetry and ACKs count only from
/// the autopilot component (`[mavlink] vehicle_component_id`, 0 = any).
#[test]
fn telemetry_and_acks_only_from_the_autopilot_component() {
    let gps = MavMessage::GPS_RAW_INT(apm::GPS_RAW_INT_DATA {
        fix_type: apm::GpsFixType::GPS_FIX_TYPE_3D_FIX,
        satellites_visible: 12,
        ..Default::default()
    });
    let ack = MavMessage::COMMAND_ACK(apm::COMMAND_ACK_DATA {
        command: apm::MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
        target_system: 1,
        target_component: 197,
        ..Default::default()
    });
    assert!(matches!(decode(&A, 1, 1, &gps), Ok(Input::Gnss(_))));
    assert_eq!(decode(&A, 1, 154, &gps), Err(Ignored::OtherComponent));
    assert!(matches!(decode(&A, 1, 1, &ack), Ok(Input::CommandAck(_))));
    assert_eq!(decode(&A, 1, 154, &ack), Err(Ignored::OtherComponent));
    let any = Addressing {
        vehicle_component_id: 0,
        ..A
    };
    assert!(matches!(decode(&any, 1, 154, &gps), Ok(Input::Gnss(_))));
}

#[test]
fn non_finite_or_absurd_attitude_and_position_are_invalid() {
    let lp = |x: f32, vz: f32| {
        MavMessage::LOCAL_POSITION_NED(apm::LOCAL_POSITION_NED_DATA {
            x,
            vz,
            ..Default::default()
        })
    };
    assert!(decode(&A, 1, 1, &lp(12.5, -0.5)).is_ok());
    for (x, vz) in [
        (f32::NAN, 0.0),
        (f32::INFINITY, 0.0),
        (2e6, 0.0),
        (0.0, 1e4),
    ] {
        assert_eq!(
            decode(&A, 1, 1, &lp(x, vz)),
            Err(Ignored::Invalid),
            "{x} {vz}"
        );
    }
    let att = |yaw: f32, rate: f32| {
        MavMessage::ATTITUDE(apm::ATTITUDE_DATA {
            yaw,
            yawspeed: rate,
            ..Default::default()
        })
    };
    assert!(decode(&A, 1, 1, &att(-3.1, 0.2)).is_ok());
    assert!(decode(&A, 1, 1, &att(6.2, 0.2)).is_ok());
    for (yaw, rate) in [(f32::NAN, 0.0), (1e9, 0.0), (0.0, f32::NEG_INFINITY)] {
        assert_eq!(decode(&A, 1, 1, &att(yaw, rate)), Err(Ignored::Invalid));
    }
}

#[test]
fn raw_imu_is_milli_g_and_mrad() {
    // values seen at rest in the ArduCopter 4.5.5 SITL tlog
    let m = MavMessage::RAW_IMU(RAW_IMU_DATA {
        time_usec: 12_345_678,
        xacc: 2,
        yacc: -1,
        zacc: -1000,
        xgyro: 1,
        ygyro: 0,
        zgyro: -2,
        ..Default::default()
    });
    let s = imu(decode(&A, 1, 1, &m).unwrap());
    assert_eq!(s.sensor_t_us, 12_345_678);
    assert!((s.acc_frd_mps2[2] + 9.80665).abs() < 1e-9);
    assert!((s.acc_frd_mps2[0] - 0.0196133).abs() < 1e-7);
    assert!((s.gyro_frd_rps[2] + 0.002).abs() < 1e-12);
    assert_eq!(s.source, ImuSource::RawImu);
}

#[test]
fn scaled_imu2_uses_boot_ms() {
    let m = MavMessage::SCALED_IMU2(SCALED_IMU2_DATA {
        time_boot_ms: 4321,
        zacc: -998,
        zgyro: 100,
        ..Default::default()
    });
    let s = imu(decode(&A, 1, 1, &m).unwrap());
    assert_eq!(s.sensor_t_us, 4_321_000);
    assert!((s.gyro_frd_rps[2] - 0.1).abs() < 1e-12);
    assert_eq!(s.source, ImuSource::ScaledImu(2));
}

#[test]
fn highres_needs_accel_and_gyro_bits() {
    let mut d = HIGHRES_IMU_DATA {
        time_usec: 1,
        zacc: -9.81,
        xgyro: 0.5,
        fields_updated: HighresImuUpdatedFlags::from_bits_truncate(0x1F),
        ..Default::default()
    };
    assert_eq!(
        decode(&A, 1, 1, &MavMessage::HIGHRES_IMU(d.clone())),
        Err(Ignored::Invalid)
    );
    d.fields_updated = HighresImuUpdatedFlags::from_bits_truncate(0x1FFF);
    let s = imu(decode(&A, 1, 1, &MavMessage::HIGHRES_IMU(d)).unwrap());
    assert!((s.acc_frd_mps2[2] + 9.81).abs() < 1e-6);
    assert!((s.gyro_frd_rps[0] - 0.5).abs() < 1e-7);
}

#[test]
fn non_finite_highres_imu_estimator_status_and_truth_are_invalid() {
    let mut d = HIGHRES_IMU_DATA {
        xacc: f32::NAN,
        fields_updated: HighresImuUpdatedFlags::from_bits_truncate(0x3F),
        ..Default::default()
    };
    assert_eq!(
        decode(&A, 1, 1, &MavMessage::HIGHRES_IMU(d.clone())),
        Err(Ignored::Invalid)
    );
    d.xacc = 0.0;
    d.zgyro = f32::INFINITY;
    assert_eq!(
        decode(&A, 1, 1, &MavMessage::HIGHRES_IMU(d.clone())),
        Err(Ignored::Invalid)
    );
    d.zgyro = 0.0;
    assert!(decode(&A, 1, 1, &MavMessage::HIGHRES_IMU(d)).is_ok());
    let e = apm::ESTIMATOR_STATUS_DATA {
        pos_horiz_accuracy: f32::NAN,
        ..Default::default()
    };
    assert_eq!(
        decode(&A, 1, 1, &MavMessage::ESTIMATOR_STATUS(e)),
        Err(Ignored::Invalid)
    );
    let t = apm::SIM_STATE_DATA {
        vn: f32::NAN,
        ..Default::default()
    };
    assert_eq!(
        decode(&A, 1, 1, &MavMessage::SIM_STATE(t)),
        Err(Ignored::Invalid)
    );
}

#[test]
fn our_own_frames_are_ignored() {
    let m = MavMessage::TIMESYNC(apm::TIMESYNC_DATA {
        tc1: 5,
        ts1: 6,
        ..Default::default()
    });
    assert_eq!(decode(&A, 1, 197, &m), Err(Ignored::Own));
    assert!(decode(&A, 1, 1, &m).is_ok());
}

#[test]
fn other_systems_are_ignored() {
    let m = MavMessage::RAW_IMU(RAW_IMU_DATA::default());
    assert_eq!(decode(&A, 2, 1, &m), Err(Ignored::OtherSystem));
}

#[test]
fn gps_extension_fields_and_unknowns() {
    let d = apm::GPS_RAW_INT_DATA {
        fix_type: apm::GpsFixType::GPS_FIX_TYPE_3D_FIX,
        lat: -353_632_610,
        lon: 1_491_652_300,
        alt: 584_000,
        eph: 121,
        satellites_visible: 10,
        h_acc: 1500,
        ..Default::default()
    };
    let Input::Gnss(g) = decode(&A, 1, 1, &MavMessage::GPS_RAW_INT(d.clone())).unwrap() else {
        panic!()
    };
    assert!(g.fix.is_3d());
    assert_eq!(g.h_acc_m, Some(1.5));
    assert_eq!(g.hdop, Some(1.21));
    assert!((g.lat_deg + 35.363261).abs() < 1e-9);
    let unknown = apm::GPS_RAW_INT_DATA {
        eph: u16::MAX,
        satellites_visible: u8::MAX,
        h_acc: 0,
        ..d
    };
    let Input::Gnss(g) = decode(&A, 1, 1, &MavMessage::GPS_RAW_INT(unknown)).unwrap() else {
        panic!()
    };
    assert_eq!((g.hdop, g.satellites, g.h_acc_m), (None, None, None));
}

#[test]
fn acks_only_when_addressed_to_us() {
    let mut d = apm::COMMAND_ACK_DATA {
        command: apm::MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
        result: apm::MavResult::MAV_RESULT_ACCEPTED,
        target_system: 1,
        target_component: 197,
        ..Default::default()
    };
    let got = decode(&A, 1, 1, &MavMessage::COMMAND_ACK(d.clone())).unwrap();
    assert_eq!(
        got,
        Input::CommandAck(CommandAck {
            command: 511,
            result: 0
        })
    );
    d.target_component = 190;
    assert_eq!(
        decode(&A, 1, 1, &MavMessage::COMMAND_ACK(d)),
        Err(Ignored::NotForUs)
    );
}
