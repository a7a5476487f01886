//! Fuzz target: the sans-IO tlog decoder (and the MAVLink decoding of what it accepts) on
//! arbitrary bytes in arbitrary chunks; every byte must be accounted for.
#![no_main]

use libfuzzer_sys::fuzz_target;
use quadposnet::io::tlog::{TlogDecoder, TlogEvent, CHECK_CREDIT_MAX};
use quadposnet::mav::decode::{decode, Addressing};
use quadposnet::mav::frame::MAX_FRAME_LEN;

const A: Addressing = Addressing {
    vehicle_system_id: 1,
    vehicle_component_id: 1,
    our_system_id: 1,
    our_component_id: 197,
};

fuzz_target!(|data: &[u8]| {
    let Some((&chunk, rest)) = data.split_first() else {
        return;
    };
    let chunk = 1 + chunk as usize * 7;
    let mut dec = TlogDecoder::new();
    let mut events = Vec::new();
    for c in rest.chunks(chunk) {
        dec.push(c);
        events.extend(std::iter::from_fn(|| dec.next_event()));
        // at most a record and the one that must witness it wait for more bytes
        assert!(dec.pending() <= 2 * (8 + MAX_FRAME_LEN));
    }
    let tail = dec.finish();
    events.extend(std::iter::from_fn(|| dec.next_event()));
    let mut record_bytes = 0u64;
    let mut last_end = 0u64;
    for ev in &events {
        let r = ev.record();
        // a record is exactly what the input holds at its offset
        let at = r.offset as usize;
        assert!(r.offset >= last_end);
        assert_eq!(&rest[at..at + 8], &r.t_us.to_be_bytes());
        assert_eq!(
            &rest[at + 8..at + 8 + r.frame.bytes.len()],
            &r.frame.bytes[..]
        );
        last_end = r.offset + 8 + r.frame.bytes.len() as u64;
        record_bytes += 8 + r.frame.bytes.len() as u64;
        if let TlogEvent::Record(rec) = ev {
            if let Ok(msg) = rec.frame.decode() {
                let _ = decode(&A, rec.frame.system_id, rec.frame.component_id, &msg);
            }
        }
    }
    let s = dec.stats();
    let tail_len = tail.map(|t| t.len).unwrap_or(0);
    assert_eq!(record_bytes + s.skipped_bytes + tail_len, rest.len() as u64);
    assert_eq!(dec.pending(), 0);
    // bounded work per input byte (see io::tlog's module docs)
    assert!(s.check_bytes <= 26 * rest.len() as u64 + CHECK_CREDIT_MAX);
});
