//! Session recorder: every frame sent and received, with its time, to rotating tlogs in a
//! directory — without ever blocking or stopping navigation.
//!
//! Callers hand frames to a [`RecorderHandle`], which only `try_send`s into a bounded channel:
//! when the queue is full the frame is dropped and counted. A blocking task
//! ([`spawn_recorder`]) owns the files: it writes `<dir>/quadposnet-NNNNNN-YYYYmmdd-HHMMSS.tlog`
//! (a sequence number one above the highest already in `dir`, then the UTC time of the first
//! record), starts a new file when the next record would pass `max_file_bytes`, and deletes the
//! oldest of its own files beyond `keep_files`. "Oldest" is by sequence number, never by the
//! time in the name: a Pi without a real-time clock can boot with a stale clock, and a
//! time-ordered prune then deleted the current session's files instead of the old ones. The
//! sequence only grows, the file being written is never deleted, and names of older versions
//! (`quadposnet-YYYYmmdd-HHMMSS[-n].tlog`, no sequence) count as older than any numbered one. A failing disk (full, read-only, unplugged) costs only the frames that
//! could not be written: errors are counted, logged once per failure spell, and the task
//! retries with a fresh file after [`RETRY_AFTER`]. Storage goes through the [`TlogStore`]
//! trait so tests can inject failures.
//!
//! What survives the process dying (the release build aborts on a panic; systemd's watchdog
//! kills with SIGABRT; an operator may SIGKILL). The writer is write-through with bounded
//! buffering: it hands what it holds to the kernel whenever the queue runs empty, at
//! [`WRITE_CHUNK`] bytes and at least every [`WRITE_EVERY`], so a frame sits in this process
//! for at most that long (plus the writer thread's scheduling) and the kernel's page cache
//! keeps it whatever kills the process afterwards. Durability against power loss: the file is
//! fsynced (`sync_data`) when it is rotated and at shutdown. On a panic, the hook of
//! [`install_panic_flush`] (the daemon installs it) queues a flush marker behind every frame
//! already queued and waits up to [`PANIC_FLUSH_WAIT`] until the writer has written and
//! fsynced them, before the process aborts.

use crate::io::tlog::{civil_utc, encode_record, is_complete_frame};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::sync::mpsc;

/// After a write or create error, frames are dropped (and counted) for this long before a new
/// file is tried.
pub const RETRY_AFTER: Duration = Duration::from_secs(5);
/// Buffered bytes that force a write even while frames keep coming.
pub const WRITE_CHUNK: usize = 64 * 1024;
/// Buffered records are written at least this often, even while frames keep coming.
pub const WRITE_EVERY: Duration = Duration::from_millis(20);
/// How long a panic waits for the recorders to write and fsync what was queued before it.
pub const PANIC_FLUSH_WAIT: Duration = Duration::from_secs(1);
/// File name prefix of our tlogs.
pub const FILE_PREFIX: &str = "quadposnet-";

/// Recorder settings (the `[record]` configuration, as plain values).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecorderSettings {
    /// Directory for the tlogs (created if missing).
    pub dir: PathBuf,
    /// Start a new file when the next record would make the current one larger than this.
    pub max_file_bytes: u64,
    /// Keep at most this many of our files in `dir` (oldest deleted first); 0 keeps all.
    pub keep_files: u32,
    /// Frames the channel holds before callers' frames are dropped.
    pub queue_len: usize,
}

impl Default for RecorderSettings {
    fn default() -> Self {
        Self {
            dir: PathBuf::from("tlogs"),
            max_file_bytes: 64 * 1024 * 1024,
            keep_files: 50,
            queue_len: 4096,
        }
    }
}

impl From<&crate::config::RecordConfig> for RecorderSettings {
    fn from(c: &crate::config::RecordConfig) -> Self {
        Self {
            dir: c.dir.clone(),
            max_file_bytes: c.max_file_bytes,
            keep_files: c.keep_files,
            ..Self::default()
        }
    }
}

