//! Fuzz target: the sans-IO MAVLink frame decoder on arbitrary bytes, fed in arbitrary chunks.
#![no_main]

use libfuzzer_sys::fuzz_target;
use quadposnet::mav::frame::{
    FrameDecoder, FrameEvent, CRC_CREDIT_MAX, CRC_CREDIT_PER_BYTE, MAX_FRAME_LEN,
};

fuzz_target!(|data: &[u8]| {
    let Some((&chunk, rest)) = data.split_first() else {
        return;
    };
    let chunk = 1 + chunk as usize;
    let mut dec = FrameDecoder::new();
    let mut frame_bytes = 0u64;
    for c in rest.chunks(chunk) {
        dec.push(c);
        while let Some(ev) = dec.next_event() {
            let f = match ev {
                FrameEvent::Frame(f) => {
                    let _ = f.decode();
                    f
                }
                FrameEvent::Unknown(f) => f,
            };
            assert!(f.bytes.len() <= MAX_FRAME_LEN);
            frame_bytes += f.bytes.len() as u64;
        }
        assert!(dec.pending() <= MAX_FRAME_LEN);
    }
    // every byte is a frame's, skipped, or still pending
    let s = dec.stats();
    assert_eq!(
        frame_bytes + s.skipped_bytes + dec.pending() as u64,
        rest.len() as u64
    );
    // bounded work per input byte, whatever the bytes (see mav::frame's module docs)
    assert!(s.crc_bytes <= (CRC_CREDIT_PER_BYTE + 1) * rest.len() as u64 + CRC_CREDIT_MAX);
});
