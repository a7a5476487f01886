//! The async I/O shell: links, tlog files, recording; it moves bytes and decides nothing.

pub mod clock;
pub mod keyfile;
pub mod link;
pub mod reconnect;
pub mod recorder;
pub mod sdnotify;
pub mod tlog;
