//! Live mode across link transitions with the pymavlink fake FC: the daemon listening
//! (udpin) before any FC talks, and an FC that dies and comes back (the daemon notices the
//! silence, reconnects and asks for its streams again without a restart).

use crate::live_support;
use crate::py_support;

use std::time::Duration;

use live_support::{check_identity, collect, finish, interval_requested, start_daemon_with};
use live_support::{wait_record, DEADLINE};
use py_support::{python_with_pymavlink, PyProcess};
use quadposnet::engine::types::{ImuSource, Input, LinkEvent};
use tokio::sync::mpsc;
use tokio::time::Instant;

async fn wait_input(
    inputs: &mut mpsc::UnboundedReceiver<(u64, Input)>,
    what: &str,
    pred: impl Fn(&Input) -> bool,
) {
    let until = Instant::now() + DEADLINE;
    loop {
        match tokio::time::timeout_at(until, inputs.recv()).await {
            Ok(Some((_, i))) if pred(&i) => return,
            Ok(Some(_)) => {}
            _ => panic!("no {what} within {DEADLINE:?}"),
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn udpin_daemon_waits_for_the_fc_then_replies_to_it() {
    let Some(py) = python_with_pymavlink("udpin live") else {
        return;
    };
    let mut s = start_daemon_with("udpin:127.0.0.1:0", 3000);
    let local = tokio::time::timeout(DEADLINE, s.opened.recv())
        .await
        .expect("link never opened")
        .flatten()
        .expect("udp socket address");
    let dir = tempfile::tempdir().unwrap();
    let rec_path = dir.path().join("fc.json");
    let rec_arg = rec_path.display().to_string();
    let connect = local.to_string();
    // our first HEARTBEAT goes out at the first tick (100 ms): let it, before any FC speaks
    tokio::time::sleep(Duration::from_millis(400)).await;
    let mut fc = PyProcess::spawn(
        &py,
        "fake_fc.py",
        &["--connect", &connect, "--record", &rec_arg],
    );
    let _ = fc.read_port();
    let seen = collect(&mut s.inputs, ImuSource::RawImu, 20).await;
    assert!(seen.link_up);
    let rec = wait_record(&rec_path, "rate requests and our heartbeat", |r| {
        interval_requested(r, 27).is_some() && r["heartbeat_count"].as_u64() > Some(0)
    })
    .await;
    check_identity(&rec);
    let (summary, _) = finish(s, fc).await;
    // our first heartbeat went out before any FC had spoken: dropped and counted, no error
    assert!(summary.link.tx_dropped_no_peer >= 1, "{summary:?}");
    assert_eq!(summary.link.ups, 1, "{summary:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn fc_restart_over_udp_reconnects_and_rerequests_rates() {
    let Some(py) = python_with_pymavlink("fc restart") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let rec1 = dir.path().join("fc1.json").display().to_string();
    let rec2_path = dir.path().join("fc2.json");
    let rec2 = rec2_path.display().to_string();
    let mut fc1 = PyProcess::spawn(
        &py,
        "fake_fc.py",
        &["--listen", "127.0.0.1:0", "--record", &rec1],
    );
    let port = fc1.read_port();
    let mut s = start_daemon_with(&format!("udpout:127.0.0.1:{port}"), 800);
    collect(&mut s.inputs, ImuSource::RawImu, 20).await;

    // the FC dies: the watchdog reports the link down
    let t_dead = Instant::now();
    fc1.terminate();
    wait_input(&mut s.inputs, "link down", |i| {
        matches!(i, Input::Link(LinkEvent::Down))
    })
    .await;
    eprintln!("link down {:?} after the FC died", t_dead.elapsed());

    // a new FC process on the same port, streaming nothing until asked
    let listen = format!("127.0.0.1:{port}");
    let t_spawn = Instant::now();
    let mut fc2 = PyProcess::spawn(&py, "fake_fc.py", &["--listen", &listen, "--record", &rec2]);
    assert_eq!(fc2.read_port(), port);
    // measured from the moment the new FC's socket is bound
    let t_back = Instant::now();
    eprintln!("python start-up took {:?}", t_back - t_spawn);
    wait_input(&mut s.inputs, "link up", |i| {
        matches!(i, Input::Link(LinkEvent::Up))
    })
    .await;
    let up_after = t_back.elapsed();
    wait_input(
        &mut s.inputs,
        "RAW_IMU from the new FC",
        |i| matches!(i, Input::Imu(x) if x.source == ImuSource::RawImu),
    )
    .await;
    let imu_after = t_back.elapsed();
    eprintln!(
        "new FC process: link up after {up_after:?}, IMU streaming after {imu_after:?} \
         (it can only answer once our next 1 Hz heartbeat reaches it)"
    );
    // functional bound with a wide margin for a loaded CI machine
    assert!(imu_after < Duration::from_secs(10), "{imu_after:?}");
    let rec = wait_record(&rec2_path, "re-requested rates and our heartbeat", |r| {
        interval_requested(r, 27) == Some(5000) && r["heartbeat_count"].as_u64() > Some(0)
    })
    .await;
    check_identity(&rec);
    let (summary, _) = finish(s, fc2).await;
    assert!(summary.link.ups >= 2, "{summary:?}");
    assert!(summary.link.downs >= 1, "{summary:?}");
}
