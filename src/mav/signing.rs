//! MAVLink 2 message signing: the shared key, verifying incoming signatures, signing our frames.
//!
//! As the MAVLink signing spec and its implementations (pymavlink, ArduPilot) define it: a signed
//! MAVLink 2 frame has incompatibility flag 0x01 and 13 trailing bytes — link id (1), timestamp
//! (6, little-endian, units of 10 µs since 2015-01-01 00:00:00 UTC) and the first 6 bytes of
//! SHA-256(key ‖ frame from the start byte to the timestamp). A frame is accepted when
//! - its signature matches the key, and
//! - its timestamp is later than the last one accepted on its stream (link id, system,
//!   component) — a replayed frame is refused — and, for a stream not seen before, no more than
//!   one minute behind our own timestamp.
//!
//! Our timestamp is the larger of the local clock and every timestamp accepted, +1 per frame we
//! sign: a Pi whose clock is stale still signs with timestamps the autopilot accepts once it has
//! heard the autopilot. The key comes from a file (see [`SigningKey::parse`]): a passphrase whose
//! SHA-256 is the key, as MAVProxy's `signing setup`, Mission Planner and QGroundControl derive
//! it, or `hex:` and the 64 hex digits of the key. Pure: the caller passes the time.

use crate::mav::frame::{mavlink_crc, RawFrame, STX_V2};
use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::Message;
use sha2::{Digest, Sha256};
use std::collections::HashMap;

/// Length of a MAVLink 2 signature block.
pub const SIGNATURE_LEN: usize = 13;
/// MAVLink 2 incompatibility flag: signed.
const IFLAG_SIGNED: u8 = 0x01;
/// The signing epoch, 2015-01-01 00:00:00 UTC, in UNIX seconds.
pub const SIGNING_EPOCH_UNIX_S: u64 = 1_420_070_400;
/// A new stream's first timestamp may lag ours by at most this (one minute), 10 µs units.
pub const NEW_STREAM_WINDOW: u64 = 6_000_000;
/// Most signed streams remembered (valid signatures only: a stranger cannot add any).
pub const MAX_STREAMS: usize = 4096;
/// Largest signing timestamp (48 bits).
const MAX_TIMESTAMP: u64 = (1 << 48) - 1;

/// The 32-byte secret shared with the autopilot and the ground station.
#[derive(Clone, PartialEq, Eq)]
pub struct SigningKey([u8; 32]);

impl std::fmt::Debug for SigningKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("SigningKey(…)")
    }
}

/// Why a key file's text is not a key.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum KeyError {
    /// Nothing but white space.
    #[error("the key file is empty (a passphrase, or hex: and 64 hex digits)")]
    Empty,
    /// `hex:` with something other than 64 hex digits.
    #[error("after `hex:` the key file must hold exactly 64 hex digits (32 bytes)")]
    BadHex,
}

impl SigningKey {
    /// The key as raw bytes.
    pub fn from_bytes(bytes: [u8; 32]) -> Self {
        Self(bytes)
    }

    /// SHA-256 of the passphrase (MAVProxy `signing setup`, Mission Planner, QGroundControl).
    pub fn from_passphrase(passphrase: &str) -> Self {
        Self(Sha256::digest(passphrase.as_bytes()).into())
    }

    /// A key file's text: its first line, trimmed, is a passphrase, or `hex:` and 64 hex digits.
    pub fn parse(text: &str) -> Result<Self, KeyError> {
        let line = text.lines().next().unwrap_or("").trim();
        if line.is_empty() {
            return Err(KeyError::Empty);
        }
        let Some(hex) = line.strip_prefix("hex:") else {
            return Ok(Self::from_passphrase(line));
        };
        let hex = hex.trim();
        if hex.len() != 64 || !hex.bytes().all(|b| b.is_ascii_hexdigit()) {
            return Err(KeyError::BadHex);
        }
        let mut key = [0u8; 32];
        for (i, k) in key.iter_mut().enumerate() {
            *k = u8::from_str_radix(&hex[2 * i..2 * i + 2], 16).map_err(|_| KeyError::BadHex)?;
        }
        Ok(Self(key))
    }

    /// The first 6 bytes of SHA-256(key ‖ `signed_part`).
    fn sign48(&self, signed_part: &[u8]) -> [u8; 6] {
        let mut h = Sha256::new();
        h.update(self.0);
        h.update(signed_part);
        let d = h.finalize();
        let mut s = [0u8; 6];
        s.copy_from_slice(&d[..6]);
        s
    }
}

/// What the signature of one frame says.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// Signed with our key, timestamp in order.
    Valid,
    /// Not signed (MAVLink 1, or MAVLink 2 without the signed flag).
    Unsigned,
    /// Signed, but not with our key (or altered).
    BadSignature,
    /// Signed with our key, but not later than the last frame of its stream: a replay.
    Replayed,
    /// A new stream more than a minute behind our timestamp.
    TooOld,
    /// A new stream when [`MAX_STREAMS`] are already known.
    TooManyStreams,
}

