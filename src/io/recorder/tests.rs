//! Unit tests of the recorder: names, order, rotation, pruning.

use super::names::session_key;
use super::*;

#[test]
fn file_names_sort_by_sequence_never_by_time() {
    let t = 1_765_540_245_000_000; // 2025-12-12T11:50:45Z
    assert_eq!(
        session_file_name(7, t),
        "quadposnet-000007-20251212-115045.tlog"
    );
    assert_eq!(
        session_file_name(1_234_567, t),
        "quadposnet-1234567-20251212-115045.tlog"
    );
    // a clock past the calendar: a valid name that still sorts by its sequence
    let far = session_file_name(8, u64::MAX);
    assert_eq!(far, "quadposnet-000008-00000000-000000.tlog");
    assert!(session_key("quadposnet-000007-20251212-115045.tlog") < session_key(&far));
    assert_eq!(
        session_key("quadposnet-000007-20251212-115045.tlog"),
        Some((7, "20251212-115045".to_string(), 0))
    );
    // a later sequence with an earlier (stale-clock) time is still newer
    assert!(
        session_key("quadposnet-000007-20261212-115045.tlog")
            < session_key("quadposnet-000008-19700101-000012.tlog")
    );
    assert!(
        session_key("quadposnet-000009-20251212-115045.tlog")
            < session_key("quadposnet-1000000-19700101-000000.tlog")
    );
    // older versions' names: before every numbered one, by time then suffix
    assert_eq!(
        session_key("quadposnet-20251212-115045-2.tlog"),
        Some((0, "20251212-115045".to_string(), 2))
    );
    assert!(
        session_key("quadposnet-20251212-115045.tlog")
            < session_key("quadposnet-20251212-115045-1.tlog")
    );
    assert!(
        session_key("quadposnet-20991212-115045.tlog")
            < session_key("quadposnet-000001-19700101-000000.tlog")
    );
    assert_eq!(session_key("other.tlog"), None);
    assert_eq!(session_key("quadposnet-2025121x-115045.tlog"), None);
    assert_eq!(session_key("quadposnet-20251212-115045-x.tlog"), None);
    assert_eq!(session_key("quadposnet-000000-20251212-115045.tlog"), None);
    assert_eq!(session_key("quadposnet-000001-2025121-115045.tlog"), None);
}
