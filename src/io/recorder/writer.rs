//! The file-owning half of the recorder, synchronous (the recorder task runs it): buffers,
//! writes through, rotates at `max_file_bytes`, prunes beyond `keep_files`, and rides out a
//! failing disk. Its log lines keep the target `quadposnet::io::recorder`.

use super::names::{session_file_name, session_key};
use super::{Counters, RecorderSettings, TlogFile, TlogStore, RETRY_AFTER, WRITE_CHUNK};
use crate::io::tlog::encode_record;
use std::io::Write;
use std::sync::Arc;
use std::time::Instant;

/// The target of the recorder's log lines (`RUST_LOG` filters name it).
const LOG_TARGET: &str = "quadposnet::io::recorder";

/// The file-owning half, synchronous (the recorder task runs it).
pub(super) struct SessionWriter {
    settings: RecorderSettings,
    store: Box<dyn TlogStore>,
    counters: Arc<Counters>,
    file: Option<(String, Box<dyn TlogFile>)>,
    file_bytes: u64,
    pending: Vec<u8>,
    pending_frames: u64,
    retry_at: Option<Instant>,
    failing: bool,
    /// Sequence number of the next file (found from the directory at the first open).
    next_seq: Option<u64>,
}

impl SessionWriter {
    pub(super) fn new(
        settings: RecorderSettings,
        store: Box<dyn TlogStore>,
        counters: Arc<Counters>,
    ) -> Self {
        Self {
            settings,
            store,
            counters,
            file: None,
            file_bytes: 0,
            pending: Vec::with_capacity(WRITE_CHUNK),
            pending_frames: 0,
            retry_at: None,
            failing: false,
            next_seq: None,
        }
    }

    /// One above the highest sequence number in the store (1 in an empty or missing one).
    fn first_free_seq(&mut self) -> u64 {
        let names = self.store.list().unwrap_or_default();
        names
            .iter()
            .filter_map(|n| session_key(n))
            .map(|k| k.0)
            .max()
            .unwrap_or(0)
            .saturating_add(1)
    }

    fn fail(&mut self, what: &str, e: std::io::Error) {
        Counters::add(&self.counters.write_errors, 1);
        let msg = format!("{what}: {e}");
        if !self.failing {
            tracing::warn!(target: LOG_TARGET, error = %msg, "tlog recording failing; frames are dropped until it recovers");
        }
        self.failing = true;
        self.counters.set_error(msg);
    }

    fn drop_pending(&mut self) {
        Counters::add(&self.counters.dropped_write_error, self.pending_frames);
        self.pending.clear();
        self.pending_frames = 0;
    }

    /// Open a new file named after `t_us`.
    fn open(&mut self, t_us: u64) -> bool {
        if self.retry_at.is_some_and(|t| Instant::now() < t) {
            return false;
        }
        self.retry_at = None;
        let first = match self.next_seq {
            Some(seq) => seq,
            None => self.first_free_seq(),
        };
        for seq in first..first.saturating_add(1000) {
            let name = session_file_name(seq, t_us);
            self.next_seq = Some(seq.saturating_add(1));
            match self.store.create(&name) {
                Ok(w) => {
                    Counters::add(&self.counters.files_opened, 1);
                    self.counters.set_current(Some(self.store.path_of(&name)));
                    tracing::info!(target: LOG_TARGET, file = %self.store.path_of(&name).display(), "recording tlog");
                    if self.failing {
                        tracing::info!(target: LOG_TARGET, "tlog recording recovered");
                        self.failing = false;
                    }
                    self.file = Some((name, w));
                    self.file_bytes = 0;
                    self.prune();
                    return true;
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
                Err(e) => {
                    let path = self.store.path_of(&name);
                    self.fail(&format!("create {}", path.display()), e);
                    self.retry_at = Some(Instant::now() + RETRY_AFTER);
                    return false;
                }
            }
        }
        self.fail(
            "create",
            std::io::Error::other("1000 consecutive sequence numbers are taken"),
        );
        self.retry_at = Some(Instant::now() + RETRY_AFTER);
        false
    }

    /// Delete our oldest files (lowest sequence numbers) beyond `keep_files`; never the one
    /// being written.
    fn prune(&mut self) {
        let keep = self.settings.keep_files as usize;
        if keep == 0 {
            return;
        }
        let mut ours: Vec<((u64, String, u32), String)> = match self.store.list() {
            Ok(names) => names
                .into_iter()
                .filter_map(|n| session_key(&n).map(|k| (k, n)))
                .collect(),
            Err(e) => {
                self.fail("list", e);
                return;
            }
        };
        ours.sort();
        let current = self.file.as_ref().map(|(n, _)| n.clone());
        let excess = ours.len().saturating_sub(keep);
        for (_, name) in ours.into_iter().take(excess) {
            if Some(&name) == current.as_ref() {
                continue;
            }
            match self.store.remove(&name) {
                Ok(()) => Counters::add(&self.counters.files_deleted, 1),
                Err(e) => self.fail(&format!("delete {name}"), e),
            }
        }
    }

    /// fsync the file being written (rotation, shutdown, panic flush).
    pub(super) fn sync(&mut self) {
        let Some((name, w)) = self.file.as_mut() else {
            return;
        };
        match w.flush().and_then(|()| w.sync()) {
            Ok(()) => Counters::add(&self.counters.syncs, 1),
            Err(e) => {
                let path = self.store.path_of(name);
                self.fail(&format!("fsync {}", path.display()), e);
            }
        }
    }

    fn close_file(&mut self) {
        self.sync();
        self.file = None;
        self.counters.set_current(None);
    }

    /// Buffer one record, rotating first if it would overflow the current file.
    pub(super) fn push(&mut self, t_us: u64, frame: &[u8]) {
        let rec_len = (8 + frame.len()) as u64;
        let would_be = self.file_bytes + self.pending.len() as u64 + rec_len;
        if self.file.is_some() && would_be > self.settings.max_file_bytes && would_be > rec_len {
            self.write_pending();
            self.close_file();
        }
        if self.file.is_none() && !self.open(t_us) {
            Counters::add(&self.counters.dropped_write_error, 1);
            return;
        }
        encode_record(t_us, frame, &mut self.pending);
        self.pending_frames += 1;
        if self.pending.len() >= WRITE_CHUNK {
            self.write_pending();
        }
    }

    /// Hand the buffered records to the file.
    pub(super) fn write_pending(&mut self) {
        if self.pending.is_empty() {
            return;
        }
        let Some((name, w)) = self.file.as_mut() else {
            self.drop_pending();
            return;
        };
        let res = w.write_all(&self.pending).and_then(|()| w.flush());
        let name = name.clone();
        match res {
            Ok(()) => {
                Counters::add(&self.counters.frames_written, self.pending_frames);
                Counters::add(&self.counters.bytes_written, self.pending.len() as u64);
                self.file_bytes += self.pending.len() as u64;
                self.pending.clear();
                self.pending_frames = 0;
            }
            Err(e) => {
                let path = self.store.path_of(&name);
                self.fail(&format!("write {}", path.display()), e);
                self.drop_pending();
                // this file is suspect (partial record): start a new one after the pause
                self.file = None;
                self.counters.set_current(None);
                self.retry_at = Some(Instant::now() + RETRY_AFTER);
            }
        }
    }

    pub(super) fn close(&mut self) {
        self.write_pending();
        self.close_file();
    }
}