impl Verdict {
    /// A short reason, for logs.
    pub fn reason(self) -> &'static str {
        match self {
            Verdict::Valid => "signed",
            Verdict::Unsigned => "unsigned",
            Verdict::BadSignature => "bad signature",
            Verdict::Replayed => "replayed signature (timestamp not after its stream's last)",
            Verdict::TooOld => "signature timestamp over a minute old",
            Verdict::TooManyStreams => "too many signed streams",
        }
    }
}

/// The signing state of one link: key, our link id, our timestamp, each stream's last one.
#[derive(Debug, Clone)]
pub struct Signing {
    key: SigningKey,
    link_id: u8,
    /// Our timestamp, 10 µs since the signing epoch.
    timestamp: u64,
    streams: HashMap<(u8, u8, u8), u64>,
}

/// `t_us` (µs since the UNIX epoch) as a signing timestamp (0 before 2015).
pub fn signing_timestamp(t_us: u64) -> u64 {
    (t_us / 10)
        .saturating_sub(SIGNING_EPOCH_UNIX_S * 100_000)
        .min(MAX_TIMESTAMP)
}

impl Signing {
    /// Signing with `key`; our frames carry `link_id`.
    pub fn new(key: SigningKey, link_id: u8) -> Self {
        Self {
            key,
            link_id,
            timestamp: 0,
            streams: HashMap::new(),
        }
    }

    /// Our current timestamp, 10 µs since the signing epoch.
    pub fn timestamp(&self) -> u64 {
        self.timestamp
    }

    /// Check `frame`, received at `now_us` (µs since the UNIX epoch, our clock).
    pub fn verify(&mut self, frame: &RawFrame, now_us: u64) -> Verdict {
        let b = &frame.bytes;
        let signed = b.first() == Some(&STX_V2)
            && b.get(2).is_some_and(|f| f & IFLAG_SIGNED != 0)
            && b.len() > SIGNATURE_LEN;
        if !signed {
            return Verdict::Unsigned;
        }
        let sig = &b[b.len() - SIGNATURE_LEN..];
        if self.key.sign48(&b[..b.len() - 6]) != sig[7..13] {
            return Verdict::BadSignature;
        }
        let link_id = sig[0];
        let mut ts = [0u8; 8];
        ts[..6].copy_from_slice(&sig[1..7]);
        let ts = u64::from_le_bytes(ts);
        self.timestamp = self.timestamp.max(signing_timestamp(now_us));
        let stream = (link_id, frame.system_id, frame.component_id);
        match self.streams.get(&stream) {
            Some(&last) if ts <= last => return Verdict::Replayed,
            Some(_) => {}
            None if ts.saturating_add(NEW_STREAM_WINDOW) < self.timestamp => {
                return Verdict::TooOld
            }
            None if self.streams.len() >= MAX_STREAMS => return Verdict::TooManyStreams,
            None => {}
        }
        self.streams.insert(stream, ts);
        self.timestamp = self.timestamp.max(ts);
        Verdict::Valid
    }