/// Which way a frame went (tlogs do not store it; it is counted).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    /// Received from the link.
    Rx,
    /// Sent by us.
    Tx,
}

/// A tlog file being written: bytes, and a way to make them durable.
pub trait TlogFile: Write + Send {
    /// Make everything written so far durable (fsync of the data).
    fn sync(&mut self) -> std::io::Result<()>;
}

impl TlogFile for std::fs::File {
    fn sync(&mut self) -> std::io::Result<()> {
        self.sync_data()
    }
}

/// Where tlog files live. [`DirStore`] is the real one; tests inject failing ones.
pub trait TlogStore: Send + 'static {
    /// Create a new, empty file called `name`; `AlreadyExists` if it is taken.
    fn create(&mut self, name: &str) -> std::io::Result<Box<dyn TlogFile>>;
    /// Names of the files in the store.
    fn list(&mut self) -> std::io::Result<Vec<String>>;
    /// Delete a file.
    fn remove(&mut self, name: &str) -> std::io::Result<()>;
    /// Where `name` is, for logs and stats.
    fn path_of(&self, name: &str) -> PathBuf;
}

/// Files in a directory on disk.
#[derive(Debug, Clone)]
pub struct DirStore {
    dir: PathBuf,
}

impl DirStore {
    /// A store in `dir` (created on first use).
    pub fn new(dir: impl Into<PathBuf>) -> Self {
        Self { dir: dir.into() }
    }
}

impl TlogStore for DirStore {
    fn create(&mut self, name: &str) -> std::io::Result<Box<dyn TlogFile>> {
        std::fs::create_dir_all(&self.dir)?;
        let f = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(self.dir.join(name))?;
        Ok(Box::new(f))
    }

    fn list(&mut self) -> std::io::Result<Vec<String>> {
        let mut names = Vec::new();
        for e in std::fs::read_dir(&self.dir)? {
            if let Some(n) = e?.file_name().to_str() {
                names.push(n.to_string());
            }
        }
        Ok(names)
    }

    fn remove(&mut self, name: &str) -> std::io::Result<()> {
        std::fs::remove_file(self.dir.join(name))
    }

    fn path_of(&self, name: &str) -> PathBuf {
        self.dir.join(name)
    }
}

/// A snapshot of the recorder's counters.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RecorderStats {
    /// Frames received from the link and handed to the recorder.
    pub rx_frames: u64,
    /// Frames we sent and handed to the recorder.
    pub tx_frames: u64,
    /// Frames written to a file.
    pub frames_written: u64,
    /// Bytes written (all files).
    pub bytes_written: u64,
    /// Frames dropped because the queue was full (the writer could not keep up).
    pub dropped_queue_full: u64,
    /// Frames dropped because writing failed (or while waiting to retry).
    pub dropped_write_error: u64,
    /// Byte slices that are not one complete MAVLink frame, refused.
    pub rejected_frames: u64,
    /// Create / write / delete errors.
    pub write_errors: u64,
    /// Files created.
    pub files_opened: u64,
    /// Old files deleted by `keep_files`.
    pub files_deleted: u64,
    /// Successful fsyncs (rotation, shutdown, panic flush).
    pub syncs: u64,
    /// The file being written, if any.
    pub current_file: Option<PathBuf>,
    /// The last error, if any.
    pub last_error: Option<String>,
}

#[derive(Debug, Default)]
struct Counters {
    rx_frames: AtomicU64,
    tx_frames: AtomicU64,
    frames_written: AtomicU64,
    bytes_written: AtomicU64,
    dropped_queue_full: AtomicU64,
    dropped_write_error: AtomicU64,
    rejected_frames: AtomicU64,
    write_errors: AtomicU64,
    files_opened: AtomicU64,
    files_deleted: AtomicU64,
    syncs: AtomicU64,
    current_file: Mutex<Option<PathBuf>>,
    last_error: Mutex<Option<String>>,
}

