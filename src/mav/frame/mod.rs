//! Sans-IO MAVLink framing: bytes in, validated v1/v2 frames out, garbage counted and skipped.
//!
//! The same decoder serves serial and stream links, UDP datagrams and tlog records. It never
//! blocks, never panics on any byte sequence, and resyncs one byte at a time after a bad start
//! byte, a bad CRC or an over-long length. Frames whose message id is not in the dialect cannot
//! have their CRC checked; they are returned as [`FrameEvent::Unknown`] so a caller can count
//! them without trusting them.
//!
//! Bounded work per input byte: MAVLink has no header checksum, so every start byte opens a
//! candidate whose CRC covers up to 263 bytes, and a stream of `0xFE` bytes used to cost a
//! 260-byte CRC per byte. Each byte pushed now earns [`CRC_CREDIT_PER_BYTE`] bytes of CRC work
//! (banked up to [`CRC_CREDIT_MAX`]); a failed CRC is paid from that credit and the search
//! resumes one byte later, as before. Once the credit is spent, a failed candidate is skipped
//! whole (counted in [`FrameStats::budget_skips`]): its CRC work is then paid by the bytes it
//! consumes. So the CRC work is at most `(CRC_CREDIT_PER_BYTE + 1)` × bytes in, plus
//! `CRC_CREDIT_MAX`, whatever the bytes ([`FrameStats::crc_bytes`] counts it). Ordinary line
//! noise never comes near the limit; a flood of false starts may cost a real frame that
//! begins inside a skipped candidate.

use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::{MavlinkVersion, Message};
use std::sync::OnceLock;

/// Start byte of a MAVLink 1 frame.
pub const STX_V1: u8 = 0xFE;
/// Start byte of a MAVLink 2 frame.
pub const STX_V2: u8 = 0xFD;
/// v1 header length after the start byte (len, seq, sys, comp, msgid).
const V1_HEADER: usize = 5;
/// v2 header length after the start byte (len, incompat, compat, seq, sys, comp, msgid×3).
const V2_HEADER: usize = 9;
/// MAVLink 2 incompatibility flag: the frame is signed (13 trailing bytes).
const IFLAG_SIGNED: u8 = 0x01;
/// Length of a MAVLink 2 signature.
const SIGNATURE_LEN: usize = 13;
/// Longest possible frame: v2 header + 255 payload + CRC + signature.
pub const MAX_FRAME_LEN: usize = 1 + V2_HEADER + 255 + 2 + SIGNATURE_LEN;

/// Bytes of CRC work each input byte earns for checking candidates that then fail.
pub const CRC_CREDIT_PER_BYTE: u64 = 8;
/// Most CRC credit banked (absorbs a burst of false starts on a noisy line).
pub const CRC_CREDIT_MAX: u64 = 64 * 1024;

/// The MAVLink checksum (CRC-16/MCRF4XX, X.25 reflected polynomial 0x8408, initial 0xFFFF)
/// over `data` followed by the message's `extra_crc` byte: the same value as
/// `mavlink::calculate_crc`, computed eight bytes per step from precomputed tables
/// ("slice-by-8") instead of one table lookup chained per byte, which made the check the
/// largest single cost of reading a tlog.
pub fn mavlink_crc(data: &[u8], extra_crc: u8) -> u16 {
    let t = crc_tables();
    let mut crc: u16 = 0xFFFF;
    let mut chunks = data.chunks_exact(8);
    for c in &mut chunks {
        // the 16-bit register folds into the first two bytes; each byte then advances by
        // its distance to the end of the block
        let (a, b) = (c[0] ^ crc as u8, c[1] ^ (crc >> 8) as u8);
        crc = t[7][a as usize]
            ^ t[6][b as usize]
            ^ t[5][c[2] as usize]
            ^ t[4][c[3] as usize]
            ^ t[3][c[4] as usize]
            ^ t[2][c[5] as usize]
            ^ t[1][c[6] as usize]
            ^ t[0][c[7] as usize];
    }
    for &b in chunks.remainder().iter().chain(std::iter::once(&extra_crc)) {
        crc = (crc >> 8) ^ t[0][((crc as u8) ^ b) as usize];
    }
    crc
}

/// `t[k][i]`: the CRC register after byte `i` followed by `k` zero bytes, from 0.
fn crc_tables() -> &'static [[u16; 256]; 8] {
    static TABLES: OnceLock<Box<[[u16; 256]; 8]>> = OnceLock::new();
    TABLES.get_or_init(|| {
        let mut t = Box::new([[0u16; 256]; 8]);
        for i in 0..256 {
            let mut crc = i as u16;
            for _ in 0..8 {
                crc = if crc & 1 != 0 {
                    (crc >> 1) ^ 0x8408
                } else {
                    crc >> 1
                };
            }
            t[0][i] = crc;
        }
        for k in 1..8 {
            for i in 0..256 {
                let prev = t[k - 1][i];
                t[k][i] = (prev >> 8) ^ t[0][(prev & 0xFF) as usize];
            }
        }
        t
    })
}

