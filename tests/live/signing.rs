//! MAVLink 2 signing and command authority end to end (#14 item 2): the daemon binary with a
//! signing key file against `scripts/fake_fc.py`, whose pymavlink signs everything it sends
//! with the same passphrase-derived key and checks every signature the daemon sends.
//!
//! Commands to the daemon (31010, deny GNSS) arrive: unsigned from the ground station's ids
//! (refused, MAV_RESULT_DENIED), signed with another key (dropped: no answer), correctly signed
//! from a stranger (refused), and correctly signed from the ground station (acted on: the EKF
//! source switch to set 2 follows). Everything the daemon sends must verify in pymavlink.

use crate::live_support::{daemon_binary, read_record, wait_record};
use crate::py_support::{python_with_pymavlink, PyProcess};
use serde_json::Value;
use std::os::unix::fs::PermissionsExt;

const PASSPHRASE: &str = "quadposnet signing test";

fn acks_31010(rec: &Value) -> Vec<(String, u64, f64)> {
    rec["acks"]
        .as_array()
        .map(|a| {
            a.iter()
                .filter(|k| k["command"].as_u64() == Some(31010))
                .map(|k| {
                    (
                        k["target"].as_str().unwrap_or("").to_string(),
                        k["result"].as_u64().unwrap_or(99),
                        k["t_s"].as_f64().unwrap_or(0.0),
                    )
                })
                .collect()
        })
        .unwrap_or_default()
}

fn set2_times(rec: &Value) -> Vec<f64> {
    rec["commands"]
        .as_array()
        .map(|a| {
            a.iter()
                .filter(|c| c["command"].as_u64() == Some(42007))
                .filter(|c| c["params"][0].as_f64() == Some(2.0))
                .filter_map(|c| c["t_s"].as_f64())
                .collect()
        })
        .unwrap_or_default()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn only_signed_commands_from_the_ground_station_act_and_everything_we_send_verifies() {
    let Some(py) = python_with_pymavlink("signing") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let rec_path = dir.path().join("fc.json");
    let rec_arg = rec_path.display().to_string();
    let (fc, port) = PyProcess::fake_fc_listening(
        &py,
        &rec_arg,
        &[
            "--signing-passphrase",
            PASSPHRASE,
            "--inject",
            "6,255,190,31010,1,none",
            "--inject",
            "7,255,190,31010,1,bad",
            "--inject",
            "8,42,42,31010,1,good",
            "--inject",
            "10,255,190,31010,1,good",
            "--max-seconds",
            "60",
        ],
    );
    let key = dir.path().join("signing.key");
    std::fs::write(&key, format!("{PASSPHRASE}\n")).unwrap();
    std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o600)).unwrap();
    let cfg = dir.path().join("config.toml");
    std::fs::write(
        &cfg,
        format!("[mavlink]\nsigning_key_file = \"{}\"\n", key.display()),
    )
    .unwrap();
    let mut daemon = daemon_binary(port, &cfg).spawn().unwrap();
    let rec = wait_record(&rec_path, "the signed command acted on", |r| {
        !set2_times(r).is_empty() || r["acks"].as_array().is_some_and(|a| a.len() > 3)
    })
    .await;
    tokio::time::sleep(std::time::Duration::from_millis(500)).await;
    let _ = daemon.kill();
    let _ = daemon.wait();
    fc.terminate();
    let rec = read_record(&rec_path).unwrap_or(rec);

    let acks = acks_31010(&rec);
    let results: Vec<(&str, u64)> = acks.iter().map(|(t, r, _)| (t.as_str(), *r)).collect();
    assert_eq!(
        results,
        vec![("255:190", 2), ("42:42", 2), ("255:190", 0)],
        "unsigned: denied; bad signature: no answer; stranger: denied; signed GCS: accepted \
         ({acks:?})"
    );
    let accepted_at = acks[2].2;
    let sets = set2_times(&rec);
    assert!(
        sets.first().is_some_and(|t| *t >= accepted_at - 0.5),
        "a source switch before the signed command: {sets:?} (accepted at {accepted_at})"
    );
    // everything the daemon sent verified in pymavlink; nothing arrived unsigned or badly signed
    let signed = &rec["signed"];
    let n = |k: &str| signed[k].as_u64().unwrap_or(0);
    assert!(
        n("VISION_POSITION_ESTIMATE@1:197") > 30 && n("HEARTBEAT@1:197") >= 3,
        "signed frames from the daemon: {signed}"
    );
    assert_eq!(rec["unsigned"], serde_json::json!({}), "unsigned frames");
    assert_eq!(
        rec["bad_signature"], 0,
        "badly signed frames from the daemon"
    );
}
