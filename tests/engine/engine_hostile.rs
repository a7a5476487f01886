//! Bytes → frames → MAVLink decode → engine, on hostile but CRC-valid traffic: the SITL
//! fixture's frames with mutated payloads (bit flips, NaN/∞/huge floats, sensor times near
//! 2^63 and u64::MAX) whose CRC is recomputed so they reach the engine, and record times that
//! jump back and forth. A seeded, deterministic campaign (the same every run): the engine
//! never panics, every step returns, and what would steer the vehicle (VISION_POSITION_ESTIMATE,
//! setpoints, NAMED_VALUE_FLOAT) is always finite.

use std::path::Path;

use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::Message;
use quadposnet::config::Config;
use quadposnet::engine::types::Output;
use quadposnet::engine::Engine;
use quadposnet::io::tlog::decode_all;
use quadposnet::mav::decode::{decode, Addressing};
use quadposnet::mav::frame::{mavlink_crc, FrameDecoder, FrameEvent, MavVersion, RawFrame};
use quadposnet::nn::TractRegressor;

struct XorShift(u64);

impl XorShift {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

/// Header length before the payload, by version.
fn header_len(f: &RawFrame) -> usize {
    match f.version {
        MavVersion::V1 => 6,
        MavVersion::V2 => 10,
    }
}

/// Mutate the payload of an unsigned frame and fix its CRC, so it still validates.
fn mutate(f: &RawFrame, x: &mut XorShift) -> Vec<u8> {
    let mut b = f.bytes.clone();
    let h = header_len(f);
    let len = b[1] as usize;
    if len == 0 {
        return b;
    }
    let specials: [[u8; 8]; 6] = [
        f32::NAN.to_le_bytes().repeat(2).try_into().unwrap(),
        f32::INFINITY.to_le_bytes().repeat(2).try_into().unwrap(),
        f32::MAX.to_le_bytes().repeat(2).try_into().unwrap(),
        (1u64 << 63).to_le_bytes(),
        u64::MAX.to_le_bytes(),
        [0; 8],
    ];
    for _ in 0..1 + x.below(4) {
        let at = h + x.below(len);
        match x.below(4) {
            0 => b[at] ^= 1 << x.below(8),
            1 => b[at] = x.next() as u8,
            _ => {
                // an aligned 4- or 8-byte field overwritten with a special value
                let s = &specials[x.below(specials.len())];
                let start = h + (x.below(len) & !3);
                for (k, v) in s.iter().enumerate().take(4 + 4 * x.below(2)) {
                    if start + k < h + len {
                        b[start + k] = *v;
                    }
                }
            }
        }
    }
    let crc_end = h + len;
    let crc = mavlink_crc(&b[1..crc_end], MavMessage::extra_crc(f.message_id));
    b[crc_end..crc_end + 2].copy_from_slice(&crc.to_le_bytes());
    b
}

fn check_output(o: &Output, round: u32) {
    assert!(o.is_finite(), "round {round}: {o:?}");
}

#[test]
fn hostile_valid_frames_never_panic_the_engine_nor_make_it_send_non_finite_values() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let bytes = std::fs::read(root.join("tests/data/sitl_gnss_outage_onset.tlog")).unwrap();
    let (events, _) = decode_all(&bytes);
    let records: Vec<_> = events
        .iter()
        .map(|e| e.record().clone())
        .filter(|r| {
            r.frame.bytes.get(2).is_some_and(|f| f & 1 == 0) || r.frame.version == MavVersion::V1
        })
        .collect();
    assert!(records.len() > 1000, "{}", records.len());
    let a = Addressing {
        vehicle_system_id: 1,
        vehicle_component_id: 1,
        our_system_id: 1,
        our_component_id: 197,
    };
    let model = root.join("models/cf-sh-s0.onnx");
    let mut x = XorShift(0x2545_F491_4F6C_DD1D);
    let mut out = Vec::new();
    let (mut steps, mut mutated, mut visions) = (0u64, 0u64, 0u64);
    for round in 0..40u32 {
        let regressor = TractRegressor::load(&model).unwrap();
        let mut engine = Engine::new(Config::default().engine_config(), Some(Box::new(regressor)));
        // the mutation rate grows with the round: from a few frames to most of them
        let rate = 1 + round as usize * 8;
        let mut t_shift: i64 = 0;
        let mut dec = FrameDecoder::new();
        for r in &records {
            let wire = if x.below(100) < rate {
                mutated += 1;
                mutate(&r.frame, &mut x)
            } else {
                r.frame.bytes.clone()
            };
            // now and then the record clock jumps (hours back or forward, or to the extremes)
            if x.below(2000) == 0 {
                t_shift = match x.below(4) {
                    0 => -3_600_000_000,
                    1 => 86_400_000_000,
                    2 => i64::MIN / 2,
                    _ => 0,
                };
            }
            let t_us = r.t_us.saturating_add_signed(t_shift);
            dec.push_bounded(&wire);
            while let Some(ev) = dec.next_event() {
                let FrameEvent::Frame(f) = ev else { continue };
                let Ok(msg) = f.decode() else { continue };
                let Ok(input) = decode(&a, f.system_id, f.component_id, &msg) else {
                    continue;
                };
                engine.step(t_us, &input, &mut out);
                steps += 1;
                for o in out.drain(..) {
                    if matches!(o, Output::Vision(_)) {
                        visions += 1;
                    }
                    check_output(&o, round);
                }
            }
            dec.discard_pending();
        }
    }
    eprintln!("{steps} engine steps, {mutated} mutated frames, {visions} VPEs checked");
    assert!(steps > 10_000 && mutated > 1000 && visions > 100);
}
