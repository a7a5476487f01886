//! The sans-IO record decoder: bytes in, [`TlogEvent`]s out, by the rules of the module docs
//! ([`super`]): candidates checked by CRC and time, resyncs counted, the checking work bounded.

use super::{
    frame_len, TlogEvent, TlogRecord, TlogStats, TruncatedTail, CHECK_CREDIT_MAX,
    CHECK_CREDIT_PER_BYTE, EPOCH_MAX_US, EPOCH_MIN_US, IFLAG_SIGNED, MAX_LISTED_UNKNOWN_IDS,
    MAX_NEIGHBOUR_JUMP_US, TIMESTAMP_LEN,
};
use crate::mav::frame::{FrameDecoder, FrameEvent, MavVersion, RawFrame, STX_V1, STX_V2};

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

/// Decode a whole in-memory tlog: events, then the final counters (after `finish`).
pub fn decode_all(bytes: &[u8]) -> (Vec<TlogEvent>, TlogStats) {
    let mut dec = TlogDecoder::new();
    dec.push(bytes);
    let mut events: Vec<TlogEvent> = std::iter::from_fn(|| dec.next_event()).collect();
    dec.finish();
    events.extend(std::iter::from_fn(|| dec.next_event()));
    (events, dec.stats().clone())
}
