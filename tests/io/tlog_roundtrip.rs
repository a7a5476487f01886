//! tlog reader/writer on real fixture bytes: every chunk size, round trip, resync, truncation,
//! non-tlog files, and a seeded mutation test (flips, truncations, insertions) that must never
//! panic nor invent records.

use quadposnet::io::tlog::{
    decode_all, TlogDecoder, TlogErrorKind, TlogEvent, TlogReader, TlogWriter, TruncatedTail,
    CHECK_CREDIT_MAX,
};
use quadposnet::mav::frame::{
    encode_v1, encode_v2, FrameDecoder, CRC_CREDIT_MAX, CRC_CREDIT_PER_BYTE, MAX_FRAME_LEN,
};
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

fn fixture(name: &str) -> Vec<u8> {
    std::fs::read(data(name)).unwrap()
}

/// A deterministic xorshift64 generator (no RNG crates; reproducible everywhere).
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

fn decode_in_chunks(bytes: &[u8], chunk: usize) -> (Vec<TlogEvent>, Option<TruncatedTail>) {
    let mut dec = TlogDecoder::new();
    let mut got = Vec::new();
    for c in bytes.chunks(chunk) {
        dec.push(c);
        got.extend(std::iter::from_fn(|| dec.next_event()));
    }
    let tail = dec.finish();
    got.extend(std::iter::from_fn(|| dec.next_event()));
    (got, tail)
}

#[test]
fn fixtures_decode_identically_in_every_chunk_size() {
    for name in ["sitl_gnss_outage_onset.tlog", "plane_vtol_v1.tlog"] {
        // the first 4 KiB in every chunk size 1..=4096, the whole file in a spread of sizes
        let bytes = fixture(name);
        let head = &bytes[..4096];
        let (reference, _) = decode_all(head);
        assert!(reference.len() > 50, "{name}");
        for chunk in 1..=head.len() {
            let (got, _) = decode_in_chunks(head, chunk);
            assert_eq!(got, reference, "{name} chunk {chunk}");
        }
        let (whole, stats) = decode_all(&bytes);
        assert_eq!(stats.skipped_bytes, 0, "{name}");
        assert_eq!(stats.truncated_tail, None, "{name}");
        for chunk in [1, 7, 13, 255, 256, 4093, 65536, bytes.len()] {
            assert_eq!(
                decode_in_chunks(&bytes, chunk).0,
                whole,
                "{name} chunk {chunk}"
            );
        }
    }
}

#[test]
fn writer_reproduces_the_fixture_byte_for_byte() {
    for name in ["sitl_gnss_outage_onset.tlog", "plane_vtol_v1.tlog"] {
        let bytes = fixture(name);
        let mut w = TlogWriter::new(Vec::new(), name);
        for ev in TlogReader::open(data(name)).unwrap() {
            let ev = ev.unwrap();
            let r = ev.record();
            w.write_record(r.t_us, &r.frame.bytes).unwrap();
        }
        assert_eq!(w.into_inner(), bytes, "{name}");
    }
}

#[test]
fn v1_and_v2_records_round_trip_through_a_file() {
    use mavlink::dialects::ardupilotmega::{MavMessage, GPS_RAW_INT_DATA, HEARTBEAT_DATA};
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("mixed.tlog");
    let t0 = 1_765_000_000_123_456u64;
    let mut frames = Vec::new();
    {
        let f = std::fs::File::create(&path).unwrap();
        let mut w = TlogWriter::new(std::io::BufWriter::new(f), &path);
        for i in 0..100u8 {
            let msg = if i % 2 == 0 {
                MavMessage::HEARTBEAT(HEARTBEAT_DATA::default())
            } else {
                MavMessage::GPS_RAW_INT(GPS_RAW_INT_DATA {
                    lat: -353_632_610 + i as i32,
                    ..Default::default()
                })
            };
            let f = if i % 3 == 0 {
                encode_v1(1, 1, i, &msg)
            } else {
                encode_v2(1, 1, i, &msg)
            };
            w.write_record(t0 + i as u64 * 10_000, &f).unwrap();
            frames.push(f);
        }
        w.flush().unwrap();
    }
    let got: Vec<_> = TlogReader::open(&path)
        .unwrap()
        .map(|e| e.unwrap())
        .collect();
    assert_eq!(got.len(), 100);
    for (i, ev) in got.iter().enumerate() {
        let r = ev.record();
        assert_eq!(r.t_us, t0 + i as u64 * 10_000);
        assert_eq!(r.frame.bytes, frames[i]);
        assert!(matches!(ev, TlogEvent::Record(_)));
    }
}