impl Counters {
    fn snapshot(&self) -> RecorderStats {
        let get = |a: &AtomicU64| a.load(Ordering::Relaxed);
        RecorderStats {
            rx_frames: get(&self.rx_frames),
            tx_frames: get(&self.tx_frames),
            frames_written: get(&self.frames_written),
            bytes_written: get(&self.bytes_written),
            dropped_queue_full: get(&self.dropped_queue_full),
            dropped_write_error: get(&self.dropped_write_error),
            rejected_frames: get(&self.rejected_frames),
            write_errors: get(&self.write_errors),
            files_opened: get(&self.files_opened),
            files_deleted: get(&self.files_deleted),
            syncs: get(&self.syncs),
            current_file: self.current_file.lock().ok().and_then(|g| g.clone()),
            last_error: self.last_error.lock().ok().and_then(|g| g.clone()),
        }
    }

    fn add(a: &AtomicU64, n: u64) {
        a.fetch_add(n, Ordering::Relaxed);
    }

    fn set_error(&self, e: String) {
        if let Ok(mut g) = self.last_error.lock() {
            *g = Some(e);
        }
    }

    fn set_current(&self, p: Option<PathBuf>) {
        if let Ok(mut g) = self.current_file.lock() {
            *g = p;
        }
    }
}

enum Item {
    /// A record to write.
    Frame { t_us: u64, frame: Vec<u8> },
    /// Write and fsync everything queued before this, then answer.
    Flush(std::sync::mpsc::SyncSender<()>),
}

/// The recorders running in this process, for the panic hook (weak: they still end when
/// every handle is dropped).
static RUNNING: Mutex<Vec<mpsc::WeakSender<Item>>> = Mutex::new(Vec::new());

fn register(tx: &mpsc::Sender<Item>) {
    if let Ok(mut running) = RUNNING.lock() {
        running.retain(|w| w.strong_count() > 0);
        running.push(tx.downgrade());
    }
}

/// Ask every running recorder to write and fsync what is queued now, and wait (at most
/// `wait`) until they have. Returns how many confirmed. Never blocks on a lock or a full queue
/// beyond `wait`: it runs in the panic hook, on whatever thread panicked.
pub fn flush_all(wait: Duration) -> usize {
    let deadline = Instant::now() + wait;
    let senders: Vec<mpsc::Sender<Item>> = match RUNNING.try_lock() {
        Ok(running) => running.iter().filter_map(|w| w.upgrade()).collect(),
        Err(_) => return 0,
    };
    let mut answers = Vec::new();
    for tx in senders {
        let (ack_tx, ack_rx) = std::sync::mpsc::sync_channel(1);
        let mut item = Item::Flush(ack_tx);
        loop {
            match tx.try_send(item) {
                Ok(()) => {
                    answers.push(ack_rx);
                    break;
                }
                Err(mpsc::error::TrySendError::Full(back)) if Instant::now() < deadline => {
                    item = back;
                    std::thread::sleep(Duration::from_millis(1));
                }
                Err(_) => break,
            }
        }
    }
    answers
        .iter()
        .filter(|a| {
            a.recv_timeout(deadline.saturating_duration_since(Instant::now()))
                .is_ok()
        })
        .count()
}

/// Install (once) a panic hook that, after the previous hook has printed the panic, gives the
/// running recorders [`PANIC_FLUSH_WAIT`] to write and fsync every frame queued before it. The
/// release build aborts right after the hook, so this is what keeps the tlog whole then.
pub fn install_panic_flush() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            previous(info);
            let n = flush_all(PANIC_FLUSH_WAIT);
            eprintln!("quadposnet: panic: {n} tlog recorder(s) flushed and synced");
        }));
    });
}

