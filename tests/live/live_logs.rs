//! What an operator sees: `link up` / `link down` at INFO with the address and the reason, and
//! the periodic INFO `stats` line with rx/tx counts, garbage, other-system frames and the
//! engine queue high-water mark.

use crate::link_support;

use std::io::Write;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use link_support::{fc_heartbeat, fc_raw_imu};
use quadposnet::app::live::{run_live, LiveOptions};
use quadposnet::config::Config;
use quadposnet::mav::frame::encode_v2;
use tokio::io::AsyncWriteExt;
use tokio::net::TcpListener;
use tokio_util::sync::CancellationToken;

#[derive(Clone, Default)]
struct Buf(Arc<Mutex<Vec<u8>>>);

impl Write for Buf {
    fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
        self.0.lock().unwrap().extend_from_slice(b);
        Ok(b.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl Buf {
    fn text(&self) -> String {
        String::from_utf8_lossy(&self.0.lock().unwrap()).into_owned()
    }
}

/// INFO and above, plain text, into a buffer, for this thread (current-thread runtime: every
/// task logs on it).
fn capture_info() -> (Buf, tracing::subscriber::DefaultGuard) {
    let buf = Buf::default();
    let writer = buf.clone();
    let subscriber = tracing_subscriber::fmt()
        .with_max_level(tracing::Level::INFO)
        .with_ansi(false)
        .with_writer(move || writer.clone())
        .finish();
    (buf, tracing::subscriber::set_default(subscriber))
}

// current-thread runtime: every task logs on this thread, under the subscriber set here
#[tokio::test]
async fn link_transitions_and_stats_are_logged_at_info() {
    let (buf, _guard) = capture_info();

    let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
    let port = listener.local_addr().unwrap().port();
    let address = format!("tcpout:127.0.0.1:{port}");
    let mut cfg = Config::default();
    cfg.link.address = address.clone();
    cfg.record.enabled = false;
    let mut opts = LiveOptions::from_config(&cfg).unwrap();
    opts.stats_interval_ms = 200;
    let token = CancellationToken::new();
    let run = tokio::spawn(run_live(opts, token.clone()));

    let (mut s, _) = tokio::time::timeout(Duration::from_secs(5), listener.accept())
        .await
        .expect("no connection")
        .unwrap();
    let mut bytes = fc_heartbeat(0);
    bytes.extend([0x00, 0x11, 0x22]); // garbage
    bytes.extend(encode_v2(
        7,
        1,
        0,
        &mavlink::dialects::ardupilotmega::MavMessage::RAW_IMU(Default::default()),
    )); // another system
    for i in 0..10u8 {
        bytes.extend(fc_raw_imu(i, i as u64 * 5000));
    }
    s.write_all(&bytes).await.unwrap();
    tokio::time::sleep(Duration::from_millis(500)).await;
    drop(s);
    tokio::time::sleep(Duration::from_millis(300)).await;
    token.cancel();
    run.await.unwrap().unwrap();

    let log = buf.text();
    let line = |needle: &str| {
        log.lines()
            .find(|l| l.contains(needle))
            .unwrap_or_else(|| panic!("no line with {needle:?} in:\n{log}"))
            .to_string()
    };
    let up = line("link up");
    assert!(up.contains(" INFO ") && up.contains(&address), "{up}");
    let down = line("link down");
    assert!(down.contains(" INFO ") && down.contains(&address), "{down}");
    // closing with our heartbeats unread makes the kernel send RST: EOF or "reset by peer"
    assert!(
        down.contains("reason=end of stream") || down.contains("reason=read error"),
        "{down}"
    );
    // the last stats line before the drop counted what arrived
    let stats: Vec<&str> = log.lines().filter(|l| l.contains(" stats ")).collect();
    assert!(!stats.is_empty(), "no stats line in:\n{log}");
    let last = stats.last().unwrap();
    for field in [
        "rx_frames=12",
        "garbage_bytes=3",
        "other_system=1",
        "engine_queue_high_water=",
        "tx_frames=",
    ] {
        assert!(last.contains(field), "{field} missing in {last}");
    }
}

/// #16 item 3: a link where no autopilot answers says so (WARN, naming the address and the ids
/// it waits for); once the vehicle's HEARTBEAT arrives it stops saying it; the stop summary is
/// one line.
#[tokio::test]
async fn no_autopilot_heartbeat_is_a_warning_naming_what_we_wait_for() {
    let (buf, _guard) = capture_info();
    let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
    let port = listener.local_addr().unwrap().port();
    let mut cfg = Config::default();
    cfg.link.address = format!("tcpout:127.0.0.1:{port}");
    cfg.record.enabled = false;
    let mut opts = LiveOptions::from_config(&cfg).unwrap();
    opts.stats_interval_ms = 200;
    let token = CancellationToken::new();
    let run = tokio::spawn(run_live(opts, token.clone()));
    let (mut sock, _) = listener.accept().await.unwrap();
    tokio::time::sleep(Duration::from_millis(700)).await;
    let waiting = |t: &str| {
        t.matches("waiting for a HEARTBEAT from the autopilot")
            .count()
    };
    let before = buf.text();
    assert!(waiting(&before) >= 2, "{before}");
    assert!(
        before.contains(&format!("tcpout:127.0.0.1:{port}")),
        "{before}"
    );
    // the vehicle speaks: the warning stops
    for _ in 0..5 {
        sock.write_all(&fc_heartbeat(0)).await.unwrap();
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    let n = waiting(&buf.text());
    tokio::time::sleep(Duration::from_millis(600)).await;
    assert_eq!(waiting(&buf.text()), n, "still waiting after the heartbeat");
    token.cancel();
    run.await.unwrap().unwrap();
    let text = buf.text();
    assert_eq!(text.matches("live mode stopped").count(), 1, "{text}");
}