#[test]
fn truncated_file_reports_offset_of_last_record() {
    let bytes = fixture("plane_vtol_v1.tlog");
    let (all, _) = decode_all(&bytes);
    let last = all.last().unwrap().record();
    let cut = last.offset as usize + 11; // timestamp + 3 bytes of the last frame
    let mut reader = TlogReader::new(&bytes[..cut], "cut.tlog");
    let n = reader.by_ref().inspect(|e| assert!(e.is_ok())).count();
    assert_eq!(n, all.len() - 1);
    assert_eq!(
        reader.stats().truncated_tail,
        Some(TruncatedTail {
            offset: last.offset,
            len: 11
        })
    );
}

#[test]
fn files_that_are_not_tlogs_get_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let mut cases: Vec<(&str, Vec<u8>)> = vec![
        (
            "notes.txt",
            b"just some text, no telemetry here\n".repeat(3000),
        ),
        // a DataFlash .BIN starts every message with 0xA3 0x95
        (
            "flight.BIN",
            [0xA3, 0x95, 0x80, 0x80, 89, 0x42].repeat(20000),
        ),
        // a ULog header
        ("log.ulg", {
            let mut v = b"ULog\x01\x12\x35\x01".to_vec();
            v.extend(std::iter::repeat_n(0u8, 100_000));
            v
        }),
    ];
    // the raw frames of a tlog without the timestamps are not a tlog either
    let mut raw = Vec::new();
    for ev in decode_all(&fixture("plane_vtol_v1.tlog")).0 {
        raw.extend_from_slice(&ev.record().frame.bytes);
    }
    cases.push(("raw.mavlink", raw));
    let mut x = XorShift(7);
    cases.push(("random.bin", (0..200_000).map(|_| x.next() as u8).collect()));
    for (name, bytes) in cases {
        let p = dir.path().join(name);
        std::fs::write(&p, &bytes).unwrap();
        let err = TlogReader::open(&p)
            .unwrap()
            .find_map(|r| r.err())
            .unwrap_or_else(|| panic!("{name} read as a tlog"));
        assert!(matches!(err.kind, TlogErrorKind::NotATlog { .. }), "{name}");
        let msg = err.to_string();
        assert!(
            msg.contains(name) && msg.contains("is this a tlog?"),
            "{msg}"
        );
    }
    // and a missing file names itself too
    let err = TlogReader::open(dir.path().join("missing.tlog"))
        .err()
        .unwrap();
    assert!(err.to_string().contains("missing.tlog"));
}

#[test]
fn shared_ulog_and_dataflash_are_rejected_if_present() {
    let root = std::env::var_os("QUADPOSNET_SHARED")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared"));
    let p = root.join("data/mavlink-logs/px4-ulog/pyulog_sample.ulg");
    if !p.exists() {
        eprintln!("SKIPPED: {} not found (set QUADPOSNET_SHARED)", p.display());
        return;
    }
    let err = TlogReader::open(&p).unwrap().find_map(|r| r.err()).unwrap();
    assert!(err.to_string().contains("is this a tlog?"), "{err}");
}

