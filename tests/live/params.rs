//! The MAVLink parameter protocol on our component (#16 item 6), as QGroundControl and Mission
//! Planner use it: the daemon binary against `scripts/fake_fc.py`, which also plays the ground
//! station (255:190) through the autopilot's routing, with pymavlink packing every request and
//! parsing every PARAM_VALUE.
//!
//! Listed to all components, read by name and by index, written (accepted; refused for the
//! sender, for the value, for the envelope), read back, the denial parameter acting as command 31010
//! does, and an autopilot parameter broadcast to every component left unanswered.

use crate::live_support::{daemon_binary, read_record, wait_record};
use crate::py_support::{python_with_pymavlink, PyProcess};
use serde_json::Value;

/// PARAM_VALUEs from the daemon (1:197), as (name, value, index, count, type).
fn ours(rec: &Value) -> Vec<(String, f64, u64, u64, u64, f64)> {
    rec["param_values"]
        .as_array()
        .map(|a| {
            a.iter()
                .filter(|p| p["src"] == "1:197")
                .map(|p| {
                    (
                        p["name"].as_str().unwrap_or("").to_string(),
                        p["value"].as_f64().unwrap_or(f64::NAN),
                        p["index"].as_u64().unwrap_or(u64::MAX),
                        p["count"].as_u64().unwrap_or(0),
                        p["type"].as_u64().unwrap_or(0),
                        p["t_s"].as_f64().unwrap_or(0.0),
                    )
                })
                .collect()
        })
        .unwrap_or_default()
}

/// The values of `name` received in the time slot [from_s, to_s).
fn values_of(rec: &Value, name: &str, from_s: f64, to_s: f64) -> Vec<f64> {
    ours(rec)
        .into_iter()
        .filter(|p| p.0 == name && p.5 >= from_s && p.5 < to_s)
        .map(|p| p.1)
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_ground_station_lists_reads_and_sets_our_parameters() {
    let Some(py) = python_with_pymavlink("params") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let rec_path = dir.path().join("fc.json");
    let rec_arg = rec_path.display().to_string();
    let ops = [
        "4,255,190,0,list,none",
        "5,255,190,197,read=QPN_TRAJ_AMP_M,none",
        "5.5,255,190,197,read#11,none",
        "6,255,190,197,set=QPN_TRAJ_AMP_M=1.5,none",
        "6.5,42,42,197,set=QPN_TRAJ_AMP_M=0.5,none",
        "7,255,190,197,set=QPN_TRAJ_LEGS=2.5,none",
        "7.25,255,190,197,set=QPN_TRAJ_AMP_M=20,none",
        "7.5,255,190,197,read=QPN_TRAJ_AMP_M,none",
        "8,255,190,0,set=EK3_SRC1_POSXY=6,none",
        "8.5,255,190,197,set=QPN_DENY_GNSS=1,none",
    ];
    let mut args = vec!["--max-seconds", "40"];
    for op in &ops {
        args.extend(["--param", op]);
    }
    let (fc, port) = PyProcess::fake_fc_listening(&py, &rec_arg, &args);
    let cfg = dir.path().join("config.toml");
    std::fs::write(&cfg, "").unwrap();
    let mut daemon = daemon_binary(port, &cfg).spawn().unwrap();
    let set2 = |r: &Value| {
        r["commands"].as_array().is_some_and(|a| {
            a.iter().any(|c| {
                c["command"].as_u64() == Some(42007)
                    && c["params"][0].as_f64() == Some(2.0)
                    && c["t_s"].as_f64().is_some_and(|t| t >= 8.5)
            })
        })
    };
    let rec = wait_record(&rec_path, "the denial parameter acting", set2).await;
    let _ = daemon.kill();
    let _ = daemon.wait();
    fc.terminate();
    let rec = read_record(&rec_path).unwrap_or(rec);
    let all = ours(&rec);

    // the list: every parameter once, indices 0..count, all REAL32 (9)
    let listed: Vec<_> = all.iter().filter(|p| p.5 >= 4.0 && p.5 < 5.0).collect();
    let count = listed.first().map(|p| p.3).unwrap_or(0);
    assert!(count >= 10, "listed {listed:?}");
    let mut indices: Vec<u64> = listed.iter().map(|p| p.2).collect();
    indices.sort_unstable();
    assert_eq!(indices, (0..count).collect::<Vec<_>>(), "{listed:?}");
    assert!(
        listed.iter().all(|p| p.3 == count && p.4 == 9),
        "{listed:?}"
    );
    let default_amp = listed
        .iter()
        .find(|p| p.0 == "QPN_TRAJ_AMP_M")
        .map(|p| p.1)
        .expect("QPN_TRAJ_AMP_M listed");
    let default_legs = listed
        .iter()
        .find(|p| p.0 == "QPN_TRAJ_LEGS")
        .map(|p| p.1)
        .expect("QPN_TRAJ_LEGS listed");
    assert_ne!(default_amp, 1.5, "the test must change the value");

    // reads by name and by index answer one value
    assert_eq!(
        values_of(&rec, "QPN_TRAJ_AMP_M", 5.0, 5.5),
        vec![default_amp]
    );
    let by_index: Vec<_> = all.iter().filter(|p| p.5 >= 5.5 && p.5 < 6.0).collect();
    assert_eq!(by_index.len(), 1, "{by_index:?}");
    assert_eq!(by_index[0].2, 11);
    assert_eq!(by_index[0].0, "QPN_RECOVERY");
    // an accepted write echoes the new value; a stranger's write, a value that is not whole
    // and a trajectory that no longer fits its envelope echo the value in force
    assert_eq!(values_of(&rec, "QPN_TRAJ_AMP_M", 6.0, 6.5), vec![1.5]);
    assert_eq!(values_of(&rec, "QPN_TRAJ_AMP_M", 6.5, 7.0), vec![1.5]);
    assert_eq!(
        values_of(&rec, "QPN_TRAJ_LEGS", 7.0, 7.25),
        vec![default_legs]
    );
    assert_eq!(values_of(&rec, "QPN_TRAJ_AMP_M", 7.25, 7.5), vec![1.5]);
    assert_eq!(values_of(&rec, "QPN_TRAJ_AMP_M", 7.5, 8.0), vec![1.5]);
    // an autopilot parameter set on every component: not ours, not answered
    assert!(
        all.iter().all(|p| p.0.starts_with("QPN_")),
        "answered for a parameter not ours: {all:?}"
    );
    // the denial parameter acts: value 1, and the switch to ExtNav follows
    assert_eq!(values_of(&rec, "QPN_DENY_GNSS", 8.5, 40.0), vec![1.0]);
    assert!(set2(&rec), "no source switch after QPN_DENY_GNSS = 1");
}
