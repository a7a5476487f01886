//! Telemetry logs (`.tlog`): a sans-IO record decoder, sync/async readers and a writer.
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

use crate::mav::frame::{FrameDecoder, FrameEvent, MavVersion, RawFrame, STX_V1, STX_V2};
use std::collections::BTreeMap;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt};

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
const IFLAG_SIGNED: u8 = 0x01;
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

/// Streaming tlog decoder (sans-IO). Feed bytes with [`TlogDecoder::push`], take events with
/// [`TlogDecoder::next_event`], call [`TlogDecoder::finish`] at end of stream.
#[derive(Debug, Default)]
pub struct TlogDecoder {
    buf: Vec<u8>,
    /// Read position in `buf`.
    pos: usize,
    /// Stream offset of `buf[0]`.
    base: u64,
    /// Time of the last accepted record.
    last_t_us: Option<u64>,
    /// True while skipping bytes (so a run counts as one resync).
    skipping: bool,
    /// No more bytes will come ([`TlogDecoder::finish`] was called).
    eof: bool,
    /// Events found by `finish`, handed out by `next_event`.
    released: std::collections::VecDeque<TlogEvent>,
    /// Validates one candidate frame at a time.
    probe: FrameDecoder,
    /// Checking work still affordable, bytes.
    check_credit: u64,
    /// The current candidate was checked without credit: skip it whole if rejected.
    unpaid: bool,
    /// A valid candidate waiting for its successor's bytes: its offset, check and `unpaid`,
    /// so it is not checked again on every push.
    waiting: Option<(u64, Check, bool)>,
    /// Unknown ids seen beyond the listed ones, one bit per 24-bit id (2 MiB, allocated
    /// only when the list overflows).
    unlisted_seen: Vec<u64>,
    stats: TlogStats,
}

enum Candidate {
    NeedMore,
    Reject,
    Accept(TlogEvent, usize),
}

#[derive(Debug)]
enum Check {
    NeedMore,
    Invalid,
    BadFrame {
        bad_crc: bool,
    },
    Valid {
        t_us: u64,
        frame: RawFrame,
        known: bool,
    },
}