/// Seeded mutations of real bytes: never a panic, never a record that was not in the input.
#[test]
fn mutated_fixtures_never_panic_nor_invent_records() {
    let bytes = fixture("sitl_gnss_outage_onset.tlog");
    let base = &bytes[..30_000];
    let (reference, _) = decode_all(base);
    let known: BTreeSet<(u64, Vec<u8>)> = reference
        .iter()
        .map(|e| (e.record().t_us, e.record().frame.bytes.clone()))
        .collect();
    let mut x = XorShift(0x9E37_79B9_7F4A_7C15);
    for round in 0..300 {
        let mut m = base.to_vec();
        for _ in 0..1 + x.below(20) {
            if m.is_empty() {
                break;
            }
            let at = x.below(m.len());
            match x.below(5) {
                0 => m[at] ^= 1 << x.below(8),
                1 => m[at] = [0xFD, 0xFE, 0x00, 0xFF][x.below(4)],
                2 => {
                    let n = x.below(40);
                    let ins: Vec<u8> = (0..n).map(|_| x.next() as u8).collect();
                    m.splice(at..at, ins);
                }
                3 => {
                    let end = (at + x.below(300)).min(m.len());
                    m.drain(at..end);
                }
                _ => m.truncate(at.max(1)),
            }
        }
        let chunk = 1 + x.below(5000);
        let mut dec = TlogDecoder::new();
        let mut got = Vec::new();
        for c in m.chunks(chunk) {
            dec.push(c);
            got.extend(std::iter::from_fn(|| dec.next_event()));
            assert!(dec.pending() <= 2 * (8 + MAX_FRAME_LEN), "round {round}");
        }
        let tail = dec.finish();
        got.extend(std::iter::from_fn(|| dec.next_event()));
        // every byte is in a record, skipped, or in the truncated tail; records are what the
        // input holds at their offsets
        let in_records: u64 = got
            .iter()
            .map(|e| 8 + e.record().frame.bytes.len() as u64)
            .sum();
        let tail_len = tail.map(|t| t.len).unwrap_or(0);
        assert_eq!(
            in_records + dec.stats().skipped_bytes + tail_len,
            m.len() as u64
        );
        for ev in &got {
            let r = ev.record();
            let at = r.offset as usize;
            assert_eq!(&m[at + 8..at + 8 + r.frame.bytes.len()], &r.frame.bytes[..]);
        }
        // bounded work per byte (see io::tlog and mav::frame)
        assert!(
            dec.stats().check_bytes <= 26 * m.len() as u64 + CHECK_CREDIT_MAX,
            "round {round}"
        );
        let mut frames = FrameDecoder::new();
        frames.push(&m);
        while frames.next_event().is_some() {}
        assert!(
            frames.stats().crc_bytes <= (CRC_CREDIT_PER_BYTE + 1) * m.len() as u64 + CRC_CREDIT_MAX,
            "round {round}"
        );
        for ev in &got {
            let r = ev.record();
            if let TlogEvent::Record(_) = ev {
                let _ = r.frame.decode();
                // a CRC-checked record must be a real one (time may differ if a bit flipped in
                // its timestamp, but only within the plausibility window)
                let real = known.iter().any(|(_, f)| *f == r.frame.bytes);
                assert!(real, "round {round}: phantom record at {}", r.offset);
            }
        }
        // most of the records survive a few mutations
        assert!(
            got.len() * 4 >= reference.len() || m.len() < base.len() / 2,
            "round {round}"
        );
    }
}

#[tokio::test]
async fn async_reader_on_a_file_matches_the_sync_reader() {
    use quadposnet::io::tlog::{AsyncTlogReader, AsyncTlogWriter};
    let path = data("plane_vtol_v1.tlog");
    let sync: Vec<TlogEvent> = TlogReader::open(&path)
        .unwrap()
        .map(|e| e.unwrap())
        .collect();
    let f = tokio::fs::File::open(&path).await.unwrap();
    let mut r = AsyncTlogReader::new(f, &path);
    let dir = tempfile::tempdir().unwrap();
    let copy = dir.path().join("copy.tlog");
    let mut w = AsyncTlogWriter::new(tokio::fs::File::create(&copy).await.unwrap(), &copy);
    let mut got = Vec::new();
    while let Some(ev) = r.next_event().await.unwrap() {
        w.write_record(ev.record().t_us, &ev.record().frame.bytes)
            .await
            .unwrap();
        got.push(ev);
    }
    w.flush().await.unwrap();
    assert_eq!(got, sync);
    assert_eq!(std::fs::read(&copy).unwrap(), fixture("plane_vtol_v1.tlog"));
    // and the async reader refuses non-tlogs the same way
    let text = b"not a tlog\n".repeat(10_000);
    let mut r = AsyncTlogReader::new(&text[..], "notes.txt");
    let err = loop {
        match r.next_event().await {
            Ok(Some(_)) => continue,
            Ok(None) => panic!("read text as a tlog"),
            Err(e) => break e,
        }
    };
    assert!(err.to_string().contains("is this a tlog?"));
}
