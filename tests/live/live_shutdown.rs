//! Live mode lifecycle without pymavlink: shutdown while the link cannot open, a bad address,
//! and a hostile wire (garbage plus CRC-valid frames with random payloads for every message id
//! the dialect knows) that must be counted and survived — no panic in the link, the decoder or
//! the engine.

use std::time::Duration;

use quadposnet::app::live::{run_with_cancel, LiveError};
use quadposnet::config::Config;
use quadposnet::mav::frame::{encode_v2, is_known_message};
use tokio::io::AsyncWriteExt;
use tokio::net::TcpListener;
use tokio_util::sync::CancellationToken;

fn config(address: &str) -> Config {
    let mut cfg = Config::default();
    cfg.link.address = address.into();
    cfg.link.reconnect_min_ms = 50;
    cfg.link.reconnect_max_ms = 200;
    cfg.record.enabled = false;
    cfg
}

#[tokio::test]
async fn cancel_while_the_port_is_missing_returns_promptly() {
    let cfg = config("serial:/nonexistent/ttyQPN0:57600");
    let token = CancellationToken::new();
    let run = tokio::spawn({
        let token = token.clone();
        async move { run_with_cancel(&cfg, token).await }
    });
    tokio::time::sleep(Duration::from_millis(400)).await;
    assert!(
        !run.is_finished(),
        "a missing port must be retried, not fatal"
    );
    token.cancel();
    let summary = tokio::time::timeout(Duration::from_secs(5), run)
        .await
        .expect("did not stop within 5 s of cancel")
        .unwrap()
        .expect("live mode failed");
    assert!(summary.link.open_failures >= 2, "{summary:?}");
    assert_eq!(summary.link.ups, 0, "{summary:?}");
    // our heartbeats were produced and dropped while the link was down
    assert!(summary.shell.frames_encoded >= 1, "{summary:?}");
}

#[tokio::test]
async fn a_bad_address_is_a_configuration_error() {
    let cfg = config("carrier-pigeon:coop:1");
    let err = run_with_cancel(&cfg, CancellationToken::new())
        .await
        .expect_err("must not run");
    assert!(matches!(err, LiveError::Address(_)), "{err}");
    assert!(err.to_string().contains("unknown scheme"), "{err}");
}

struct XorShift(u64);

impl XorShift {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    fn byte(&mut self) -> u8 {
        self.next() as u8
    }
}

/// A MAVLink 2 frame from system 1 with a valid CRC but arbitrary payload bytes.
fn random_valid_frame(rng: &mut XorShift, msg_id: u32, seq: u8) -> Vec<u8> {
    let len = (rng.next() % 256) as usize;
    let mut f = vec![
        0xFD,
        len as u8,
        0,
        0,
        seq,
        1,
        1,
        msg_id as u8,
        (msg_id >> 8) as u8,
        (msg_id >> 16) as u8,
    ];
    for _ in 0..len {
        // bias towards extreme values: NaN/inf patterns, 0xFF, 0x00
        f.push(match rng.next() % 4 {
            0 => 0xFF,
            1 => 0x7F,
            2 => 0x00,
            _ => rng.byte(),
        });
    }
    let extra =
        <mavlink::dialects::ardupilotmega::MavMessage as mavlink::Message>::extra_crc(msg_id);
    let crc = mavlink::calculate_crc(&f[1..], extra);
    f.extend(crc.to_le_bytes());
    f
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn hostile_wire_is_counted_and_survived() {
    let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
    let port = listener.local_addr().unwrap().port();
    let mut cfg = config(&format!("tcpout:127.0.0.1:{port}"));
    cfg.link.silence_timeout_ms = 5000;
    let token = CancellationToken::new();
    let run = tokio::spawn({
        let token = token.clone();
        async move { run_with_cancel(&cfg, token).await }
    });
    let (mut s, _) = tokio::time::timeout(Duration::from_secs(5), listener.accept())
        .await
        .expect("daemon never connected")
        .unwrap();
    let known: Vec<u32> = (0..65_536u32).filter(|&id| is_known_message(id)).collect();
    assert!(known.len() > 200, "dialect ids: {}", known.len());
    let mut rng = XorShift(0x5EED_1234_ABCD_0001);
    let heartbeat = encode_v2(
        1,
        1,
        0,
        &mavlink::dialects::ardupilotmega::MavMessage::HEARTBEAT(
            mavlink::dialects::ardupilotmega::HEARTBEAT_DATA {
                autopilot:
                    mavlink::dialects::ardupilotmega::MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
                ..Default::default()
            },
        ),
    );
    let mut sent_valid = 0u64;
    for round in 0..6 {
        let mut chunk = Vec::new();
        for (i, &id) in known.iter().enumerate() {
            chunk.extend(random_valid_frame(&mut rng, id, i as u8));
            sent_valid += 1;
            if i % 7 == 0 {
                for _ in 0..(rng.next() % 40) {
                    chunk.push(match rng.next() % 3 {
                        0 => 0xFD,
                        1 => 0xFE,
                        _ => rng.byte(),
                    });
                }
            }
            if i % 50 == 0 {
                chunk.extend(&heartbeat);
            }
        }
        s.write_all(&chunk).await.expect("daemon dropped the link");
        eprintln!("round {round}: {} bytes", chunk.len());
    }
    tokio::time::sleep(Duration::from_millis(500)).await;
    assert!(!run.is_finished(), "live mode ended on hostile input");
    token.cancel();
    let summary = tokio::time::timeout(Duration::from_secs(10), run)
        .await
        .expect("did not stop")
        .unwrap()
        .expect("live mode failed (engine panic?)");
    eprintln!("{summary:?}");
    let l = summary.link;
    assert!(l.rx_garbage_bytes > 0, "{l:?}");
    assert!(l.rx_frames > sent_valid / 2, "{l:?} of {sent_valid}");
    assert_eq!(l.downs, 0, "garbage must not drop the link: {l:?}");
    let sh = summary.shell;
    assert!(sh.engine_inputs > 0 && sh.unused > 0, "{sh:?}");
}

/// A regressor that panics as soon as the engine asks it anything (an engine bug stand-in).
struct PanicRegressor;

impl quadposnet::engine::regressor::Regressor for PanicRegressor {
    fn spec(&self) -> quadposnet::engine::regressor::WindowSpec {
        panic!("test: engine bug")
    }
    fn output_frame(&self) -> quadposnet::engine::regressor::OutputFrame {
        panic!("test: engine bug")
    }
    fn predict(
        &mut self,
        _window: &quadposnet::engine::regressor::ImuWindow,
    ) -> Result<
        quadposnet::engine::regressor::Prediction,
        quadposnet::engine::regressor::RegressorError,
    > {
        panic!("test: engine bug")
    }
}

#[tokio::test]
async fn an_engine_panic_ends_the_session_with_an_error_even_while_the_link_is_down() {
    let cfg = config("serial:/nonexistent/ttyQPN2:57600");
    let mut opts = quadposnet::app::live::LiveOptions::from_config(&cfg).unwrap();
    opts.regressor = Some(Box::new(PanicRegressor));
    let token = CancellationToken::new();
    let err = tokio::time::timeout(
        Duration::from_secs(5),
        quadposnet::app::live::run_live(opts, token),
    )
    .await
    .expect("live mode hung after the engine died")
    .expect_err("an engine panic is an error");
    assert!(matches!(err, LiveError::EnginePanicked(_)), "{err}");
    assert!(err.to_string().contains("test: engine bug"), "{err}");
}
