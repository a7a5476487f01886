//! The I/O shell: links and reconnects (UDP, TCP, a serial pty), tlog reading, writing and recording, packaging files.
//!
//! One test binary for the group (it links once); each former `tests/<name>.rs` is a module.

#[path = "../link_support/mod.rs"]
mod link_support;

mod cli_messages;
mod link_reconnect;
mod packaging;
mod serial_pty;
mod tlog_recorder;
mod tlog_roundtrip;