/// One validated frame as it was on the wire.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RawFrame {
    /// Protocol version of the frame.
    pub version: MavVersion,
    /// Sender system id.
    pub system_id: u8,
    /// Sender component id.
    pub component_id: u8,
    /// Sequence number.
    pub sequence: u8,
    /// Message id.
    pub message_id: u32,
    /// The complete frame bytes, start byte to CRC (and signature, if any).
    pub bytes: Vec<u8>,
}

/// MAVLink protocol version of a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum MavVersion {
    /// MAVLink 1 (0xFE).
    V1,
    /// MAVLink 2 (0xFD).
    V2,
}

impl From<MavVersion> for MavlinkVersion {
    fn from(v: MavVersion) -> Self {
        match v {
            MavVersion::V1 => MavlinkVersion::V1,
            MavVersion::V2 => MavlinkVersion::V2,
        }
    }
}

impl RawFrame {
    /// Payload bytes (as sent; MAVLink 2 may have trimmed trailing zeros).
    pub fn payload(&self) -> &[u8] {
        let start = match self.version {
            MavVersion::V1 => 1 + V1_HEADER,
            MavVersion::V2 => 1 + V2_HEADER,
        };
        let len = self.bytes[1] as usize;
        &self.bytes[start..start + len]
    }

    /// Decode the payload into a dialect message.
    pub fn decode(&self) -> Result<MavMessage, mavlink::error::ParserError> {
        MavMessage::parse(self.version.into(), self.message_id, self.payload())
    }
}

/// What the decoder found next in the byte stream.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum FrameEvent {
    /// A frame of a known message id with a valid CRC.
    Frame(RawFrame),
    /// A structurally complete frame whose message id the dialect does not know (CRC unchecked).
    Unknown(RawFrame),
}

/// Counters of what the decoder had to throw away.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FrameStats {
    /// Valid frames returned.
    pub frames: u64,
    /// Frames with an unknown message id.
    pub unknown: u64,
    /// Candidate frames rejected for a bad CRC.
    pub bad_crc: u64,
    /// Bytes skipped while hunting for a start byte (including those of rejected frames).
    pub skipped_bytes: u64,
    /// Bytes run through the CRC (the decoder's work; see the module docs for its bound).
    pub crc_bytes: u64,
    /// Failed candidates skipped whole because the CRC credit was spent.
    pub budget_skips: u64,
}

/// Streaming MAVLink frame decoder (sans-IO). Feed bytes with [`FrameDecoder::push`], take
/// events with [`FrameDecoder::next_event`].
#[derive(Debug, Default)]
pub struct FrameDecoder {
    buf: Vec<u8>,
    /// Read position in `buf`; bytes before it are consumed.
    pos: usize,
    /// Index in `buf` where a unit (datagram, record) ends, if the caller said so.
    boundary: Option<usize>,
    /// CRC work still affordable for candidates that fail, bytes.
    crc_credit: u64,
    stats: FrameStats,
}

fn known_ids() -> &'static [bool] {
    static KNOWN: OnceLock<Vec<bool>> = OnceLock::new();
    KNOWN.get_or_init(|| {
        (0..65536u32)
            .map(|id| MavMessage::default_message_from_id(id).is_some())
            .collect()
    })
}

/// True when the dialect (ardupilotmega, which includes common) knows `message_id`.
pub fn is_known_message(message_id: u32) -> bool {
    known_ids()
        .get(message_id as usize)
        .copied()
        .unwrap_or(false)
}

/// Outcome of looking for a frame at the current position.
enum Probe {
    NeedMore,
    /// Not a frame here; resume `n` bytes later.
    Skip(usize),
    Got(FrameEvent, usize),
}

impl FrameDecoder {
    /// A decoder with empty buffers.
    pub fn new() -> Self {
        Self::default()
    }

    /// Append bytes received from a link or file.
    pub fn push(&mut self, bytes: &[u8]) {
        if self.pos > 0 && self.pos >= self.buf.len() / 2 {
            self.buf.drain(..self.pos);
            self.boundary = self.boundary.and_then(|b| b.checked_sub(self.pos));
            self.pos = 0;
        }
        self.buf.extend_from_slice(bytes);
        self.crc_credit = self
            .crc_credit
            .saturating_add((bytes.len() as u64).saturating_mul(CRC_CREDIT_PER_BYTE))
            .min(CRC_CREDIT_MAX);
    }

    /// Append bytes that form a complete unit (a UDP datagram, a tlog record's frame): a frame
    /// of unknown id that ends exactly here is accepted as [`FrameEvent::Unknown`].
    pub fn push_bounded(&mut self, bytes: &[u8]) {
        self.push(bytes);
        self.boundary = Some(self.buf.len());
    }

    /// Counters so far.
    pub fn stats(&self) -> FrameStats {
        self.stats
    }

    /// Bytes buffered but not yet turned into a frame or skipped.
    pub fn pending(&self) -> usize {
        self.buf.len() - self.pos
    }

