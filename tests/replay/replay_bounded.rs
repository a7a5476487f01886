//! Replay memory and summary size are bounded whatever the file holds: a tlog with 10⁵
//! distinct unknown message ids from 10³ sources used to grow one map entry (and one summary
//! line) per id and per source — 1 M ids reached 297 MB RSS and a million-line summary.

use mavlink::dialects::ardupilotmega::{MavMessage, HEARTBEAT_DATA};
use quadposnet::app::replay::{replay_file, ReplayOptions, MAX_LISTED_SOURCES};
use quadposnet::config::Config;
use quadposnet::engine::Engine;
use quadposnet::io::tlog::{encode_record, MAX_LISTED_UNKNOWN_IDS};
use quadposnet::mav::frame::encode_v2;

const T0: u64 = 1_797_059_811_822_912; // 2026-12-12T07:16:51Z
const IDS: u32 = 100_000;

/// A MAVLink 2 frame of an id the dialect does not know (its CRC cannot be checked).
fn unknown_frame(sys: u8, comp: u8, id: u32) -> Vec<u8> {
    let [a, b, c, _] = id.to_le_bytes();
    vec![0xFD, 1, 0, 0, 0, sys, comp, a, b, c, 0x42, 0xAA, 0xBB]
}

#[test]
fn millions_of_distinct_ids_and_sources_keep_the_summary_small() {
    let mut bytes = Vec::new();
    let hb = encode_v2(1, 1, 0, &MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()));
    encode_record(T0, &hb, &mut bytes);
    for k in 0..IDS {
        // ids above 2^16 are never in the dialect; sources cycle through 1000 pairs
        let (sys, comp) = ((k % 250) as u8 + 2, (k / 250 % 4) as u8 + 1);
        encode_record(
            T0 + 1000 + k as u64,
            &unknown_frame(sys, comp, 0x10_0000 + k),
            &mut bytes,
        );
    }
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("many-ids.tlog");
    std::fs::write(&f, &bytes).unwrap();
    let engine = Engine::new(Config::default().engine_config(), None);
    let s = replay_file(&f, &ReplayOptions::default(), engine, &mut |_, _| {}).unwrap();
    assert_eq!(s.records, IDS as u64 + 1);
    // every record is counted, but only a bounded number of keys is kept
    assert_eq!(s.bad.unknown_by_id.len(), MAX_LISTED_UNKNOWN_IDS);
    assert_eq!(
        s.bad.unknown_ids_unlisted,
        (IDS as usize - MAX_LISTED_UNKNOWN_IDS) as u64
    );
    let listed: u64 = s.bad.unknown_by_id.values().sum();
    assert_eq!(listed + s.bad.unknown_records_unlisted, IDS as u64);
    assert!(
        s.by_type.len() <= MAX_LISTED_UNKNOWN_IDS + 2,
        "{}",
        s.by_type.len()
    );
    assert_eq!(s.by_type.values().sum::<u64>(), IDS as u64 + 1);
    assert_eq!(s.by_type["UNKNOWN_OTHER"], listed_other(&s));
    assert!(s.by_source.len() <= MAX_LISTED_SOURCES + 1);
    assert_eq!(
        s.by_source.values().map(|x| x.frames).sum::<u64>(),
        IDS as u64 + 1
    );
    for src in s.by_source.values() {
        assert!(src.by_type.len() <= MAX_LISTED_UNKNOWN_IDS + 2);
    }
    let text = s.to_text();
    assert!(
        text.lines().count() < 1000,
        "{} lines",
        text.lines().count()
    );
    assert!(
        text.contains(&format!(
            "… and {} more ids",
            IDS as usize - MAX_LISTED_UNKNOWN_IDS
        )),
        "{text}"
    );
    assert!(
        s.to_json().len() < 200_000,
        "{} bytes of JSON",
        s.to_json().len()
    );
}

fn listed_other(s: &quadposnet::app::replay::ReplaySummary) -> u64 {
    s.bad.unknown_records_unlisted
}
