//! Unit tests of the frame decoder and encoders: chunking, resync, CRC, signatures, the work bound.

use super::*;
use mavlink::dialects::ardupilotmega::{HEARTBEAT_DATA, RAW_IMU_DATA};

fn sample_stream() -> (Vec<u8>, usize) {
    let mut out = Vec::new();
    let mut n = 0;
    for i in 0..20u8 {
        let imu = MavMessage::RAW_IMU(RAW_IMU_DATA {
            time_usec: 1_000_000 + i as u64 * 5000,
            zacc: -1000,
            xgyro: i as i16,
            ..Default::default()
        });
        let f = if i % 3 == 0 {
            encode_v1(1, 1, i, &imu)
        } else {
            encode_v2(1, 1, i, &imu)
        };
        out.extend_from_slice(&f);
        out.extend_from_slice(&encode_v2(
            1,
            1,
            i,
            &MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()),
        ));
        n += 2;
    }
    (out, n)
}

fn decode_all(dec: &mut FrameDecoder) -> Vec<FrameEvent> {
    std::iter::from_fn(|| dec.next_event()).collect()
}

#[test]
fn every_chunk_size_gives_the_same_frames() {
    let (stream, n) = sample_stream();
    let mut whole = FrameDecoder::new();
    whole.push(&stream);
    let reference = decode_all(&mut whole);
    assert_eq!(reference.len(), n);
    for chunk in 1..=stream.len() {
        let mut dec = FrameDecoder::new();
        let mut got = Vec::new();
        for c in stream.chunks(chunk) {
            dec.push(c);
            got.extend(decode_all(&mut dec));
        }
        assert_eq!(got, reference, "chunk size {chunk}");
        assert_eq!(dec.stats().skipped_bytes, 0);
    }
}

#[test]
fn decoded_values_round_trip_v1_and_v2() {
    let (stream, _) = sample_stream();
    let mut dec = FrameDecoder::new();
    dec.push(&stream);
    let mut gyros = Vec::new();
    for ev in decode_all(&mut dec) {
        let FrameEvent::Frame(f) = ev else {
            panic!("unknown frame")
        };
        if let MavMessage::RAW_IMU(d) = f.decode().unwrap() {
            assert_eq!(d.zacc, -1000);
            gyros.push(d.xgyro);
        }
    }
    assert_eq!(gyros, (0..20).collect::<Vec<i16>>());
}

#[test]
fn crc_matches_the_mavlink_crate_on_every_length() {
    let mut x: u32 = 0x1234_5678;
    let data: Vec<u8> = (0..600)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 17;
            x ^= x << 5;
            x as u8
        })
        .collect();
    for len in 0..data.len() {
        for extra in [0u8, 50, 255] {
            assert_eq!(
                mavlink_crc(&data[..len], extra),
                mavlink::calculate_crc(&data[..len], extra),
                "len {len} extra {extra}"
            );
        }
    }
}

#[test]
fn resyncs_after_garbage_and_bad_crc() {
    let (stream, n) = sample_stream();
    let mut noisy = vec![0x00, STX_V2, 0x05, STX_V1, 0xFF, 0x12];
    noisy.extend_from_slice(&stream[..40]);
    // corrupt one byte of the payload of the first frame: CRC fails
    noisy[6 + 8] ^= 0x55;
    noisy.extend_from_slice(&[STX_V2, 3, 0, 0]);
    noisy.extend_from_slice(&stream[40..]);
    let mut dec = FrameDecoder::new();
    dec.push(&noisy);
    let got = decode_all(&mut dec);
    // all frames that were not corrupted come through
    assert!(got.len() >= n - 3, "{} of {n}", got.len());
    assert!(dec.stats().bad_crc >= 1);
    assert!(dec.stats().skipped_bytes > 0);
}

#[test]
fn unknown_message_id_is_reported_not_trusted() {
    // msg id 0x00FFFE is not in the dialect
    let mut f = vec![STX_V2, 1, 0, 0, 7, 1, 1, 0xFE, 0xFF, 0x00, 0x42];
    f.extend_from_slice(&[0xAA, 0xBB]);
    let mut dec = FrameDecoder::new();
    dec.push_bounded(&f);
    match dec.next_event() {
        Some(FrameEvent::Unknown(raw)) => assert_eq!(raw.message_id, 0xFFFE),
        other => panic!("{other:?}"),
    }
    // in a stream, it waits to see what follows
    let mut dec = FrameDecoder::new();
    dec.push(&f);
    assert_eq!(dec.next_event(), None);
}