/// Length of the frame starting at `b[0]` (a start byte), if the header is complete and sane.
/// `Err(())` when the header cannot start a frame we can parse.
fn frame_len(b: &[u8]) -> Option<Result<usize, ()>> {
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

fn epoch_plausible(t_us: u64) -> bool {
    (EPOCH_MIN_US..EPOCH_MAX_US).contains(&t_us)
}

impl TlogDecoder {
    /// A decoder at stream offset 0.
    pub fn new() -> Self {
        Self::default()
    }

    /// Append bytes read from a file or socket.
    pub fn push(&mut self, bytes: &[u8]) {
        if self.pos > 0 && self.pos >= self.buf.len() / 2 {
            self.buf.drain(..self.pos);
            self.base += self.pos as u64;
            self.pos = 0;
        }
        self.buf.extend_from_slice(bytes);
        self.check_credit = self
            .check_credit
            .saturating_add((bytes.len() as u64).saturating_mul(CHECK_CREDIT_PER_BYTE))
            .min(CHECK_CREDIT_MAX);
    }

    /// Counters so far.
    pub fn stats(&self) -> &TlogStats {
        &self.stats
    }

    /// Bytes buffered but not yet turned into a record or skipped.
    pub fn pending(&self) -> usize {
        self.buf.len() - self.pos
    }

    /// Stream offset of the next byte to be examined.
    pub fn offset(&self) -> u64 {
        self.base + self.pos as u64
    }

    /// Records (of both kinds) accepted so far.
    pub fn records_seen(&self) -> u64 {
        self.stats.records + self.stats.unknown
    }

    fn skip_one(&mut self) {
        if !self.skipping {
            self.skipping = true;
            self.stats.resyncs += 1;
            if self.stats.first_skip_offset.is_none() {
                self.stats.first_skip_offset = Some(self.offset());
            }
        }
        self.stats.skipped_bytes += 1;
        self.pos += 1;
    }

    /// Reject the candidate at the current position: one byte, or (checked without credit)
    /// the whole candidate record.
    fn reject(&mut self) {
        let span = if self.unpaid {
            let b = &self.buf[self.pos..];
            match b.get(TIMESTAMP_LEN..).and_then(frame_len) {
                Some(Ok(n)) => (TIMESTAMP_LEN + n).min(b.len()),
                _ => 1,
            }
        } else {
            1
        };
        if span > 1 {
            self.stats.budget_skips += 1;
        }
        for _ in 0..span {
            self.skip_one();
        }
    }

    /// The next record in the buffered bytes, or `None` when more bytes are needed.
    pub fn next_event(&mut self) -> Option<TlogEvent> {
        match self.released.pop_front() {
            Some(ev) => Some(ev),
            None => self.scan(),
        }
    }

    fn scan(&mut self) -> Option<TlogEvent> {
        loop {
            self.unpaid = false;
            match self.candidate() {
                Candidate::NeedMore => return None,
                Candidate::Reject => self.reject(),
                Candidate::Accept(ev, len) => {
                    self.skipping = false;
                    self.pos += len;
                    let rec = ev.record();
                    if let Some(prev) = self.last_t_us {
                        if rec.t_us.abs_diff(prev) > MAX_NEIGHBOUR_JUMP_US {
                            self.stats.time_jumps += 1;
                        }
                    }
                    self.last_t_us = Some(rec.t_us);
                    match rec.frame.version {
                        MavVersion::V1 => self.stats.v1_frames += 1,
                        MavVersion::V2 => self.stats.v2_frames += 1,
                    }
                    if rec.frame.version == MavVersion::V2
                        && rec
                            .frame
                            .bytes
                            .get(2)
                            .is_some_and(|f| f & IFLAG_SIGNED != 0)
                    {
                        self.stats.signed_frames += 1;
                    }
                    match &ev {
                        TlogEvent::Record(_) => self.stats.records += 1,
                        TlogEvent::Unknown(r) => {
                            self.stats.unknown += 1;
                            let id = r.frame.message_id;
                            let listed = &mut self.stats.unknown_by_id;
                            if let Some(n) = listed.get_mut(&id) {
                                *n += 1;
                            } else if listed.len() < MAX_LISTED_UNKNOWN_IDS {
                                listed.insert(id, 1);
                            } else {
                                self.stats.unknown_records_unlisted += 1;
                                if self.unlisted_seen.is_empty() {
                                    self.unlisted_seen = vec![0; (1 << 24) / 64];
                                }
                                let (w, b) = ((id as usize & 0xFF_FFFF) / 64, id % 64);
                                if self.unlisted_seen[w] & (1 << b) == 0 {
                                    self.unlisted_seen[w] |= 1 << b;
                                    self.stats.unknown_ids_unlisted += 1;
                                }
                            }
                        }
                    }
                    return Some(ev);
                }
            }
        }
    }

    /// Structure and CRC of the record that would start at `buf[at]`.
    fn check_at(&mut self, at: usize) -> Check {
        let b = &self.buf[at.min(self.buf.len())..];
        if b.len() <= TIMESTAMP_LEN {
            return Check::NeedMore;
        }
        let magic = b[TIMESTAMP_LEN];
        if magic != STX_V1 && magic != STX_V2 {
            return Check::Invalid;
        }
        let total = match frame_len(&b[TIMESTAMP_LEN..]) {
            None => return Check::NeedMore,
            Some(Err(())) => return Check::Invalid,
            Some(Ok(n)) => n,
        };
        if b.len() < TIMESTAMP_LEN + total {
            return Check::NeedMore;
        }
        let mut ts = [0u8; TIMESTAMP_LEN];
        ts.copy_from_slice(&b[..TIMESTAMP_LEN]);
        let t_us = u64::from_be_bytes(ts);
        let work = total as u64;
        self.stats.check_bytes += work;
        if self.check_credit >= work {
            self.check_credit -= work;
        } else {
            self.check_credit = 0;
            self.unpaid = true;
        }
        // CRC (and structure) through the frame decoder, on exactly this frame's bytes.
        self.probe.discard_pending();
        let before = self.probe.stats();
        self.probe
            .push_bounded(&b[TIMESTAMP_LEN..TIMESTAMP_LEN + total]);
        let ev = self.probe.next_event();
        let after = self.probe.stats();
        let clean = after.skipped_bytes == before.skipped_bytes;
        match ev {
            Some(FrameEvent::Frame(frame)) if clean && frame.bytes.len() == total => Check::Valid {
                t_us,
                frame,
                known: true,
            },
            Some(FrameEvent::Unknown(frame)) if clean && frame.bytes.len() == total => {
                Check::Valid {
                    t_us,
                    frame,
                    known: false,
                }
            }
            _ => Check::BadFrame {
                bad_crc: after.bad_crc > before.bad_crc,
            },
        }
    }

    /// Examine the record that would start at the current position.
    ///
    /// A record whose time fits the previous record's is accepted on its own. One that opens
    /// the stream (except a CRC-checked one with a plausible time at offset 0), or follows a
    /// clock jump, must also be followed by a valid record within a day of it (or by the end
    /// of the stream): two chained records are needed to anchor.
    fn candidate(&mut self) -> Candidate {
        let own = match self.waiting.take() {
            Some((at, check, unpaid)) if at == self.offset() => {
                self.unpaid |= unpaid;
                check
            }
            _ => self.check_at(self.pos),
        };
        let (t_us, frame, known) = match own {
            Check::NeedMore => return Candidate::NeedMore,
            Check::Invalid => return Candidate::Reject,
            Check::BadFrame { bad_crc } => {
                if bad_crc {
                    self.stats.bad_crc += 1;
                }
                return Candidate::Reject;
            }
            Check::Valid { t_us, frame, known } => (t_us, frame, known),
        };
        let len = TIMESTAMP_LEN + frame.bytes.len();
        let offset = self.offset();
        let near_prev = self
            .last_t_us
            .is_some_and(|p| t_us.abs_diff(p) <= MAX_NEIGHBOUR_JUMP_US);
        if !near_prev {
            let first = self.last_t_us.is_none();
            // unchecked (unknown-id) frames never carry a clock jump
            let plausible = epoch_plausible(t_us) || (first && offset == 0);
            if !plausible || (!first && !known) {
                if known {
                    self.stats.bad_time += 1;
                }
                return Candidate::Reject;
            }
            // a checked frame with a plausible time at the very start needs no second witness
            let strong_start = first && offset == 0 && known && epoch_plausible(t_us);
            let next_at = self.pos + len;
            if !strong_start && (next_at < self.buf.len() || !self.eof) {
                match self.check_at(next_at) {
                    Check::NeedMore if self.eof => {}
                    Check::NeedMore => {
                        let own = Check::Valid { t_us, frame, known };
                        self.waiting = Some((offset, own, self.unpaid));
                        return Candidate::NeedMore;
                    }
                    Check::Valid { t_us: t2, .. } if t2.abs_diff(t_us) <= MAX_NEIGHBOUR_JUMP_US => {
                    }
                    _ => {
                        if known {
                            self.stats.bad_time += 1;
                        }
                        return Candidate::Reject;
                    }
                }
            }
        }
        let rec = TlogRecord {
            t_us,
            frame,
            offset,
        };
        let ev = if known {
            TlogEvent::Record(rec)
        } else {
            TlogEvent::Unknown(rec)
        };
        Candidate::Accept(ev, len)
    }

    /// End of stream. Records that were waiting for a successor are released (take them with
    /// [`TlogDecoder::next_event`] afterwards); whatever is then left is a truncated record (if
    /// it could still have become one) or garbage. Returns the truncated tail, also kept in
    /// the stats.
    pub fn finish(&mut self) -> Option<TruncatedTail> {
        self.eof = true;
        while let Some(ev) = self.scan() {
            self.released.push_back(ev);
        }
        // Anything that can never complete is skipped first.
        while self.pending() > 0 {
            let b = &self.buf[self.pos..];
            let could_be_record = if b.len() <= TIMESTAMP_LEN {
                true
            } else {
                let magic = b[TIMESTAMP_LEN];
                (magic == STX_V1 || magic == STX_V2)
                    && !matches!(frame_len(&b[TIMESTAMP_LEN..]), Some(Err(())))
            };
            if could_be_record {
                break;
            }
            self.skip_one();
            while let Some(ev) = self.scan() {
                self.released.push_back(ev);
            }
        }
        let len = self.pending() as u64;
        self.skipping = false;
        if len == 0 {
            return None;
        }
        let tail = TruncatedTail {
            offset: self.offset(),
            len,
        };
        self.pos = self.buf.len();
        self.stats.truncated_tail = Some(tail);
        Some(tail)
    }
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

/// Blocking tlog reader over any [`Read`]; an iterator of events.
///
/// Fails with [`TlogErrorKind::NotATlog`] when the first [`SNIFF_LEN`] bytes (or the whole,
/// shorter, stream) hold no record. After end of stream, [`TlogReader::stats`] holds the
/// counters including a truncated tail.
pub struct TlogReader<R> {
    inner: R,
    path: PathBuf,
    dec: TlogDecoder,
    read_bytes: u64,
    eof: bool,
    finished: bool,
    failed: bool,
    chunk: Vec<u8>,
}

impl TlogReader<std::io::BufReader<std::fs::File>> {
    /// Open a file for reading.
    pub fn open(path: impl AsRef<Path>) -> Result<Self, TlogError> {
        let path = path.as_ref();
        let f = std::fs::File::open(path).map_err(|e| TlogError {
            path: path.to_path_buf(),
            offset: 0,
            kind: e.into(),
        })?;
        Ok(Self::new(std::io::BufReader::new(f), path))
    }
}

impl<R: Read> TlogReader<R> {
    /// Wrap a reader; `path` names it in errors.
    pub fn new(inner: R, path: impl Into<PathBuf>) -> Self {
        Self {
            inner,
            path: path.into(),
            dec: TlogDecoder::new(),
            read_bytes: 0,
            eof: false,
            finished: false,
            failed: false,
            chunk: vec![0; 64 * 1024],
        }
    }

    /// Decoder counters so far.
    pub fn stats(&self) -> &TlogStats {
        self.dec.stats()
    }

    /// Bytes read from the underlying reader so far.
    pub fn bytes_read(&self) -> u64 {
        self.read_bytes
    }

    fn not_a_tlog(&self) -> Option<TlogError> {
        (self.dec.records_seen() == 0 && self.dec.offset() >= SNIFF_LEN.min(self.read_bytes)).then(
            || TlogError {
                path: self.path.clone(),
                offset: 0,
                kind: TlogErrorKind::NotATlog {
                    scanned: self.read_bytes.min(SNIFF_LEN.max(self.dec.offset())),
                },
            },
        )
    }
}

impl<R: Read> Iterator for TlogReader<R> {
    type Item = Result<TlogEvent, TlogError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.failed {
            return None;
        }
        loop {
            if let Some(ev) = self.dec.next_event() {
                return Some(Ok(ev));
            }
            if self.dec.records_seen() == 0 && self.dec.offset() >= SNIFF_LEN {
                self.failed = true;
                return self.not_a_tlog().map(Err);
            }
            if self.finished {
                self.failed = true;
                if self.read_bytes > 0 {
                    return self.not_a_tlog().map(Err);
                }
                return None;
            }
            if self.eof {
                self.dec.finish();
                self.finished = true;
                continue;
            }
            match self.inner.read(&mut self.chunk) {
                Ok(0) => self.eof = true,
                Ok(n) => {
                    self.read_bytes += n as u64;
                    self.dec.push(&self.chunk[..n]);
                }
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => {
                    self.failed = true;
                    return Some(Err(TlogError {
                        path: self.path.clone(),
                        offset: self.read_bytes,
                        kind: e.into(),
                    }));
                }
            }
        }
    }
}

/// Async tlog reader over any [`AsyncRead`] (same rules as [`TlogReader`]).
pub struct AsyncTlogReader<R> {
    inner: R,
    path: PathBuf,
    dec: TlogDecoder,
    read_bytes: u64,
    finished: bool,
    done: bool,
    chunk: Vec<u8>,
}

impl<R: AsyncRead + Unpin> AsyncTlogReader<R> {
    /// Wrap a reader; `path` names it in errors.
    pub fn new(inner: R, path: impl Into<PathBuf>) -> Self {
        Self {
            inner,
            path: path.into(),
            dec: TlogDecoder::new(),
            read_bytes: 0,
            finished: false,
            done: false,
            chunk: vec![0; 64 * 1024],
        }
    }

    /// Decoder counters so far.
    pub fn stats(&self) -> &TlogStats {
        self.dec.stats()
    }

    fn not_a_tlog(&self) -> TlogError {
        TlogError {
            path: self.path.clone(),
            offset: 0,
            kind: TlogErrorKind::NotATlog {
                scanned: self.dec.offset().max(self.read_bytes.min(SNIFF_LEN)),
            },
        }
    }

    /// The next event, `Ok(None)` at end of stream.
    pub async fn next_event(&mut self) -> Result<Option<TlogEvent>, TlogError> {
        if self.done {
            return Ok(None);
        }
        loop {
            if let Some(ev) = self.dec.next_event() {
                return Ok(Some(ev));
            }
            if self.finished {
                self.done = true;
                if self.read_bytes > 0 && self.dec.records_seen() == 0 {
                    return Err(self.not_a_tlog());
                }
                return Ok(None);
            }
            if self.dec.records_seen() == 0 && self.dec.offset() >= SNIFF_LEN {
                self.done = true;
                return Err(self.not_a_tlog());
            }
            match self.inner.read(&mut self.chunk).await {
                Ok(0) => {
                    self.dec.finish();
                    self.finished = true;
                }
                Ok(n) => {
                    self.read_bytes += n as u64;
                    self.dec.push(&self.chunk[..n]);
                }
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => {
                    self.done = true;
                    return Err(TlogError {
                        path: self.path.clone(),
                        offset: self.read_bytes,
                        kind: e.into(),
                    });
                }
            }
        }
    }
}

/// Append one record (timestamp + frame bytes) to `out`.
pub fn encode_record(t_us: u64, frame: &[u8], out: &mut Vec<u8>) {
    out.extend_from_slice(&t_us.to_be_bytes());
    out.extend_from_slice(frame);
}

/// True when `frame` is exactly one complete MAVLink v1/v2 frame by its header (length,
/// flags); the CRC is not checked.
pub fn is_complete_frame(frame: &[u8]) -> bool {
    check_frame(frame).is_ok()
}

fn check_frame(frame: &[u8]) -> Result<(), TlogErrorKind> {
    match frame_len(frame) {
        Some(Ok(n)) if n == frame.len() => Ok(()),
        _ => Err(TlogErrorKind::BadFrame(frame.len())),
    }
}

/// Blocking tlog writer: records of v1 or v2 frames, as given.
pub struct TlogWriter<W> {
    inner: W,
    path: PathBuf,
    written: u64,
    buf: Vec<u8>,
}

impl<W: Write> TlogWriter<W> {
    /// Wrap a writer; `path` names it in errors.
    pub fn new(inner: W, path: impl Into<PathBuf>) -> Self {
        Self {
            inner,
            path: path.into(),
            written: 0,
            buf: Vec::with_capacity(512),
        }
    }

    /// Write one record. `frame` must be one complete frame (start byte to CRC/signature).
    pub fn write_record(&mut self, t_us: u64, frame: &[u8]) -> Result<(), TlogError> {
        check_frame(frame).map_err(|kind| TlogError {
            path: self.path.clone(),
            offset: self.written,
            kind,
        })?;
        self.buf.clear();
        encode_record(t_us, frame, &mut self.buf);
        self.inner.write_all(&self.buf).map_err(|e| TlogError {
            path: self.path.clone(),
            offset: self.written,
            kind: e.into(),
        })?;
        self.written += self.buf.len() as u64;
        Ok(())
    }

    /// Bytes written so far.
    pub fn bytes_written(&self) -> u64 {
        self.written
    }

    /// Flush the underlying writer.
    pub fn flush(&mut self) -> Result<(), TlogError> {
        self.inner.flush().map_err(|e| TlogError {
            path: self.path.clone(),
            offset: self.written,
            kind: e.into(),
        })
    }

    /// The underlying writer.
    pub fn into_inner(self) -> W {
        self.inner
    }
}

/// Async tlog writer (same format as [`TlogWriter`]).
pub struct AsyncTlogWriter<W> {
    inner: W,
    path: PathBuf,
    written: u64,
    buf: Vec<u8>,
}

impl<W: AsyncWrite + Unpin> AsyncTlogWriter<W> {
    /// Wrap a writer; `path` names it in errors.
    pub fn new(inner: W, path: impl Into<PathBuf>) -> Self {
        Self {
            inner,
            path: path.into(),
            written: 0,
            buf: Vec::with_capacity(512),
        }
    }

    /// Write one record.
    pub async fn write_record(&mut self, t_us: u64, frame: &[u8]) -> Result<(), TlogError> {
        check_frame(frame).map_err(|kind| TlogError {
            path: self.path.clone(),
            offset: self.written,
            kind,
        })?;
        self.buf.clear();
        encode_record(t_us, frame, &mut self.buf);
        self.inner
            .write_all(&self.buf)
            .await
            .map_err(|e| TlogError {
                path: self.path.clone(),
                offset: self.written,
                kind: e.into(),
            })?;
        self.written += self.buf.len() as u64;
        Ok(())
    }

    /// Flush the underlying writer.
    pub async fn flush(&mut self) -> Result<(), TlogError> {
        self.inner.flush().await.map_err(|e| TlogError {
            path: self.path.clone(),
            offset: self.written,
            kind: e.into(),
        })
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

/// Decode a whole in-memory tlog: events, then the final counters (after `finish`).
pub fn decode_all(bytes: &[u8]) -> (Vec<TlogEvent>, TlogStats) {
    let mut dec = TlogDecoder::new();
    dec.push(bytes);
    let mut events: Vec<TlogEvent> = std::iter::from_fn(|| dec.next_event()).collect();
    dec.finish();
    events.extend(std::iter::from_fn(|| dec.next_event()));
    (events, dec.stats().clone())
}

#[cfg(test)]
mod tests {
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
}
