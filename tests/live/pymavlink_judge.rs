//! pymavlink decodes every message type we send, with the exact field values.
//!
//! Engine outputs are encoded exactly as live mode does it (`mav::encode::encode`, then
//! `encode_v2` with our ids and a running sequence), sent through our own UDP link
//! (`io::reconnect::run_link`, udpout) to `scripts/judge_decode.py`, which decodes them with
//! pymavlink (CRC and CRC_EXTRA checked) and prints JSON. Float fields are compared as f32,
//! exactly.

use crate::link_support;
use crate::py_support;

use std::io::BufRead;
use std::time::Duration;

use link_support::{start_link, test_settings};
use py_support::{python_with_pymavlink, PyProcess};
use quadposnet::engine::types::{
    CommandOut, DaemonState, Output, Setpoint, Severity, Timesync, VisionEstimate,
};
use quadposnet::mav::decode::Addressing;
use quadposnet::mav::encode::encode;
use quadposnet::mav::frame::encode_v2;
use serde_json::Value;

const IDS: Addressing = Addressing {
    vehicle_system_id: 1,
    vehicle_component_id: 1,
    our_system_id: 1,
    our_component_id: 197,
};
const BOOT_T_MS: u32 = 123_456;
/// Exactly 50 bytes: STATUSTEXT's limit, sent without a NUL.
const TEXT_50: &str = "QPN: GNSS lost, dead reckoning on (DR 0.0 s) ABCDE";

fn outputs() -> Vec<Output> {
    let mut cov = [0.0f32; 21];
    for (i, c) in cov.iter_mut().enumerate() {
        *c = 0.25 + i as f32 * 0.5;
    }
    let mut cov_unknown = [0.0f32; 21];
    cov_unknown[0] = f32::NAN;
    vec![
        Output::Heartbeat(DaemonState::Standby),
        Output::Command(CommandOut {
            command: 511,
            params: [105.0, 5000.0, 0.0, 0.0, 0.0, 0.0, 1.0],
            confirmation: 2,
        }),
        Output::Vision(VisionEstimate {
            usec: 1_765_000_000_123_456,
            pos_ned_m: [1.25, -2.5, -10.125],
            rpy_rad: [0.01, -0.02, 1.5],
            covariance: cov,
            reset_counter: 7,
        }),
        // trailing zeros are trimmed from a MAVLink 2 payload; the receiver must zero-fill
        Output::Vision(VisionEstimate {
            usec: 42,
            pos_ned_m: [0.0, 0.0, -1.0],
            rpy_rad: [0.0, 0.0, 0.0],
            covariance: cov_unknown,
            reset_counter: 0,
        }),
        Output::Setpoint(Setpoint {
            type_mask: 0x0DC0,
            pos_ned_m: [3.0, -4.5, -20.0],
            vel_ned_mps: [0.5, -0.25, 0.125],
            acc_ned_mps2: [0.0625, 0.0, -0.03125],
            yaw_rad: 0.75,
            yaw_rate_rps: -0.1,
        }),
        Output::StatusText {
            severity: Severity::Warning,
            text: TEXT_50.into(),
        },
        Output::StatusText {
            severity: Severity::Critical,
            text: format!("{TEXT_50} and this tail is cut"),
        },
        Output::NamedValue {
            name: "DR_ERR".into(),
            value: 1.25,
        },
        Output::NamedValue {
            name: "ABCDEFGHIJ".into(),
            value: -3.5e-3,
        },
        Output::Timesync(Timesync {
            tc1_ns: 0,
            ts1_ns: 1_765_000_000_123_456_789,
        }),
    ]
}

fn f32_of(v: &Value) -> f32 {
    match v {
        Value::String(s) if s == "NaN" => f32::NAN,
        v => v.as_f64().unwrap_or_else(|| panic!("not a number: {v}")) as f32,
    }
}

fn assert_f32(v: &Value, want: f32, what: &str) {
    let got = f32_of(v);
    if want.is_nan() {
        assert!(got.is_nan(), "{what}: {got} is not NaN");
    } else {
        assert_eq!(got.to_bits(), want.to_bits(), "{what}: {got} != {want}");
    }
}

fn u(v: &Value) -> u64 {
    v.as_u64()
        .unwrap_or_else(|| panic!("not an unsigned integer: {v}"))
}