/// The callers' side: cheap to clone, never blocks.
#[derive(Debug, Clone)]
pub struct RecorderHandle {
    tx: mpsc::Sender<Item>,
    counters: Arc<Counters>,
}

impl RecorderHandle {
    /// Queue one complete frame with its time (UNIX µs). Returns false when it was dropped
    /// (queue full, recorder gone, or not a frame); the drop is counted.
    pub fn record(&self, dir: Direction, t_us: u64, frame: &[u8]) -> bool {
        match dir {
            Direction::Rx => Counters::add(&self.counters.rx_frames, 1),
            Direction::Tx => Counters::add(&self.counters.tx_frames, 1),
        }
        if !is_complete_frame(frame) {
            Counters::add(&self.counters.rejected_frames, 1);
            return false;
        }
        let item = Item::Frame {
            t_us,
            frame: frame.to_vec(),
        };
        match self.tx.try_send(item) {
            Ok(()) => true,
            Err(_) => {
                Counters::add(&self.counters.dropped_queue_full, 1);
                false
            }
        }
    }

    /// The counters now.
    pub fn stats(&self) -> RecorderStats {
        self.counters.snapshot()
    }
}

/// Start the recorder on a blocking thread of the current tokio runtime. It ends (flushing
/// its file) when every [`RecorderHandle`] is dropped; the join handle yields the final stats.
pub fn spawn_recorder(
    settings: RecorderSettings,
    store: Box<dyn TlogStore>,
) -> (RecorderHandle, tokio::task::JoinHandle<RecorderStats>) {
    let (tx, rx) = mpsc::channel(settings.queue_len.max(1));
    let counters = Arc::new(Counters::default());
    let handle = RecorderHandle {
        tx,
        counters: counters.clone(),
    };
    register(&handle.tx);
    let task = tokio::task::spawn_blocking(move || {
        let mut w = SessionWriter::new(settings, store, counters.clone());
        let mut rx = rx;
        let mut written_at = Instant::now();
        while let Some(item) = rx.blocking_recv() {
            match item {
                Item::Frame { t_us, frame } => w.push(t_us, &frame),
                Item::Flush(done) => {
                    w.write_pending();
                    w.sync();
                    let _ = done.try_send(());
                }
            }
            // write-through, bounded: nothing waits here for more than WRITE_EVERY
            if rx.is_empty() || written_at.elapsed() >= WRITE_EVERY {
                w.write_pending();
                written_at = Instant::now();
            }
        }
        w.close();
        counters.snapshot()
    });
    (handle, task)
}

/// Start a recorder writing to `settings.dir` on disk.
pub fn spawn_dir_recorder(
    settings: RecorderSettings,
) -> (RecorderHandle, tokio::task::JoinHandle<RecorderStats>) {
    let store = Box::new(DirStore::new(settings.dir.clone()));
    spawn_recorder(settings, store)
}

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
fn session_key(name: &str) -> Option<(u64, String, u32)> {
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

/// The file-owning half, synchronous (the recorder task runs it).
struct SessionWriter {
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
    fn new(settings: RecorderSettings, store: Box<dyn TlogStore>, counters: Arc<Counters>) -> Self {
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
            tracing::warn!(error = %msg, "tlog recording failing; frames are dropped until it recovers");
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
                    tracing::info!(file = %self.store.path_of(&name).display(), "recording tlog");
                    if self.failing {
                        tracing::info!("tlog recording recovered");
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
    fn sync(&mut self) {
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
    fn push(&mut self, t_us: u64, frame: &[u8]) {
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
    fn write_pending(&mut self) {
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

    fn close(&mut self) {
        self.write_pending();
        self.close_file();
    }
}

/// For tests and tools: is `path` one of our session files?
pub fn is_session_file(path: &Path) -> bool {
    path.file_name()
        .and_then(|n| n.to_str())
        .is_some_and(|n| session_key(n).is_some())
}

#[cfg(test)]
mod tests {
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
}
