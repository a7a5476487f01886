//! Session file names: `quadposnet-NNNNNN-YYYYmmdd-HHMMSS.tlog`, ordered by sequence number
//! (older, unnumbered names first), never by the time in the name.

use super::FILE_PREFIX;
use crate::io::tlog::civil_utc;
use std::path::Path;

/// `quadposnet-NNNNNN-YYYYmmdd-HHMMSS.tlog`: sequence number `seq` (at least 6 digits), then
/// the UTC time of a UNIX µs time (`00000000-000000` for a clock past year 9999: the sequence
/// number orders the files, so the name stays valid).
pub fn session_file_name(seq: u64, t_us: u64) -> String {
    let stamp = match civil_utc(t_us / 1_000_000) {
        Some((y, mo, d, h, mi, s)) => format!("{y:04}{mo:02}{d:02}-{h:02}{mi:02}{s:02}"),
        None => UNKNOWN_STAMP.to_string(),
    };
    format!("{FILE_PREFIX}{seq:06}-{stamp}.tlog")
}

/// The date-time part of a file name whose clock the calendar cannot represent.
const UNKNOWN_STAMP: &str = "00000000-000000";

/// `YYYYmmdd-HHMMSS`?
fn is_stamp(s: &str) -> bool {
    s.len() == 15
        && s.as_bytes()[8] == b'-'
        && s.bytes()
            .enumerate()
            .all(|(i, c)| i == 8 || c.is_ascii_digit())
}

/// Sort key of one of our file names: (sequence, date-time, legacy suffix). Names without a
/// sequence (older versions) get sequence 0. Other names give `None`.
pub(super) fn session_key(name: &str) -> Option<(u64, String, u32)> {
    let stem = name.strip_prefix(FILE_PREFIX)?.strip_suffix(".tlog")?;
    if let Some((seq, stamp)) = stem.split_once('-') {
        if seq.len() >= 6 && seq.len() <= 19 && seq.bytes().all(|c| c.is_ascii_digit()) {
            if let (Ok(seq @ 1..), true) = (seq.parse::<u64>(), is_stamp(stamp)) {
                return Some((seq, stamp.to_string(), 0));
            }
        }
    }
    // legacy: quadposnet-YYYYmmdd-HHMMSS[-n].tlog
    let (stamp, n) = match stem.get(15..) {
        Some("") => (stem, 0),
        Some(rest) => (stem.get(..15)?, rest.strip_prefix('-')?.parse().ok()?),
        None => return None,
    };
    is_stamp(stamp).then(|| (0, stamp.to_string(), n))
}

/// For tests and tools: is `path` one of our session files?
pub fn is_session_file(path: &Path) -> bool {
    path.file_name()
        .and_then(|n| n.to_str())
        .is_some_and(|n| session_key(n).is_some())
}
