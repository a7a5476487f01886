//! The tlog decoder, readers and writers against each other and against hostile input.

use super::*;
use crate::mav::frame::{encode_v1, encode_v2};
use mavlink::dialects::ardupilotmega::{MavMessage, HEARTBEAT_DATA, RAW_IMU_DATA};

const T0: u64 = 1_765_000_000_000_000;

fn sample() -> (Vec<u8>, usize) {
    let mut out = Vec::new();
    let mut n = 0;
    for i in 0..30u8 {
        let imu = MavMessage::RAW_IMU(RAW_IMU_DATA {
            time_usec: 1_000_000 + i as u64 * 10_000,
            zacc: -1000,
            xgyro: i as i16,
            ..Default::default()
        });
        let f = if i % 4 == 0 {
            encode_v1(1, 1, i, &imu)
        } else {
            encode_v2(1, 1, i, &imu)
        };
        // timestamps full of start bytes
        let t = T0 + ((i as u64) << 8 | 0xFD) * 1000 + 0xFE;
        encode_record(t, &f, &mut out);
        let hb = encode_v2(1, 1, i, &MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()));
        encode_record(t + 0xFDFE, &hb, &mut out);
        n += 2;
    }
    (out, n)
}

#[test]
fn every_chunk_size_gives_the_same_records() {
    let (bytes, n) = sample();
    let (reference, stats) = decode_all(&bytes);
    assert_eq!(reference.len(), n);
    assert_eq!(stats.skipped_bytes, 0);
    assert_eq!(stats.truncated_tail, None);
    assert_eq!(reference[0].record().offset, 0);
    for chunk in 1..=bytes.len() {
        let mut dec = TlogDecoder::new();
        let mut got = Vec::new();
        for c in bytes.chunks(chunk) {
            dec.push(c);
            got.extend(std::iter::from_fn(|| dec.next_event()));
        }
        assert_eq!(dec.finish(), None, "chunk {chunk}");
        got.extend(std::iter::from_fn(|| dec.next_event()));
        assert_eq!(got, reference, "chunk size {chunk}");
    }
}

#[test]
fn resyncs_after_garbage_without_phantoms() {
    let (bytes, n) = sample();
    let mut noisy = vec![0xFD; 3];
    noisy.extend_from_slice(&[0, 0, 1, 2, 3, 4, 5, 6, 0xFE, 9, 9, 9]);
    let cut = 8 + 40; // inside the second record
    noisy.extend_from_slice(&bytes[..cut]);
    noisy.extend_from_slice(&[0xFE, 0xFD, 0x00, 0xFD, 0x10]);
    noisy.extend_from_slice(&bytes[cut..]);
    let (events, stats) = decode_all(&noisy);
    assert!(stats.skipped_bytes > 0);
    // the garbled first/second records are lost, everything else is intact and real
    assert!(events.len() >= n - 2, "{} of {n}", events.len());
    let (reference, _) = decode_all(&bytes);
    for ev in &events {
        assert!(
            reference
                .iter()
                .any(|r| r.record().frame == ev.record().frame),
            "phantom {ev:?}"
        );
    }
}

#[test]
fn truncated_tail_reported_with_offset() {
    let (bytes, n) = sample();
    let cut = bytes.len() - 5;
    let (events, stats) = decode_all(&bytes[..cut]);
    assert_eq!(events.len(), n - 1);
    let last_end = {
        let r = events.last().unwrap().record();
        r.offset + 8 + r.frame.bytes.len() as u64
    };
    assert_eq!(
        stats.truncated_tail,
        Some(TruncatedTail {
            offset: last_end,
            len: cut as u64 - last_end
        })
    );
}

#[test]
fn unknown_ids_are_counted_by_id() {
    let mut bytes = Vec::new();
    let hb = encode_v2(1, 1, 0, &MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()));
    encode_record(T0, &hb, &mut bytes);
    let unknown = [0xFD, 1, 0, 0, 7, 1, 1, 0xFE, 0xFF, 0x00, 0x42, 0xAA, 0xBB];
    encode_record(T0 + 10, &unknown, &mut bytes);
    encode_record(T0 + 20, &hb, &mut bytes);
    let (events, stats) = decode_all(&bytes);
    assert_eq!(events.len(), 3);
    assert!(matches!(events[1], TlogEvent::Unknown(_)));
    assert_eq!(stats.unknown_by_id.get(&0xFFFE), Some(&1));
    assert_eq!(stats.records, 2);
}

#[test]
fn implausible_time_is_rejected_mid_stream() {
    let mut bytes = Vec::new();
    let hb = encode_v2(1, 1, 0, &MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()));
    encode_record(T0, &hb, &mut bytes);
    encode_record(12345, &hb, &mut bytes); // 1970: a garbage timestamp
    encode_record(T0 + 30 * MAX_NEIGHBOUR_JUMP_US, &hb, &mut bytes); // clock jump
    let (events, stats) = decode_all(&bytes);
    assert_eq!(events.len(), 2);
    assert_eq!(stats.bad_time, 1);
    assert_eq!(stats.time_jumps, 1);
}