#[tokio::test]
async fn pymavlink_decodes_every_message_we_send() {
    let Some(py) = python_with_pymavlink("pymavlink judge") else {
        return;
    };
    let outs = outputs();
    let mut judge = PyProcess::spawn(
        &py,
        "judge_decode.py",
        &["--count", &outs.len().to_string(), "--timeout", "20"],
    );
    let port = judge.read_port();
    let link = start_link(&format!("udpout:127.0.0.1:{port}"), test_settings(5000));
    for (seq, out) in outs.iter().enumerate() {
        let msg = encode(out, &IDS, BOOT_T_MS).unwrap_or_else(|| panic!("cannot encode {out:?}"));
        let frame = encode_v2(IDS.our_system_id, IDS.our_component_id, seq as u8, &msg);
        link.send.send(frame).await.unwrap();
    }
    let lines = tokio::task::spawn_blocking(move || {
        let mut lines = Vec::new();
        let mut line = String::new();
        while judge.stdout.read_line(&mut line).unwrap_or(0) > 0 {
            lines.push(std::mem::take(&mut line));
        }
        let status = judge.child.wait().unwrap();
        (lines, status)
    });
    let (lines, status) = tokio::time::timeout(Duration::from_secs(30), lines)
        .await
        .expect("judge did not finish")
        .unwrap();
    link.cancel.cancel();
    let got: Vec<Value> = lines
        .iter()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{l:?}: {e}")))
        .collect();
    assert!(
        status.success(),
        "judge got {} of {}: {got:#?}",
        got.len(),
        outs.len()
    );
    assert_eq!(got.len(), outs.len(), "{got:#?}");

    for (i, m) in got.iter().enumerate() {
        assert_ne!(m["type"], "BAD_DATA", "message {i}: {m}");
        assert_eq!(m["version"], 2, "we send MAVLink 2: {m}");
        assert_eq!(
            (u(&m["src_system"]), u(&m["src_component"])),
            (1, 197),
            "{m}"
        );
        assert_eq!(u(&m["seq"]), i as u64, "{m}");
    }
    let f = |i: usize| &got[i]["fields"];

    assert_eq!(got[0]["type"], "HEARTBEAT");
    let hb = f(0);
    assert_eq!(u(&hb["type"]), 18, "MAV_TYPE_ONBOARD_CONTROLLER");
    assert_eq!(u(&hb["autopilot"]), 8, "MAV_AUTOPILOT_INVALID");
    assert_eq!(u(&hb["base_mode"]), 0);
    assert_eq!(u(&hb["custom_mode"]), 0);
    assert_eq!(u(&hb["system_status"]), 3, "MAV_STATE_STANDBY");
    assert_eq!(u(&hb["mavlink_version"]), 3);

    assert_eq!(got[1]["type"], "COMMAND_LONG");
    let c = f(1);
    assert_eq!(u(&c["command"]), 511);
    assert_eq!((u(&c["target_system"]), u(&c["target_component"])), (1, 1));
    assert_eq!(u(&c["confirmation"]), 2);
    for (k, want) in [105.0f32, 5000.0, 0.0, 0.0, 0.0, 0.0, 1.0]
        .iter()
        .enumerate()
    {
        assert_f32(&c[format!("param{}", k + 1)], *want, "COMMAND_LONG param");
    }

    assert_eq!(got[2]["type"], "VISION_POSITION_ESTIMATE");
    let v = f(2);
    assert_eq!(u(&v["usec"]), 1_765_000_000_123_456);
    for (k, want) in [("x", 1.25f32), ("y", -2.5), ("z", -10.125)] {
        assert_f32(&v[k], want, k);
    }
    for (k, want) in [("roll", 0.01f32), ("pitch", -0.02), ("yaw", 1.5)] {
        assert_f32(&v[k], want, k);
    }
    let cov = v["covariance"].as_array().expect("covariance extension");
    assert_eq!(cov.len(), 21);
    for (i, c) in cov.iter().enumerate() {
        assert_f32(c, 0.25 + i as f32 * 0.5, "covariance");
    }
    assert_eq!(u(&v["reset_counter"]), 7);

    let v = f(3);
    let cov = v["covariance"].as_array().expect("covariance extension");
    assert_eq!(cov.len(), 21);
    assert_f32(&cov[0], f32::NAN, "covariance[0] = NaN means unknown");
    assert!(cov[1..].iter().all(|c| f32_of(c) == 0.0), "{cov:?}");
    assert_eq!(u(&v["reset_counter"]), 0);
    assert_f32(&v["z"], -1.0, "z");

    assert_eq!(got[4]["type"], "SET_POSITION_TARGET_LOCAL_NED");
    let s = f(4);
    assert_eq!(u(&s["time_boot_ms"]), BOOT_T_MS as u64);
    assert_eq!((u(&s["target_system"]), u(&s["target_component"])), (1, 1));
    assert_eq!(u(&s["coordinate_frame"]), 1, "MAV_FRAME_LOCAL_NED");
    assert_eq!(u(&s["type_mask"]), 0x0DC0);
    for (k, want) in [
        ("x", 3.0f32),
        ("y", -4.5),
        ("z", -20.0),
        ("vx", 0.5),
        ("vy", -0.25),
        ("vz", 0.125),
        ("afx", 0.0625),
        ("afy", 0.0),
        ("afz", -0.03125),
        ("yaw", 0.75),
        ("yaw_rate", -0.1),
    ] {
        assert_f32(&s[k], want, k);
    }

    assert_eq!(got[5]["type"], "STATUSTEXT");
    assert_eq!(u(&f(5)["severity"]), 4, "MAV_SEVERITY_WARNING");
    assert_eq!(f(5)["text"], TEXT_50);
    assert_eq!(u(&f(6)["severity"]), 2, "MAV_SEVERITY_CRITICAL");
    assert_eq!(f(6)["text"], TEXT_50, "cut to 50 bytes");

    assert_eq!(got[7]["type"], "NAMED_VALUE_FLOAT");
    assert_eq!(f(7)["name"], "DR_ERR");
    assert_f32(&f(7)["value"], 1.25, "value");
    assert_eq!(u(&f(7)["time_boot_ms"]), BOOT_T_MS as u64);
    assert_eq!(f(8)["name"], "ABCDEFGHIJ");
    assert_f32(&f(8)["value"], -3.5e-3, "value");

    assert_eq!(got[9]["type"], "TIMESYNC");
    let t = f(9);
    assert_eq!(t["tc1"].as_i64(), Some(0));
    assert_eq!(t["ts1"].as_i64(), Some(1_765_000_000_123_456_789));
    // target_system/target_component are a newer extension that pymavlink 2.4.50's dialect
    // does not know yet; check them only when the judge decodes them.
    if !t["target_system"].is_null() {
        assert_eq!((u(&t["target_system"]), u(&t["target_component"])), (1, 1));
    }
}
