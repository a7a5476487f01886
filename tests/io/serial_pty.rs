//! Serial link through a pseudo-terminal pair: stream, unplug, replug, stream again.
//!
//! The link opens a symlink (like `/dev/serial/by-id/...`) that points at the slave side of a
//! pty; a fake flight controller writes frames on the master side. Unplugging closes the master
//! and removes the symlink (the device node disappears); replugging creates a new pty and a new
//! symlink. The link must resume without a restart, within the reconnect bound.

use crate::link_support;

use std::path::Path;
use std::time::Duration;

use link_support::{
    fc_heartbeat, fc_raw_imu, our_heartbeat, start_link, test_settings, wait_for, wait_frames,
    RESUME_BOUND,
};
use quadposnet::io::reconnect::LinkRx;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::sync::mpsc;
use tokio::task::JoinHandle;
use tokio::time::Instant;
use tokio_serial::{SerialPort, SerialStream};
use tokio_util::sync::CancellationToken;

/// A pty whose master side plays a flight controller.
struct PluggedFc {
    stop: CancellationToken,
    task: JoinHandle<()>,
    /// Bytes the daemon wrote to the port.
    received: mpsc::UnboundedReceiver<Vec<u8>>,
}

/// Create a pty, point `link_path` at its slave, stream HEARTBEAT + RAW_IMU at ~100 Hz.
fn plug(link_path: &Path) -> PluggedFc {
    let (mut master, slave) = SerialStream::pair().expect("pty pair");
    let slave_name = slave.name().expect("slave name");
    // The test's own slave handle keeps the pty alive until the link opens it.
    let _ = std::fs::remove_file(link_path);
    std::os::unix::fs::symlink(&slave_name, link_path).expect("symlink");
    let stop = CancellationToken::new();
    let (got_tx, received) = mpsc::unbounded_channel();
    let stop2 = stop.clone();
    let task = tokio::spawn(async move {
        let _slave = slave;
        let mut tick = tokio::time::interval(Duration::from_millis(10));
        let mut seq: u8 = 0;
        let mut buf = [0u8; 1024];
        loop {
            tokio::select! {
                _ = stop2.cancelled() => break,
                _ = tick.tick() => {
                    seq = seq.wrapping_add(1);
                    let mut out = fc_raw_imu(seq, seq as u64 * 10_000);
                    if seq.is_multiple_of(10) {
                        out.extend(fc_heartbeat(seq));
                    }
                    if master.write_all(&out).await.is_err() {
                        break;
                    }
                }
                r = master.read(&mut buf) => match r {
                    Ok(n) if n > 0 => { let _ = got_tx.send(buf[..n].to_vec()); }
                    // EIO until the link opens the slave: keep polling slowly
                    _ => tokio::time::sleep(Duration::from_millis(5)).await,
                },
            }
        }
        // master and slave drop here: the "cable" is pulled
    });
    PluggedFc {
        stop,
        task,
        received,
    }
}

async fn unplug(fc: PluggedFc, link_path: &Path) {
    fc.stop.cancel();
    fc.task.await.expect("fake FC task");
    std::fs::remove_file(link_path).expect("remove symlink");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn serial_survives_unplug_and_replug() {
    let dir = tempfile::tempdir().unwrap();
    let link_path = dir.path().join("ttyFC");
    let mut fc = plug(&link_path);

    let address = format!("serial:{}:921600", link_path.display());
    let mut link = start_link(&address, test_settings(1000));

    wait_for(&mut link.events, RESUME_BOUND, "first link up", |e| {
        matches!(e, LinkRx::Up)
    })
    .await;
    wait_frames(&mut link.events, 20, RESUME_BOUND).await;

    // we can also write to the FC over the same port
    let hb = our_heartbeat(7);
    link.send.send(hb.clone()).await.unwrap();
    let mut seen = Vec::new();
    let until = Instant::now() + RESUME_BOUND;
    while !seen.windows(hb.len()).any(|w| w == hb.as_slice()) {
        let chunk = tokio::time::timeout_at(until, fc.received.recv())
            .await
            .expect("FC never received our heartbeat")
            .expect("FC task ended");
        seen.extend(chunk);
    }

    // pull the cable: the device node disappears
    let t_unplug = Instant::now();
    unplug(fc, &link_path).await;
    let down = wait_for(
        &mut link.events,
        RESUME_BOUND,
        "link down after unplug",
        |e| matches!(e, LinkRx::Down(_)),
    )
    .await;
    eprintln!(
        "serial unplug detected after {:?}: {down:?}",
        t_unplug.elapsed()
    );

    // stay unplugged long enough for several failed reopen attempts
    tokio::time::sleep(Duration::from_millis(700)).await;
    let failures_while_unplugged = link.counters.snapshot().open_failures;
    assert!(
        failures_while_unplugged >= 1,
        "the link should have retried while the device was gone"
    );

    // plug it back in (a different pty, same path)
    let t_replug = Instant::now();
    let fc2 = plug(&link_path);
    wait_for(
        &mut link.events,
        RESUME_BOUND,
        "link up after replug",
        |e| matches!(e, LinkRx::Up),
    )
    .await;
    let resumed = t_replug.elapsed();
    wait_frames(&mut link.events, 20, RESUME_BOUND).await;
    eprintln!("serial streaming resumed {resumed:?} after replug");
    assert!(resumed < RESUME_BOUND, "resumed after {resumed:?}");

    let c = link.counters.snapshot();
    assert_eq!(c.ups, 2, "{c:?}");
    assert_eq!(c.downs, 1, "{c:?}");
    assert_eq!(c.rx_bad_crc, 0, "{c:?}");

    link.cancel.cancel();
    let outcome = tokio::time::timeout(RESUME_BOUND, link.task)
        .await
        .expect("link loop did not stop on cancel")
        .unwrap();
    assert_eq!(outcome, quadposnet::io::reconnect::LinkOutcome::Cancelled);
    unplug(fc2, &link_path).await;
}

#[tokio::test]
async fn serial_silence_trips_the_watchdog() {
    // The port stays open but nothing arrives (a yanked adapter that leaves reads pending):
    // the watchdog drops and reopens it.
    let dir = tempfile::tempdir().unwrap();
    let link_path = dir.path().join("ttyFC");
    let (mut master, slave) = SerialStream::pair().expect("pty pair");
    std::os::unix::fs::symlink(slave.name().unwrap(), &link_path).unwrap();
    // a few frames, then silence with the port still present
    let mut burst = Vec::new();
    for i in 0..5u8 {
        burst.extend(fc_raw_imu(i, i as u64 * 5000));
    }
    master.write_all(&burst).await.unwrap();
    let address = format!("serial:{}:115200", link_path.display());
    let mut link = start_link(&address, test_settings(300));
    wait_for(&mut link.events, RESUME_BOUND, "link up", |e| {
        matches!(e, LinkRx::Up)
    })
    .await;
    let t0 = Instant::now();
    let down = wait_for(&mut link.events, RESUME_BOUND, "watchdog down", |e| {
        matches!(e, LinkRx::Down(_))
    })
    .await;
    assert_eq!(
        down,
        LinkRx::Down(quadposnet::io::reconnect::DownReason::Silence)
    );
    eprintln!("watchdog fired {:?} after the last frame", t0.elapsed());
    // and the port is reopened
    wait_for(&mut link.events, RESUME_BOUND, "reopen", |e| {
        matches!(e, LinkRx::Opened { .. })
    })
    .await;
    assert!(link.counters.snapshot().opens >= 2);
    link.cancel.cancel();
    let _ = link.task.await;
    drop(slave);
}