    /// Drop whatever is buffered (e.g. at end of a UDP datagram or of a file), counting it as
    /// skipped. Returns how many bytes were dropped.
    pub fn discard_pending(&mut self) -> usize {
        let n = self.pending();
        self.stats.skipped_bytes += n as u64;
        self.buf.clear();
        self.pos = 0;
        self.boundary = None;
        n
    }

    /// The next frame in the buffered bytes, or `None` when more bytes are needed.
    pub fn next_event(&mut self) -> Option<FrameEvent> {
        loop {
            // hunt for a start byte
            let rest = &self.buf[self.pos..];
            match rest.iter().position(|&b| b == STX_V1 || b == STX_V2) {
                None => {
                    self.stats.skipped_bytes += rest.len() as u64;
                    self.pos = self.buf.len();
                    return None;
                }
                Some(k) => {
                    self.stats.skipped_bytes += k as u64;
                    self.pos += k;
                }
            }
            match self.probe() {
                Probe::NeedMore => return None,
                Probe::Skip(n) => {
                    self.stats.skipped_bytes += n as u64;
                    self.pos += n;
                }
                Probe::Got(ev, len) => {
                    self.pos += len;
                    match &ev {
                        FrameEvent::Frame(_) => self.stats.frames += 1,
                        FrameEvent::Unknown(_) => self.stats.unknown += 1,
                    }
                    return Some(ev);
                }
            }
        }
    }

    fn probe(&mut self) -> Probe {
        let b = &self.buf[self.pos..];
        let (version, hdr) = match b[0] {
            STX_V1 => (MavVersion::V1, V1_HEADER),
            _ => (MavVersion::V2, V2_HEADER),
        };
        if b.len() < 1 + hdr {
            return Probe::NeedMore;
        }
        let payload_len = b[1] as usize;
        let (seq, sys, comp, msgid, sig_len) = match version {
            MavVersion::V1 => (b[2], b[3], b[4], b[5] as u32, 0),
            MavVersion::V2 => {
                let incompat = b[2];
                if incompat & !IFLAG_SIGNED != 0 {
                    // unknown incompatibility flag: we must not parse this frame
                    return Probe::Skip(1);
                }
                let sig = if incompat & IFLAG_SIGNED != 0 {
                    SIGNATURE_LEN
                } else {
                    0
                };
                let id = b[7] as u32 | (b[8] as u32) << 8 | (b[9] as u32) << 16;
                (b[4], b[5], b[6], id, sig)
            }
        };
        let total = 1 + hdr + payload_len + 2 + sig_len;
        if b.len() < total {
            return Probe::NeedMore;
        }
        // the frame bytes are copied only once the frame is accepted: a copy per candidate
        // would cost as much as the CRC
        let frame = |b: &[u8]| RawFrame {
            version,
            system_id: sys,
            component_id: comp,
            sequence: seq,
            message_id: msgid,
            bytes: b[..total].to_vec(),
        };
        if !is_known_message(msgid) {
            let end = self.pos + total;
            let next = self.buf.get(end).copied();
            return match next {
                Some(STX_V1 | STX_V2) => Probe::Got(FrameEvent::Unknown(frame(b)), total),
                None if self.boundary == Some(end) => {
                    Probe::Got(FrameEvent::Unknown(frame(b)), total)
                }
                None => Probe::NeedMore,
                Some(_) => Probe::Skip(1),
            };
        }
        let crc_end = 1 + hdr + payload_len;
        let crc = u16::from_le_bytes([b[crc_end], b[crc_end + 1]]);
        let extra = MavMessage::extra_crc(msgid);
        let work = (crc_end - 1) as u64;
        self.stats.crc_bytes += work;
        if mavlink_crc(&b[1..crc_end], extra) != crc {
            self.stats.bad_crc += 1;
            if self.crc_credit >= work {
                self.crc_credit -= work;
                return Probe::Skip(1);
            }
            // out of credit: the bytes of this candidate pay for its CRC
            self.crc_credit = 0;
            self.stats.budget_skips += 1;
            return Probe::Skip(total);
        }
        Probe::Got(FrameEvent::Frame(frame(b)), total)
    }
}

/// Serialise `msg` as a MAVLink 2 frame from (`system_id`, `component_id`) with `sequence`.
pub fn encode_v2(system_id: u8, component_id: u8, sequence: u8, msg: &MavMessage) -> Vec<u8> {
    let mut raw = mavlink::MAVLinkV2MessageRaw::new();
    raw.serialize_message(header(system_id, component_id, sequence), msg);
    raw.raw_bytes().to_vec()
}

fn header(system_id: u8, component_id: u8, sequence: u8) -> mavlink::MavHeader {
    mavlink::MavHeader {
        system_id: system_id.into(),
        component_id,
        sequence,
    }
}

/// Serialise `msg` as a MAVLink 1 frame (for tests and for replaying to v1-only peers).
pub fn encode_v1(system_id: u8, component_id: u8, sequence: u8, msg: &MavMessage) -> Vec<u8> {
    let mut raw = mavlink::MAVLinkV1MessageRaw::new();
    raw.serialize_message(header(system_id, component_id, sequence), msg);
    raw.raw_bytes().to_vec()
}

#[cfg(test)]
mod tests;