#[test]
fn writer_round_trips_and_rejects_non_frames() {
    let (bytes, _) = sample();
    let (events, _) = decode_all(&bytes);
    let mut w = TlogWriter::new(Vec::new(), "mem");
    for ev in &events {
        let r = ev.record();
        w.write_record(r.t_us, &r.frame.bytes).unwrap();
    }
    assert_eq!(w.bytes_written(), bytes.len() as u64);
    assert_eq!(w.into_inner(), bytes);
    let mut w = TlogWriter::new(Vec::new(), "mem");
    let err = w.write_record(T0, &[0xFD, 3, 0]).unwrap_err();
    assert!(matches!(err.kind, TlogErrorKind::BadFrame(3)));
}

#[test]
fn not_a_tlog_names_the_file() {
    let text = b"This is not a tlog, just some text.\n".repeat(100);
    let err = TlogReader::new(&text[..], "notes.txt")
        .collect::<Result<Vec<_>, _>>()
        .unwrap_err();
    let msg = err.to_string();
    assert!(msg.contains("notes.txt"), "{msg}");
    assert!(msg.contains("is this a tlog?"), "{msg}");
    // a raw frame stream without timestamps is not a tlog either
    let hb = encode_v2(1, 1, 0, &MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()));
    let raw = hb.repeat(50);
    assert!(TlogReader::new(&raw[..], "raw.bin").any(|r| r.is_err()));
    // empty is fine: no records
    assert_eq!(TlogReader::new(&[][..], "empty").count(), 0);
}

#[test]
fn civil_dates() {
    assert_eq!(civil_utc(0), Some((1970, 1, 1, 0, 0, 0)));
    assert_eq!(civil_utc(951_782_400), Some((2000, 2, 29, 0, 0, 0)));
    assert_eq!(civil_utc(1_765_540_245), Some((2025, 12, 12, 11, 50, 45)));
    // the last second the crate represents, then out of range: None, never a panic
    assert_eq!(civil_utc(253_402_300_799), Some((9999, 12, 31, 23, 59, 59)));
    assert_eq!(civil_utc(253_402_300_800), None);
    assert_eq!(civil_utc(u64::MAX), None);
}

#[tokio::test]
async fn async_reader_and_writer_agree_with_sync() {
    let (bytes, n) = sample();
    let mut r = AsyncTlogReader::new(&bytes[..], "mem");
    let mut w = AsyncTlogWriter::new(Vec::new(), "mem");
    let mut count = 0;
    while let Some(ev) = r.next_event().await.unwrap() {
        let rec = ev.record();
        w.write_record(rec.t_us, &rec.frame.bytes).await.unwrap();
        count += 1;
    }
    w.flush().await.unwrap();
    assert_eq!(count, n);
    assert_eq!(w.inner, bytes);
}

fn decode_stats(input: &[u8], chunk: usize) -> (usize, TlogStats) {
    let mut dec = TlogDecoder::new();
    let mut n = 0;
    for c in input.chunks(chunk) {
        dec.push(c);
        while dec.next_event().is_some() {
            n += 1;
        }
    }
    dec.finish();
    while dec.next_event().is_some() {
        n += 1;
    }
    (n, dec.stats().clone())
}

#[test]
fn checking_work_per_input_byte_is_bounded() {
    // before: every byte of a 0xFE file opened a 262-byte candidate (copy + CRC)
    let n = 1 << 20;
    let bound = |len: usize| 26 * len as u64 + CHECK_CREDIT_MAX;
    for fill in [STX_V1, STX_V2] {
        let (records, st) = decode_stats(&vec![fill; n], 64 * 1024);
        assert_eq!(records, 0);
        assert!(
            st.check_bytes <= bound(n),
            "fill {fill:#x}: {} bytes checked for {n}",
            st.check_bytes
        );
        // 0xFD: the incompatibility flags byte (0xFD) rules every candidate out unchecked
        assert_eq!(st.budget_skips > 0, fill == STX_V1, "{st:?}");
    }
    // real records after the flood are found, but for those a skipped candidate at the
    // flood's end covers (at most one candidate's 280 bytes)
    let (good, want) = sample();
    let mut input = vec![STX_V1; 200_000];
    input.extend_from_slice(&good);
    let (records, st) = decode_stats(&input, 64 * 1024);
    assert!(
        records + 10 >= want && records <= want,
        "{records} of {want}"
    );
    assert!(st.check_bytes <= bound(input.len()));
    // pushed one byte at a time (a socket), a record that waits for its witness (here
    // every other one: the clock jumps by two days between pairs) is checked once, not
    // again on every push
    let mut jumpy = Vec::new();
    for k in 0..200u64 {
        let t = T0 + (k / 2) * 2 * MAX_NEIGHBOUR_JUMP_US + (k % 2) * 1_000;
        let hb = encode_v2(
            1,
            1,
            k as u8,
            &MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()),
        );
        encode_record(t, &hb, &mut jumpy);
    }
    let (records, st) = decode_stats(&jumpy, 1);
    assert_eq!(records, 200);
    assert_eq!(st.time_jumps, 99);
    assert!(
        st.check_bytes <= 2 * jumpy.len() as u64,
        "{}",
        st.check_bytes
    );
    let (_, st) = decode_stats(&vec![STX_V1; 100_000], 1);
    assert!(st.check_bytes <= bound(100_000), "{}", st.check_bytes);
    // and an ordinary file costs about one check per byte, no skips
    let (records, st) = decode_stats(&good, 4096);
    assert_eq!(records, want);
    assert_eq!(st.budget_skips, 0);
    assert!(
        st.check_bytes <= 2 * good.len() as u64,
        "{}",
        st.check_bytes
    );
}