    /// Sign `frame` (an unsigned MAVLink 2 frame, as [`crate::mav::frame::encode_v2`] makes
    /// it) in place at `now_us`: sets the signed flag, recomputes the CRC, appends the block.
    /// A MAVLink 1 or already signed frame is left alone (returns false).
    pub fn sign(&mut self, frame: &mut Vec<u8>, now_us: u64) -> bool {
        const HDR: usize = 10; // start byte + 9 header bytes
        if frame.len() < HDR + 2 || frame[0] != STX_V2 || frame[2] & IFLAG_SIGNED != 0 {
            return false;
        }
        let payload_len = frame[1] as usize;
        let crc_end = HDR + payload_len;
        if frame.len() != crc_end + 2 {
            return false;
        }
        let msg_id = u32::from(frame[7]) | u32::from(frame[8]) << 8 | u32::from(frame[9]) << 16;
        frame[2] |= IFLAG_SIGNED;
        let crc = mavlink_crc(&frame[1..crc_end], MavMessage::extra_crc(msg_id));
        frame[crc_end..crc_end + 2].copy_from_slice(&crc.to_le_bytes());
        self.timestamp = signing_timestamp(now_us)
            .max(self.timestamp.saturating_add(1))
            .min(MAX_TIMESTAMP);
        frame.push(self.link_id);
        frame.extend_from_slice(&self.timestamp.to_le_bytes()[..6]);
        let sig = self.key.sign48(frame);
        frame.extend_from_slice(&sig);
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mav::frame::{encode_v1, encode_v2, FrameDecoder, FrameEvent};
    use mavlink::dialects::ardupilotmega::{self as apm};

    const T_US: u64 = 1_765_000_000_000_000; // 2025-12

    fn msg() -> MavMessage {
        MavMessage::HEARTBEAT(apm::HEARTBEAT_DATA::default())
    }

    fn parse(bytes: &[u8]) -> RawFrame {
        let mut dec = FrameDecoder::new();
        dec.push(bytes);
        match dec.next_event() {
            Some(FrameEvent::Frame(f)) => f,
            other => panic!("{other:?}"),
        }
    }

    fn signer(pass: &str) -> Signing {
        Signing::new(SigningKey::from_passphrase(pass), 7)
    }

    #[test]
    fn a_signed_frame_still_decodes_and_verifies_with_the_same_key_only() {
        let mut tx = signer("secret");
        let mut f = encode_v2(1, 197, 3, &msg());
        assert!(tx.sign(&mut f, T_US));
        let frame = parse(&f);
        assert_eq!(frame.decode().unwrap(), msg());
        assert_eq!(signer("secret").verify(&frame, T_US), Verdict::Valid);
        assert_eq!(signer("other").verify(&frame, T_US), Verdict::BadSignature);
        // one flipped payload bit (CRC fixed up so the decoder takes it): bad signature
        let mut g = f.clone();
        g[10] ^= 1;
        let crc = mavlink_crc(&g[1..g.len() - 15], MavMessage::extra_crc(0));
        let n = g.len();
        g[n - 15..n - 13].copy_from_slice(&crc.to_le_bytes());
        assert_eq!(
            signer("secret").verify(&parse(&g), T_US),
            Verdict::BadSignature
        );
    }

    #[test]
    fn unsigned_frames_are_unsigned() {
        let mut rx = signer("secret");
        assert_eq!(
            rx.verify(&parse(&encode_v2(1, 1, 0, &msg())), T_US),
            Verdict::Unsigned
        );
        assert_eq!(
            rx.verify(&parse(&encode_v1(1, 1, 0, &msg())), T_US),
            Verdict::Unsigned
        );
        let mut v1 = encode_v1(1, 1, 0, &msg());
        assert!(!rx.sign(&mut v1, T_US), "MAVLink 1 cannot be signed");
    }

    #[test]
    fn a_replayed_frame_and_an_old_new_stream_are_refused() {
        let mut tx = signer("secret");
        let mut rx = signer("secret");
        let mut a = encode_v2(1, 197, 0, &msg());
        tx.sign(&mut a, T_US);
        let mut b = encode_v2(1, 197, 1, &msg());
        tx.sign(&mut b, T_US); // same clock reading: the timestamp still counts up
        assert_eq!(rx.verify(&parse(&a), T_US), Verdict::Valid);
        assert_eq!(rx.verify(&parse(&b), T_US), Verdict::Valid);
        assert_eq!(rx.verify(&parse(&a), T_US), Verdict::Replayed);
        assert_eq!(rx.verify(&parse(&b), T_US), Verdict::Replayed);
        // another sender whose first frame is two minutes behind our clock
        let mut late = signer("secret");
        let mut c = encode_v2(2, 1, 0, &msg());
        late.sign(&mut c, T_US - 120_000_000);
        assert_eq!(rx.verify(&parse(&c), T_US), Verdict::TooOld);
        // 30 s behind is within the window
        let mut d = encode_v2(3, 1, 0, &msg());
        late.sign(&mut d, T_US - 30_000_000);
        assert_eq!(rx.verify(&parse(&d), T_US), Verdict::Valid);
    }

    #[test]
    fn a_stale_local_clock_follows_the_timestamps_it_accepts() {
        let mut fc = signer("secret");
        let mut pi = signer("secret");
        let mut hb = encode_v2(1, 1, 0, &msg());
        fc.sign(&mut hb, T_US);
        // the Pi believes it is 1970: it accepts the FC's first frame (a new stream) ...
        assert_eq!(pi.verify(&parse(&hb), 5_000_000), Verdict::Valid);
        // ... and signs after it
        let mut ours = encode_v2(1, 197, 0, &msg());
        pi.sign(&mut ours, 5_000_000);
        assert!(pi.timestamp() > fc.timestamp());
        assert_eq!(fc.verify(&parse(&ours), T_US), Verdict::Valid);
    }

    #[test]
    fn key_files_take_a_passphrase_or_hex() {
        let hex = "hex:000102030405060708090a0b0c0d0e0f101112131415161718191a1b1c1d1e1f\n";
        let want: [u8; 32] = std::array::from_fn(|i| i as u8);
        assert_eq!(
            SigningKey::parse(hex).unwrap(),
            SigningKey::from_bytes(want)
        );
        assert_eq!(
            SigningKey::parse("  my pass  \nignored").unwrap(),
            SigningKey::from_passphrase("my pass")
        );
        assert_eq!(SigningKey::parse(" \n"), Err(KeyError::Empty));
        assert_eq!(SigningKey::parse("hex:0011"), Err(KeyError::BadHex));
        assert_eq!(
            format!("{:?}", SigningKey::from_bytes(want)),
            "SigningKey(…)"
        );
    }
}
