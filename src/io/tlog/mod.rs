//! Telemetry logs (`.tlog`): the format's types and limits here; the sans-IO record decoder
//! in `decoder.rs`, the sync/async readers and the read-once [`DecodedTlog`] in `reader.rs`,
//! the writers in `writer.rs`.
//!
//! A tlog is a plain sequence of records: an 8-byte big-endian UNIX time in µs (when the
//! recorder received or sent the frame), then one raw MAVLink frame (v1 `0xFE` or v2 `0xFD`,
//! possibly signed). There is no header, no index and no direction flag. MAVProxy, Mission
//! Planner, QGroundControl, mavlink-router and our own recorder all write this format.
//!
//! [`TlogDecoder`] accepts arbitrary chunks and yields [`TlogEvent`]s. A candidate record is
//! accepted only when the byte at offset 8 is a start byte, the frame is complete and passes
//! the CRC check of [`FrameDecoder`] (frames of an unknown message id cannot be checked and are
//! reported as [`TlogEvent::Unknown`], counted by id), and its timestamp is plausible: within
//! ±1 day of the previous record; or, for the first record or a clock jump, inside 2000..2100
//! *and* followed by a valid record within a day of it (two witnesses; a checked first record
//! at offset 0 needs none). Anything else is skipped one byte at a time and counted, so a
//! timestamp that happens to contain `0xFD`/`0xFE`, a raw frame stream without timestamps or
//! a run of garbage never produces phantom records. A truncated last record is reported with its byte offset by
//! [`TlogDecoder::finish`]. No byte sequence makes it panic.
//!
//! Bounded work: checking a candidate copies and CRCs up to 280 bytes, and every byte followed
//! 8 bytes later by a start byte is a candidate (a file of `0xFE` was 262 bytes of work per
//! byte). Each byte pushed earns [`CHECK_CREDIT_PER_BYTE`] bytes of checking (banked up to
//! [`CHECK_CREDIT_MAX`]); once that is spent, a rejected candidate is skipped whole instead of
//! one byte (counted in [`TlogStats::budget_skips`]), so its check is paid by the bytes it
//! consumes; a valid record waiting for its witness keeps its check until the witness's bytes
//! arrive. [`TlogStats::check_bytes`] counts the work: at most 26 bytes per input byte
//! (a 16-byte record whose 280-byte witness is checked too), about 1 for an ordinary file.

mod decoder;
mod reader;
mod writer;

pub use decoder::{decode_all, TlogDecoder};
pub use reader::{AsyncTlogReader, DecodedTlog, TlogReader};
pub use writer::{encode_record, is_complete_frame, AsyncTlogWriter, TlogWriter};

use crate::mav::frame::{RawFrame, STX_V1, STX_V2};
use std::collections::BTreeMap;
use std::path::PathBuf;

/// Length of the big-endian µs timestamp in front of every frame.
pub const TIMESTAMP_LEN: usize = 8;
/// A record timestamp may differ from its predecessor by at most this much (1 day), µs.
pub const MAX_NEIGHBOUR_JUMP_US: u64 = 86_400 * 1_000_000;
/// Earliest plausible record time: 2000-01-01T00:00:00Z, µs.
pub const EPOCH_MIN_US: u64 = 946_684_800 * 1_000_000;
/// Latest plausible record time: 2100-01-01T00:00:00Z, µs.
pub const EPOCH_MAX_US: u64 = 4_102_444_800 * 1_000_000;
/// A reader that found no record in this many leading bytes gives up: not a tlog.
pub const SNIFF_LEN: u64 = 64 * 1024;
/// MAVLink 2 incompatibility flag for a signed frame.
pub(super) const IFLAG_SIGNED: u8 = 0x01;
/// Most distinct unknown message ids counted one by one (a file can hold 2^24 of them); the
/// rest are counted together.
pub const MAX_LISTED_UNKNOWN_IDS: usize = 64;
/// Bytes of candidate checking (copy + CRC) each input byte earns.
pub const CHECK_CREDIT_PER_BYTE: u64 = 8;
/// Most checking credit banked, bytes.
pub const CHECK_CREDIT_MAX: u64 = 64 * 1024;

/// One record: receive time, the frame, and where it started in the stream.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TlogRecord {
    /// Record time, UNIX µs (big-endian on disk).
    pub t_us: u64,
    /// The raw frame as it was on the wire.
    pub frame: RawFrame,
    /// Byte offset of the record (its timestamp) from the start of the stream.
    pub offset: u64,
}

/// What the decoder found next.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum TlogEvent {
    /// A record whose frame has a known message id and a valid CRC.
    Record(TlogRecord),
    /// A record whose frame has a message id the dialect does not know: CRC unchecked, so
    /// it is counted but must not be decoded or trusted.
    Unknown(TlogRecord),
}

