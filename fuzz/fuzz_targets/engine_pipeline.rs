//! Fuzz target: bytes → MAVLink frames → decode → engine, as live mode feeds it (through
//! [`Feeder`]: ticks, addressing, decoding, `Engine::step`), with a cheap regressor that
//! answers from the window it is given (now and then NaN). No panic, and every output that
//! could steer the vehicle is finite.
//!
//! The input is a sequence of records, `[dt u16 LE, ×100 µs][source u8][message id u24 LE]
//! [payload length u8][payload]`; each becomes a MAVLink 2 frame with a valid CRC (so the
//! fuzzer reaches the engine instead of the CRC check), from the autopilot (1:1), a ground
//! station (255:190, 255:0) or another system (2:1). `scripts/fuzz_seeds.py` turns tlogs into
//! such records.
#![no_main]

use libfuzzer_sys::fuzz_target;
use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::Message;
use quadposnet::config::Config;
use quadposnet::engine::regressor::{
    ImuWindow, OutputFrame, Prediction, Regressor, RegressorError, WindowSpec,
};
use quadposnet::engine::Engine;
use quadposnet::feed::{FeedConfig, Feeder};
use quadposnet::mav::encode::encode;
use quadposnet::mav::frame::{mavlink_crc, FrameDecoder, FrameEvent};
use std::sync::OnceLock;

/// 2026-12-12T07:16:51Z, µs.
const T0_US: u64 = 1_797_059_811_822_912;
const SOURCES: [(u8, u8); 4] = [(1, 1), (255, 190), (255, 0), (2, 1)];

/// Answers from the window: the first and last samples as a change of position, NaN on every
/// 13th call.
struct Echo {
    calls: u64,
}

impl Regressor for Echo {
    fn spec(&self) -> WindowSpec {
        WindowSpec {
            len: 20,
            stride: 10,
            rate_hz: 100.0,
        }
    }
    fn output_frame(&self) -> OutputFrame {
        OutputFrame::Heading
    }
    fn predict(&mut self, w: &ImuWindow) -> Result<Prediction, RegressorError> {
        self.calls += 1;
        let (Some(a), Some(g)) = (w.acc_frd_mps2.first(), w.gyro_frd_rps.last()) else {
            return Err(RegressorError::WrongLength {
                expected: 20,
                got: 0,
            });
        };
        if self.calls % 13 == 0 {
            return Ok(Prediction {
                dp_m: [f64::NAN; 3],
                sigma_m: None,
            });
        }
        Ok(Prediction {
            dp_m: [a[0] as f64 * 0.01, a[1] as f64 * 0.01, g[2] as f64],
            sigma_m: Some([g[0].abs() as f64, 0.1, a[2].abs() as f64]),
        })
    }
}

fn config() -> &'static Config {
    static CFG: OnceLock<Config> = OnceLock::new();
    CFG.get_or_init(Config::default)
}

/// One MAVLink 2 frame with a valid CRC.
fn frame(seq: u8, (sys, comp): (u8, u8), msg_id: u32, payload: &[u8]) -> Vec<u8> {
    let mut b = vec![0xFD, payload.len() as u8, 0, 0, seq, sys, comp];
    b.extend_from_slice(&msg_id.to_le_bytes()[..3]);
    b.extend_from_slice(payload);
    let crc = mavlink_crc(&b[1..], MavMessage::extra_crc(msg_id));
    b.extend_from_slice(&crc.to_le_bytes());
    b
}

fuzz_target!(|data: &[u8]| {
    let cfg = config();
    let engine = Engine::new(cfg.engine_config(), Some(Box::new(Echo { calls: 0 })));
    let feed = FeedConfig::from_config(cfg);
    let ids = feed.ids;
    let mut feeder = Feeder::new(engine, feed);
    feeder.start(T0_US);
    let mut dec = FrameDecoder::new();
    let mut out = Vec::new();
    let mut t_us = T0_US;
    let mut rest = data;
    let mut seq = 0u8;
    while rest.len() >= 7 {
        let dt_us = u16::from_le_bytes([rest[0], rest[1]]) as u64 * 100;
        let source = SOURCES[rest[2] as usize % SOURCES.len()];
        let msg_id = u32::from_le_bytes([rest[3], rest[4], rest[5], 0]);
        let len = (rest[6] as usize).min(rest.len() - 7);
        let payload = &rest[7..7 + len];
        rest = &rest[7 + len..];
        t_us = t_us.saturating_add(dt_us);
        seq = seq.wrapping_add(1);
        dec.push_bounded(&frame(seq, source, msg_id, payload));
        while let Some(ev) = dec.next_event() {
            if let FrameEvent::Frame(f) = ev {
                feeder.on_frame(t_us, &f, &mut out);
            }
        }
        dec.discard_pending();
        for (at_us, o) in out.drain(..) {
            assert!(o.is_finite(), "at {at_us} µs: {o:?}");
            let _ = encode(&o, &ids, ((at_us - T0_US) / 1000) as u32);
        }
    }
    feeder.idle(t_us.saturating_add(10_000_000), &mut out);
    for (_, o) in out.drain(..) {
        assert!(o.is_finite(), "{o:?}");
    }
});