#[test]
fn a_false_start_with_an_unknown_id_does_not_swallow_real_frames() {
    let hb = encode_v2(1, 1, 0, &MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()));
    let mut s = vec![0xFD, 0x10, 0, 0, 0, 0, 0xEE, 0xEE, 0xEE];
    for _ in 0..3 {
        s.extend_from_slice(&hb);
    }
    for chunk in [1, 7, s.len()] {
        let mut dec = FrameDecoder::new();
        let mut n = 0;
        for c in s.chunks(chunk) {
            dec.push(c);
            while let Some(ev) = dec.next_event() {
                assert!(matches!(ev, FrameEvent::Frame(_)), "{ev:?}");
                n += 1;
            }
        }
        assert_eq!(n, 3, "chunk {chunk}");
    }
}

#[test]
fn arbitrary_bytes_never_panic() {
    // deterministic xorshift so the test is reproducible
    let mut x: u64 = 0x9E37_79B9_7F4A_7C15;
    let mut dec = FrameDecoder::new();
    for _ in 0..2000 {
        let mut chunk = [0u8; 97];
        for b in chunk.iter_mut() {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            *b = match x % 8 {
                0 => STX_V2,
                1 => STX_V1,
                _ => x as u8,
            };
        }
        dec.push(&chunk);
        while let Some(ev) = dec.next_event() {
            if let FrameEvent::Frame(f) = ev {
                let _ = f.decode();
            }
        }
    }
    assert!(dec.pending() <= MAX_FRAME_LEN);
}

/// CRC work for `input` pushed in `chunk`-byte pieces (datagrams when `bounded`).
fn crc_work(input: &[u8], chunk: usize, bounded: bool) -> FrameStats {
    let mut dec = FrameDecoder::new();
    for c in input.chunks(chunk) {
        if bounded {
            dec.push_bounded(c);
        } else {
            dec.push(c);
        }
        while dec.next_event().is_some() {}
        if bounded {
            dec.discard_pending();
        }
    }
    dec.stats()
}

fn work_bound(input_len: usize) -> u64 {
    (CRC_CREDIT_PER_BYTE + 1) * input_len as u64 + CRC_CREDIT_MAX
}

#[test]
fn crc_work_per_input_byte_is_bounded_for_a_flood_of_start_bytes() {
    // before: each 0xFE opened a 254-byte DEBUG candidate whose 259-byte CRC failed, then
    // the search moved one byte: 1 MB of 0xFE cost 259 MB of CRC
    let n = 1 << 20;
    for fill in [STX_V1, STX_V2] {
        let flood = vec![fill; n];
        for (chunk, bounded) in [(65_507, true), (4096, false), (1, false)] {
            let st = crc_work(&flood, chunk, bounded);
            assert!(
                st.crc_bytes <= work_bound(n),
                "fill {fill:#x} chunk {chunk}: {} CRC bytes for {n} input bytes",
                st.crc_bytes
            );
        }
    }
    // a crafted period-2 pattern: every other byte starts a v1 FILE_TRANSFER_PROTOCOL
    // (id 110, up to 254 bytes) candidate of length 0x6E
    let pattern: Vec<u8> = (0..n)
        .map(|i| if i % 2 == 0 { STX_V1 } else { 110 })
        .collect();
    let st = crc_work(&pattern, 4096, false);
    assert!(st.bad_crc > 0);
    assert!(st.crc_bytes <= work_bound(n), "{} CRC bytes", st.crc_bytes);
}

#[test]
fn real_frames_after_a_flood_still_decode_and_noise_is_resynced_byte_by_byte() {
    let (stream, n) = sample_stream();
    // a datagram-sized flood, then the real frames in later pushes: all of them decode
    let mut dec = FrameDecoder::new();
    dec.push(&vec![STX_V1; 65_000]);
    while dec.next_event().is_some() {}
    dec.discard_pending();
    assert!(dec.stats().budget_skips > 0);
    dec.push(&stream);
    let got = decode_all(&mut dec);
    assert_eq!(got.len(), n);
    // light noise never touches the budget: the resync is byte by byte as before, so a
    // false start in front of every frame costs none of them
    let mut noisy = Vec::new();
    for ev in &got {
        let FrameEvent::Frame(f) = ev else {
            panic!("{ev:?}")
        };
        noisy.extend_from_slice(&[STX_V1, 9, 0, 0]);
        noisy.extend_from_slice(&f.bytes);
    }
    let mut dec = FrameDecoder::new();
    dec.push(&noisy);
    let again = decode_all(&mut dec);
    assert_eq!(dec.stats().budget_skips, 0);
    assert!(dec.stats().bad_crc > 0);
    assert_eq!(again, got);
}