impl TlogEvent {
    /// The record, whichever kind it is.
    pub fn record(&self) -> &TlogRecord {
        match self {
            TlogEvent::Record(r) | TlogEvent::Unknown(r) => r,
        }
    }
}

/// Bytes left over at the end of a stream that look like the start of a record.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct TruncatedTail {
    /// Offset of the incomplete record.
    pub offset: u64,
    /// How many bytes of it are present.
    pub len: u64,
}

/// Counters of what the decoder accepted and what it had to throw away.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct TlogStats {
    /// Records with a known, CRC-checked frame.
    pub records: u64,
    /// Records with an unknown message id.
    pub unknown: u64,
    /// Unknown-id records by message id: the first [`MAX_LISTED_UNKNOWN_IDS`] ids seen.
    pub unknown_by_id: BTreeMap<u32, u64>,
    /// Distinct unknown ids beyond those listed in `unknown_by_id`.
    pub unknown_ids_unlisted: u64,
    /// Records with those ids.
    pub unknown_records_unlisted: u64,
    /// MAVLink 1 frames accepted (both kinds of record).
    pub v1_frames: u64,
    /// MAVLink 2 frames accepted.
    pub v2_frames: u64,
    /// Signed MAVLink 2 frames accepted.
    pub signed_frames: u64,
    /// Candidate records rejected for a bad CRC.
    pub bad_crc: u64,
    /// Candidate records (known frame, good CRC) rejected for an implausible timestamp.
    pub bad_time: u64,
    /// Accepted records whose time jumped by more than a day from the previous record.
    pub time_jumps: u64,
    /// Bytes skipped while resyncing (not counting a truncated tail).
    pub skipped_bytes: u64,
    /// Runs of skipped bytes (each resync counts once).
    pub resyncs: u64,
    /// Offset of the first skipped byte, if any.
    pub first_skip_offset: Option<u64>,
    /// A truncated last record, once [`TlogDecoder::finish`] found one.
    pub truncated_tail: Option<TruncatedTail>,
    /// Bytes copied and CRC-checked while validating candidates (the decoder's work).
    pub check_bytes: u64,
    /// Rejected candidates skipped whole because the checking credit was spent.
    pub budget_skips: u64,
}

/// What went wrong reading or writing a tlog.
#[derive(Debug, thiserror::Error)]
pub enum TlogErrorKind {
    /// The operating system refused or failed.
    #[error("{0}")]
    Io(#[from] std::io::Error),
    /// Not a single record in the leading bytes.
    #[error("no MAVLink records in the first {scanned} bytes — is this a tlog?")]
    NotATlog {
        /// How many bytes were examined.
        scanned: u64,
    },
    /// A frame too long for a record (writer side).
    #[error("frame of {0} bytes is not a MAVLink frame")]
    BadFrame(usize),
}

/// An error reading or writing a tlog, naming the file and the byte offset.
#[derive(Debug, thiserror::Error)]
#[error("{}: at byte {offset}: {kind}", path.display())]
pub struct TlogError {
    /// The file (or a description of the stream).
    pub path: PathBuf,
    /// Byte offset at which it happened.
    pub offset: u64,
    /// What happened (shown in the message; not repeated as a `source`).
    pub kind: TlogErrorKind,
}

/// Length of the frame starting at `b[0]` (a start byte), if the header is complete and sane.
/// `Err(())` when the header cannot start a frame we can parse.
pub(super) fn frame_len(b: &[u8]) -> Option<Result<usize, ()>> {
    match *b.first()? {
        STX_V1 => {
            let len = *b.get(1)? as usize;
            Some(Ok(1 + 5 + len + 2))
        }
        STX_V2 => {
            let len = *b.get(1)? as usize;
            let incompat = *b.get(2)?;
            if incompat & !IFLAG_SIGNED != 0 {
                return Some(Err(()));
            }
            let sig = if incompat & IFLAG_SIGNED != 0 { 13 } else { 0 };
            Some(Ok(1 + 9 + len + 2 + sig))
        }
        _ => Some(Err(())),
    }
}

/// UTC calendar date and time of a UNIX time in seconds: (year, month, day, hour, min, sec),
/// by the `time` crate. None past what it represents (after 9999-12-31T23:59:59Z): the value
/// comes from a wall clock or a file, so callers fall back instead of panicking.
pub fn civil_utc(unix_s: u64) -> Option<(i32, u8, u8, u8, u8, u8)> {
    let t = time::OffsetDateTime::from_unix_timestamp(i64::try_from(unix_s).ok()?).ok()?;
    Some((
        t.year(),
        u8::from(t.month()),
        t.day(),
        t.hour(),
        t.minute(),
        t.second(),
    ))
}

#[cfg(test)]
mod tests;
